// Automatic white balance: its cues, its model file and the shipped fit.
#include <filesystem>
#include <fstream>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "isp/mosaic.h"
#include "isp/noise.h"
#include "isp/white_balance.h"
#include "temp_dir.h"

using namespace stereoisp;
using stereoisp::fixtures::TempDir;

namespace {

// Grey surfaces of random brightness under a light with these gains (red, blue against green).
cv::Mat greyScene(double redGain, double blueGain, const BayerFormat& format, uint64_t seed) {
    cv::Mat rgb(64, 96, CV_32FC3);
    cv::RNG rng(seed);
    for (int y = 0; y < rgb.rows; y += 4)
        for (int x = 0; x < rgb.cols; x += 4) {
            const float grey = 0.05f + 0.6f * static_cast<float>(rng.uniform(0.0, 1.0));
            rgb(cv::Rect(x, y, 4, 4)).setTo(cv::Scalar(grey / redGain, grey, grey / blueGain));
        }
    return mosaicFromRgb(rgb, format);
}

WhiteBalanceModel::Weights cueWeights(int cue) {
    WhiteBalanceModel::Weights weights = WhiteBalanceModel::Weights::zeros();
    weights(0, 2 * cue) = weights(1, 2 * cue + 1) = 1;
    return weights;
}

}  // namespace

TEST(WhiteBalance, EveryCueFindsTheLightOfAGreyScene) {
    for (auto order : {BayerFormat::Order::RGGB, BayerFormat::Order::GBRG}) {
        const BayerFormat format(order, 12);
        const WhiteBalanceCues cues = measureWhiteBalanceCues(greyScene(2.1, 1.7, format, 3), format);
        for (int c = 0; c < WhiteBalanceCues::kCues; ++c) {
            EXPECT_NEAR(cues.values[2 * c], std::log(2.1), 2e-3) << WhiteBalanceCues::names()[c];
            EXPECT_NEAR(cues.values[2 * c + 1], std::log(1.7), 2e-3) << WhiteBalanceCues::names()[c];
        }
    }
}

TEST(WhiteBalance, ClippedAndBlackPixelsSayNothing) {
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    cv::Mat mosaic = greyScene(2.0, 1.5, format, 5);
    mosaic(cv::Rect(0, 0, 48, 64)).setTo(1.0f);  // half the picture clipped white: no light's colour in it
    const WhiteBalanceCues cues = measureWhiteBalanceCues(mosaic, format);
    EXPECT_NEAR(cues.values[0], std::log(2.0), 2e-3);
    EXPECT_NEAR(cues.values[1], std::log(1.5), 2e-3);
    const WhiteBalanceCues dark = measureWhiteBalanceCues(cv::Mat(64, 96, CV_32FC1, cv::Scalar(0.001f)), format);
    for (double v : dark.values) EXPECT_EQ(v, 0.0) << "too dark to tell: grey";
}

TEST(WhiteBalance, TheLightErrorIsTheAngleBetweenTheLightsTheGainsImply) {
    // Gains (1, 1, 2) imply the light (1, 1, 0.5): 15.79 degrees from a grey one.
    EXPECT_NEAR(lightAngleDegrees({1, 1, 2}, {1, 1, 1}), 15.79, 0.01);
    // A common scale (the exposure) is not an error of the light, and the angle is symmetric.
    EXPECT_NEAR(lightAngleDegrees({4, 2, 3}, {2, 1, 1.5}), 0, 1e-6);
    EXPECT_NEAR(lightAngleDegrees({2, 1, 1.6}, {2.2, 1, 1.5}), lightAngleDegrees({2.2, 1, 1.5}, {2, 1, 1.6}), 1e-9);
    EXPECT_GT(lightAngleDegrees({2, 1, 1.6}, {2.2, 1, 1.5}), 1);
}

TEST(WhiteBalance, ModelClampsToItsRangeOfLights) {
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const WhiteBalanceModel model(cueWeights(0), {std::log(1.8), std::log(1.4)}, {std::log(2.5), std::log(2.0)});
    const auto inside = model.estimate(greyScene(2.2, 1.6, format, 1), format);
    EXPECT_NEAR(inside[0], 2.2, 0.01);
    EXPECT_EQ(inside[1], 1.0);
    EXPECT_NEAR(inside[2], 1.6, 0.01);
    const auto outside = model.estimate(greyScene(4.0, 1.0, format, 1), format);
    EXPECT_NEAR(outside[0], 2.5, 1e-9);
    EXPECT_NEAR(outside[2], 1.4, 1e-9);
}

TEST(WhiteBalance, ModelFileRoundTripsAndBadFilesNameTheirLine) {
    const TempDir dir;
    WhiteBalanceModel::Weights weights = cueWeights(4);
    weights(0, WhiteBalanceCues::kValues) = 0.125;
    const WhiteBalanceModel model(weights, {0.1, 0.2}, {0.9, 0.8});
    model.save((dir / "a.awb").string(), "a comment\non two lines");
    const WhiteBalanceModel loaded = WhiteBalanceModel::load((dir / "a.awb").string());
    for (int i = 0; i < WhiteBalanceModel::Weights::rows * WhiteBalanceModel::Weights::cols; ++i)
        EXPECT_EQ(loaded.weights().val[i], model.weights().val[i]);

    auto errorOf = [&](const std::string& name, const std::string& text) {
        if (name.find('/') == std::string::npos) fixtures::writeFile(dir / name, text);
        try {
            WhiteBalanceModel::load((dir / name).string());
        } catch (const std::runtime_error& e) {
            return std::string(e.what());
        }
        return std::string("loaded");
    };
    const std::string good = fixtures::readFile(dir / "a.awb");
    EXPECT_NE(errorOf("magic", "PNG\n").find("magic:1: not a white-balance model"), std::string::npos);
    std::string renamed = good;
    renamed.replace(renamed.find("grey-edge"), 9, "grey-egde");
    EXPECT_NE(errorOf("cues", renamed).find("cues differ"), std::string::npos);
    std::string word = good;
    word.replace(word.find("range ") + 6, 1, "x");
    EXPECT_NE(errorOf("word", word).find("word:7: expected four numbers"), std::string::npos) << errorOf("word", word);
    WhiteBalanceModel::Weights notFinite = weights;
    notFinite(1, 3) = std::nan("");
    EXPECT_THROW(WhiteBalanceModel(notFinite, {0.1, 0.2}, {0.9, 0.8}), std::invalid_argument);
    EXPECT_THROW(WhiteBalanceModel(weights, {0.5, 0.2}, {0.4, 0.8}), std::invalid_argument) << "an empty range";
    EXPECT_NE(errorOf("short", good.substr(0, good.find("blue"))).find("incomplete"), std::string::npos);
    EXPECT_NE(errorOf("missing", "").find("not a white-balance model"), std::string::npos);
    EXPECT_NE(std::string(errorOf("none/x.awb", "")).find("cannot open"), std::string::npos);
}

namespace {
// A histogram filter that only counts the pixels a light makes grey: the estimate is then the
// light under which most pixels are grey, whatever the cue fit says (its sigma is huge).
ChromaFilter greyPixelCounter() {
    ChromaFilter f;
    f.grid = {{0.2, 0.0}, 0.02, 60};
    f.size = 21;
    for (auto& m : f.filters) m = cv::Mat::zeros(f.size, f.size, CV_32FC1);
    f.filters[0].at<float>(f.size / 2, f.size / 2) = 400;
    f.bias = cv::Mat::zeros(f.lights(), f.lights(), CV_32FC1);
    f.cueSigma = 1e3;
    return f;
}
}  // namespace

TEST(WhiteBalance, HistogramFilterFindsTheLightMostPixelsAreGreyUnder) {
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const WhiteBalanceModel model(cueWeights(0), {-2, -2}, {2, 2}, greyPixelCounter());
    const WhiteBalanceModel greyWorld(cueWeights(0), {-2, -2}, {2, 2});
    for (auto [red, blue] : {std::pair{1.95, 1.55}, std::pair{2.35, 1.85}}) {
        cv::Mat mosaic = greyScene(red, blue, format, 7);
        // A saturated green object over a sixth of the picture pulls grey world off.
        mosaicFromRgb(cv::Mat(32, 32, CV_32FC3, cv::Scalar(0.05, 0.5, 0.05)), format).copyTo(mosaic(cv::Rect(0, 0, 32, 32)));
        const auto gains = model.estimate(mosaic, format), grey = greyWorld.estimate(mosaic, format);
        EXPECT_NEAR(std::log(gains[0] / red), 0, 0.02) << red;
        EXPECT_NEAR(std::log(gains[2] / blue), 0, 0.02) << blue;
        EXPECT_GT(std::abs(std::log(grey[0] / red)), 0.1) << "grey world is pulled off: the test means something";
    }
    // Without usable pixels the histograms are empty and the cue fit (grey) answers.
    const auto dark = model.estimate(cv::Mat(64, 96, CV_32FC1, cv::Scalar(0.001f)), format);
    EXPECT_EQ(dark[0], 1.0);
}

TEST(WhiteBalance, ModelFileWithAFilterRoundTripsAndRefusesMissingRows) {
    const TempDir dir;
    ChromaFilter filter = greyPixelCounter();
    cv::randu(filter.filters[1], -1, 1);
    cv::randu(filter.bias, -2, 2);
    const WhiteBalanceModel model(cueWeights(1), {0.1, 0.2}, {0.9, 0.8}, filter);
    model.save((dir / "f.awb").string(), "with a filter");
    const WhiteBalanceModel loaded = WhiteBalanceModel::load((dir / "f.awb").string());
    ASSERT_TRUE(loaded.filter().has_value());
    EXPECT_TRUE(loaded.histogramGrid() == filter.grid);
    EXPECT_EQ(cv::norm(loaded.filter()->filters[1], filter.filters[1], cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(loaded.filter()->bias, filter.bias, cv::NORM_INF), 0.0);
    EXPECT_EQ(loaded.filter()->cueSigma, filter.cueSigma);

    const std::string good = fixtures::readFile(dir / "f.awb");
    auto errorOf = [&](const std::string& text) {
        fixtures::writeFile(dir / "bad.awb", text);
        try {
            WhiteBalanceModel::load((dir / "bad.awb").string());
        } catch (const std::runtime_error& e) {
            return std::string(e.what());
        }
        return std::string("loaded");
    };
    const std::size_t lastBias = good.rfind("\nbias ");
    EXPECT_NE(errorOf(good.substr(0, lastBias + 1)).find("incomplete histogram filter"), std::string::npos);
    const std::size_t firstRow = good.find("\nfilter-edges 0 ");
    std::string repeated = good;
    repeated.replace(firstRow + 14, 1, "1");  // row 0 becomes a second row 1
    EXPECT_NE(errorOf(repeated).find("given twice"), std::string::npos) << errorOf(repeated);
    std::string huge = good;
    huge.replace(huge.find(" 60 21 "), 7, " 60 99 ");
    EXPECT_NE(errorOf(huge).find("a filter no larger"), std::string::npos) << errorOf(huge);
    std::string narrow = good;  // a cue sigma that would make every score inf or NaN
    const std::size_t sigmaAt = narrow.rfind(' ', narrow.find('\n', narrow.find("histogram "))) + 1;
    narrow.replace(sigmaAt, narrow.find('\n', sigmaAt) - sigmaAt, "1e-300");
    EXPECT_NE(errorOf(narrow).find("cue sigma must be"), std::string::npos) << errorOf(narrow);
    ChromaFilter loud = filter;
    loud.bias.at<float>(0, 0) = 1e30f;
    EXPECT_THROW(WhiteBalanceModel(cueWeights(1), {0.1, 0.2}, {0.9, 0.8}, loud), std::invalid_argument);
    WhiteBalanceModel::Weights overflowing = cueWeights(1);
    overflowing(0, 0) = 1e300, overflowing(0, 1) = -1e300;  // inf - inf on a real picture
    EXPECT_THROW(WhiteBalanceModel(overflowing, {0.1, 0.2}, {0.9, 0.8}), std::invalid_argument);
    std::string nan = good;
    nan.replace(nan.find(' ', firstRow + 16) + 1, 1, "nan ");
    EXPECT_NE(errorOf(nan).find("finite numbers"), std::string::npos) << errorOf(nan);
}

// The shipped fit (stereoisp fit-awb) on scenes it never saw: a grey world with a saturated
// green object over a fifth of it, under two lights at the ends of section 6's range. Grey
// world is pulled far off by the object; the fit knows where lights lie and still follows them.
TEST(WhiteBalance, ShippedModelBeatsGreyWorldAndFollowsTheLight) {
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const WhiteBalanceModel model = WhiteBalanceModel::load(STEREOISP_SOURCE_DIR "/models/weights/awb_linear.awb");
    const WhiteBalanceModel greyWorld(cueWeights(0), {-2, -2}, {2, 2});
    std::vector<std::array<double, 3>> estimates;
    for (auto [red, blue] : {std::pair{1.95, 1.55}, std::pair{2.35, 1.85}}) {
        cv::Mat mosaic = greyScene(red, blue, format, 7);
        mosaicFromRgb(cv::Mat(24, 40, CV_32FC3, cv::Scalar(0.05, 0.5, 0.05)), format).copyTo(mosaic(cv::Rect(0, 0, 40, 24)));
        std::mt19937_64 rng(2);
        addNoise(mosaic, {0.002, 1e-5}, rng);
        const auto gains = model.estimate(mosaic, format), grey = greyWorld.estimate(mosaic, format);
        auto error = [&](const std::array<double, 3>& g) { return std::hypot(std::log(g[0] / red), std::log(g[2] / blue)); };
        EXPECT_LT(error(gains), 0.5 * error(grey)) << red << "," << blue;
        EXPECT_LT(error(gains), 0.15) << red << "," << blue << ": within the range of lights, not pinned to one end";
        estimates.push_back(gains);
    }
    EXPECT_GT(estimates[1][0], estimates[0][0] * 1.02) << "a redder light, a larger red gain";
    EXPECT_GT(estimates[1][2], estimates[0][2] * 1.02);
}

// The colour stages of a camera pipeline and PROTOCOL section 6's unprocessing.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "isp/colour.h"
#include "isp/mosaic.h"
#include "isp/noise.h"
#include "isp/restorer.h"
#include "isp/white_balance.h"
#include "offline/metrics.h"
#include "offline/synthesis.h"
#include "test_images.h"

using namespace stereoisp;

namespace {

// A model that takes grey world's word for the light, over a wide range.
WhiteBalanceModel greyWorldModel() {
    WhiteBalanceModel::Weights weights = WhiteBalanceModel::Weights::zeros();
    weights(0, 0) = weights(1, 1) = 1;
    return WhiteBalanceModel(weights, {-2, -2}, {2, 2});
}

cv::Mat smoothColours(int width, int height) {
    cv::Mat rgb(height, width, CV_32FC3);
    for (int y = 0; y < height; ++y)
        for (int x = 0; x < width; ++x)
            rgb.at<cv::Vec3f>(y, x) = {0.1f + 0.7f * x / width, 0.2f + 0.6f * y / height, 0.5f + 0.3f * std::sin(0.05f * (x + y))};
    return rgb;
}

}  // namespace

TEST(Colour, UnprocessingIsUndoneByWhiteBalanceColourMatrixGammaAndTone) {
    const cv::Mat srgb = smoothColours(64, 48);
    for (uint64_t seed : {1000u, 1001u, 1002u}) {
        std::mt19937_64 rng(seed);
        const LinearRawMetadata metadata = drawLinearRawMetadata(rng);
        EXPECT_GT(metadata.whiteBalance[0], metadata.whiteBalance[1]) << "red gain 1.9-2.4 times green's";
        const cv::Mat linear = unprocessToLinear(srgb, metadata);
        cv::Mat balanced;
        cv::multiply(linear, cv::Scalar(metadata.whiteBalance[0], metadata.whiteBalance[1], metadata.whiteBalance[2]), balanced);
        const cv::Mat back = cameraToDisplay(balanced, metadata.cameraToSrgb);
        EXPECT_GT(psnr8(back, toRgb8(srgb)), 45.0) << "seed " << seed;
    }
}

TEST(Colour, TheTabulatedToneIsTheFormula) {
    // cameraToDisplay tabulates gamma 1/2.2 + smoothstep: within 2e-5 of the formula (a tenth
    // of a 16-bit level) everywhere, shadows included, and clipped outside [0, 1].
    cv::Mat values(1, 20001, CV_32FC3);
    for (int i = 0; i < values.cols; ++i) {
        const float x = i < 2000 ? i * 1e-6f : (i - 2000) / 18000.f;  // dense in the shadows
        values.at<cv::Vec3f>(0, i) = {x, x * 0.5f, i == 0 ? -0.2f : std::min(1.3f, x * 1.3f)};
    }
    const cv::Mat out = cameraToDisplay(values, cv::Matx33d::eye());
    double worst = 0;
    for (int i = 0; i < values.cols; ++i)
        for (int c = 0; c < 3; ++c) {
            const double x = std::clamp<double>(values.at<cv::Vec3f>(0, i)[c], 0.0, 1.0);
            const double v = std::pow(std::max(x, 1e-8), 1 / 2.2), expected = 3 * v * v - 2 * v * v * v;
            worst = std::max(worst, std::abs(out.at<cv::Vec3f>(0, i)[c] - expected));
        }
    EXPECT_LT(worst, 2e-5);
    // What no restorer should give, but a pixel may: NaN, and infinities that the matrix turns
    // into inf - inf. Black or white, never a read outside the table.
    cv::Mat broken(1, 3, CV_32FC3);
    broken.at<cv::Vec3f>(0, 0) = {std::nanf(""), 0.5f, 0.5f};
    broken.at<cv::Vec3f>(0, 1) = {INFINITY, INFINITY, -INFINITY};
    broken.at<cv::Vec3f>(0, 2) = {-INFINITY, 0.2f, INFINITY};
    const cv::Mat shown = cameraToDisplay(broken, cv::Matx33d(1.8, -0.6, -0.2, -0.3, 1.5, -0.2, 0.0, -0.5, 1.5));
    for (int i = 0; i < 3; ++i)
        for (int c = 0; c < 3; ++c) {
            const float v = shown.at<cv::Vec3f>(0, i)[c];
            EXPECT_TRUE(v >= 0.f && v <= 1.f) << "pixel " << i << " colour " << c << ": " << v;
        }
}

// Lens shading gains folded into the tone pass give what multiplying first gives.
TEST(Colour, GainsInTheTonePassAreGainsAppliedFirst) {
    cv::Mat camera(48, 64, CV_32FC3), gains(48, 64, CV_32FC3);
    cv::randu(camera, 0.0, 0.6);
    cv::randu(gains, 0.8, 2.5);
    const cv::Matx33d matrix(1.8, -0.6, -0.2, -0.3, 1.5, -0.2, 0.0, -0.5, 1.5);
    const cv::Mat folded = cameraToDisplay(camera, matrix, gains);
    const cv::Mat first = cameraToDisplay(camera.mul(gains), matrix);
    EXPECT_LT(cv::norm(folded, first, cv::NORM_INF), 1e-6);
    EXPECT_GT(cv::norm(folded, cameraToDisplay(camera, matrix), cv::NORM_INF), 0.05) << "the gains act";
    EXPECT_EQ(cv::norm(cameraToDisplay(camera, matrix, cv::Mat()), cameraToDisplay(camera, matrix), cv::NORM_INF), 0.0);
}

TEST(Colour, WhiteBalanceActsOnEachCfaColour) {
    const BayerFormat format(BayerFormat::Order::GRBG, 12);
    const cv::Mat mosaic(4, 4, CV_32FC1, cv::Scalar(0.25f));
    const cv::Mat out = whiteBalanceMosaic(mosaic, format, {2.0, 1.0, 1.5});
    EXPECT_FLOAT_EQ(out.at<float>(0, 0), 0.25f);   // G
    EXPECT_FLOAT_EQ(out.at<float>(0, 1), 0.5f);    // R
    EXPECT_FLOAT_EQ(out.at<float>(1, 0), 0.375f);  // B
    EXPECT_FLOAT_EQ(out.at<float>(1, 1), 0.25f);   // G
}

// Linear output: the gains and the matrix alone, clipped, where display sRGB adds the gamma
// and the tone curve; NaN and negatives are black in both.
TEST(Colour, LinearOutputIsTheMatrixAloneClipped) {
    const cv::Matx33d matrix(1.8, -0.6, -0.2, -0.3, 1.5, -0.2, 0.0, -0.5, 1.5);
    cv::Mat camera(1, 4, CV_32FC3);
    camera.at<cv::Vec3f>(0, 0) = {0.1f, 0.2f, 0.3f};
    camera.at<cv::Vec3f>(0, 1) = {0.9f, 0.9f, 0.9f};
    camera.at<cv::Vec3f>(0, 2) = {std::nanf(""), -1.f, 0.05f};
    camera.at<cv::Vec3f>(0, 3) = {0.02f, 0.01f, 0.01f};
    cv::Mat gains(1, 4, CV_32FC3, cv::Scalar(1.0, 2.0, 1.0));
    const cv::Mat linear = cameraToLinearSrgb(camera, matrix, gains), display = cameraToDisplay(camera, matrix, gains);
    for (int x = 0; x < 4; ++x) {
        const cv::Vec3f in = camera.at<cv::Vec3f>(0, x);
        const cv::Vec3d gained(in[0], 2.0 * in[1], in[2]);
        const cv::Vec3d expected = matrix * gained;
        for (int c = 0; c < 3; ++c) {
            const double want = std::isnan(expected[c]) ? 0.0 : std::clamp(expected[c], 0.0, 1.0);
            EXPECT_NEAR(linear.at<cv::Vec3f>(0, x)[c], want, 1e-6) << x << "," << c;
        }
    }
    // The tone lifts the shadows: a dark linear value becomes a far brighter display one.
    EXPECT_LT(linear.at<cv::Vec3f>(0, 3)[0], 0.5 * display.at<cv::Vec3f>(0, 3)[0]);
}

TEST(Colour, Ciede2000MatchesSharmasTestData) {
    // Sharma, Wu and Dalal (2005), table 1: pairs 1, 7 and 17.
    EXPECT_NEAR(ciede2000({50.0, 2.6772, -79.7751}, {50.0, 0.0, -82.7485}), 2.0425, 1e-4);
    EXPECT_NEAR(ciede2000({50.0, 0.0, 0.0}, {50.0, -1.0, 2.0}), 2.3669, 1e-4);
    EXPECT_NEAR(ciede2000({50.0, 2.5, 0.0}, {73.0, 25.0, -18.0}), 27.1492, 1e-4);
    const cv::Mat image = smoothColours(16, 16);
    EXPECT_DOUBLE_EQ(meanCiede2000(image, image), 0.0);
}

// After its first frames the automatic white balance estimates on every Nth frame only (as
// libcamera's AWB): a new light is seen at the next estimate, the gains moving towards the last
// estimate in between; with a period of 1 it is seen at once.
TEST(Colour, AutomaticWhiteBalanceEstimatesAtItsPeriodAfterTheFirstFrames) {
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const cv::Mat scene = smoothColours(96, 64);
    auto underLight = [&](double red, double blue) {
        cv::Mat camera;
        cv::multiply(scene, cv::Scalar(1 / red, 1.0, 1 / blue), camera);
        return mosaicFromRgb(camera, format);
    };
    const cv::Mat warm = underLight(2.0, 1.6), cool = underLight(1.4, 2.4);
    auto redGains = [&](int period) {
        ColourStageOptions stages;
        stages.automaticWhiteBalance = greyWorldModel();
        stages.whiteBalancePeriod = period;
        auto restorer = makeLinearColourRestorer(makeBilinearRestorer(), std::nullopt, ColourMetadata{}, stages);
        std::vector<double> gains;
        for (int frame = 0; frame < 40; ++frame) {  // the light changes at frame 25
            restorer->restore({frame < 25 ? warm : cool, nullptr, format, NoiseParams{}});
            gains.push_back(restorer->colourUsed()->whiteBalance[0]);
        }
        return gains;
    };
    const std::vector<double> every = redGains(1), tenth = redGains(10);
    for (int frame = 0; frame < 10; ++frame) EXPECT_DOUBLE_EQ(tenth[frame], every[frame]) << "each of the first frames";
    EXPECT_LT(every[25], every[24] - 0.02) << "seen at once";
    // Period 10: estimates at frames 20 and 30; frames 25-29 still head for the warm light's gains.
    for (int frame = 25; frame < 30; ++frame) EXPECT_NEAR(tenth[frame], tenth[24], 0.01) << "frame " << frame;
    EXPECT_LT(tenth[30], tenth[29] - 0.02) << "seen at the next estimate";
    EXPECT_NEAR(tenth[39], every[34], 0.01) << "then followed as fast, five frames later";
}

// A stream of a still scene with fresh noise in every frame: the automatic white balance must
// settle and then hold (no flicker), where the per-frame estimate alone would wander.
TEST(Colour, AutomaticWhiteBalanceDoesNotFlickerOnAStillScene) {
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    cv::Mat camera = smoothColours(96, 64);
    cv::multiply(camera, cv::Scalar(1 / 2.0, 1.0, 1 / 1.6), camera);  // a warm light
    const cv::Mat clean = mosaicFromRgb(camera, format);
    ColourMetadata colour;
    ColourStageOptions stages;
    stages.automaticWhiteBalance = greyWorldModel();
    auto restorer = makeLinearColourRestorer(makeBilinearRestorer(), std::nullopt, colour, stages);
    std::mt19937_64 rng(9);
    const NoiseParams noise{0.002, 1e-5};
    std::vector<std::array<double, 3>> gains;
    for (int frame = 0; frame < 40; ++frame) {
        cv::Mat noisy = clean.clone();
        addNoise(noisy, noise, rng);
        restorer->restore({noisy, nullptr, format, noise});
        ASSERT_TRUE(restorer->colourUsed());
        EXPECT_TRUE(restorer->colourUsed()->estimated);
        gains.push_back(restorer->colourUsed()->whiteBalance);
    }
    for (int frame = 20; frame < 40; ++frame)
        for (int c : {0, 2}) EXPECT_NEAR(gains[frame][c] / gains[frame - 1][c], 1.0, 0.003) << "frame " << frame;
    EXPECT_NEAR(gains.back()[0] / gains.back()[2], 2.0 / 1.6, 0.25) << "red against blue follows the light";
}

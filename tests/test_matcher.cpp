#include <gtest/gtest.h>

#include "isp/mosaic.h"
#include "isp/stereo_matcher.h"
#include "offline/metrics.h"
#include "offline/synthesis.h"
#include "test_images.h"

using namespace stereoisp;

namespace {

const BayerFormat kFormat(BayerFormat::Order::RGGB, 12);

// A random texture and its copy shifted by d, as a noisy raw pair.
NoisyRawPair shiftedTexturePair(const char* condition, int d, double blurSigma = 1.2) {
    const cv::Mat left = fixtures::randomTexture(192, 96, 21, blurSigma);
    const cv::Mat right = fixtures::shiftedRight(left, d);
    std::mt19937_64 rng(1000);
    return synthesiseRawPair(left, right, kFormat, *NoiseCondition::parse(condition), rng);
}

StereoScores matchShiftedTexture(const char* condition, int d, SgbmOptions options = {}, double blurSigma = 1.2) {
    const NoisyRawPair raw = shiftedTexturePair(condition, d, blurSigma);
    const BayerFormat& format = kFormat;
    options.maxDisparity = 64;
    auto matcher = makeSgbmRawMatcher(options);
    const Disparity disparity = matcher->match({raw.primary, raw.secondary, format, raw.noise});
    EXPECT_EQ(disparity.values.size(), raw.primary.size());
    cv::Mat truth(raw.primary.size(), CV_32FC1, cv::Scalar(static_cast<float>(d)));
    // Pixels left of the search range cannot be matched; score the rest.
    const cv::Rect scored(80, 0, truth.cols - 80, truth.rows);
    return scoreDisparity(disparity.values(scored).clone(), disparity.valid(scored).clone(), truth(scored).clone());
}

// The matcher's error on a texture shifted by a fractional disparity, at P100; the secondary
// `brighter` by a constant, as a second camera exposed differently.
double fractionalShiftError(int refineWindow, double brighter = 0.0) {
    const cv::Mat left = fixtures::randomTexture(256, 96, 23, 1.2);
    const float d = 20.5f;  // 10.25 binned pixels: a quarter pixel off SGBM's whole-pixel search
    cv::Mat mapX(left.size(), CV_32FC1), mapY(left.size(), CV_32FC1);
    for (int y = 0; y < left.rows; ++y)
        for (int x = 0; x < left.cols; ++x) {
            mapX.at<float>(y, x) = static_cast<float>(x) + d;  // right(x) = left(x + d)
            mapY.at<float>(y, x) = static_cast<float>(y);
        }
    cv::Mat right;
    cv::remap(left, right, mapX, mapY, cv::INTER_CUBIC, cv::BORDER_REFLECT_101);
    right += cv::Scalar::all(brighter);
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    std::mt19937_64 rng(1001);
    const NoisyRawPair raw = synthesiseRawPair(left, right, format, *NoiseCondition::parse("P100"), rng);
    SgbmOptions options;
    options.maxDisparity = 64;
    options.refineWindow = refineWindow;
    const Disparity disparity = makeSgbmRawMatcher(options)->match({raw.primary, raw.secondary, format, raw.noise});
    cv::Mat truth(raw.primary.size(), CV_32FC1, cv::Scalar(d));
    const cv::Rect scored(80, 8, truth.cols - 100, truth.rows - 16);
    return scoreDisparity(disparity.values(scored).clone(), disparity.valid(scored).clone(), truth(scored).clone()).epe;
}

}  // namespace

TEST(SgbmRawMatcher, TheLucasKanadeStepRefinesAFractionalDisparity) {
    const double sgbmAlone = fractionalShiftError(0), refined = fractionalShiftError(SgbmOptions{}.refineWindow);
    EXPECT_LT(refined, 0.8 * sgbmAlone) << sgbmAlone << " -> " << refined;
    // The step is centred in its window: a brightness offset between the views does not undo it.
    const double offsetAlone = fractionalShiftError(0, 0.04), offsetRefined = fractionalShiftError(SgbmOptions{}.refineWindow, 0.04);
    EXPECT_LT(offsetRefined, 0.8 * offsetAlone) << offsetAlone << " -> " << offsetRefined;
}

TEST(SgbmRawMatcher, TheNonLocalMeansPrefilterMatchesLowLightTextureBetterThanTheLocalWiener) {
    // With OpenCV's cost, which chose the pre-filter (session 26). The default Intensity cost
    // matches this texture better through the Wiener filter, the train split's scenes worse
    // (NOTES.md, session 27).
    SgbmOptions nonLocalMeans;
    nonLocalMeans.cost = SgbmOptions::Cost::OpenCvSobel;
    SgbmOptions wiener = nonLocalMeans;
    wiener.prefilter = SgbmOptions::Prefilter::LocalWiener;
    const StereoScores withWiener = matchShiftedTexture("P10", 24, wiener);
    const StereoScores withNonLocalMeans = matchShiftedTexture("P10", 24, nonLocalMeans);
    EXPECT_LT(withNonLocalMeans.epe, 0.7 * withWiener.epe) << withWiener.epe << " -> " << withNonLocalMeans.epe;
    EXPECT_LT(withNonLocalMeans.bad2, withWiener.bad2);
    // (On a smoother texture, blur sigma 2.5 instead of 1.2, it is slightly worse: EPE 0.95 ->
    // 1.17 px. The scenes of the train split decided; NOTES.md, session 26.)
}

TEST(SgbmRawMatcher, TheDefaultCostMatchesAcrossAGainBetweenTheViews) {
    // The secondary 30 % darker towards its right edge (a lens's shading seen at two positions,
    // or an exposure step), at P10.
    const cv::Mat left = fixtures::randomTexture(192, 96, 21, 1.2);
    cv::Mat right = fixtures::shiftedRight(left, 24);
    for (int x = 0; x < right.cols; ++x) right.col(x) *= 1.0 - 0.3 * x / right.cols;
    std::mt19937_64 rng(1000);
    const NoisyRawPair raw = synthesiseRawPair(left, right, kFormat, *NoiseCondition::parse("P10"), rng);
    auto error = [&](SgbmOptions options) {
        options.maxDisparity = 64;
        const Disparity disparity = makeSgbmRawMatcher(options)->match({raw.primary, raw.secondary, kFormat, raw.noise});
        const cv::Rect scored(80, 0, left.cols - 80 - 24, left.rows);
        const cv::Mat truth(left.size(), CV_32FC1, cv::Scalar(24.f));
        return scoreDisparity(disparity.values(scored).clone(), disparity.valid(scored).clone(), truth(scored).clone());
    };
    SgbmOptions openCv;
    openCv.cost = SgbmOptions::Cost::OpenCvSobel;
    const StereoScores withOpenCv = error(openCv), withOwn = error({});
    EXPECT_LT(withOwn.epe, 0.8 * withOpenCv.epe) << withOpenCv.epe << " -> " << withOwn.epe;  // 3.10 -> 0.41 px
    EXPECT_EQ(makeStereoMatcher("sgbm-raw", {})->name(), "sgbm-raw");
    EXPECT_EQ(makeStereoMatcher("sgbm-raw-opencv", {})->name(), "sgbm-raw-opencv");
}

TEST(SgbmRawMatcher, TheMedianPassesRemoveIsolatedWrongMatches) {
    SgbmOptions none;
    none.medianPasses = 0;
    // A smooth texture at P10, where SGBM leaves small clusters of wrong matches.
    const StereoScores without = matchShiftedTexture("P10", 24, none, 2.5);
    const StereoScores with = matchShiftedTexture("P10", 24, SgbmOptions{}, 2.5);
    EXPECT_LT(with.epe, 0.95 * without.epe) << without.epe << " -> " << with.epe;  // 1.17 -> 1.03 px
    EXPECT_LT(with.bad2, without.bad2);
}

TEST(SgbmRawMatcher, WithoutFillingTheMedianKeepsTheHolesAsHoles) {
    const NoisyRawPair raw = shiftedTexturePair("P10", 24);
    const BayerFormat& format = kFormat;
    auto measuredOnly = [&](int passes) {
        SgbmOptions options;
        options.maxDisparity = 64;
        options.fillHoles = false;
        options.medianPasses = passes;
        return makeSgbmRawMatcher(options)->match({raw.primary, raw.secondary, format, raw.noise});
    };
    const Disparity plain = measuredOnly(0), filtered = measuredOnly(3);
    EXPECT_EQ(cv::norm(plain.valid, filtered.valid, cv::NORM_INF), 0.0) << "the median moves values, not validity";
    ASSERT_GT(cv::countNonZero(~filtered.valid), 0) << "the left band has no match";
    cv::Mat inHoles;
    filtered.values.copyTo(inHoles, ~filtered.valid);
    EXPECT_EQ(cv::countNonZero(inHoles), 0) << "holes stay at zero";
}

TEST(SgbmRawMatcher, FindsAConstantDisparityOnCleanRaw) {
    const StereoScores scores = matchShiftedTexture("clean", 20);
    EXPECT_LT(scores.epe, 0.5);
    EXPECT_GT(scores.density, 90.0);
    EXPECT_LT(scores.bad2, 10.0);
}

TEST(SgbmRawMatcher, StillMatchesNoisyRawAtP100) {
    const StereoScores scores = matchShiftedTexture("P100", 24);
    EXPECT_LT(scores.epe, 1.0);
    EXPECT_GT(scores.density, 70.0);
}

TEST(SgbmRawMatcher, SearchRangeCoversTheRequestInFullResolutionPixels) {
    SgbmOptions options;
    options.maxDisparity = 100;
    EXPECT_GE(makeSgbmRawMatcher(options)->maxDisparity(), 100.f);
    EXPECT_EQ(static_cast<int>(makeSgbmRawMatcher(options)->maxDisparity()) % 32, 0);
}

TEST(FillHoles, FillsEachRunWithTheFartherOfItsEnds) {
    Disparity disparity{(cv::Mat_<float>(1, 10) << 0, 0, 7, 7, 0, 0, 20, 20, 0, 0),
                        (cv::Mat_<uint8_t>(1, 10) << 0, 0, 255, 255, 0, 0, 255, 255, 0, 0), {}};
    const Disparity filled = fillHoles(disparity);
    const cv::Mat expected = (cv::Mat_<float>(1, 10) << 7, 7, 7, 7, 7, 7, 20, 20, 20, 20);
    EXPECT_EQ(cv::norm(filled.values, expected, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::countNonZero(filled.valid), 10);
    EXPECT_EQ(cv::norm(filled.measured, disparity.valid, cv::NORM_INF), 0.0) << "measured keeps the input's validity";
    const cv::Mat code = filled.validityCode();
    EXPECT_EQ(code.at<uint8_t>(0, 0), kValidityFilled);
    EXPECT_EQ(code.at<uint8_t>(0, 2), kValidityMeasured);
}

TEST(FillHoles, LeavesARowWithoutAnyMeasurementEmpty) {
    const Disparity none{cv::Mat::zeros(2, 8, CV_32FC1), cv::Mat::zeros(2, 8, CV_8UC1), {}};
    EXPECT_EQ(cv::countNonZero(fillHoles(none).valid), 0);
    EXPECT_EQ(cv::countNonZero(none.validityCode()), 0);
}

TEST(SgbmRawMatcher, FilledHolesAreMarkedAndMeasuredPixelsStayAccurate) {
    // P10 on a fine texture: SGBM leaves holes; filling covers them but says so.
    const NoisyRawPair raw = shiftedTexturePair("P10", 16);
    const BayerFormat& format = kFormat;
    SgbmOptions options;
    options.maxDisparity = 64;
    const Disparity disparity = makeSgbmRawMatcher(options)->match({raw.primary, raw.secondary, format, raw.noise});
    ASSERT_FALSE(disparity.measured.empty());
    const cv::Rect scored(80, 0, raw.primary.cols - 80, raw.primary.rows);
    const double measured = cv::countNonZero(disparity.measured(scored)) / static_cast<double>(scored.area());
    const double valid = cv::countNonZero(disparity.valid(scored)) / static_cast<double>(scored.area());
    std::printf("  measured %.0f %%, valid after filling %.0f %%\n", 100 * measured, 100 * valid);
    EXPECT_GT(valid, measured);
    EXPECT_GT(valid, 0.99);
}

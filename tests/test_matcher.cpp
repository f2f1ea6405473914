#include <gtest/gtest.h>

#include "isp/metrics.h"
#include "isp/mosaic.h"
#include "isp/stereo_matcher.h"
#include "isp/synthesis.h"
#include "test_images.h"

using namespace stereoisp;

namespace {

StereoScores matchShiftedTexture(const char* condition, int d) {
    const cv::Mat left = fixtures::randomTexture(192, 96, 21, 1.2);
    const cv::Mat right = fixtures::shiftedRight(left, d);
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    std::mt19937_64 rng(1000);
    const NoisyRawPair raw = synthesiseRawPair(left, right, format, *NoiseCondition::parse(condition), rng);
    SgbmOptions options;
    options.maxDisparity = 64;
    auto matcher = makeSgbmRawMatcher(options);
    const Disparity disparity = matcher->match({raw.primary, raw.secondary, format, raw.noise});
    EXPECT_EQ(disparity.values.size(), raw.primary.size());
    cv::Mat truth(raw.primary.size(), CV_32FC1, cv::Scalar(static_cast<float>(d)));
    // Pixels left of the search range cannot be matched; score the rest.
    const cv::Rect scored(80, 0, truth.cols - 80, truth.rows);
    return scoreDisparity(disparity.values(scored).clone(), disparity.valid(scored).clone(), truth(scored).clone());
}

}  // namespace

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

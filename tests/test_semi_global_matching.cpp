#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "isp/semi_global_matching.h"
#include "test_images.h"

using namespace stereoisp;

namespace {

// A grey random texture in (0, 1] and its copy shifted by d: primary pixel x matches x - d.
struct ShiftedPair {
    cv::Mat left, right;
};

ShiftedPair shiftedGreyTexture(int d) {
    cv::Mat rgb = fixtures::randomTexture(160, 64, 5, 1.2), grey;
    cv::cvtColor(rgb, grey, cv::COLOR_RGB2GRAY);
    grey = grey * 0.8 + 0.1;
    return {grey, fixtures::shiftedRight(grey, d)};
}

// The share of the pixels right of `from` whose disparity is within half a pixel of d.
double shareWithin(const cv::Mat& disparity, int from, int d) {
    int good = 0, total = 0;
    for (int y = 0; y < disparity.rows; ++y)
        for (int x = from; x < disparity.cols; ++x) {
            ++total;
            const int16_t value = disparity.at<int16_t>(y, x);
            good += value >= 0 && std::abs(value / 16.0 - d) <= 0.5;
        }
    return static_cast<double>(good) / total;
}

// The share of a pair shifted by 12 that `options` match within half a pixel, the secondary's
// flat right edge and the primary's unmatched left edge left out.
double shareMatched(const SemiGlobalOptions& options, const ShiftedPair& pair) {
    SemiGlobalMatching matching(options);
    return shareWithin(matching.compute(pair.left, pair.right).colRange(0, pair.left.cols - 12), 16, 12);
}

SemiGlobalOptions smallRange() {
    SemiGlobalOptions options;
    options.numDisparities = 32;
    return options;
}

}  // namespace

TEST(SemiGlobalMatching, FindsTheShiftOfATextureAndNothingWhereTheSecondaryDoesNotSee) {
    const ShiftedPair pair = shiftedGreyTexture(12);
    SemiGlobalMatching matching(smallRange());
    const cv::Mat disparity = matching.compute(pair.left, pair.right);
    ASSERT_EQ(disparity.type(), CV_16SC1);
    ASSERT_EQ(disparity.size(), pair.left.size());
    // The last columns of the secondary are a flat fill (shiftedRight), which the primary does
    // not show: leave them out with the first columns, whose match lies outside the secondary.
    const cv::Mat inner = disparity.colRange(0, disparity.cols - 12);
    EXPECT_GT(shareWithin(inner, 16, 12), 0.97);
    for (int y = 0; y < disparity.rows; ++y)
        for (int x = 0; x < 12; ++x)
            EXPECT_TRUE(disparity.at<int16_t>(y, x) < 0 || disparity.at<int16_t>(y, x) <= 16 * x)
                << "a match outside the secondary view at x = " << x;
    // Run again on the same object: its kept buffers give the same answer.
    EXPECT_EQ(cv::countNonZero(matching.compute(pair.left, pair.right) != disparity), 0);
}

TEST(SemiGlobalMatching, AnExposureStepBetweenTheViewsDoesNotMoveTheMatch) {
    ShiftedPair pair = shiftedGreyTexture(12);
    pair.right *= 0.6;  // the secondary exposed 40 % shorter
    // On the intensities (no local means), the secondary scaled to the primary's mean.
    SemiGlobalOptions equalised = smallRange();
    equalised.normaliseWindow = 1;
    SemiGlobalOptions asIs = equalised;
    asIs.equaliseGain = false;
    const double share = shareMatched(equalised, pair);
    EXPECT_GT(share, 0.95);
    EXPECT_LT(shareMatched(asIs, pair), share - 0.2) << "the comparison: intensities as they are";
}

TEST(SemiGlobalMatching, TheLocalMeansTakeOutAGainThatVariesAcrossTheView) {
    ShiftedPair pair = shiftedGreyTexture(12);
    // The secondary 40 % darker towards its right edge, as a lens's shading seen at two positions.
    for (int x = 0; x < pair.right.cols; ++x) pair.right.col(x) *= 1.0 - 0.4 * x / pair.right.cols;
    SemiGlobalOptions global = smallRange();
    global.normaliseWindow = 1;
    const double share = shareMatched(smallRange(), pair);
    EXPECT_GT(share, 0.95);
    EXPECT_LT(shareMatched(global, pair), share - 0.2) << "the comparison: one gain for the whole view";
}

TEST(SemiGlobalMatching, LeavesItsInputsAloneAndRefusesWhatItCannotDo) {
    const ShiftedPair pair = shiftedGreyTexture(8);
    const cv::Mat leftBefore = pair.left.clone(), rightBefore = pair.right.clone();
    SemiGlobalMatching(smallRange()).compute(pair.left, pair.right);
    EXPECT_EQ(cv::norm(pair.left, leftBefore, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(pair.right, rightBefore, cv::NORM_INF), 0.0);

    SemiGlobalMatching matching(smallRange());
    EXPECT_THROW(matching.compute(pair.left, pair.right.colRange(0, 100).clone()), std::invalid_argument);
    cv::Mat bytes;
    pair.right.convertTo(bytes, CV_8U, 255);
    EXPECT_THROW(matching.compute(pair.left, bytes), std::invalid_argument);
    const auto refused = [](auto change) {
        SemiGlobalOptions options;
        change(options);
        EXPECT_THROW(SemiGlobalMatching{options}, std::invalid_argument);
    };
    refused([](SemiGlobalOptions& o) { o.costWindow = 4; });
    refused([](SemiGlobalOptions& o) { o.normaliseWindow = 0; });
    refused([](SemiGlobalOptions& o) { o.p2 = o.p1 - 1; });
    refused([](SemiGlobalOptions& o) { o.numDisparities = 0; });
    refused([](SemiGlobalOptions& o) { o.uniquenessRatio = 100; });
    refused([](SemiGlobalOptions& o) { o.costWindow = 15; });  // the path sums would overflow int16
    refused([](SemiGlobalOptions& o) { o.costCap = 600; });  // the path sums would overflow int16
    refused([](SemiGlobalOptions& o) { o.normaliseWindow = 1, o.intensityTerm = false; });  // no term left
}

#include <random>
#include <gtest/gtest.h>

#include "isp/mosaic.h"
#include "isp/warp.h"
#include "test_images.h"

using namespace stereoisp;

namespace {

Disparity constantDisparity(cv::Size size, float d) {
    return {cv::Mat(size, CV_32FC1, cv::Scalar(d)), cv::Mat(size, CV_8UC1, cv::Scalar(255)), {}};
}

}  // namespace

TEST(Warp, EvenShiftRecoversThePrimaryExactly) {
    const cv::Mat left = fixtures::randomTexture(64, 32, 11);
    const int d = 10;
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const cv::Mat primary = mosaicFromRgb(left, format);
    const cv::Mat secondary = mosaicFromRgb(fixtures::shiftedRight(left, d), format);
    const WarpedView warped = warpToPrimary(secondary, constantDisparity(primary.size(), d), format);
    const cv::Rect valid(d, 0, left.cols - d, left.rows);
    EXPECT_LT(cv::norm(warped.mosaic(valid), primary(valid), cv::NORM_INF), 1e-6);
    EXPECT_EQ(cv::countNonZero(warped.valid(valid)), valid.area());
    EXPECT_EQ(cv::countNonZero(warped.valid(cv::Rect(0, 0, d - 1, left.rows))), 0) << "no source left of x = d";
}

TEST(Warp, ColoursNeverMixAtAnyDisparity) {
    // Each colour has one value; a warp that mixed planes would produce other values.
    const cv::Mat rgb(20, 40, CV_32FC3, cv::Scalar(0.1f, 0.5f, 0.9f));
    for (auto order : {BayerFormat::Order::RGGB, BayerFormat::Order::GBRG}) {
        const BayerFormat format(order, 12);
        const cv::Mat mosaic = mosaicFromRgb(rgb, format);
        for (float d : {0.f, 1.f, 2.5f, 3.25f, 7.f}) {
            const WarpedView warped = warpToPrimary(mosaic, constantDisparity(mosaic.size(), d), format);
            for (int y = 0; y < mosaic.rows; ++y)
                for (int x = 0; x < mosaic.cols; ++x)
                    if (warped.valid.at<uint8_t>(y, x)) {
                        ASSERT_NEAR(warped.mosaic.at<float>(y, x), mosaic.at<float>(y, x), 1e-6)
                            << "d=" << d << " at " << x << "," << y;
                    }
        }
    }
}

TEST(Warp, OddShiftInterpolatesWithinThePlane) {
    const cv::Mat left = fixtures::randomTexture(80, 16, 12, 3.0);
    const int d = 7;
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const cv::Mat primary = mosaicFromRgb(left, format);
    const cv::Mat secondary = mosaicFromRgb(fixtures::shiftedRight(left, d), format);
    const WarpedView warped = warpToPrimary(secondary, constantDisparity(primary.size(), d), format);
    const cv::Rect valid(d + 4, 0, left.cols - d - 4, left.rows);
    // Half-sample interpolation of a smooth texture: close, not exact; far closer than the
    // same warp one sample off.
    const double rms = cv::norm(warped.mosaic(valid), primary(valid), cv::NORM_L2) / std::sqrt(valid.area());
    const WarpedView off = warpToPrimary(secondary, constantDisparity(primary.size(), d + 2), format);
    const double offRms = cv::norm(off.mosaic(valid), primary(valid), cv::NORM_L2) / std::sqrt(valid.area());
    EXPECT_LT(rms, 0.3 * offRms);
    EXPECT_GT(rms, 0.0);
}

TEST(Warp, InvalidDisparityMarksPixelsInvalid) {
    const cv::Mat mosaic(8, 8, CV_32FC1, cv::Scalar(0.5f));
    Disparity disparity = constantDisparity(mosaic.size(), 0);
    disparity.valid.at<uint8_t>(4, 4) = 0;
    const WarpedView warped = warpToPrimary(mosaic, disparity, BayerFormat(BayerFormat::Order::RGGB, 12));
    EXPECT_EQ(warped.valid.at<uint8_t>(4, 4), 0);
    EXPECT_EQ(cv::countNonZero(warped.valid), 63);
}

TEST(Warp, TruthDisparityMarksUnknownPixels) {
    cv::Mat truth(2, 2, CV_32FC1, cv::Scalar(3.f));
    truth.at<float>(0, 1) = std::numeric_limits<float>::quiet_NaN();
    truth.at<float>(1, 0) = std::numeric_limits<float>::infinity();
    const Disparity d = disparityFromTruth(truth);
    EXPECT_EQ(cv::countNonZero(d.valid), 2);
    EXPECT_EQ(d.values.at<float>(0, 1), 0.f);
}

TEST(MaskOccluded, HidesTheBackgroundANearerSurfaceCoversInTheSecondary) {
    // One row: background at disparity 2, a nearer strip x in [40, 60) at disparity 10. In
    // the secondary the strip lands on [30, 50) and covers the background that primary
    // pixels 32..39 would fetch.
    Disparity disparity{cv::Mat(1, 100, CV_32FC1, cv::Scalar(2.f)), cv::Mat(1, 100, CV_8UC1, cv::Scalar(255)), {}};
    disparity.values.colRange(40, 60).setTo(10.f);
    const Disparity masked = maskOccluded(disparity);
    for (int x = 0; x < 100; ++x) {
        const bool hidden = x >= 34 && x < 40;  // 32 and 33 land within the 1 px tolerance
        EXPECT_EQ(masked.valid.at<uint8_t>(0, x) == 0, hidden) << "x=" << x;
    }
    EXPECT_EQ(cv::countNonZero(disparity.valid), 100) << "the input stays as it was";
}

TEST(MaskOccluded, KeepsSlantedSurfacesAndTheirJitter) {
    // A surface slanting away (disparity falling by 0.5 px per pixel) with +-0.4 px of noise
    // never folds over itself.
    Disparity disparity{cv::Mat(1, 200, CV_32FC1), cv::Mat(1, 200, CV_8UC1, cv::Scalar(255)), {}};
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> jitter(-0.4f, 0.4f);
    for (int x = 0; x < 200; ++x) disparity.values.at<float>(0, x) = 120.f - 0.5f * x + jitter(rng);
    EXPECT_EQ(cv::countNonZero(maskOccluded(disparity).valid), 200);
}

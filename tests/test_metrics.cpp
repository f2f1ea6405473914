#include <cmath>

#include <gtest/gtest.h>

#include "offline/metrics.h"
#include "test_images.h"

using namespace stereoisp;

TEST(Psnr, MatchesTheDefinition) {
    cv::Mat truth(40, 40, CV_8UC3, cv::Scalar(100, 100, 100));
    cv::Mat out = truth.clone();
    out(cv::Rect(8, 8, 24, 24)).setTo(cv::Scalar(110, 100, 100));  // error 10 on one channel inside
    const double mse = 100.0 * 24 * 24 / (24.0 * 24 * 3);
    EXPECT_NEAR(psnr8(out, truth), 10 * std::log10(255.0 * 255.0 / mse), 1e-9);
    EXPECT_EQ(psnr8(truth, truth), 100.0);
}

TEST(Psnr, IgnoresTheEightPixelBorder) {
    cv::Mat truth(40, 40, CV_8UC3, cv::Scalar(50, 60, 70));
    cv::Mat out = truth.clone();
    out(cv::Rect(0, 0, 40, 8)).setTo(cv::Scalar(0, 0, 0));
    out(cv::Rect(32, 0, 8, 40)).setTo(cv::Scalar(255, 0, 0));
    EXPECT_EQ(psnr8(out, truth), 100.0);
}

TEST(Psnr, QuantisesFloatOutputLikeProtocol) {
    cv::Mat truth(20, 20, CV_8UC3, cv::Scalar(255, 0, 128));
    cv::Mat out(20, 20, CV_32FC3, cv::Scalar(1.3f, -0.2f, 128.2f / 255));  // clipped, rounded
    EXPECT_EQ(psnr8(out, truth, 2), 100.0);
}

TEST(Ssim, IsOneForIdenticalAndDropsWithNoise) {
    const cv::Mat truth = toRgb8(fixtures::randomTexture(64, 64, 3));
    EXPECT_NEAR(ssim8(truth, truth), 1.0, 1e-9);
    cv::Mat noisy = fixtures::randomTexture(64, 64, 3);
    cv::Mat noise(noisy.size(), CV_32FC3);
    cv::randn(noise, 0, 0.05);
    const double s = ssim8(cv::Mat(noisy + noise), truth);
    EXPECT_LT(s, 0.95);
    EXPECT_GT(s, 0.2);
}

TEST(StereoScores, CountErrorsAndDensityAsProtocol) {
    cv::Mat truth(1, 5, CV_32FC1, cv::Scalar(10.f));
    truth.at<float>(0, 4) = std::numeric_limits<float>::quiet_NaN();  // no GT: not counted
    const cv::Mat disparity = (cv::Mat_<float>(1, 5) << 10.f, 11.f, 12.5f, 0.f, 99.f);
    const cv::Mat valid = (cv::Mat_<uint8_t>(1, 5) << 255, 255, 255, 0, 255);
    const StereoScores scores = scoreDisparity(disparity, valid, truth);
    EXPECT_EQ(scores.pixels, 4);
    EXPECT_NEAR(scores.epe, (0 + 1 + 2.5) / 3.0, 1e-9);
    EXPECT_NEAR(scores.density, 75.0, 1e-9);
    EXPECT_NEAR(scores.bad2, 50.0, 1e-9);  // 2.5 px error and the invalid pixel
    EXPECT_NEAR(scores.d1, 25.0, 1e-9);    // only the invalid pixel: 2.5 px is not > 3 px
}

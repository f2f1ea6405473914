#include <gtest/gtest.h>

#include "isp/demosaic.h"
#include "isp/mosaic.h"
#include "offline/metrics.h"
#include "test_images.h"

using namespace stereoisp;

TEST(Demosaic, FlatColourIsReproducedExactlyIncludingBorders) {
    const cv::Mat rgb(10, 12, CV_32FC3, cv::Scalar(0.2f, 0.5f, 0.8f));
    for (auto order : {BayerFormat::Order::RGGB, BayerFormat::Order::BGGR, BayerFormat::Order::GRBG}) {
        const BayerFormat format(order, 12);
        const cv::Mat out = demosaicBilinear(mosaicFromRgb(rgb, format), format);
        EXPECT_LT(cv::norm(out, rgb, cv::NORM_INF), 1e-6) << format.toString();
    }
}

TEST(Demosaic, LinearRampIsExactInside) {
    cv::Mat rgb(12, 16, CV_32FC3);
    for (int y = 0; y < rgb.rows; ++y)
        for (int x = 0; x < rgb.cols; ++x)
            rgb.at<cv::Vec3f>(y, x) = {0.01f * x, 0.02f * y, 0.01f * (x + y)};
    const BayerFormat format(BayerFormat::Order::GBRG, 12);
    const cv::Mat out = demosaicBilinear(mosaicFromRgb(rgb, format), format);
    const cv::Rect inside(2, 2, rgb.cols - 4, rgb.rows - 4);
    EXPECT_LT(cv::norm(out(inside), rgb(inside), cv::NORM_INF), 1e-5);
}

TEST(Demosaic, SmoothTextureScoresWellAboveTheMosaic) {
    const cv::Mat rgb = fixtures::randomTexture(96, 64, 9, 2.0);
    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const cv::Mat mosaic = mosaicFromRgb(rgb, format);
    const double demosaicked = psnr8(demosaicBilinear(mosaic, format), toRgb8(rgb));
    const double masked = psnr8(maskedMosaic(mosaic, format), toRgb8(rgb));
    EXPECT_GT(demosaicked, 35.0);
    EXPECT_GT(demosaicked, masked + 20.0);
}

#include <gtest/gtest.h>

#include "isp/mosaic.h"
#include "test_images.h"

using namespace stereoisp;

namespace {
const BayerFormat::Order kOrders[] = {BayerFormat::Order::RGGB, BayerFormat::Order::GRBG, BayerFormat::Order::GBRG,
                                      BayerFormat::Order::BGGR};
}

TEST(Mosaic, KeepsTheCfaColourOfEachPixel) {
    const cv::Mat rgb = fixtures::randomTexture(8, 6, 1);
    for (auto order : kOrders) {
        const BayerFormat format(order, 12);
        const cv::Mat mosaic = mosaicFromRgb(rgb, format);
        for (int y = 0; y < rgb.rows; ++y)
            for (int x = 0; x < rgb.cols; ++x)
                EXPECT_EQ(mosaic.at<float>(y, x), rgb.at<cv::Vec3f>(y, x)[static_cast<int>(format.colourAt(x, y))]);
    }
}

TEST(Mosaic, PackAndUnpackAreInverse) {
    const cv::Mat rgb = fixtures::randomTexture(16, 10, 2);
    for (auto order : kOrders) {
        const BayerFormat format(order, 12);
        const cv::Mat mosaic = mosaicFromRgb(rgb, format);
        const BayerPlanes planes = packPlanes(mosaic, format);
        ASSERT_EQ(planes[0].size(), cv::Size(8, 5));
        EXPECT_EQ(cv::norm(unpackPlanes(planes, format), mosaic, cv::NORM_INF), 0.0);
        // The red plane holds red samples only, whatever the order.
        const PlaneOffset r = format.planeOffset(BayerPlane::R);
        EXPECT_EQ(planes[0].at<float>(2, 3), rgb.at<cv::Vec3f>(2 * 2 + r.y, 2 * 3 + r.x)[0]);
        EXPECT_EQ(planes[3].at<float>(1, 1), rgb.at<cv::Vec3f>(2 + format.planeOffset(BayerPlane::B).y,
                                                                2 + format.planeOffset(BayerPlane::B).x)[2]);
    }
}

TEST(Mosaic, NormaliseUndoesQuantise) {
    const cv::Mat rgb = fixtures::randomTexture(12, 8, 3);
    cv::Mat mosaic = mosaicFromRgb(rgb, BayerFormat(BayerFormat::Order::RGGB, 12));
    mosaic.at<float>(0, 0) = -0.02f;  // noise below black survives while above code 0
    const auto samples = quantiseMosaic(mosaic, 256, 4095, 12);
    const cv::Mat back = normaliseSamples(samples, 12, 8, 256, 4095);
    EXPECT_LE(cv::norm(back, mosaic, cv::NORM_INF), 0.5 / 3839 + 1e-6);
    EXPECT_LT(back.at<float>(0, 0), 0.f);
    EXPECT_THROW(normaliseSamples(samples, 12, 9, 256, 4095), std::invalid_argument);
}

TEST(Mosaic, QuantiseClipsToTheCodeRange) {
    cv::Mat mosaic(2, 2, CV_32FC1, cv::Scalar(2.0f));
    mosaic.at<float>(0, 0) = -1.f;
    const auto samples = quantiseMosaic(mosaic, 64, 1023, 10);
    EXPECT_EQ(samples[0], 0);
    EXPECT_EQ(samples[1], 1023);
}

TEST(Mosaic, UnpacksCsi2TenBit) {
    // Samples 0x3FF, 0x001, 0x200, 0x155: high bytes, then the 2-bit remainders packed LSB first.
    const uint8_t bytes[] = {0xFF, 0x00, 0x80, 0x55, static_cast<uint8_t>(0x3 | (0x1 << 2) | (0x0 << 4) | (0x1 << 6))};
    const auto samples = unpackSamples(bytes, sizeof bytes, 4, 1, *BayerFormat::fromString("RGGB10P"));
    EXPECT_EQ(samples, (std::vector<uint16_t>{0x3FF, 0x001, 0x200, 0x155}));
}

TEST(Mosaic, UnpacksCsi2TwelveBitAnd16BitContainers) {
    const uint8_t packed[] = {0xAB, 0x12, 0x3C};  // 0xABC, 0x123
    EXPECT_EQ(unpackSamples(packed, 3, 2, 1, *BayerFormat::fromString("RGGB12P")),
              (std::vector<uint16_t>{0xABC, 0x123}));
    const uint8_t plain[] = {0x34, 0x12, 0xFF, 0xFF};
    EXPECT_EQ(unpackSamples(plain, 4, 2, 1, *BayerFormat::fromString("RGGB12")),
              (std::vector<uint16_t>{0x234, 0xFFF}));  // bits above the depth are masked
}

TEST(Mosaic, UnpackRefusesShortBuffers) {
    const uint8_t bytes[6] = {};
    EXPECT_THROW(unpackSamples(bytes, 6, 4, 1, *BayerFormat::fromString("RGGB12")), std::invalid_argument);
    EXPECT_THROW(unpackSamples(bytes, 6, 2, 2, *BayerFormat::fromString("RGGB12"), 3), std::invalid_argument);
}

TEST(Mosaic, EightBitSamplesTakeOneByte) {
    const BayerFormat format = *BayerFormat::fromString("GRBG8");
    EXPECT_EQ(format.bytesPerLine(6), 6u);
    const uint8_t bytes[] = {0, 1, 127, 128, 254, 255};
    EXPECT_EQ(unpackSamples(bytes, sizeof bytes, 6, 1, format), (std::vector<uint16_t>{0, 1, 127, 128, 254, 255}));
}

TEST(Mosaic, Csi2RowsEndOnWholeGroups) {
    EXPECT_EQ(BayerFormat::fromString("RGGB10P")->bytesPerLine(6), 10u);  // 4 + 2 samples: two 5-byte groups
    EXPECT_EQ(BayerFormat::fromString("RGGB12P")->bytesPerLine(5), 9u);
}

TEST(Mosaic, PackIsTheInverseOfUnpackInEveryLayout) {
    const unsigned width = 12, height = 3;
    for (const char* name : {"RGGB8", "BGGR10", "GRBG12", "GBRG16", "RGGB10P", "BGGR12P", "GBRG14"}) {
        const BayerFormat format = *BayerFormat::fromString(name);
        std::vector<uint16_t> samples(width * height);
        const unsigned max = (1u << format.bitDepth()) - 1;
        for (std::size_t i = 0; i < samples.size(); ++i) samples[i] = static_cast<uint16_t>((i * 2654435761u) % (max + 1));
        samples[0] = 0;
        samples[1] = static_cast<uint16_t>(max);
        for (std::size_t stride : {std::size_t{0}, format.bytesPerLine(width) + 7}) {
            const std::vector<uint8_t> bytes = packSamples(samples, width, height, format, stride);
            EXPECT_EQ(bytes.size(), (stride ? stride : format.bytesPerLine(width)) * height) << name;
            EXPECT_EQ(unpackSamples(bytes.data(), bytes.size(), width, height, format, stride), samples) << name;
        }
    }
    EXPECT_THROW(packSamples(std::vector<uint16_t>(5), 2, 2, *BayerFormat::fromString("RGGB12")), std::invalid_argument);
}

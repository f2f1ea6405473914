// What can be tested of the libcamera source without a camera: its format mapping, and that
// with no camera present it names what it looked for and what it found.
#include <gtest/gtest.h>

#include "daemon/sources.h"

#ifdef STEREOISP_WITH_LIBCAMERA
#include <libcamera/formats.h>

#include "capture/libcamera_camera.h"
#include "capture/libcamera_formats.h"
#include "capture/v4l2_formats.h"

using namespace stereoisp;

TEST(LibcameraFormats, MapBothWaysForEveryBayerLayout) {
    EXPECT_EQ(libcameraFormatFor(*BayerFormat::fromString("RGGB10P")), libcamera::formats::SRGGB10_CSI2P);
    EXPECT_EQ(libcameraFormatFor(*BayerFormat::fromString("BGGR12P")), libcamera::formats::SBGGR12_CSI2P);
    EXPECT_EQ(libcameraFormatFor(*BayerFormat::fromString("GBRG8")), libcamera::formats::SGBRG8);
    EXPECT_EQ(libcameraFormatFor(*BayerFormat::fromString("GRBG16")), libcamera::formats::SGRBG16);
    EXPECT_FALSE(libcameraFormatFor(*BayerFormat::fromString("RGGB14")).isValid()) << "libcamera 0.0.3 has no 14-bit Bayer";
    EXPECT_EQ(bayerFormatForLibcamera(libcamera::formats::SGRBG10)->toString(), "GRBG10");
    EXPECT_FALSE(bayerFormatForLibcamera(libcamera::formats::YUYV));
    EXPECT_FALSE(bayerFormatForLibcamera(libcamera::formats::SRGGB10_IPU3)) << "IPU3 packing is not unpacked";
    // Every layout libcamera and V4L2 both have maps to the same core format.
    for (const char* name : {"RGGB8", "GRBG10", "GBRG12", "BGGR16", "RGGB10P", "GBRG12P"}) {
        const BayerFormat format = *BayerFormat::fromString(name);
        EXPECT_EQ(*bayerFormatForLibcamera(libcameraFormatFor(format)), format) << name;
        EXPECT_NE(v4l2FourccFor(format), 0u) << name;
    }
}

TEST(LibcameraSource, WithNoCameraNamesWhatIsMissing) {
    auto cameras = LibcameraCameras::start();
    ASSERT_TRUE(cameras->ids().empty()) << "this test expects a machine without cameras";
    try {
        cameras->resolve("0");
        FAIL();
    } catch (const CaptureError& e) {
        EXPECT_STREQ(e.what(), "no camera '0' (available: none)");
    }
    SourceConfig config;
    config.spec = "libcamera:/base/soc/i2c0mux/i2c@1/imx477@1a,1";
    try {
        makeSource(config);
        FAIL();
    } catch (const CaptureError& e) {
        EXPECT_STREQ(e.what(), "no camera '/base/soc/i2c0mux/i2c@1/imx477@1a' (available: none)");
    }
}
#endif

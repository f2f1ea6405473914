// The V4L2 code against the kernel's real devices: these machines have no camera, so what is
// checked here is that every kind of wrong device is refused with a message naming it. The
// streaming paths run against the emulated device (test_capture.cpp).
#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include "capture/v4l2_camera.h"

using namespace stereoisp;

namespace {

std::string openError(const std::string& device) {
    CameraRequest request;
    request.width = 640;
    request.height = 480;
    try {
        V4l2Camera camera(systemVideoDevices(), device, request);
    } catch (const CaptureError& e) {
        return e.what();
    }
    return "";
}

}  // namespace

TEST(V4l2Camera, MissingDeviceIsNamed) {
    EXPECT_NE(openError("/dev/video-does-not-exist").find("/dev/video-does-not-exist: no such device"), std::string::npos);
}

TEST(V4l2Camera, FileThatIsNotADeviceIsRefused) {
    EXPECT_NE(openError("/etc/hostname").find("not a character device"), std::string::npos);
}

TEST(V4l2Camera, CharacterDeviceThatIsNotV4l2IsRefusedByQuerycap) {
    EXPECT_NE(openError("/dev/null").find("/dev/null: not a V4L2 device"), std::string::npos);
}

TEST(V4l2Camera, BayerFormatsMapToV4l2Fourccs) {
    EXPECT_EQ(v4l2FourccFor(*BayerFormat::fromString("RGGB10")), V4L2_PIX_FMT_SRGGB10);
    EXPECT_EQ(v4l2FourccFor(*BayerFormat::fromString("BGGR12P")), V4L2_PIX_FMT_SBGGR12P);
    EXPECT_EQ(v4l2FourccFor(*BayerFormat::fromString("GBRG8")), V4L2_PIX_FMT_SGBRG8);
    EXPECT_EQ(v4l2FourccFor(*BayerFormat::fromString("RGGB14")), V4L2_PIX_FMT_SRGGB14);
    EXPECT_EQ(v4l2FourccFor(*BayerFormat::fromString("RGGB9")), 0u);
    EXPECT_EQ(bayerFormatForV4l2(V4L2_PIX_FMT_SGRBG10P)->toString(), "GRBG10P");
    EXPECT_FALSE(bayerFormatForV4l2(V4L2_PIX_FMT_YUYV));
    EXPECT_EQ(fourccText(V4L2_PIX_FMT_SRGGB10P), "pRAA");
}

// The V4L2 code runs against the kernel's real ioctl interface; these machines have no
// camera, so what can be checked here is that every kind of wrong device is refused with
// a message naming it.
#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include "capture/v4l2_camera.h"

using namespace stereoisp;

namespace {

std::string openError(const std::string& device) {
    CameraConfig config;
    config.device = device;
    config.width = 640;
    config.height = 480;
    try {
        V4l2Camera camera(config);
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
    EXPECT_EQ(v4l2FourccFor(*BayerFormat::fromString("RGGB14")), 0u);
}

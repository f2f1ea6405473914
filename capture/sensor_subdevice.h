#pragma once
// What a sensor's V4L2 sub-device says about its modes, through the device seam: the Bayer
// codes and frame sizes its pad offers, its current mode, and where that mode reads the pixel
// array (its crop). Shared by the camera, which sets the mode, and `stereoisp devices`.
//
// Every call takes an open sub-device descriptor and queries pad 0, the source pad of every
// sensor driver in the kernel tree; none throws: what the driver does not answer is empty.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/video_device.h"
#include "isp/bayer_format.h"
#include "isp/sensor_area.h"

namespace stereoisp {

// The media-bus codes pad 0 offers that are raw Bayer, in the driver's order.
std::vector<uint32_t> sensorBayerCodes(VideoDevices& devices, int fd);
// The frame sizes (modes) pad 0 offers for a code.
std::vector<cv::Size> sensorModeSizes(VideoDevices& devices, int fd, uint32_t code);

struct SensorMode {
    cv::Size size;
    uint32_t code = 0;
};
// The pad's active format; nullopt when it has none to report.
std::optional<SensorMode> currentSensorMode(VideoDevices& devices, int fd);

// The current mode's crop within the active pixels (V4L2_SEL_TGT_CROP within CROP_DEFAULT, else
// CROP_BOUNDS, as libcamera reads a sensor); nullopt when the driver does not report them.
// Not validated against a frame size.
std::optional<SensorArea> sensorCrop(VideoDevices& devices, int fd);

// "3280x2464, 1920x1080, 640x480"
std::string sizeList(const std::vector<cv::Size>& sizes);

}  // namespace stereoisp

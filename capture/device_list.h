#pragma once
// What `stereoisp devices` prints: the video nodes present, their raw Bayer formats and sizes
// (as `v4l2-ctl --list-formats-ext` shows them), through the same device seam as capture.

#include <optional>
#include <string>
#include <vector>

#include "capture/video_device.h"
#include "isp/bayer_format.h"

namespace stereoisp {

struct VideoFormatInfo {
    uint32_t fourcc = 0;
    std::string description;
    std::optional<BayerFormat> bayer;  // nullopt: not a raw format the daemon takes
    std::vector<std::string> sizes;    // "1280x720 (30, 60 fps)" or "64x64 - 4096x4096 step 2x2"
};

struct VideoDeviceInfo {
    std::string path;
    std::string driver, card, bus;
    bool capture = false, multiPlanar = false, streaming = false;
    std::string error;  // why the node could not be queried; the rest is empty then
    std::vector<VideoFormatInfo> formats;
    std::string pipeline;  // on a media-controller board: the sensor and stages feeding it (MediaPipeline::describe)
};

std::vector<VideoDeviceInfo> listVideoDevices(VideoDevices& devices);
std::string formatDeviceList(const std::vector<VideoDeviceInfo>& devices);

// The sub-device nodes (media-controller boards' sensors and receivers, for --v4l2-controls):
// their entity names, and the gain law of a sensor the table knows.
std::string formatSubdeviceList(VideoDevices& devices);

}  // namespace stereoisp

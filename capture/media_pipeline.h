#pragma once
// A media-controller board's capture pipeline behind one video node (Raspberry Pi 5's CFE,
// RK3588, i.MX8: the sensor, a CSI-2 receiver and perhaps bridges, each a sub-device with pads,
// joined by links), read from the media graph (MEDIA_IOC_G_TOPOLOGY) through the device seam.
//
// What libcamera's simple pipeline handler does, for the part a raw capture needs: find the
// sensor upstream of the video node, enable the links on the way, and give every sub-device
// between them the sensor's format on its sink and source pads, so that streaming passes the
// kernel's link validation. Without it the pipeline is `media-ctl`'s job.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/video_device.h"

namespace stereoisp {

// One step of the pipeline, from the sensor towards the video node.
struct MediaPipelineStage {
    std::string name;           // the entity's ("imx219 10-0010", "csi2-receiver")
    std::string subdevice;      // its /dev/v4l-subdevN; empty when it has none (the video node)
    uint32_t entity = 0;        // its id in the graph
    uint32_t sinkPad = 0;       // pad indexes: where the data enters (not for the sensor)
    uint32_t sourcePad = 0;     // and leaves (not for the video node)
};

// A link between consecutive stages.
struct MediaPipelineLink {
    uint32_t sourceEntity = 0, sourcePad = 0, sinkEntity = 0, sinkPad = 0;
    bool enabled = false, immutable = false;
};

struct MediaPipeline {
    std::string mediaDevice;                // /dev/mediaN
    std::vector<MediaPipelineStage> stages;  // sensor first, the video node's entity last
    std::vector<MediaPipelineLink> links;    // stages.size() - 1 of them, in the same order
    const MediaPipelineStage& sensor() const { return stages.front(); }
    // "imx219 10-0010 (/dev/v4l-subdev0) -> csi2-receiver (/dev/v4l-subdev1) -> rx-video on /dev/media0"
    std::string describe() const;
};

// The pipeline that feeds `videoNode`, from the media device whose graph has the node's interface
// (matched by device number); nullopt when no media device has it or no camera sensor lies
// upstream (a USB camera, a board without a media controller). Where the upstream path branches
// (a multiplexer), the enabled link is followed, else the first that reaches a sensor.
std::optional<MediaPipeline> findMediaPipeline(VideoDevices& devices, const std::string& videoNode);

// Enables the pipeline's links (immutable ones already are) and sets each sub-device between
// the sensor and the video node to the sensor's media-bus `code` and `size` on its sink pad,
// then its source pad. Throws CaptureError naming the link or pad that was refused, or the
// format a pad came back with instead.
void configureMediaPipeline(VideoDevices& devices, const MediaPipeline& pipeline, uint32_t code, const cv::Size& size);

}  // namespace stereoisp

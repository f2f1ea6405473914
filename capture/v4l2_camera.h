#pragma once
// One V4L2 raw Bayer sensor streamed through memory-mapped buffers, single- or multi-planar
// (VIDEO_CAPTURE_MPLANE is what most CSI-2 receivers on ARM boards expose).
//
// Ownership: the camera owns its file descriptors (the video node's, and the sensor
// sub-device's where its controls live there) and its mmap'ed buffers (RAII, released in the
// destructor, also after the device was lost). Thread rules: one thread at a time.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "capture/camera_stream.h"
#include "capture/media_pipeline.h"
#include "capture/sensor_gain_law.h"
#include "capture/v4l2_formats.h"
#include "capture/video_device.h"

namespace stereoisp {

class V4l2Camera final : public CameraStream {
public:
    // Opens, configures (format, frame interval, controls) and starts streaming; throws
    // CaptureError naming the device and the failing step (missing device, not a capture
    // device, format refused, ...).
    V4l2Camera(std::shared_ptr<VideoDevices> devices, std::string device, const CameraRequest& request);
    ~V4l2Camera() override;
    V4l2Camera(const V4l2Camera&) = delete;
    V4l2Camera& operator=(const V4l2Camera&) = delete;

    // The frame's samples are copied out and the buffer requeued before returning.
    std::optional<RawFrame> next(int timeoutMs) override;
    std::string name() const override { return device_; }
    double fps() const override { return fps_; }
    bool multiPlanar() const { return multiPlanar_; }
    std::size_t stride() const { return stride_; }
    const FrameControls& controls() const { return controls_; }
    std::optional<ExposureRange> exposureRange() const override { return exposureRange_; }
    // Read from the sensor sub-device (--v4l2-controls); nullopt without one.
    std::optional<SensorArea> sensorArea() const override { return sensorArea_; }
    ExposureSettings exposureSettings() const override { return settings_; }
    ExposureSettings setExposure(const ExposureSettings& wanted) override;

private:
    struct Mapping {
        void* start = nullptr;
        std::size_t length = 0;
    };
    [[noreturn]] void fail(const std::string& step) const;
    // On a media-controller board: the pipeline behind the video node, its sensor's sub-device
    // taken for the controls unless the request names one.
    void findPipeline();
    bool sameNode(const std::string& a, const std::string& b) const;
    void openControlSubdevice();
    // Where the sensor's controls are: its sub-device when one is given, else the video node.
    int controlFd() const { return subdeviceFd_ >= 0 ? subdeviceFd_ : fd_; }
    // With a sensor sub-device: its mode (pad format) set to the request, and its crop read.
    void setSensorMode();
    void readSensorArea();
    void setFormat();
    void setFrameRate();
    void setControls();
    void findExposureRange();
    std::optional<int32_t> getControl(uint32_t id) const;
    std::optional<double> lineTimeUs() const;
    // The gain control's law: the named sensor's, else linear about unity (nullopt: no unity known).
    std::optional<SensorGainLaw> gainLaw(int32_t defaultCode) const;
    void startStreaming();
    void release();

    std::shared_ptr<VideoDevices> devices_;
    std::string device_;
    CameraRequest request_;
    int fd_ = -1;
    int subdeviceFd_ = -1;  // the sensor's sub-device (request's controlSubdevice), or -1
    bool multiPlanar_ = false;
    uint32_t bufferType_ = 0;
    std::size_t stride_ = 0;
    double fps_ = 0;
    FrameControls controls_;
    // The rig's exposure loop: the controls it drives and their ranges (set when both exist).
    std::optional<ExposureRange> exposureRange_;
    std::optional<SensorArea> sensorArea_;
    std::optional<MediaPipeline> pipeline_;  // configured at start; nullopt: none found or left alone
    uint32_t exposureControl_ = 0, gainControl_ = 0;
    double exposureUnit_ = 1;  // camera units per control step (100 us for EXPOSURE_ABSOLUTE)
    std::optional<SensorGainLaw> sensorLaw_;  // the request's gainLaw, resolved
    std::optional<SensorGainLaw> gainLaw_;    // the driven gain control's law; unset = gain not driven
    ExposureSettings settings_;
    bool exposureRefused_ = false;
    std::vector<Mapping> mappings_;
    bool streaming_ = false;
};

}  // namespace stereoisp

#pragma once
// One camera delivering raw frames, whatever the camera stack (V4L2, libcamera). The paired
// source (paired_source.h) drives two of them; that is where pairing, drop accounting, stall
// detection and reopening after a device loss live, once for every stack.

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include "isp/bayer_format.h"
#include "isp/exposure_settings.h"
#include "isp/raw_pair.h"
#include "isp/sensor_area.h"

namespace stereoisp {

// A camera that cannot be set up or used; the message names the device and the failing step.
class CaptureError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

// The device went away or failed mid-stream (ENODEV, EIO, a libcamera disconnect): worth
// reopening later, unlike a CaptureError at set-up.
class DeviceLost : public CaptureError {
public:
    using CaptureError::CaptureError;
};

// A frame the device delivered but that cannot be used (short buffer, error flag): skipped.
class CorruptFrame : public CaptureError {
public:
    using CaptureError::CaptureError;
};

// What a camera is asked for. Sizes and format must be met exactly (the restorer and the
// matcher assume both views share them); rate and controls are requests, applied as close as
// the driver allows and reported back.
struct CameraRequest {
    unsigned width = 0;
    unsigned height = 0;
    BayerFormat format{BayerFormat::Order::RGGB, 10, BayerFormat::Packing::None};
    unsigned buffers = 4;
    double fps = 0;             // 0 = the driver's default
    double exposureUs = 0;      // 0 = leave as is
    double analogueGain = 0;    // 0 = leave as is
    // The rig's exposure loop will drive this camera (libcamera: its own AE is switched off).
    bool externalExposure = false;
    // V4L2: the gain control's value that means unity gain (its codes are taken as linear in
    // gain); 0 = the control's default value. Unused when gainLaw names a sensor.
    double gainUnity = 0;
    // V4L2: the sensor whose gain law the gain control follows (capture/sensor_gain_law.h, e.g.
    // imx219); analogueGain is then a multiplier. "linear": codes linear about gainUnity. Empty:
    // the control sub-device's sensor where its name is a known one, else linear.
    std::string gainLaw;
    // V4L2: the sensor's sub-device (/dev/v4l-subdevN) holding its exposure and gain controls, on
    // media-controller boards whose video node has none; empty: the media graph's sensor behind
    // the video node where it has a sub-device (configurePipeline), else the video node's.
    std::string controlSubdevice;
    // V4L2 on a media-controller board: find the sensor behind the video node in the media graph,
    // enable the links and set the receiver's pads to the sensor's mode (capture/media_pipeline.h);
    // false: the pipeline is left as media-ctl set it.
    bool configurePipeline = true;
};

// Thread rules: a stream is used by one thread at a time (its camera thread); it owns its
// device handles and buffers and releases them on destruction.
class CameraStream {
public:
    virtual ~CameraStream() = default;
    // Waits up to timeoutMs for a frame: nullopt on timeout. Throws DeviceLost when the device
    // failed, CorruptFrame for an unusable frame (the stream goes on).
    virtual std::optional<RawFrame> next(int timeoutMs) = 0;
    virtual std::string name() const = 0;
    // The frame rate the device settled on, 0 when unknown.
    virtual double fps() const { return 0; }
    // Where its frames lie on the sensor's active array (the mode's crop) as the stack reports
    // it, not checked against the frames (the paired source does that); nullopt when it does not say.
    virtual std::optional<SensorArea> sensorArea() const { return std::nullopt; }

    // Exposure control for the rig's loop (isp/exposure_settings.h for the units): what the
    // camera accepts, nullopt when its exposure cannot be set (then the other two are unused).
    virtual std::optional<ExposureRange> exposureRange() const { return std::nullopt; }
    // The settings the camera runs with now, as far as it knows.
    virtual ExposureSettings exposureSettings() const { return {}; }
    // Asks for new settings for the frames from about now (sensors apply them a few frames
    // later) and returns what the device set (drivers round). A camera that refuses keeps its
    // settings, logs why and returns them; this does not throw for a refusal.
    virtual ExposureSettings setExposure(const ExposureSettings& wanted) { return wanted; }
};

// Opens (or reopens, after a loss) one camera; throws CaptureError when it cannot.
using CameraOpener = std::function<std::unique_ptr<CameraStream>()>;

}  // namespace stereoisp

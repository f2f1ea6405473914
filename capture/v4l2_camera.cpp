#include "capture/v4l2_camera.h"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <numeric>

#include <fcntl.h>
#include <linux/v4l2-subdev.h>
#include <linux/videodev2.h>
#include <sys/mman.h>

#include <spdlog/spdlog.h>

#include "capture/media_pipeline.h"
#include "capture/sensor_subdevice.h"
#include "common/clock.h"
#include "isp/mosaic.h"

namespace stereoisp {
namespace {

std::string errnoText(int error) { return std::strerror(error); }

int64_t timevalNs(const timeval& tv) { return static_cast<int64_t>(tv.tv_sec) * 1000000000LL + tv.tv_usec * 1000LL; }

bool isLossErrno(int error) { return error == ENODEV || error == EIO || error == EPIPE || error == ENXIO; }

}  // namespace

[[noreturn]] void V4l2Camera::fail(const std::string& step) const {
    const int error = errno;
    const std::string text = device_ + ": " + step + " (" + errnoText(error) + ")";
    if (streaming_ && isLossErrno(error)) throw DeviceLost(text);
    throw CaptureError(text);
}

V4l2Camera::V4l2Camera(std::shared_ptr<VideoDevices> devices, std::string device, const CameraRequest& request)
    : devices_(std::move(devices)), device_(std::move(device)), request_(request) {
    struct stat info {};
    if (devices_->stat(device_, &info) != 0) throw CaptureError(device_ + ": no such device (" + errnoText(errno) + ")");
    if (!S_ISCHR(info.st_mode)) throw CaptureError(device_ + ": not a character device");
    fd_ = devices_->open(device_, O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) throw CaptureError(device_ + ": cannot open (" + errnoText(errno) + ")");
    try {
        v4l2_capability cap {};
        if (devices_->ioctl(fd_, VIDIOC_QUERYCAP, &cap) < 0) fail("not a V4L2 device");
        const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
        if (caps & V4L2_CAP_VIDEO_CAPTURE) multiPlanar_ = false;
        else if (caps & V4L2_CAP_VIDEO_CAPTURE_MPLANE) multiPlanar_ = true;
        else throw CaptureError(device_ + ": not a video capture device (" + reinterpret_cast<const char*>(cap.card) + ")");
        if (!(caps & V4L2_CAP_STREAMING)) throw CaptureError(device_ + ": does not support streaming I/O");
        bufferType_ = multiPlanar_ ? V4L2_BUF_TYPE_VIDEO_CAPTURE_MPLANE : V4L2_BUF_TYPE_VIDEO_CAPTURE;
        if (request_.configurePipeline) findPipeline();
        if (!request_.controlSubdevice.empty()) openControlSubdevice();
        if (request_.gainLaw.empty() && subdeviceFd_ >= 0) {
            // The sensor's sub-device names it ("imx219 10-0010"), and so the law of its gain codes.
            const std::string sensor = devices_->entityName(request_.controlSubdevice);
            if ((sensorLaw_ = SensorGainLaw::forSensor(sensor)))
                spdlog::info("{}: gain codes read as {} (the sensor sub-device is '{}')", device_, sensorLaw_->description(),
                             sensor);
        } else if (!request_.gainLaw.empty() && request_.gainLaw != "linear" &&
                   !(sensorLaw_ = SensorGainLaw::forSensor(request_.gainLaw))) {
            throw CaptureError(device_ + ": no gain law known for sensor '" + request_.gainLaw + "' (known: " +
                               SensorGainLaw::knownSensors() + ")");
        }
        if (subdeviceFd_ >= 0) setSensorMode();
        if (pipeline_) {
            // The links and the receiver's pads, to the sensor's mode (the capture size and format).
            configureMediaPipeline(*devices_, *pipeline_, mediaBusCodeFor(request_.format),
                                   {static_cast<int>(request_.width), static_cast<int>(request_.height)});
        }
        setFormat();
        if (subdeviceFd_ >= 0) readSensorArea();
        setFrameRate();
        setControls();
        if (request_.externalExposure) findExposureRange();
        startStreaming();
    } catch (...) {
        release();
        throw;
    }
}

void V4l2Camera::findPipeline() {
    std::optional<MediaPipeline> found = findMediaPipeline(*devices_, device_);
    if (!found) return;  // no media graph knows the node: nothing to configure
    const std::string& sensor = found->sensor().subdevice;
    if (request_.controlSubdevice.empty()) {
        if (sensor.empty()) {
            spdlog::info("{}: media pipeline {}; the sensor has no sub-device node, its controls are the video node's",
                         device_, found->describe());
            return;
        }
        request_.controlSubdevice = sensor;
    } else if (!sameNode(request_.controlSubdevice, sensor)) {
        // The user named another sub-device: theirs holds the controls, and the graph is left alone.
        spdlog::warn("{}: --v4l2-controls names {}, but the media graph has {} behind this node ({}); the pipeline "
                     "is left as it is",
                     device_, request_.controlSubdevice, sensor.empty() ? std::string("no sensor sub-device") : sensor,
                     found->describe());
        return;
    }
    spdlog::info("{}: media pipeline {}", device_, found->describe());
    pipeline_ = std::move(found);
}

bool V4l2Camera::sameNode(const std::string& a, const std::string& b) const {
    if (a == b) return true;
    struct stat first {}, second {};
    return !a.empty() && !b.empty() && devices_->stat(a, &first) == 0 && devices_->stat(b, &second) == 0 &&
           first.st_rdev == second.st_rdev;
}

void V4l2Camera::openControlSubdevice() {
    const std::string& path = request_.controlSubdevice;
    struct stat info {};
    if (devices_->stat(path, &info) != 0)
        throw CaptureError(device_ + ": its control sub-device " + path + ": no such device (" + errnoText(errno) + ")");
    if (!S_ISCHR(info.st_mode)) throw CaptureError(device_ + ": its control sub-device " + path + " is not a character device");
    subdeviceFd_ = devices_->open(path, O_RDWR | O_CLOEXEC);
    if (subdeviceFd_ < 0)
        throw CaptureError(device_ + ": cannot open its control sub-device " + path + " (" + errnoText(errno) + ")");
    v4l2_queryctrl probe {};
    probe.id = V4L2_CTRL_FLAG_NEXT_CTRL;  // the first control it has
    if (devices_->ioctl(subdeviceFd_, VIDIOC_QUERYCTRL, &probe) != 0 && errno == ENOTTY)
        throw CaptureError(device_ + ": " + path + " has no controls (not a V4L2 sub-device?)");
}

void V4l2Camera::setSensorMode() {
    // On a media-controller board the sensor's pad format picks its mode; the video node's format
    // must match it, or streaming fails link validation (EPIPE).
    const std::string& path = request_.controlSubdevice;
    const uint32_t code = mediaBusCodeFor(request_.format);
    const auto now = code ? currentSensorMode(*devices_, subdeviceFd_) : std::nullopt;
    if (!now) {
        spdlog::info("{}: {} reports no pad format; its mode is left as the board set it", device_, path);
        return;
    }
    const cv::Size wanted(static_cast<int>(request_.width), static_cast<int>(request_.height));
    if (now->size == wanted && now->code == code) return;
    v4l2_subdev_format fmt {};
    fmt.which = V4L2_SUBDEV_FORMAT_ACTIVE;
    fmt.pad = 0;
    fmt.format.width = request_.width;
    fmt.format.height = request_.height;
    fmt.format.code = code;
    fmt.format.field = V4L2_FIELD_NONE;
    if (devices_->ioctl(subdeviceFd_, VIDIOC_SUBDEV_S_FMT, &fmt) < 0) fail("cannot set the sensor mode on " + path);
    if (fmt.format.width != request_.width || fmt.format.height != request_.height || fmt.format.code != code) {
        // Sensors pick their nearest mode instead of failing: name what they have.
        const auto offered = bayerFormatForMediaBus(fmt.format.code);
        const std::string modes = sizeList(sensorModeSizes(*devices_, subdeviceFd_, code));
        throw CaptureError(device_ + ": the sensor " + path + " has no " + std::to_string(request_.width) + "x" +
                           std::to_string(request_.height) + " " + request_.format.toString() + " mode; it offered " +
                           std::to_string(fmt.format.width) + "x" + std::to_string(fmt.format.height) + " " +
                           (offered ? offered->toString() : "a non-Bayer code") +
                           (modes.empty() ? std::string() : " (its modes at this format: " + modes + ")"));
    }
    spdlog::info("{}: sensor {} set to its {}x{} {} mode", device_, path, request_.width, request_.height,
                 request_.format.toString());
}

void V4l2Camera::readSensorArea() {
    sensorArea_ = sensorCrop(*devices_, subdeviceFd_);
    if (!sensorArea_)
        spdlog::info("{}: {} does not report its crop; its frames are taken as the whole sensor", device_,
                     request_.controlSubdevice);
}

void V4l2Camera::setFormat() {
    const uint32_t fourcc = v4l2FourccFor(request_.format);
    if (!fourcc) throw CaptureError(device_ + ": V4L2 has no pixel format for " + request_.format.toString());
    v4l2_format fmt {};
    fmt.type = bufferType_;
    if (multiPlanar_) {
        fmt.fmt.pix_mp.width = request_.width;
        fmt.fmt.pix_mp.height = request_.height;
        fmt.fmt.pix_mp.pixelformat = fourcc;
        fmt.fmt.pix_mp.field = V4L2_FIELD_NONE;
        fmt.fmt.pix_mp.num_planes = 1;
    } else {
        fmt.fmt.pix.width = request_.width;
        fmt.fmt.pix.height = request_.height;
        fmt.fmt.pix.pixelformat = fourcc;
        fmt.fmt.pix.field = V4L2_FIELD_NONE;
    }
    if (devices_->ioctl(fd_, VIDIOC_S_FMT, &fmt) < 0) fail("VIDIOC_S_FMT failed");
    // Drivers adjust what they cannot do instead of failing: compare what came back.
    const uint32_t gotFourcc = multiPlanar_ ? fmt.fmt.pix_mp.pixelformat : fmt.fmt.pix.pixelformat;
    const unsigned width = multiPlanar_ ? fmt.fmt.pix_mp.width : fmt.fmt.pix.width;
    const unsigned height = multiPlanar_ ? fmt.fmt.pix_mp.height : fmt.fmt.pix.height;
    if (gotFourcc != fourcc) {
        const auto offered = bayerFormatForV4l2(gotFourcc);
        throw CaptureError(device_ + ": driver refused " + request_.format.toString() + " (" + fourccText(fourcc) +
                           "), offered " + (offered ? offered->toString() : "non-Bayer") + " (" +
                           fourccText(gotFourcc) + "); `stereoisp devices` lists what it supports");
    }
    if (width != request_.width || height != request_.height)
        throw CaptureError(device_ + ": driver refused " + std::to_string(request_.width) + "x" +
                           std::to_string(request_.height) + " " + request_.format.toString() + ", offered " +
                           std::to_string(width) + "x" + std::to_string(height));
    if (multiPlanar_ && fmt.fmt.pix_mp.num_planes != 1)
        throw CaptureError(device_ + ": driver wants " + std::to_string(fmt.fmt.pix_mp.num_planes) +
                           " planes for a Bayer format; one was expected");
    stride_ = multiPlanar_ ? fmt.fmt.pix_mp.plane_fmt[0].bytesperline : fmt.fmt.pix.bytesperline;
    if (stride_ == 0) stride_ = request_.format.bytesPerLine(width);
    if (stride_ < request_.format.bytesPerLine(width))
        throw CaptureError(device_ + ": driver reports " + std::to_string(stride_) + " bytes per line, less than " +
                           std::to_string(request_.format.bytesPerLine(width)) + " for " + request_.format.toString());
}

void V4l2Camera::setFrameRate() {
    v4l2_streamparm parm {};
    parm.type = bufferType_;
    const bool canGet = devices_->ioctl(fd_, VIDIOC_G_PARM, &parm) == 0;
    const bool canSet = canGet && (parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME);
    if (request_.fps > 0) {
        if (!canSet) {
            spdlog::warn("{}: the driver does not set the frame interval; streaming at its own rate", device_);
        } else {
            // As an exact fraction: 29.97 fps is 1001/30000 s.
            const uint32_t denominator = static_cast<uint32_t>(std::lround(request_.fps * 1000));
            const uint32_t divisor = std::gcd(1000u, denominator);
            parm.parm.capture.timeperframe = {1000 / divisor, denominator / divisor};
            if (devices_->ioctl(fd_, VIDIOC_S_PARM, &parm) < 0) fail("VIDIOC_S_PARM failed");
        }
    }
    const v4l2_fract& interval = parm.parm.capture.timeperframe;
    if ((canGet || canSet) && interval.numerator > 0)
        fps_ = static_cast<double>(interval.denominator) / interval.numerator;
    if (request_.fps > 0 && canSet && std::abs(fps_ - request_.fps) > 0.01 * request_.fps)
        spdlog::warn("{}: asked for {:.3g} fps, the driver set {:.3g}", device_, request_.fps, fps_);
}

void V4l2Camera::setControls() {
    auto has = [&](uint32_t id) {
        v4l2_queryctrl query {};
        query.id = id;
        return devices_->ioctl(controlFd(), VIDIOC_QUERYCTRL, &query) == 0 && !(query.flags & V4L2_CTRL_FLAG_DISABLED);
    };
    auto set = [&](uint32_t id, int32_t value, const char* what) {
        v4l2_control control {id, value};
        if (devices_->ioctl(controlFd(), VIDIOC_S_CTRL, &control) < 0) fail(std::string("cannot set ") + what);
    };
    // Exposure: EXPOSURE_ABSOLUTE is in 100 us units; plain EXPOSURE is in the driver's units,
    // sensor lines on CSI-2 sensors, whose length the driver's PIXEL_RATE and HBLANK give.
    const bool absolute = has(V4L2_CID_EXPOSURE_ABSOLUTE);
    const bool lines = !absolute && has(V4L2_CID_EXPOSURE);
    const double lineTime = lines ? lineTimeUs().value_or(0) : 0;  // 0: not known
    if (request_.exposureUs > 0) {
        if (absolute) set(V4L2_CID_EXPOSURE_ABSOLUTE, static_cast<int32_t>(std::lround(request_.exposureUs / 100)), "exposure");
        else if (lineTime > 0) set(V4L2_CID_EXPOSURE, static_cast<int32_t>(std::lround(request_.exposureUs / lineTime)), "exposure");
        else if (lines) {
            spdlog::warn("{}: only V4L2_CID_EXPOSURE in driver units (no PIXEL_RATE and HBLANK to convert): setting it "
                         "to {}", device_, request_.exposureUs);
            set(V4L2_CID_EXPOSURE, static_cast<int32_t>(std::lround(request_.exposureUs)), "exposure");
        } else {
            throw CaptureError(device_ + ": has no exposure control (V4L2_CID_EXPOSURE_ABSOLUTE or V4L2_CID_EXPOSURE); "
                               "on CSI-2 boards the sensor's controls are on its sub-device: use the libcamera source");
        }
    }
    if (absolute)
        if (auto value = getControl(V4L2_CID_EXPOSURE_ABSOLUTE)) controls_.exposureUs = *value * 100.0;
    if (lineTime > 0)
        if (auto value = getControl(V4L2_CID_EXPOSURE)) controls_.exposureUs = *value * lineTime;
    // Gain: the driver's value, or a multiplier where the sensor's gain law is known.
    const uint32_t gainId = has(V4L2_CID_ANALOGUE_GAIN) ? V4L2_CID_ANALOGUE_GAIN : has(V4L2_CID_GAIN) ? V4L2_CID_GAIN : 0;
    if (request_.analogueGain > 0) {
        if (!gainId) throw CaptureError(device_ + ": has no gain control (V4L2_CID_ANALOGUE_GAIN or V4L2_CID_GAIN)");
        const double code = sensorLaw_ ? sensorLaw_->code(request_.analogueGain) : request_.analogueGain;
        set(gainId, static_cast<int32_t>(std::lround(code)), "analogue gain");
    }
    if (gainId)
        if (auto value = getControl(gainId)) controls_.analogueGain = sensorLaw_ ? sensorLaw_->gain(*value) : *value;
    const double exposureStepUs = absolute ? 100 : lineTime;  // 0: not in microseconds
    if (request_.exposureUs > 0 && exposureStepUs > 0 && std::abs(controls_.exposureUs - request_.exposureUs) > exposureStepUs)
        spdlog::warn("{}: asked for exposure {} us, the driver set {} us", device_, request_.exposureUs, controls_.exposureUs);
    if (request_.analogueGain > 0 && std::abs(controls_.analogueGain - request_.analogueGain) > 0.01 * request_.analogueGain)
        spdlog::warn("{}: asked for gain {}, the driver set {}", device_, request_.analogueGain, controls_.analogueGain);
}

std::optional<double> V4l2Camera::lineTimeUs() const {
    // V4L2's sensor model: a line is width + HBLANK pixels read at PIXEL_RATE (a 64-bit control).
    v4l2_ext_control rate {};
    rate.id = V4L2_CID_PIXEL_RATE;
    v4l2_ext_controls list {};
    list.which = V4L2_CTRL_WHICH_CUR_VAL;
    list.count = 1;
    list.controls = &rate;
    if (devices_->ioctl(controlFd(), VIDIOC_G_EXT_CTRLS, &list) < 0 || rate.value64 <= 0) return std::nullopt;
    const auto hblank = getControl(V4L2_CID_HBLANK);
    if (!hblank || *hblank < 0) return std::nullopt;
    return (request_.width + static_cast<double>(*hblank)) * 1e6 / static_cast<double>(rate.value64);
}

std::optional<SensorGainLaw> V4l2Camera::gainLaw(int32_t defaultCode) const {
    if (sensorLaw_) return sensorLaw_;
    const double unity = request_.gainUnity > 0 ? request_.gainUnity : defaultCode;
    if (unity <= 0) return std::nullopt;
    return SensorGainLaw::linear(unity);
}

std::optional<int32_t> V4l2Camera::getControl(uint32_t id) const {
    v4l2_control control {id, 0};
    if (devices_->ioctl(controlFd(), VIDIOC_G_CTRL, &control) < 0) return std::nullopt;
    return control.value;
}

void V4l2Camera::findExposureRange() {
    auto query = [&](uint32_t id) -> std::optional<v4l2_queryctrl> {
        v4l2_queryctrl q {};
        q.id = id;
        if (devices_->ioctl(controlFd(), VIDIOC_QUERYCTRL, &q) != 0) return std::nullopt;
        if (q.flags & (V4L2_CTRL_FLAG_DISABLED | V4L2_CTRL_FLAG_READ_ONLY | V4L2_CTRL_FLAG_GRABBED)) return std::nullopt;
        if (q.type != V4L2_CTRL_TYPE_INTEGER || q.maximum <= 0) return std::nullopt;
        return q;
    };
    ExposureRange range;
    std::optional<v4l2_queryctrl> exposure = query(V4L2_CID_EXPOSURE_ABSOLUTE);
    if (exposure) {
        exposureControl_ = V4L2_CID_EXPOSURE_ABSOLUTE;
        exposureUnit_ = 100;  // the control counts 100 us steps
        range.microseconds = true;
    } else if ((exposure = query(V4L2_CID_EXPOSURE))) {
        exposureControl_ = V4L2_CID_EXPOSURE;
        // Sensor lines: in microseconds where the line length is known, else in the driver's units.
        const std::optional<double> lineTime = lineTimeUs();
        exposureUnit_ = lineTime.value_or(1);
        range.microseconds = lineTime.has_value();
        if (lineTime) spdlog::info("{}: exposure in sensor lines of {:.3g} us", device_, *lineTime);
    } else {
        spdlog::warn("{}: no settable exposure control (EXPOSURE_ABSOLUTE or EXPOSURE): the rig's auto exposure "
                     "cannot drive it (on CSI-2 boards the sensor's controls are on its sub-device: use the libcamera source)",
                     device_);
        return;
    }
    range.minExposure = std::max<int32_t>(exposure->minimum, 1) * exposureUnit_;
    range.maxExposure = exposure->maximum * exposureUnit_;
    const auto current = getControl(exposureControl_);
    settings_.exposure = (current && *current > 0 ? *current : exposure->default_value) * exposureUnit_;

    std::optional<v4l2_queryctrl> gain = query(V4L2_CID_ANALOGUE_GAIN);
    gainControl_ = gain ? V4L2_CID_ANALOGUE_GAIN : 0;
    if (!gain && (gain = query(V4L2_CID_GAIN))) gainControl_ = V4L2_CID_GAIN;
    const std::optional<SensorGainLaw> law = gain ? gainLaw(gain->default_value) : std::nullopt;
    if (law && law->gain(gain->maximum) > 1) {
        // The loop never asks for less than unity gain: below it, a longer exposure is better.
        range.minGain = 1;
        range.maxGain = law->gain(gain->maximum);
        const auto code = getControl(gainControl_);
        settings_.gain = std::max(1.0, law->gain(code ? *code : gain->default_value));
        gainLaw_ = law;
        spdlog::info("{}: gain codes {}-{} read as {} ({:.3g}-{:.3g}x)", device_, gain->minimum, gain->maximum,
                     law->description(), law->gain(gain->minimum), range.maxGain);
    } else {
        gainControl_ = 0;
        spdlog::info("{}: the rig's auto exposure drives the exposure time only ({})", device_,
                     !gain  ? "no settable gain control"
                     : !law ? "no unity gain value; see --v4l2-gain-unity or --v4l2-gain-law"
                            : "its gain control has no value above unity; see --v4l2-gain-unity or --v4l2-gain-law");
    }
    exposureRange_ = range;
}

ExposureSettings V4l2Camera::setExposure(const ExposureSettings& wanted) {
    if (!exposureRange_ || exposureRefused_) return settings_;
    auto set = [&](uint32_t id, int32_t value) {
        v4l2_control control {id, value};
        if (devices_->ioctl(controlFd(), VIDIOC_S_CTRL, &control) == 0) return true;
        if (isLossErrno(errno)) fail("cannot set the exposure");  // the device is gone: a loss, not a refusal
        spdlog::warn("{}: refused an exposure or gain setting ({}); the rig's auto exposure leaves it as it is",
                     device_, errnoText(errno));
        exposureRefused_ = true;  // e.g. the driver's own auto exposure holds the control
        return false;
    };
    const auto steps = static_cast<int32_t>(std::lround(wanted.exposure / exposureUnit_));
    if (set(exposureControl_, std::max<int32_t>(steps, 1)))
        if (auto value = getControl(exposureControl_)) settings_.exposure = *value * exposureUnit_;
    if (gainLaw_ && !exposureRefused_ && set(gainControl_, static_cast<int32_t>(std::lround(gainLaw_->code(wanted.gain)))))
        if (auto code = getControl(gainControl_)) {
            settings_.gain = gainLaw_->gain(*code);
            controls_.analogueGain = sensorLaw_ ? settings_.gain : *code;
        }
    if (exposureRange_->microseconds) controls_.exposureUs = settings_.exposure;
    return settings_;
}

void V4l2Camera::startStreaming() {
    v4l2_requestbuffers request {};
    request.count = request_.buffers;
    request.type = bufferType_;
    request.memory = V4L2_MEMORY_MMAP;
    if (devices_->ioctl(fd_, VIDIOC_REQBUFS, &request) < 0) fail("cannot allocate capture buffers");
    if (request.count < 2)
        throw CaptureError(device_ + ": driver granted " + std::to_string(request.count) + " capture buffer(s), 2 needed");
    for (uint32_t i = 0; i < request.count; ++i) {
        v4l2_plane plane {};
        v4l2_buffer buf {};
        buf.type = bufferType_;
        buf.memory = V4L2_MEMORY_MMAP;
        buf.index = i;
        if (multiPlanar_) {
            buf.m.planes = &plane;
            buf.length = 1;
        }
        if (devices_->ioctl(fd_, VIDIOC_QUERYBUF, &buf) < 0) fail("VIDIOC_QUERYBUF failed");
        const std::size_t length = multiPlanar_ ? plane.length : buf.length;
        const off_t offset = multiPlanar_ ? plane.m.mem_offset : buf.m.offset;
        void* start = devices_->mmap(length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, offset);
        if (start == MAP_FAILED) fail("mmap failed");
        mappings_.push_back({start, length});
        if (devices_->ioctl(fd_, VIDIOC_QBUF, &buf) < 0) fail("VIDIOC_QBUF failed");
    }
    int type = static_cast<int>(bufferType_);
    if (devices_->ioctl(fd_, VIDIOC_STREAMON, &type) < 0) {
        // EPIPE: the media pipeline's link validation found formats that disagree along the way.
        if (errno == EPIPE)
            fail("VIDIOC_STREAMON failed: the media pipeline's pad formats do not match the capture format " +
                 std::to_string(request_.width) + "x" + std::to_string(request_.height) + " " +
                 request_.format.toString() +
                 (pipeline_ ? " after stereoispd set " + pipeline_->describe() +
                                  " (a stage it does not know converts: set the pads with media-ctl -V and run with "
                                  "--v4l2-pipeline off)"
                            : std::string(" (set the sensor and receiver pads with media-ctl -V, or name the sensor "
                                          "with --v4l2-controls so that stereoispd sets its mode)")));
        if (errno == ENOLINK)
            fail("VIDIOC_STREAMON failed: a link of the media pipeline to " + device_ + " is not enabled (" +
                 (pipeline_ ? pipeline_->describe() : std::string("enable it with media-ctl -l")) + ")");
        fail("VIDIOC_STREAMON failed");
    }
    streaming_ = true;
}

void V4l2Camera::release() {
    if (streaming_) {
        int type = static_cast<int>(bufferType_);
        devices_->ioctl(fd_, VIDIOC_STREAMOFF, &type);  // fails on a lost device; nothing to do then
        streaming_ = false;
    }
    for (const auto& mapping : mappings_) devices_->munmap(mapping.start, mapping.length);
    if (!mappings_.empty()) {
        v4l2_requestbuffers none {};
        none.type = bufferType_;
        none.memory = V4L2_MEMORY_MMAP;
        devices_->ioctl(fd_, VIDIOC_REQBUFS, &none);
    }
    mappings_.clear();
    if (fd_ >= 0) devices_->close(fd_);
    fd_ = -1;
    if (subdeviceFd_ >= 0) devices_->close(subdeviceFd_);
    subdeviceFd_ = -1;
}

V4l2Camera::~V4l2Camera() { release(); }

std::optional<RawFrame> V4l2Camera::next(int timeoutMs) {
    pollfd pfd {fd_, POLLIN, 0};
    const int ready = devices_->poll(&pfd, 1, timeoutMs);
    if (ready < 0 && errno != EINTR) fail("poll failed");
    if (ready <= 0) return std::nullopt;
    // POLLERR: DQBUF below reports why (ENODEV, EIO).
    v4l2_plane plane {};
    v4l2_buffer buf {};
    buf.type = bufferType_;
    buf.memory = V4L2_MEMORY_MMAP;
    if (multiPlanar_) {
        buf.m.planes = &plane;
        buf.length = 1;
    }
    if (devices_->ioctl(fd_, VIDIOC_DQBUF, &buf) < 0) {
        if (errno == EAGAIN) return std::nullopt;
        const int error = errno;
        throw DeviceLost(device_ + ": VIDIOC_DQBUF failed (" + errnoText(error) + ")");
    }
    RawFrame frame;
    const bool monotonic = (buf.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
    frame.captured.monotonicNs = monotonic ? timevalNs(buf.timestamp) : monotonicNs();
    frame.captured.wallNs = wallNsOf(frame.captured.monotonicNs);
    frame.sensorSequence = buf.sequence;
    frame.controls = controls_;
    std::string failure;
    if (buf.index >= mappings_.size()) {
        failure = device_ + ": driver returned buffer " + std::to_string(buf.index) + " of " + std::to_string(mappings_.size());
    } else if (buf.flags & V4L2_BUF_FLAG_ERROR) {
        failure = device_ + ": frame " + std::to_string(buf.sequence) + " flagged as damaged by the driver";
    } else {
        const std::size_t offset = multiPlanar_ ? plane.data_offset : 0;
        const std::size_t used = multiPlanar_ ? plane.bytesused : buf.bytesused;
        try {
            if (used < offset || used > mappings_[buf.index].length) throw std::invalid_argument("bad payload size");
            frame.samples = unpackSamples(static_cast<const uint8_t*>(mappings_[buf.index].start) + offset, used - offset,
                                          request_.width, request_.height, request_.format, stride_);
        } catch (const std::exception& e) {
            failure = device_ + ": frame " + std::to_string(buf.sequence) + ": " + e.what();
        }
    }
    if (devices_->ioctl(fd_, VIDIOC_QBUF, &buf) < 0) {
        const int error = errno;
        throw DeviceLost(device_ + ": VIDIOC_QBUF failed (" + errnoText(error) + ")");
    }
    if (!failure.empty()) throw CorruptFrame(failure);
    return frame;
}

}  // namespace stereoisp

#include "emulated_v4l2.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <thread>
#include <time.h>

#include <linux/media.h>
#include <linux/v4l2-subdev.h>
#include <sys/sysmacros.h>
#include <linux/videodev2.h>
#include <sys/mman.h>
#include <fcntl.h>

#include <opencv2/imgcodecs.hpp>

#include "capture/v4l2_formats.h"
#include "common/clock.h"
#include "isp/mosaic.h"

namespace stereoisp::testing {
namespace {

int refuse(int error) {
    errno = error;
    return -1;
}

struct Control {
    uint32_t id;
    const char* name;
    int32_t min, max, initial;
    bool readOnly = false;
};

// A UVC-like camera's: exposure in 100 us units, gain linear with unity at 16.
constexpr Control kUvcControls[] = {
    {V4L2_CID_EXPOSURE_ABSOLUTE, "Exposure Time, Absolute", 1, 10000, 100},
    {V4L2_CID_ANALOGUE_GAIN, "Analogue Gain", 0, 255, 16},
};
// An IMX219's (drivers/media/i2c/imx219.c): exposure in lines, its gain register's codes.
constexpr int64_t kImx219PixelRate = 182400000;
constexpr int32_t kImx219LineLength = 3448;  // pixels, width + HBLANK
constexpr Control kImx219Controls[] = {
    {V4L2_CID_EXPOSURE, "Exposure", 4, 1759, 1600},
    {V4L2_CID_ANALOGUE_GAIN, "Analogue Gain", 0, 232, 0},
    {V4L2_CID_HBLANK, "Horizontal Blanking", 0, kImx219LineLength, 0, true},  // the value: line length - width
};

template <std::size_t N>
const Control* findControl(const Control (&table)[N], uint32_t id) {
    for (const Control& control : table)
        if (control.id == id) return &control;
    return nullptr;
}

const Control* controlOf(const EmulatedSensor& spec, uint32_t id) {
    if (!spec.controls) return nullptr;
    return spec.imx219Controls ? findControl(kImx219Controls, id) : findControl(kUvcControls, id);
}

uint32_t exposureId(const EmulatedSensor& spec) {
    return spec.imx219Controls ? V4L2_CID_EXPOSURE : V4L2_CID_EXPOSURE_ABSOLUTE;
}

// The controls' values a device starts with (its defaults; 100 x 16 without controls).
int32_t initialExposure(const EmulatedSensor& spec) {
    const Control* exposure = controlOf(spec, exposureId(spec));
    return exposure ? exposure->initial : 100;
}
int32_t initialGain(const EmulatedSensor& spec) {
    const Control* gain = controlOf(spec, V4L2_CID_ANALOGUE_GAIN);
    return gain ? gain->initial : 16;
}

// The exposure time x gain that controls mean, in arbitrary units of the sensor's.
double exposureOf(const EmulatedSensor& spec, int32_t exposure, int32_t gain) {
    return spec.imx219Controls ? exposure * 256.0 / (256 - gain) : static_cast<double>(exposure) * gain;
}

void copyText(uint8_t* out, std::size_t size, const std::string& text) {
    std::memset(out, 0, size);
    std::memcpy(out, text.data(), std::min(size - 1, text.size()));
}

}  // namespace

EmulatedV4l2::EmulatedV4l2() : epochNs_(monotonicNs()) {}

EmulatedV4l2::~EmulatedV4l2() = default;

void EmulatedV4l2::add(EmulatedSensor sensor) {
    std::lock_guard lock(mutex_);
    auto device = std::make_unique<Device>();
    device->rng.seed(sensor.seed);
    device->spec = std::move(sensor);
    device->videoMinor = nextMinor_++;
    device->sensorMinor = nextMinor_++;
    device->receiverMinor = nextMinor_++;
    device->sensorLinkEnabled = device->receiverLinkEnabled = device->spec.linksEnabled;
    device->receiverCode = device->spec.receiverFixedCode
                               ? device->spec.receiverFixedCode
                               : (device->spec.fourccs.empty() ? 0 : mediaBusCodeFor(*bayerFormatForV4l2(device->spec.fourccs.front())));
    if (!device->spec.mediaDevice.empty() && !mediaMinors_.count(device->spec.mediaDevice))
        mediaMinors_[device->spec.mediaDevice] = static_cast<unsigned>(mediaMinors_.size());
    resetNegotiation(*device);
    devices_[device->spec.path] = std::move(device);
}

void EmulatedV4l2::resetNegotiation(Device& device) {
    device.fps = device.spec.rates.empty() ? 30 : device.spec.rates.front();
    device.exposure = device.frameExposure = initialExposure(device.spec);
    device.gain = device.frameGain = initialGain(device.spec);
    device.controlQueue.clear();
    device.renderedFactor = 1;
    device.sensorMode = 0;
    if (!device.spec.fourccs.empty() && !device.spec.sizes.empty())
        setFormat(device, device.spec.fourccs.front(), device.spec.sizes.front().first, device.spec.sizes.front().second);
}

EmulatedV4l2::Negotiated EmulatedV4l2::negotiate(const Device& device, uint32_t fourcc, unsigned width,
                                                 unsigned height) const {
    Negotiated out;
    const auto& formats = device.spec.fourccs;
    // Drivers do not fail S_FMT for a format they lack: they substitute one they have.
    out.fourcc = std::find(formats.begin(), formats.end(), fourcc) != formats.end() ? fourcc : formats.front();
    auto distance = [&](const std::pair<unsigned, unsigned>& s) {
        return std::abs(static_cast<long>(s.first) - static_cast<long>(width)) +
               std::abs(static_cast<long>(s.second) - static_cast<long>(height));
    };
    auto nearest = device.spec.sizes.front();
    for (const auto& size : device.spec.sizes)
        if (distance(size) < distance(nearest)) nearest = size;
    out.width = nearest.first;
    out.height = nearest.second;
    const std::size_t align = std::max(1u, device.spec.strideAlign);
    out.stride = (bayerFormatForV4l2(out.fourcc)->bytesPerLine(out.width) + align - 1) / align * align;
    out.sizeimage = out.stride * out.height;
    return out;
}

void EmulatedV4l2::setFormat(Device& device, uint32_t fourcc, unsigned width, unsigned height) {
    const Negotiated format = negotiate(device, fourcc, width, height);
    device.fourcc = format.fourcc;
    device.width = format.width;
    device.height = format.height;
    device.stride = format.stride;
    device.sizeimage = format.sizeimage;
    device.frame = packSamples(samplesOf(device), device.width, device.height, *bayerFormatForV4l2(device.fourcc),
                               device.stride);
    device.renderedFactor = 1;
}

double EmulatedV4l2::brightnessFactor(const Device& device) const {
    if (!device.spec.respondsToExposure) return 1;
    const EmulatedSensor& spec = device.spec;
    return spec.light * exposureOf(spec, device.frameExposure, device.frameGain) /
           exposureOf(spec, initialExposure(spec), initialGain(spec));
}

std::vector<uint16_t> EmulatedV4l2::samplesOf(const Device& device, double factor) const {
    const BayerFormat format = *bayerFormatForV4l2(device.fourcc);
    const double black = device.spec.blackLevel, white = (1u << format.bitDepth()) - 1;
    std::vector<uint16_t> samples(static_cast<std::size_t>(device.width) * device.height);
    const cv::Mat& scene = device.spec.scene;
    for (unsigned y = 0; y < device.height; ++y)
        for (unsigned x = 0; x < device.width; ++x) {
            // Tiled by whole 2x2 tiles so the CFA phase stays the scene's.
            const int sy = static_cast<int>(y % (scene.rows & ~1)), sx = static_cast<int>(x % (scene.cols & ~1));
            const uint16_t value = static_cast<uint16_t>(scene.at<uint16_t>(sy, sx) >> (16 - format.bitDepth()));
            samples[static_cast<std::size_t>(y) * device.width + x] =
                factor == 1 ? value
                            : static_cast<uint16_t>(std::clamp(std::round(black + (std::max(value - black, 0.0)) * factor),
                                                               0.0, white));
        }
    return samples;
}

std::vector<uint16_t> EmulatedV4l2::expectedSamples(const std::string& path) const {
    std::lock_guard lock(mutex_);
    const Device* device = byPath(path);
    return device ? samplesOf(*device, brightnessFactor(*device)) : std::vector<uint16_t>{};
}

void EmulatedV4l2::setLight(const std::string& path, double light) {
    std::lock_guard lock(mutex_);
    if (Device* device = byPath(path)) device->spec.light = light;
}

std::pair<int32_t, int32_t> EmulatedV4l2::frameControls(const std::string& path) const {
    std::lock_guard lock(mutex_);
    const Device* device = byPath(path);
    return device ? std::pair{device->frameExposure, device->frameGain} : std::pair{0, 0};
}

uint64_t EmulatedV4l2::framesDelivered(const std::string& path) const {
    std::lock_guard lock(mutex_);
    const Device* device = byPath(path);
    return device ? device->delivered : 0;
}

int EmulatedV4l2::openCount(const std::string& path) const {
    std::lock_guard lock(mutex_);
    const Device* device = byPath(path);
    return device ? device->opens : 0;
}

void EmulatedV4l2::fail(const std::string& path, int error, std::chrono::milliseconds goneFor) {
    std::lock_guard lock(mutex_);
    Device* device = byPath(path);
    if (!device) return;
    device->failed = true;
    device->failErrno = error;
    device->present = false;
    device->returnsAt = std::chrono::steady_clock::now() + goneFor;
}

void EmulatedV4l2::freeze(const std::string& path, bool frozen) {
    std::lock_guard lock(mutex_);
    if (Device* device = byPath(path)) device->frozen = frozen;
}

EmulatedV4l2::Device* EmulatedV4l2::byFd(int fd, Node* node) {
    if (fd < 0) return nullptr;
    for (auto& [path, device] : devices_)
        if (device->fd == fd || device->subdeviceFd == fd || device->receiverFd == fd) {
            if (node) *node = device->fd == fd ? Node::Video : device->subdeviceFd == fd ? Node::Sensor : Node::Receiver;
            return device.get();
        }
    return nullptr;
}

EmulatedV4l2::Device* EmulatedV4l2::byReceiver(const std::string& path) {
    for (auto& [node, device] : devices_)
        if (!device->spec.receiverSubdevice.empty() && device->spec.receiverSubdevice == path) return device.get();
    return nullptr;
}

EmulatedV4l2::Device* EmulatedV4l2::bySubdevice(const std::string& path) {
    for (auto& [node, device] : devices_)
        if (!device->spec.controlSubdevice.empty() && device->spec.controlSubdevice == path) return device.get();
    return nullptr;
}

std::vector<std::string> EmulatedV4l2::listSubdevices() {
    std::lock_guard lock(mutex_);
    std::vector<std::string> nodes;
    for (auto& [path, device] : devices_)
        for (const std::string* node : {&device->spec.controlSubdevice, &device->spec.receiverSubdevice})
            if (!node->empty()) nodes.push_back(*node);
    std::sort(nodes.begin(), nodes.end());
    return nodes;
}

std::vector<std::string> EmulatedV4l2::listMediaDevices() {
    std::lock_guard lock(mutex_);
    std::vector<std::string> nodes;
    for (const auto& [path, minor] : mediaMinors_) nodes.push_back(path);
    return nodes;
}

std::pair<bool, bool> EmulatedV4l2::linksEnabled(const std::string& path) const {
    std::lock_guard lock(mutex_);
    const Device* device = byPath(path);
    return device ? std::pair{device->sensorLinkEnabled, device->receiverLinkEnabled} : std::pair{false, false};
}

std::string EmulatedV4l2::entityName(const std::string& path) {
    std::lock_guard lock(mutex_);
    if (Device* device = bySubdevice(path)) return device->spec.subdeviceName;
    if (Device* device = byReceiver(path)) return device->spec.receiverName;
    if (Device* device = byPath(path)) return device->spec.card;
    return "";
}

EmulatedV4l2::Device* EmulatedV4l2::byPath(const std::string& path) {
    const auto it = devices_.find(path);
    return it == devices_.end() ? nullptr : it->second.get();
}

const EmulatedV4l2::Device* EmulatedV4l2::byPath(const std::string& path) const {
    const auto it = devices_.find(path);
    return it == devices_.end() ? nullptr : it->second.get();
}

void EmulatedV4l2::refreshPresence(Device& device) {
    // A failed node comes back fresh once its absence is over and its last user closed it.
    if (!device.present && device.fd < 0 && std::chrono::steady_clock::now() >= device.returnsAt) {
        device.present = true;
        device.failed = false;
        device.spec.failAtFrame.reset();
        resetNegotiation(device);
    }
}

int EmulatedV4l2::stat(const std::string& path, struct stat* info) {
    std::lock_guard lock(mutex_);
    if (const auto media = mediaMinors_.find(path); media != mediaMinors_.end()) {
        std::memset(info, 0, sizeof *info);
        info->st_mode = S_IFCHR | 0660;
        info->st_rdev = makedev(238, media->second);
        return 0;
    }
    Device* device = byPath(path);
    unsigned minor = device ? device->videoMinor : 0;
    if (!device && (device = bySubdevice(path))) minor = device->sensorMinor;
    if (!device && (device = byReceiver(path))) minor = device->receiverMinor;
    if (device) refreshPresence(*device);
    if (!device || !device->present) return refuse(ENOENT);
    std::memset(info, 0, sizeof *info);
    info->st_mode = S_IFCHR | 0660;
    info->st_rdev = makedev(81, minor);
    return 0;
}

int EmulatedV4l2::open(const std::string& path, int flags) {
    std::lock_guard lock(mutex_);
    if (mediaMinors_.count(path)) {  // any number of users, as the kernel allows
        mediaFds_[nextFd_] = path;
        return nextFd_++;
    }
    if (Device* receiver = byReceiver(path)) {
        if (receiver->receiverFd >= 0) return refuse(EBUSY);
        return receiver->receiverFd = nextFd_++;
    }
    if (Device* sensor = bySubdevice(path)) {  // the sensor's sub-device: controls only
        refreshPresence(*sensor);
        if (!sensor->present) return refuse(ENOENT);
        if (sensor->subdeviceFd >= 0) return refuse(EBUSY);
        return sensor->subdeviceFd = nextFd_++;
    }
    Device* device = byPath(path);
    if (device) refreshPresence(*device);
    if (!device || !device->present) return refuse(ENOENT);
    if (device->fd >= 0) return refuse(EBUSY);  // one user at a time is enough here
    device->fd = nextFd_++;
    device->nonBlocking = (flags & O_NONBLOCK) != 0;
    ++device->opens;
    return device->fd;
}

int EmulatedV4l2::close(int fd) {
    std::lock_guard lock(mutex_);
    if (mediaFds_.erase(fd)) return 0;
    Node node = Node::Video;
    Device* device = byFd(fd, &node);
    if (!device) return refuse(EBADF);
    if (node == Node::Sensor) {
        device->subdeviceFd = -1;
        return 0;
    }
    if (node == Node::Receiver) {
        device->receiverFd = -1;
        return 0;
    }
    // Closing releases everything the descriptor held, as the kernel does.
    device->streaming = false;
    device->waitingForTrigger = false;
    device->buffers.clear();
    device->queued.clear();
    device->done.clear();
    device->fd = -1;
    return 0;
}

int64_t EmulatedV4l2::dueNs(const Device& device, uint64_t frame) const {
    if (device.waitingForTrigger) return INT64_MAX;
    return device.clockStartNs + static_cast<int64_t>(static_cast<double>(frame) * 1e9 / device.fps);
}

void EmulatedV4l2::streamOn(Device& device, int64_t nowNs) {
    device.streaming = true;
    device.nextFrame = 0;
    const double period = 1e9 / device.fps;
    // The first tick after now of a clock that started at `origin`.
    auto nextTick = [&](int64_t origin) {
        return origin + static_cast<int64_t>((std::floor((nowNs - origin) / period) + 1) * period);
    };
    if (!device.spec.triggered) {
        device.clockStartNs = nextTick(epochNs_ + device.spec.phaseNs);
        return;
    }
    if (triggerStartNs_ > 0) {  // the trigger runs: join at its next pulse
        device.clockStartNs = nextTick(triggerStartNs_) + device.spec.phaseNs;
        return;
    }
    for (auto& [path, other] : devices_)
        if (other->spec.triggered && other->present && !other->streaming) {
            device.waitingForTrigger = true;  // pulses start once every triggered sensor streams
            return;
        }
    triggerStartNs_ = nowNs;
    for (auto& [path, other] : devices_)
        if (other->spec.triggered && other->streaming) {
            other->waitingForTrigger = false;
            other->nextFrame = 0;
            other->clockStartNs = nowNs + static_cast<int64_t>(period) + other->spec.phaseNs;
        }
}

void EmulatedV4l2::advance(Device& device, int64_t nowNs) {
    while (device.streaming && !device.failed && dueNs(device, device.nextFrame) <= nowNs) {
        const uint64_t sequence = device.nextFrame++;
        if (device.spec.failAtFrame && sequence >= *device.spec.failAtFrame) {
            device.failed = true;
            device.failErrno = device.spec.failErrno;
            device.present = false;
            device.returnsAt = std::chrono::steady_clock::now() + device.spec.goneFor;
            return;
        }
        if (device.frozen || device.spec.lostFrames.count(sequence) || device.queued.empty()) continue;
        Buffer& buffer = device.buffers[device.queued.front()];
        device.done.push_back(device.queued.front());
        device.queued.erase(device.queued.begin());
        while (!device.controlQueue.empty() && std::get<0>(device.controlQueue.front()) <= sequence) {
            device.frameExposure = std::get<1>(device.controlQueue.front());
            device.frameGain = std::get<2>(device.controlQueue.front());
            device.controlQueue.pop_front();
        }
        if (const double factor = brightnessFactor(device); factor != device.renderedFactor) {
            device.frame = packSamples(samplesOf(device, factor), device.width, device.height,
                                       *bayerFormatForV4l2(device.fourcc), device.stride);
            device.renderedFactor = factor;
        }
        std::copy(device.frame.begin(), device.frame.end(), buffer.memory.begin());
        buffer.state = Buffer::State::Done;
        buffer.bytesused = static_cast<uint32_t>(device.sizeimage);
        buffer.sequence = static_cast<uint32_t>(sequence);
        std::uniform_int_distribution<int64_t> jitter(-device.spec.jitterNs, device.spec.jitterNs);
        buffer.timestampNs = dueNs(device, sequence) + (device.spec.jitterNs ? jitter(device.rng) : 0);
        ++device.delivered;
    }
}

int EmulatedV4l2::ioctl(int fd, unsigned long request, void* arg) {
    std::lock_guard lock(mutex_);
    if (const auto media = mediaFds_.find(fd); media != mediaFds_.end()) return handleMedia(media->second, request, arg);
    Node node = Node::Video;
    Device* device = byFd(fd, &node);
    if (!device) return refuse(EBADF);
    if (node == Node::Receiver) return handleReceiver(*device, request, arg);
    const bool subdevice = node == Node::Sensor;
    // Frames due since the last call happened meanwhile: into the buffers queued then, or lost.
    advance(*device, monotonicNs());
    if (device->failed) return refuse(device->failErrno);
    const bool control = request == VIDIOC_QUERYCTRL || request == VIDIOC_G_CTRL || request == VIDIOC_S_CTRL ||
                         request == VIDIOC_G_EXT_CTRLS;
    // With the controls on a sub-device, the video node has none.
    if (!subdevice && control && !device->spec.controlSubdevice.empty()) return refuse(EINVAL);
    if (subdevice && !control) return handleSubdevice(*device, request, arg);
    return handle(*device, request, arg);
}

std::vector<EmulatedSensor::Mode> EmulatedV4l2::sensorModes(const EmulatedSensor& spec) {
    if (!spec.sensorModes.empty()) return spec.sensorModes;
    std::vector<EmulatedSensor::Mode> modes;
    for (const auto& [width, height] : spec.sizes) modes.push_back({width, height, cv::Rect({0, 0}, activeArray(spec))});
    return modes;
}

cv::Size EmulatedV4l2::activeArray(const EmulatedSensor& spec) {
    if (!spec.activeArray.empty()) return spec.activeArray;
    cv::Size largest;
    for (const auto& [width, height] : spec.sizes) largest = {std::max(largest.width, static_cast<int>(width)), std::max(largest.height, static_cast<int>(height))};
    for (const auto& mode : spec.sensorModes) largest = {std::max(largest.width, mode.crop.br().x), std::max(largest.height, mode.crop.br().y)};
    return largest;
}

int EmulatedV4l2::handleSubdevice(Device& d, unsigned long request, void* arg) {
    const std::vector<EmulatedSensor::Mode> modes = sensorModes(d.spec);
    // The bus carries the video node's Bayer order and depth (one format per emulated sensor).
    const uint32_t code = d.spec.fourccs.empty() ? 0 : mediaBusCodeFor(*bayerFormatForV4l2(d.spec.fourccs.front()));
    constexpr int kBorder = 8;  // the active array's offset in the native one
    switch (request) {
    case VIDIOC_SUBDEV_G_FMT:
    case VIDIOC_SUBDEV_S_FMT: {
        auto* fmt = static_cast<v4l2_subdev_format*>(arg);
        if (fmt->pad != 0 || modes.empty()) return refuse(EINVAL);
        std::size_t chosen = d.sensorMode;
        if (request == VIDIOC_SUBDEV_S_FMT) {
            if (d.streaming && fmt->which == V4L2_SUBDEV_FORMAT_ACTIVE) return refuse(EBUSY);
            // As drivers do (v4l2_find_nearest_size): the mode nearest in size.
            auto distance = [&](const EmulatedSensor::Mode& m) {
                return std::abs(static_cast<long>(m.width) - fmt->format.width) + std::abs(static_cast<long>(m.height) - fmt->format.height);
            };
            chosen = 0;
            for (std::size_t i = 1; i < modes.size(); ++i)
                if (distance(modes[i]) < distance(modes[chosen])) chosen = i;
            if (fmt->which == V4L2_SUBDEV_FORMAT_ACTIVE) d.sensorMode = chosen;
        }
        std::memset(&fmt->format, 0, sizeof fmt->format);
        fmt->format.width = modes[chosen].width;
        fmt->format.height = modes[chosen].height;
        fmt->format.code = code;
        fmt->format.field = V4L2_FIELD_NONE;
        return 0;
    }
    case VIDIOC_SUBDEV_ENUM_MBUS_CODE: {
        auto* mbus = static_cast<v4l2_subdev_mbus_code_enum*>(arg);
        if (mbus->pad != 0 || mbus->index != 0 || !code) return refuse(EINVAL);
        mbus->code = code;
        return 0;
    }
    case VIDIOC_SUBDEV_ENUM_FRAME_SIZE: {
        auto* size = static_cast<v4l2_subdev_frame_size_enum*>(arg);
        if (size->pad != 0 || size->code != code || size->index >= modes.size()) return refuse(EINVAL);
        size->min_width = size->max_width = modes[size->index].width;
        size->min_height = size->max_height = modes[size->index].height;
        return 0;
    }
    case VIDIOC_SUBDEV_G_SELECTION: {
        auto* sel = static_cast<v4l2_subdev_selection*>(arg);
        if (!d.spec.reportsCrop || sel->pad != 0 || modes.empty()) return refuse(EINVAL);
        const cv::Size array = activeArray(d.spec);
        cv::Rect r;
        switch (sel->target) {
        case V4L2_SEL_TGT_CROP: r = modes[d.sensorMode].crop + cv::Point(kBorder, kBorder); break;
        case V4L2_SEL_TGT_CROP_DEFAULT:
        case V4L2_SEL_TGT_CROP_BOUNDS: r = cv::Rect({kBorder, kBorder}, array); break;
        case V4L2_SEL_TGT_NATIVE_SIZE: r = cv::Rect({0, 0}, array + cv::Size(2 * kBorder, 2 * kBorder)); break;
        default: return refuse(EINVAL);
        }
        sel->r = {r.x, r.y, static_cast<uint32_t>(r.width), static_cast<uint32_t>(r.height)};
        return 0;
    }
    default: return refuse(ENOTTY);  // a sub-device does not stream
    }
}

int EmulatedV4l2::handleReceiver(Device& d, unsigned long request, void* arg) {
    if (request != VIDIOC_SUBDEV_G_FMT && request != VIDIOC_SUBDEV_S_FMT) return refuse(ENOTTY);
    auto* fmt = static_cast<v4l2_subdev_format*>(arg);
    if (fmt->pad > 1) return refuse(EINVAL);
    if (request == VIDIOC_SUBDEV_S_FMT && fmt->pad == 1 && d.spec.receiverSourceReadOnly) return refuse(EINVAL);
    // The sink takes any size; the source always carries the sink's format.
    if (request == VIDIOC_SUBDEV_S_FMT && fmt->pad == 0 && fmt->which == V4L2_SUBDEV_FORMAT_ACTIVE) {
        if (d.streaming) return refuse(EBUSY);
        d.receiverWidth = fmt->format.width;
        d.receiverHeight = fmt->format.height;
        if (!d.spec.receiverFixedCode) d.receiverCode = fmt->format.code;
    }
    std::memset(&fmt->format, 0, sizeof fmt->format);
    fmt->format.width = d.receiverWidth;
    fmt->format.height = d.receiverHeight;
    fmt->format.code = d.receiverCode;
    fmt->format.field = V4L2_FIELD_NONE;
    return 0;
}

namespace {

// One sensor's part of a media graph: ids from `base`, in the kernel's single id space.
struct GraphIds {
    uint32_t base;
    uint32_t sensor() const { return base; }
    uint32_t receiver() const { return base + 1; }
    uint32_t video() const { return base + 2; }
    uint32_t interface(int i) const { return base + 3 + static_cast<uint32_t>(i); }  // sensor, receiver, video
    uint32_t pad(int i) const { return base + 6 + static_cast<uint32_t>(i); }        // sensor 0, receiver 0 / 1, video 0
    uint32_t link(int i) const { return base + 10 + static_cast<uint32_t>(i); }
};

}  // namespace

int EmulatedV4l2::handleMedia(const std::string& mediaDevice, unsigned long request, void* arg) {
    std::vector<Device*> members;  // in path order: the ids are stable between calls
    for (auto& [path, device] : devices_)
        if (device->spec.mediaDevice == mediaDevice) members.push_back(device.get());
    auto idsOf = [](std::size_t k) { return GraphIds{1 + 20 * static_cast<uint32_t>(k)}; };
    if (request == MEDIA_IOC_G_TOPOLOGY) {
        std::vector<media_v2_entity> entities;
        std::vector<media_v2_interface> interfaces;
        std::vector<media_v2_pad> pads;
        std::vector<media_v2_link> links;
        for (std::size_t k = 0; k < members.size(); ++k) {
            const Device& d = *members[k];
            const GraphIds ids = idsOf(k);
            const bool receiver = !d.spec.receiverSubdevice.empty();
            auto entity = [&](uint32_t id, const std::string& name, uint32_t function) {
                media_v2_entity e {};
                e.id = id;
                copyText(reinterpret_cast<uint8_t*>(e.name), sizeof e.name, name);
                e.function = function;
                entities.push_back(e);
            };
            auto interface = [&](int i, uint32_t type, unsigned minor, uint32_t entityId) {
                media_v2_interface in {};
                in.id = ids.interface(i);
                in.intf_type = type;
                in.devnode.major = 81;
                in.devnode.minor = minor;
                interfaces.push_back(in);
                links.push_back({ids.link(4 + i), in.id, entityId,
                                 MEDIA_LNK_FL_INTERFACE_LINK | MEDIA_LNK_FL_ENABLED | MEDIA_LNK_FL_IMMUTABLE, {}});
            };
            auto pad = [&](int i, uint32_t entityId, uint32_t flags, uint32_t index) {
                pads.push_back({ids.pad(i), entityId, flags, index, {}});
            };
            entity(ids.sensor(), d.spec.subdeviceName, MEDIA_ENT_F_CAM_SENSOR);
            interface(0, MEDIA_INTF_T_V4L_SUBDEV, d.sensorMinor, ids.sensor());
            pad(0, ids.sensor(), MEDIA_PAD_FL_SOURCE, 0);
            if (receiver) {
                entity(ids.receiver(), d.spec.receiverName, MEDIA_ENT_F_VID_IF_BRIDGE);
                interface(1, MEDIA_INTF_T_V4L_SUBDEV, d.receiverMinor, ids.receiver());
                pad(1, ids.receiver(), MEDIA_PAD_FL_SINK, 0);
                pad(2, ids.receiver(), MEDIA_PAD_FL_SOURCE, 1);
            }
            entity(ids.video(), d.spec.card, MEDIA_ENT_F_IO_V4L);
            interface(2, MEDIA_INTF_T_V4L_VIDEO, d.videoMinor, ids.video());
            pad(3, ids.video(), MEDIA_PAD_FL_SINK | MEDIA_PAD_FL_MUST_CONNECT, 0);
            const uint32_t data = MEDIA_LNK_FL_DATA_LINK;
            links.push_back({ids.link(0), ids.pad(0), receiver ? ids.pad(1) : ids.pad(3),
                             data | (d.sensorLinkEnabled ? MEDIA_LNK_FL_ENABLED : 0u), {}});
            if (receiver)
                links.push_back({ids.link(1), ids.pad(2), ids.pad(3), data | (d.receiverLinkEnabled ? MEDIA_LNK_FL_ENABLED : 0u), {}});
        }
        auto* topology = static_cast<media_v2_topology*>(arg);
        // The kernel fills an array only when given room for all of it (ENOSPC otherwise), and
        // always reports the counts.
        auto give = [](const auto& items, uint32_t room, uint64_t pointer) {
            const bool fits = pointer == 0 || room >= items.size();
            if (pointer != 0 && fits) std::memcpy(reinterpret_cast<void*>(pointer), items.data(), items.size() * sizeof items[0]);
            return fits;
        };
        topology->topology_version = 1;
        const bool fits = give(entities, topology->num_entities, topology->ptr_entities) &&
                          give(interfaces, topology->num_interfaces, topology->ptr_interfaces) &&
                          give(pads, topology->num_pads, topology->ptr_pads) && give(links, topology->num_links, topology->ptr_links);
        topology->num_entities = static_cast<uint32_t>(entities.size());
        topology->num_interfaces = static_cast<uint32_t>(interfaces.size());
        topology->num_pads = static_cast<uint32_t>(pads.size());
        topology->num_links = static_cast<uint32_t>(links.size());
        return fits ? 0 : refuse(ENOSPC);
    }
    if (request == MEDIA_IOC_SETUP_LINK) {
        const auto* desc = static_cast<const media_link_desc*>(arg);
        for (std::size_t k = 0; k < members.size(); ++k) {
            Device& d = *members[k];
            const GraphIds ids = idsOf(k);
            const bool receiver = !d.spec.receiverSubdevice.empty();
            bool* enabled = nullptr;
            if (desc->source.entity == ids.sensor() && desc->source.index == 0 &&
                desc->sink.entity == (receiver ? ids.receiver() : ids.video()) && desc->sink.index == 0)
                enabled = &d.sensorLinkEnabled;
            else if (receiver && desc->source.entity == ids.receiver() && desc->source.index == 1 &&
                     desc->sink.entity == ids.video() && desc->sink.index == 0)
                enabled = &d.receiverLinkEnabled;
            if (!enabled) continue;
            if (d.streaming) return refuse(EBUSY);
            *enabled = (desc->flags & MEDIA_LNK_FL_ENABLED) != 0;
            return 0;
        }
        return refuse(EINVAL);  // no such link
    }
    return refuse(ENOTTY);
}

int EmulatedV4l2::validateMediaPipeline(const Device& d) const {
    const bool receiver = !d.spec.receiverSubdevice.empty();
    if (!d.sensorLinkEnabled || (receiver && !d.receiverLinkEnabled)) return ENOLINK;
    const EmulatedSensor::Mode mode = sensorModes(d.spec)[d.sensorMode];
    const uint32_t sensorCode = mediaBusCodeFor(*bayerFormatForV4l2(d.spec.fourccs.front()));
    const uint32_t videoCode = mediaBusCodeFor(*bayerFormatForV4l2(d.fourcc));
    // Each link's two pads must agree; the receiver's source is its sink.
    const bool sensorToNext = receiver ? mode.width == d.receiverWidth && mode.height == d.receiverHeight && sensorCode == d.receiverCode
                                       : mode.width == d.width && mode.height == d.height && sensorCode == videoCode;
    const bool receiverToVideo = !receiver || (d.receiverWidth == d.width && d.receiverHeight == d.height && d.receiverCode == videoCode);
    return sensorToNext && receiverToVideo ? 0 : EPIPE;
}

int EmulatedV4l2::handle(Device& d, unsigned long request, void* arg) {
    const uint32_t type = d.spec.multiPlanar ? V4L2_BUF_TYPE_VIDEO_CAPTURE_MPLANE : V4L2_BUF_TYPE_VIDEO_CAPTURE;
    switch (request) {
    case VIDIOC_QUERYCAP: {
        auto* cap = static_cast<v4l2_capability*>(arg);
        std::memset(cap, 0, sizeof *cap);
        copyText(cap->driver, sizeof cap->driver, "stereoisp-emu");
        copyText(cap->card, sizeof cap->card, d.spec.card);
        copyText(cap->bus_info, sizeof cap->bus_info, "platform:" + d.spec.path);
        cap->version = 0x060100;
        cap->device_caps = d.spec.capture ? (type == V4L2_BUF_TYPE_VIDEO_CAPTURE ? V4L2_CAP_VIDEO_CAPTURE
                                                                                  : V4L2_CAP_VIDEO_CAPTURE_MPLANE) |
                                                V4L2_CAP_STREAMING
                                          : V4L2_CAP_VIDEO_OUTPUT;
        cap->capabilities = cap->device_caps | V4L2_CAP_DEVICE_CAPS;
        return 0;
    }
    case VIDIOC_ENUM_FMT: {
        auto* desc = static_cast<v4l2_fmtdesc*>(arg);
        if (desc->type != type || desc->index >= d.spec.fourccs.size()) return refuse(EINVAL);
        desc->pixelformat = d.spec.fourccs[desc->index];
        desc->flags = 0;
        copyText(desc->description, sizeof desc->description,
                 "Bayer " + bayerFormatForV4l2(desc->pixelformat)->toString());
        return 0;
    }
    case VIDIOC_ENUM_FRAMESIZES: {
        auto* size = static_cast<v4l2_frmsizeenum*>(arg);
        const auto& formats = d.spec.fourccs;
        if (std::find(formats.begin(), formats.end(), size->pixel_format) == formats.end() ||
            size->index >= d.spec.sizes.size())
            return refuse(EINVAL);
        size->type = V4L2_FRMSIZE_TYPE_DISCRETE;
        size->discrete = {d.spec.sizes[size->index].first, d.spec.sizes[size->index].second};
        return 0;
    }
    case VIDIOC_ENUM_FRAMEINTERVALS: {
        auto* ival = static_cast<v4l2_frmivalenum*>(arg);
        if (ival->index >= d.spec.rates.size()) return refuse(EINVAL);
        ival->type = V4L2_FRMIVAL_TYPE_DISCRETE;
        ival->discrete = {1000, static_cast<uint32_t>(std::lround(d.spec.rates[ival->index] * 1000))};
        return 0;
    }
    case VIDIOC_G_FMT:
    case VIDIOC_S_FMT:
    case VIDIOC_TRY_FMT: {
        auto* fmt = static_cast<v4l2_format*>(arg);
        if (fmt->type != type) return refuse(EINVAL);
        if (request == VIDIOC_S_FMT && !d.buffers.empty()) return refuse(EBUSY);
        Negotiated reply{d.fourcc, d.width, d.height, d.stride, d.sizeimage};
        if (request != VIDIOC_G_FMT) {
            const bool mp = d.spec.multiPlanar;
            reply = negotiate(d, mp ? fmt->fmt.pix_mp.pixelformat : fmt->fmt.pix.pixelformat,
                              mp ? fmt->fmt.pix_mp.width : fmt->fmt.pix.width,
                              mp ? fmt->fmt.pix_mp.height : fmt->fmt.pix.height);
            if (request == VIDIOC_S_FMT) setFormat(d, reply.fourcc, reply.width, reply.height);
        }
        if (d.spec.multiPlanar) {
            auto& mp = fmt->fmt.pix_mp;
            mp.pixelformat = reply.fourcc;
            mp.width = reply.width;
            mp.height = reply.height;
            mp.field = V4L2_FIELD_NONE;
            mp.num_planes = 1;
            mp.plane_fmt[0].bytesperline = static_cast<uint32_t>(reply.stride);
            mp.plane_fmt[0].sizeimage = static_cast<uint32_t>(reply.sizeimage);
        } else {
            auto& pix = fmt->fmt.pix;
            pix.pixelformat = reply.fourcc;
            pix.width = reply.width;
            pix.height = reply.height;
            pix.field = V4L2_FIELD_NONE;
            pix.bytesperline = static_cast<uint32_t>(reply.stride);
            pix.sizeimage = static_cast<uint32_t>(reply.sizeimage);
        }
        return 0;
    }
    case VIDIOC_G_PARM:
    case VIDIOC_S_PARM: {
        auto* parm = static_cast<v4l2_streamparm*>(arg);
        if (parm->type != type) return refuse(EINVAL);
        if (request == VIDIOC_S_PARM) {
            if (!d.spec.timePerFrame) return refuse(ENOTTY);
            const auto& tpf = parm->parm.capture.timeperframe;
            if (tpf.numerator > 0 && tpf.denominator > 0) {
                const double wanted = static_cast<double>(tpf.denominator) / tpf.numerator;
                double best = d.spec.rates.front();
                for (double rate : d.spec.rates)
                    if (std::abs(rate - wanted) < std::abs(best - wanted)) best = rate;
                d.fps = best;
            }
        }
        std::memset(&parm->parm, 0, sizeof parm->parm);
        parm->parm.capture.capability = d.spec.timePerFrame ? V4L2_CAP_TIMEPERFRAME : 0;
        parm->parm.capture.timeperframe = {1000, static_cast<uint32_t>(std::lround(d.fps * 1000))};
        return 0;
    }
    case VIDIOC_QUERYCTRL: {
        auto* query = static_cast<v4l2_queryctrl*>(arg);
        const Control* control = controlOf(d.spec, query->id);
        if (!control) return refuse(EINVAL);
        *query = {};
        query->id = control->id;
        query->type = V4L2_CTRL_TYPE_INTEGER;
        copyText(query->name, sizeof query->name, control->name);
        query->minimum = control->min, query->maximum = control->max, query->step = 1;
        query->default_value = control->initial;
        query->flags = control->readOnly ? V4L2_CTRL_FLAG_READ_ONLY : 0;
        return 0;
    }
    case VIDIOC_G_CTRL:
    case VIDIOC_S_CTRL: {
        auto* control = static_cast<v4l2_control*>(arg);
        const Control* known = controlOf(d.spec, control->id);
        if (!known) return refuse(EINVAL);
        if (control->id == V4L2_CID_HBLANK) {
            if (request == VIDIOC_S_CTRL) return refuse(EACCES);  // read-only
            control->value = kImx219LineLength - static_cast<int32_t>(d.width);
            return 0;
        }
        int32_t* value = control->id == exposureId(d.spec) ? &d.exposure : &d.gain;
        if (request == VIDIOC_S_CTRL) {
            *value = std::clamp(control->value, known->min, known->max);
            d.controlQueue.emplace_back(d.nextFrame + d.spec.controlDelay, d.exposure, d.gain);
        }
        control->value = *value;
        return 0;
    }
    case VIDIOC_G_EXT_CTRLS: {
        // Only PIXEL_RATE, the one 64-bit control the capture code reads.
        auto* list = static_cast<v4l2_ext_controls*>(arg);
        if (list->count != 1 || list->controls == nullptr) return refuse(EINVAL);
        if (!d.spec.controls || !d.spec.imx219Controls || list->controls[0].id != V4L2_CID_PIXEL_RATE) {
            list->error_idx = 0;
            return refuse(EINVAL);
        }
        list->controls[0].value64 = kImx219PixelRate;
        return 0;
    }
    case VIDIOC_REQBUFS: {
        auto* req = static_cast<v4l2_requestbuffers*>(arg);
        if (req->type != type || req->memory != V4L2_MEMORY_MMAP) return refuse(EINVAL);
        if (d.streaming) return refuse(EBUSY);
        for (const auto& buffer : d.buffers)
            if (buffer.mappings > 0) return refuse(EBUSY);
        d.buffers.clear();
        d.queued.clear();
        d.done.clear();
        if (req->count == 0) return 0;
        req->count = std::clamp<uint32_t>(req->count, 2, 8);
        const std::size_t page = 4096;
        d.bufferSpan = (d.sizeimage + page - 1) / page * page;
        d.buffers.resize(req->count);
        for (auto& buffer : d.buffers) buffer.memory.assign(d.sizeimage, 0);
        return 0;
    }
    case VIDIOC_QUERYBUF:
    case VIDIOC_QBUF:
    case VIDIOC_DQBUF: {
        auto* buf = static_cast<v4l2_buffer*>(arg);
        if (buf->type != type || buf->memory != V4L2_MEMORY_MMAP) return refuse(EINVAL);
        const bool mp = d.spec.multiPlanar;
        if (mp && (buf->m.planes == nullptr || buf->length < 1)) return refuse(EINVAL);
        if (request == VIDIOC_DQBUF) {
            if (!d.streaming) return refuse(EINVAL);
            advance(d, monotonicNs());
            if (d.failed) return refuse(d.failErrno);
            if (d.done.empty()) return refuse(EAGAIN);  // descriptors here are non-blocking
            buf->index = static_cast<uint32_t>(d.done.front());
            d.done.erase(d.done.begin());
        }
        if (buf->index >= d.buffers.size()) return refuse(EINVAL);
        Buffer& buffer = d.buffers[buf->index];
        if (request == VIDIOC_QBUF) {
            if (buffer.state != Buffer::State::User) return refuse(EINVAL);
            buffer.state = Buffer::State::Queued;
            d.queued.push_back(buf->index);
        } else if (request == VIDIOC_DQBUF) {
            buffer.state = Buffer::State::User;
        }
        const uint32_t index = buf->index;
        v4l2_plane* planes = mp ? buf->m.planes : nullptr;
        const uint32_t length = buf->length;
        std::memset(buf, 0, sizeof *buf);
        buf->index = index;
        buf->type = type;
        buf->memory = V4L2_MEMORY_MMAP;
        buf->field = V4L2_FIELD_NONE;
        buf->flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | (buffer.mappings ? V4L2_BUF_FLAG_MAPPED : 0) |
                     (buffer.state == Buffer::State::Queued ? V4L2_BUF_FLAG_QUEUED : 0) |
                     (buffer.state == Buffer::State::Done ? V4L2_BUF_FLAG_DONE : 0);
        buf->sequence = buffer.sequence;
        buf->timestamp.tv_sec = buffer.timestampNs / 1000000000LL;
        buf->timestamp.tv_usec = (buffer.timestampNs % 1000000000LL) / 1000;
        const uint32_t offset = static_cast<uint32_t>(index * d.bufferSpan);
        if (mp) {
            buf->m.planes = planes;
            buf->length = length;
            std::memset(planes, 0, sizeof *planes);
            planes[0].length = static_cast<uint32_t>(d.sizeimage);
            planes[0].m.mem_offset = offset;
            planes[0].bytesused = request == VIDIOC_DQBUF ? buffer.bytesused : 0;
        } else {
            buf->length = static_cast<uint32_t>(d.sizeimage);
            buf->m.offset = offset;
            buf->bytesused = request == VIDIOC_DQBUF ? buffer.bytesused : 0;
        }
        return 0;
    }
    case VIDIOC_STREAMON:
    case VIDIOC_STREAMOFF: {
        if (*static_cast<int*>(arg) != static_cast<int>(type)) return refuse(EINVAL);
        if (request == VIDIOC_STREAMON) {
            if (d.buffers.empty()) return refuse(EINVAL);
            if (!d.spec.mediaDevice.empty()) {
                if (const int error = validateMediaPipeline(d)) return refuse(error);
            } else if (!d.spec.controlSubdevice.empty()) {  // media link validation: the sensor's pad must match
                const EmulatedSensor::Mode mode = sensorModes(d.spec)[d.sensorMode];
                const uint32_t padCode = mediaBusCodeFor(*bayerFormatForV4l2(d.spec.fourccs.front()));
                if (mode.width != d.width || mode.height != d.height ||
                    mediaBusCodeFor(*bayerFormatForV4l2(d.fourcc)) != padCode)
                    return refuse(EPIPE);
            }
            if (!d.streaming) streamOn(d, monotonicNs());
        } else {
            d.streaming = false;
            d.waitingForTrigger = false;
            d.queued.clear();
            d.done.clear();
            for (auto& buffer : d.buffers) buffer.state = Buffer::State::User;
        }
        return 0;
    }
    default:
        return refuse(ENOTTY);
    }
}

void* EmulatedV4l2::mmap(std::size_t length, int prot, int flags, int fd, off_t offset) {
    std::lock_guard lock(mutex_);
    Device* device = byFd(fd);
    if (!device || device->failed || device->bufferSpan == 0 || !(flags & MAP_SHARED)) {
        errno = device && device->failed ? ENODEV : EINVAL;
        return MAP_FAILED;
    }
    const std::size_t index = static_cast<std::size_t>(offset) / device->bufferSpan;
    if (static_cast<std::size_t>(offset) % device->bufferSpan || index >= device->buffers.size() ||
        length > device->buffers[index].memory.size()) {
        errno = EINVAL;
        return MAP_FAILED;
    }
    ++device->buffers[index].mappings;
    return device->buffers[index].memory.data();
}

int EmulatedV4l2::munmap(void* address, std::size_t length) {
    std::lock_guard lock(mutex_);
    for (auto& [path, device] : devices_)
        for (auto& buffer : device->buffers)
            if (buffer.memory.data() == address && buffer.mappings > 0) {
                --buffer.mappings;
                return 0;
            }
    return 0;  // buffers of a closed descriptor are already gone, as the kernel's would be unmapped
}

int EmulatedV4l2::poll(pollfd* fds, nfds_t count, int timeoutMs) {
    const int64_t deadline = monotonicNs() + static_cast<int64_t>(timeoutMs) * 1000000;
    for (;;) {
        int ready = 0;
        int64_t wakeNs = deadline;
        {
            std::lock_guard lock(mutex_);
            const int64_t now = monotonicNs();
            for (nfds_t i = 0; i < count; ++i) {
                fds[i].revents = 0;
                Device* device = byFd(fds[i].fd);
                if (!device) {
                    fds[i].revents = POLLNVAL;
                } else {
                    advance(*device, now);
                    if (device->failed) fds[i].revents = POLLERR;
                    else if (!device->done.empty()) fds[i].revents = static_cast<short>(fds[i].events & (POLLIN | POLLRDNORM));
                    else if (device->streaming) wakeNs = std::min(wakeNs, dueNs(*device, device->nextFrame));
                }
                if (fds[i].revents) ++ready;
            }
        }
        const int64_t now = monotonicNs();
        if (ready > 0 || now >= deadline) return ready;
        std::this_thread::sleep_for(std::chrono::nanoseconds(std::max<int64_t>(wakeNs - now, 100000)));
    }
}

std::vector<std::string> EmulatedV4l2::listNodes() {
    std::lock_guard lock(mutex_);
    std::vector<std::string> nodes;
    for (auto& [path, device] : devices_) {
        refreshPresence(*device);
        if (device->present) nodes.push_back(path);
    }
    return nodes;
}

cv::Mat realBayerScene() {
    const cv::Mat raw = cv::imread(std::string(STEREOISP_DATA_DIR) + "/raw/bayer_small.png", cv::IMREAD_UNCHANGED);
    if (raw.empty() || raw.type() != CV_16UC1) return {};
    cv::Mat scene;
    raw.convertTo(scene, CV_16UC1, 64.0);  // 10-bit values to 16-bit scale (saturating)
    return scene;
}

cv::Mat synthesisedBayerScene(unsigned width, unsigned height) {
    cv::Mat rgb(static_cast<int>(height), static_cast<int>(width), CV_32FC3);
    for (int y = 0; y < rgb.rows; ++y)
        for (int x = 0; x < rgb.cols; ++x) {
            const int bar = x * 8 / rgb.cols;
            const float ramp = static_cast<float>(y) / static_cast<float>(rgb.rows - 1);
            rgb.at<cv::Vec3f>(y, x) = {(bar & 1) ? ramp : 0.1f, (bar & 2) ? ramp : 0.2f, (bar & 4) ? ramp : 0.05f};
        }
    const cv::Mat mosaic = mosaicFromRgb(rgb, BayerFormat(BayerFormat::Order::RGGB, 16));
    cv::Mat scene;
    mosaic.convertTo(scene, CV_16UC1, 65535.0);
    return scene;
}

}  // namespace stereoisp::testing

namespace stereoisp::testing {

cv::Mat defaultScene() {
    cv::Mat real = realBayerScene();
    return real.empty() ? synthesisedBayerScene(344, 256) : real;
}

}  // namespace stereoisp::testing

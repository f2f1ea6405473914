#include "capture/v4l2_camera.h"

#include <cerrno>
#include <cstring>
#include <ctime>

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "isp/mosaic.h"

namespace stereoisp {
namespace {

int xioctl(int fd, unsigned long request, void* arg) {
    int result;
    do result = ::ioctl(fd, request, arg);
    while (result == -1 && errno == EINTR);
    return result;
}

std::string errnoText() { return std::strerror(errno); }

int64_t timevalNs(const timeval& tv) { return static_cast<int64_t>(tv.tv_sec) * 1000000000LL + tv.tv_usec * 1000LL; }

int64_t clockNs(clockid_t clock) {
    timespec ts;
    clock_gettime(clock, &ts);
    return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

}  // namespace

uint32_t v4l2FourccFor(const BayerFormat& format) {
    using O = BayerFormat::Order;
    const bool packed = format.packing() == BayerFormat::Packing::CSI2;
    const auto pick = [&](uint32_t rggb, uint32_t grbg, uint32_t gbrg, uint32_t bggr) {
        switch (format.order()) {
        case O::RGGB: return rggb;
        case O::GRBG: return grbg;
        case O::GBRG: return gbrg;
        case O::BGGR: return bggr;
        }
        return 0u;
    };
    switch (format.bitDepth()) {
    case 8: return packed ? 0u : pick(V4L2_PIX_FMT_SRGGB8, V4L2_PIX_FMT_SGRBG8, V4L2_PIX_FMT_SGBRG8, V4L2_PIX_FMT_SBGGR8);
    case 10:
        return packed ? pick(V4L2_PIX_FMT_SRGGB10P, V4L2_PIX_FMT_SGRBG10P, V4L2_PIX_FMT_SGBRG10P, V4L2_PIX_FMT_SBGGR10P)
                      : pick(V4L2_PIX_FMT_SRGGB10, V4L2_PIX_FMT_SGRBG10, V4L2_PIX_FMT_SGBRG10, V4L2_PIX_FMT_SBGGR10);
    case 12:
        return packed ? pick(V4L2_PIX_FMT_SRGGB12P, V4L2_PIX_FMT_SGRBG12P, V4L2_PIX_FMT_SGBRG12P, V4L2_PIX_FMT_SBGGR12P)
                      : pick(V4L2_PIX_FMT_SRGGB12, V4L2_PIX_FMT_SGRBG12, V4L2_PIX_FMT_SGBRG12, V4L2_PIX_FMT_SBGGR12);
    case 16: return packed ? 0u : pick(V4L2_PIX_FMT_SRGGB16, V4L2_PIX_FMT_SGRBG16, V4L2_PIX_FMT_SGBRG16, V4L2_PIX_FMT_SBGGR16);
    default: return 0;
    }
}

V4l2Camera::V4l2Camera(const CameraConfig& config) : config_(config) {
    const std::string& dev = config.device;
    struct stat st {};
    if (::stat(dev.c_str(), &st) != 0) throw CaptureError(dev + ": no such device (" + errnoText() + ")");
    if (!S_ISCHR(st.st_mode)) throw CaptureError(dev + ": not a character device");
    fd_ = ::open(dev.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) throw CaptureError(dev + ": cannot open (" + errnoText() + ")");
    try {
        v4l2_capability cap {};
        if (xioctl(fd_, VIDIOC_QUERYCAP, &cap) < 0) throw CaptureError(dev + ": not a V4L2 device (" + errnoText() + ")");
        const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
        if (!(caps & V4L2_CAP_VIDEO_CAPTURE)) throw CaptureError(dev + ": not a single-planar video capture device");
        if (!(caps & V4L2_CAP_STREAMING)) throw CaptureError(dev + ": does not support streaming I/O");

        const uint32_t fourcc = v4l2FourccFor(config.format);
        if (!fourcc) throw CaptureError(dev + ": V4L2 has no pixel format for " + config.format.toString());
        v4l2_format fmt {};
        fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        fmt.fmt.pix.width = config.width;
        fmt.fmt.pix.height = config.height;
        fmt.fmt.pix.pixelformat = fourcc;
        fmt.fmt.pix.field = V4L2_FIELD_NONE;
        if (xioctl(fd_, VIDIOC_S_FMT, &fmt) < 0) throw CaptureError(dev + ": VIDIOC_S_FMT failed (" + errnoText() + ")");
        if (fmt.fmt.pix.pixelformat != fourcc || fmt.fmt.pix.width != config.width || fmt.fmt.pix.height != config.height)
            throw CaptureError(dev + ": driver refused " + std::to_string(config.width) + "x" + std::to_string(config.height) +
                               " " + config.format.toString() + ", offered " + std::to_string(fmt.fmt.pix.width) + "x" +
                               std::to_string(fmt.fmt.pix.height));
        stride_ = fmt.fmt.pix.bytesperline;

        v4l2_requestbuffers request {};
        request.count = config.buffers;
        request.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        request.memory = V4L2_MEMORY_MMAP;
        if (xioctl(fd_, VIDIOC_REQBUFS, &request) < 0 || request.count < 2)
            throw CaptureError(dev + ": cannot allocate capture buffers (" + errnoText() + ")");
        for (uint32_t i = 0; i < request.count; ++i) {
            v4l2_buffer buf {};
            buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
            buf.memory = V4L2_MEMORY_MMAP;
            buf.index = i;
            if (xioctl(fd_, VIDIOC_QUERYBUF, &buf) < 0) throw CaptureError(dev + ": VIDIOC_QUERYBUF failed (" + errnoText() + ")");
            void* start = ::mmap(nullptr, buf.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, buf.m.offset);
            if (start == MAP_FAILED) throw CaptureError(dev + ": mmap failed (" + errnoText() + ")");
            mappings_.push_back({start, buf.length});
            if (xioctl(fd_, VIDIOC_QBUF, &buf) < 0) throw CaptureError(dev + ": VIDIOC_QBUF failed (" + errnoText() + ")");
        }
        v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        if (xioctl(fd_, VIDIOC_STREAMON, &type) < 0) throw CaptureError(dev + ": VIDIOC_STREAMON failed (" + errnoText() + ")");
        streaming_ = true;
    } catch (...) {
        for (const auto& mapping : mappings_) ::munmap(mapping.start, mapping.length);
        ::close(fd_);
        throw;
    }
}

V4l2Camera::~V4l2Camera() {
    if (streaming_) {
        v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        xioctl(fd_, VIDIOC_STREAMOFF, &type);
    }
    for (const auto& mapping : mappings_) ::munmap(mapping.start, mapping.length);
    if (fd_ >= 0) ::close(fd_);
}

std::optional<RawFrame> V4l2Camera::dequeue(int timeoutMs) {
    pollfd pfd {fd_, POLLIN, 0};
    const int ready = ::poll(&pfd, 1, timeoutMs);
    if (ready < 0 && errno != EINTR) throw CaptureError(config_.device + ": poll failed (" + errnoText() + ")");
    if (ready <= 0) return std::nullopt;
    v4l2_buffer buf {};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    if (xioctl(fd_, VIDIOC_DQBUF, &buf) < 0) {
        if (errno == EAGAIN) return std::nullopt;
        throw CaptureError(config_.device + ": VIDIOC_DQBUF failed (" + errnoText() + ")");
    }
    RawFrame frame;
    const bool monotonic = (buf.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
    frame.captured.monotonicNs = monotonic ? timevalNs(buf.timestamp) : clockNs(CLOCK_MONOTONIC);
    frame.captured.wallNs = clockNs(CLOCK_REALTIME) - (clockNs(CLOCK_MONOTONIC) - frame.captured.monotonicNs);
    std::string failure;
    try {
        frame.samples = unpackSamples(static_cast<const uint8_t*>(mappings_[buf.index].start), buf.bytesused,
                                      config_.width, config_.height, config_.format, stride_);
    } catch (const std::exception& e) {
        failure = config_.device + ": " + e.what();
    }
    if (xioctl(fd_, VIDIOC_QBUF, &buf) < 0) throw CaptureError(config_.device + ": VIDIOC_QBUF failed (" + errnoText() + ")");
    if (!failure.empty()) throw CaptureError(failure);
    return frame;
}

V4l2PairSource::V4l2PairSource(const V4l2PairConfig& config) : config_(config) {
    if (config.primary.width != config.secondary.width || config.primary.height != config.secondary.height ||
        config.primary.format != config.secondary.format)
        throw CaptureError("primary and secondary sensors must share size and Bayer format");
    primary_ = std::make_unique<V4l2Camera>(config.primary);
    secondary_ = std::make_unique<V4l2Camera>(config.secondary);
    sensor_.width = config.primary.width;
    sensor_.height = config.primary.height;
    sensor_.format = config.primary.format;
    sensor_.blackLevel = config.blackLevel;
    sensor_.whiteLevel = config.whiteLevel;
    sensor_.noise = config.noise;
}

std::optional<RawPair> V4l2PairSource::next() {
    std::optional<RawFrame> left, right;
    try {
        while (!stopped_) {
            if (!left) left = primary_->dequeue(100);
            if (!right) right = secondary_->dequeue(100);
            if (!left || !right) continue;
            const int64_t skew = right->captured.monotonicNs - left->captured.monotonicNs;
            if (skew > config_.maxSkewNs) left.reset();        // primary frame too old: take the next
            else if (-skew > config_.maxSkewNs) right.reset();  // secondary frame too old
            else break;
        }
    } catch (const CaptureError& e) {
        error_ = e.what();
        return std::nullopt;
    }
    if (stopped_) return std::nullopt;
    RawPair pair;
    pair.sequence = sequence_++;
    pair.primary = std::move(*left);
    pair.secondary = std::move(*right);
    pair.acquiredNs = std::max(pair.primary.captured.monotonicNs, pair.secondary.captured.monotonicNs);
    return pair;
}

void V4l2PairSource::stop() { stopped_ = true; }

std::string V4l2PairSource::describe() const {
    return "v4l2:" + config_.primary.device + "," + config_.secondary.device;
}

}  // namespace stereoisp

#pragma once
// One V4L2 raw Bayer sensor streamed through memory-mapped buffers.
//
// Ownership: the camera owns its file descriptor and its mmap'ed buffers (RAII, released in
// the destructor). Thread rules: all methods on one thread, except that the descriptor may be
// polled by the same thread only.

#include <atomic>
#include <cstdint>
#include <stdexcept>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "isp/bayer_format.h"
#include "isp/raw_pair.h"

namespace stereoisp {

class CaptureError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

struct CameraConfig {
    std::string device;  // e.g. /dev/video0
    unsigned width = 0;
    unsigned height = 0;
    BayerFormat format{BayerFormat::Order::RGGB, 10, BayerFormat::Packing::None};
    unsigned buffers = 4;
};

// V4L2 fourcc for a Bayer format, 0 when V4L2 has none.
uint32_t v4l2FourccFor(const BayerFormat& format);

class V4l2Camera {
public:
    // Opens, configures and starts streaming; throws CaptureError naming the device and the
    // failing step (missing device, not a capture device, format refused, ...).
    explicit V4l2Camera(const CameraConfig& config);
    ~V4l2Camera();
    V4l2Camera(const V4l2Camera&) = delete;
    V4l2Camera& operator=(const V4l2Camera&) = delete;

    // Waits up to timeoutMs for a frame; nullopt on timeout. The frame's samples are copied
    // out and the buffer requeued before returning.
    std::optional<RawFrame> dequeue(int timeoutMs);
    int fd() const { return fd_; }
    const CameraConfig& config() const { return config_; }

private:
    struct Mapping {
        void* start = nullptr;
        std::size_t length = 0;
    };
    CameraConfig config_;
    int fd_ = -1;
    std::size_t stride_ = 0;
    std::vector<Mapping> mappings_;
    bool streaming_ = false;
};

struct V4l2PairConfig {
    CameraConfig primary;
    CameraConfig secondary;
    int64_t maxSkewNs = 5000000;  // frames further apart are not a pair
    unsigned blackLevel = 64;
    unsigned whiteLevel = 1023;
    NoiseParams noise;
};

// Two V4L2 sensors paired by capture timestamp: the older frame of a pair whose skew exceeds
// maxSkewNs is dropped and the next one taken, so pairs stay synchronised.
class V4l2PairSource final : public PairSource {
public:
    explicit V4l2PairSource(const V4l2PairConfig& config);
    const SensorInfo& sensor() const override { return sensor_; }
    std::optional<RawPair> next() override;
    void stop() override;
    bool isLive() const override { return true; }
    std::string error() const override { return error_; }
    std::string describe() const override;

private:
    V4l2PairConfig config_;
    SensorInfo sensor_;
    std::unique_ptr<V4l2Camera> primary_, secondary_;
    uint64_t sequence_ = 0;
    std::atomic<bool> stopped_{false};
    std::string error_;
};

}  // namespace stereoisp

#pragma once
// An in-process V4L2 device for tests: these machines have no /dev/video nodes and cannot load
// kernel modules (vivid, v4l2loopback), so the capture code runs against this emulation through
// the VideoDevices seam. It follows the kernel's documented behaviour (V4L2 API, "Streaming I/O
// (Memory Mapping)", VIDIOC_* pages) for what the capture code uses:
//   - QUERYCAP with device_caps, single- or multi-planar capture;
//   - ENUM_FMT / ENUM_FRAMESIZES / ENUM_FRAMEINTERVALS, EINVAL past the last index;
//   - S_FMT / TRY_FMT adjust: an unsupported pixel format becomes the first supported one, a
//     size the nearest supported one, bytesperline is padded to the driver's alignment;
//     EINVAL for a buffer type the device does not have, EBUSY once buffers exist;
//   - S_PARM picks the nearest supported frame interval, QUERYCTRL / S_CTRL clamp integer
//     controls to their range and step;
//   - REQBUFS (EBUSY while streaming or mapped), QUERYBUF, mmap by offset, QBUF / DQBUF with
//     buffer ownership checked (EINVAL for a buffer already queued), EAGAIN on an empty done
//     queue of a non-blocking descriptor, STREAMON / STREAMOFF returning every buffer;
//   - frames on a clock at the configured rate, monotonic timestamps with jitter, sequence
//     numbers that skip frames the sensor lost or that found no queued buffer;
//   - ENODEV / EIO mid-stream: every later ioctl fails, poll reports POLLERR, the node is gone
//     (ENOENT) for a while and then comes back fresh.
// Frame content: a 16-bit scene (e.g. ../shared/data/raw/bayer_small.png) cropped or tiled to
// the negotiated size, scaled to the format's bit depth and packed in its layout.
//
// Thread-safe: one mutex guards every device; poll sleeps without holding it.

#include <chrono>
#include <deque>
#include <tuple>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "capture/video_device.h"
#include "isp/bayer_format.h"

namespace stereoisp::testing {

cv::Mat defaultScene();

struct EmulatedSensor {
    std::string path = "/dev/video0";
    std::string card = "emulated raw sensor";
    bool multiPlanar = false;
    bool capture = true;                      // false: a node that is not a capture device
    std::vector<uint32_t> fourccs;            // supported pixel formats, the first is the default
    std::vector<std::pair<unsigned, unsigned>> sizes{{344, 256}};
    unsigned strideAlign = 1;                 // bytesperline rounded up to a multiple of this
    std::vector<double> rates{100};           // selectable frame rates; the first is the default
    bool timePerFrame = true;                 // V4L2_CAP_TIMEPERFRAME
    bool controls = true;                     // EXPOSURE_ABSOLUTE and ANALOGUE_GAIN (linear, unity 16)
    // Instead, the controls an IMX219's driver registers (and a Raspberry Pi's unicam node
    // exposes): EXPOSURE in lines 4-1759 (default 1600), ANALOGUE_GAIN codes 0-232 meaning
    // 256 / (256 - code) (default 0), PIXEL_RATE 182.4 MHz (64-bit) and HBLANK (read-only) that
    // make a line 3448 pixels, 18.9 us.
    bool imx219Controls = false;
    // Controls on a sensor sub-device node instead of the video node, as on media-controller
    // boards (Raspberry Pi 5, RK3588): the video node then has none.
    std::string controlSubdevice;             // e.g. /dev/v4l-subdev0; empty: on the video node
    std::string subdeviceName = "imx219 10-0010";
    // The sub-device's modes (pad formats), each read from a crop of the active pixel array (in
    // its coordinates) and binned or scaled to its size, as a sensor driver has them. Empty: one
    // mode per entry of `sizes`, each reading the whole array. The pad starts in the first mode,
    // S_FMT picks the nearest, and the video node then streams only in its pad's size and Bayer
    // order and depth: otherwise STREAMON fails link validation (EPIPE), as on a media-controller
    // board. The active array lies at (8, 8) of the native one (an IMX219's left and top
    // borders); empty activeArray: the largest mode's size.
    struct Mode {
        unsigned width = 0, height = 0;
        cv::Rect crop;
    };
    std::vector<Mode> sensorModes;
    cv::Size activeArray;
    bool reportsCrop = true;                  // G_SELECTION answered (CROP, CROP_DEFAULT, ...)
    // A media-controller board's graph (with controlSubdevice), read through the media node
    // `mediaDevice` (MEDIA_IOC_G_TOPOLOGY, SETUP_LINK; sensors naming one node share its graph):
    // the sensor's entity (CAM_SENSOR, source pad 0), a CSI-2 receiver's (VID_IF_BRIDGE, its
    // sub-device `receiverSubdevice`: sink pad 0, source pad 1 following the sink, as receivers'
    // do) and the video node's (IO_V4L, sink pad 0), linked sensor -> receiver -> video node (or
    // sensor -> video node without a receiver). Device numbers: 81:N for V4L2 nodes, 238:N for
    // media nodes. The data links start disabled unless linksEnabled; streaming then needs them
    // enabled (else ENOLINK) and every pad on the way in the sensor's mode (else EPIPE). A receiver
    // with a fixedCode keeps that media-bus code whatever it is asked (a stage that converts).
    std::string mediaDevice;                  // e.g. /dev/media0; empty: no graph
    std::string receiverSubdevice;            // e.g. /dev/v4l-subdev1
    std::string receiverName = "csi2-receiver";
    bool linksEnabled = false;
    uint32_t receiverFixedCode = 0;
    bool receiverSourceReadOnly = false;      // S_FMT on its source pad: EINVAL (drivers with routing)
    // Frame clocks: free-running sensors tick on a clock shared by the emulation, offset by
    // phaseNs, so the skew between two of them is exactly the phase difference. Triggered
    // sensors tick together once all triggered ones stream, sequence numbers counting
    // triggers; phaseNs is then the delay of their timestamps.
    bool triggered = false;
    int64_t phaseNs = 0;
    int64_t jitterNs = 0;                     // timestamps jitter uniformly within +-jitterNs
    std::set<uint64_t> lostFrames;            // sequence numbers the sensor loses
    std::optional<uint64_t> failAtFrame;      // fails when this frame is due (once)
    int failErrno = ENODEV;                   // ENODEV or EIO
    std::chrono::milliseconds goneFor{0};     // after failing: absent this long, then back
    uint32_t seed = 1;
    cv::Mat scene = defaultScene();           // CV_16UC1 at full 16-bit scale, even size
    // Frame content that follows the exposure controls, as a sensor's does: the scene above the
    // black level is scaled by light x (exposure time x gain) / (that at the defaults), clipped at
    // the format's white level, from `controlDelay` frames after a control is set (sensors
    // apply new settings at a later frame). Off: the content ignores the controls.
    bool respondsToExposure = false;
    unsigned controlDelay = 2;
    unsigned blackLevel = 0;                  // in the format's bit depth
    double light = 1;
};

class EmulatedV4l2 final : public VideoDevices {
public:
    EmulatedV4l2();
    ~EmulatedV4l2() override;
    void add(EmulatedSensor sensor);

    // Test controls.
    void fail(const std::string& path, int error, std::chrono::milliseconds goneFor);
    void freeze(const std::string& path, bool frozen);  // open and streaming, but no frames
    void setLight(const std::string& path, double light);  // for sensors that respond to exposure
    // The exposure and gain the last delivered frame was taken with (control values).
    std::pair<int32_t, int32_t> frameControls(const std::string& path) const;
    // The samples a frame carries at the negotiated size and bit depth.
    std::vector<uint16_t> expectedSamples(const std::string& path) const;
    uint64_t framesDelivered(const std::string& path) const;
    int openCount(const std::string& path) const;

    // VideoDevices
    int stat(const std::string& path, struct stat* info) override;
    int open(const std::string& path, int flags) override;
    int close(int fd) override;
    int ioctl(int fd, unsigned long request, void* arg) override;
    void* mmap(std::size_t length, int prot, int flags, int fd, off_t offset) override;
    int munmap(void* address, std::size_t length) override;
    int poll(pollfd* fds, nfds_t count, int timeoutMs) override;
    std::vector<std::string> listNodes() override;
    std::vector<std::string> listSubdevices() override;
    std::vector<std::string> listMediaDevices() override;
    // The media graph's data links as the test sees them: (sensor -> receiver or video node,
    // receiver -> video node) enabled.
    std::pair<bool, bool> linksEnabled(const std::string& path) const;
    std::string entityName(const std::string& path) override;

private:
    struct Buffer {
        enum class State { User, Queued, Done } state = State::User;
        std::vector<uint8_t> memory;
        uint32_t bytesused = 0;
        uint32_t sequence = 0;
        int64_t timestampNs = 0;
        int mappings = 0;
    };
    struct Device {
        EmulatedSensor spec;
        bool present = true;
        std::chrono::steady_clock::time_point returnsAt;
        int fd = -1;
        int subdeviceFd = -1;
        bool nonBlocking = false;
        bool failed = false;
        int failErrno = 0;
        bool frozen = false;
        int opens = 0;
        // negotiated
        uint32_t fourcc = 0;
        unsigned width = 0, height = 0;
        std::size_t stride = 0, sizeimage = 0;
        double fps = 0;
        int32_t exposure = 100, gain = 16;
        std::size_t sensorMode = 0;  // the sub-device pad's mode (an index into sensorModes())
        // The media graph: device numbers (minors), the receiver's descriptor and sink format,
        // the two data links.
        unsigned videoMinor = 0, sensorMinor = 0, receiverMinor = 0;
        int receiverFd = -1;
        uint32_t receiverCode = 0;
        unsigned receiverWidth = 0, receiverHeight = 0;
        bool sensorLinkEnabled = false, receiverLinkEnabled = false;
        // Control values on their way to the frames: (first frame that has them, exposure, gain).
        std::deque<std::tuple<uint64_t, int32_t, int32_t>> controlQueue;
        int32_t frameExposure = 100, frameGain = 16;
        double renderedFactor = 1;   // the brightness factor `frame` was rendered with
        std::vector<uint8_t> frame;  // packed content, sizeimage bytes
        std::vector<Buffer> buffers;
        std::size_t bufferSpan = 0;  // bytes between buffers' mmap offsets
        std::vector<std::size_t> queued, done;
        bool streaming = false;
        int64_t clockStartNs = 0;
        bool waitingForTrigger = false;
        uint64_t nextFrame = 0;
        uint64_t delivered = 0;
        std::mt19937 rng;
    };

    struct Negotiated {
        uint32_t fourcc = 0;
        unsigned width = 0, height = 0;
        std::size_t stride = 0, sizeimage = 0;
    };
    Negotiated negotiate(const Device& device, uint32_t fourcc, unsigned width, unsigned height) const;
    std::vector<uint16_t> samplesOf(const Device& device, double factor = 1) const;
    double brightnessFactor(const Device& device) const;
    void resetNegotiation(Device& device);
    void setFormat(Device& device, uint32_t fourcc, unsigned width, unsigned height);
    void advance(Device& device, int64_t nowNs);
    int64_t dueNs(const Device& device, uint64_t frame) const;
    enum class Node { Video, Sensor, Receiver };
    Device* byFd(int fd, Node* node = nullptr);
    Device* bySubdevice(const std::string& path);
    Device* byReceiver(const std::string& path);
    Device* byPath(const std::string& path);
    const Device* byPath(const std::string& path) const;
    void refreshPresence(Device& device);
    int handle(Device& device, unsigned long request, void* arg);
    int handleSubdevice(Device& device, unsigned long request, void* arg);
    int handleReceiver(Device& device, unsigned long request, void* arg);
    int handleMedia(const std::string& mediaDevice, unsigned long request, void* arg);
    // STREAMON's check of the graph's links and pads; 0 or the errno.
    int validateMediaPipeline(const Device& device) const;
    static std::vector<EmulatedSensor::Mode> sensorModes(const EmulatedSensor& spec);
    static cv::Size activeArray(const EmulatedSensor& spec);

    void streamOn(Device& device, int64_t nowNs);

    mutable std::mutex mutex_;
    std::map<std::string, std::unique_ptr<Device>> devices_;
    const int64_t epochNs_;
    int64_t triggerStartNs_ = 0;  // 0: the trigger has not started
    int nextFd_ = 1000;
    unsigned nextMinor_ = 0;
    std::map<std::string, unsigned> mediaMinors_;  // media node -> its minor
    std::map<int, std::string> mediaFds_;          // open media node descriptors
};

// The real 10-bit Bayer crop of ../shared/data (GRBG-phased, 344x256), scaled to 16 bits.
cv::Mat realBayerScene();
// A Bayer mosaic (RGGB, 16-bit) of a synthetic colour test chart: bars and a ramp.
cv::Mat synthesisedBayerScene(unsigned width, unsigned height);

}  // namespace stereoisp::testing

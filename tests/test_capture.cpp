// The capture code streaming from the emulated V4L2 device (emulated_v4l2.h): every Bayer
// format single- and multi-planar, the driver's adjustments, frame rate and controls, buffer
// ownership, pairing by timestamp and by sequence, drops, stalls, device loss and return, the
// device listing, and a pipeline fed by two emulated cameras.
#include <atomic>
#include <cmath>
#include <thread>

#include <gtest/gtest.h>
#include <fcntl.h>
#include <linux/videodev2.h>
#include <opencv2/imgcodecs.hpp>

#include "capture/device_list.h"
#include "capture/media_pipeline.h"
#include "collecting_sink.h"
#include "capture/paired_source.h"
#include "capture/sensor_gain_law.h"
#include "capture/v4l2_camera.h"
#include "daemon/pipeline.h"
#include "daemon/sources.h"
#include "emulated_v4l2.h"
#include "isp/restorer.h"
#include "isp/stereo_matcher.h"

using namespace stereoisp;
using namespace stereoisp::testing;
using stereoisp::fixtures::CollectingSink;
using namespace std::chrono_literals;

namespace {

constexpr uint32_t kAllBayerFourccs[] = {
    V4L2_PIX_FMT_SRGGB8,   V4L2_PIX_FMT_SGRBG8,   V4L2_PIX_FMT_SGBRG8,   V4L2_PIX_FMT_SBGGR8,
    V4L2_PIX_FMT_SRGGB10,  V4L2_PIX_FMT_SGRBG10,  V4L2_PIX_FMT_SGBRG10,  V4L2_PIX_FMT_SBGGR10,
    V4L2_PIX_FMT_SRGGB12,  V4L2_PIX_FMT_SGRBG12,  V4L2_PIX_FMT_SGBRG12,  V4L2_PIX_FMT_SBGGR12,
    V4L2_PIX_FMT_SRGGB14,  V4L2_PIX_FMT_SRGGB16,  V4L2_PIX_FMT_SBGGR16,
    V4L2_PIX_FMT_SRGGB10P, V4L2_PIX_FMT_SGRBG10P, V4L2_PIX_FMT_SGBRG10P, V4L2_PIX_FMT_SBGGR10P,
    V4L2_PIX_FMT_SRGGB12P, V4L2_PIX_FMT_SGRBG12P, V4L2_PIX_FMT_SGBRG12P, V4L2_PIX_FMT_SBGGR12P,
};

EmulatedSensor sensor(const std::string& path, uint32_t fourcc = V4L2_PIX_FMT_SRGGB10, bool multiPlanar = false) {
    EmulatedSensor spec;
    spec.path = path;
    spec.fourccs = {fourcc};
    spec.sizes = {{320, 240}, {640, 480}};
    spec.multiPlanar = multiPlanar;
    spec.rates = {200, 100, 50, 30};
    return spec;
}

CameraRequest request(const std::string& format = "RGGB10", unsigned width = 320, unsigned height = 240) {
    CameraRequest r;
    r.width = width;
    r.height = height;
    r.format = *BayerFormat::fromString(format);
    r.fps = 0;
    r.buffers = 8;  // 160 ms of slack at 50 fps: a loaded CI machine must not lose frames here
    return r;
}

std::string errorOf(const std::function<void()>& what) {
    try {
        what();
    } catch (const std::exception& e) {
        return e.what();
    }
    return "";
}

RawFrame nextFrame(CameraStream& camera) {
    for (int i = 0; i < 100; ++i)
        if (auto frame = camera.next(100)) return std::move(*frame);
    ADD_FAILURE() << camera.name() << ": no frame within 10 s";
    return {};
}

SensorInfo sensorInfo(const CameraRequest& r) {
    SensorInfo info;
    info.width = r.width;
    info.height = r.height;
    info.format = r.format;
    info.blackLevel = 16;
    info.whiteLevel = (1u << r.format.bitDepth()) - 1;
    info.noise = {1e-4, 1e-6};
    return info;
}

std::unique_ptr<PairedCameraSource> pairedSource(std::shared_ptr<EmulatedV4l2> devices, const CameraRequest& r,
                                                 PairingOptions options) {
    std::array<CameraOpener, 2> openers;
    const char* paths[] = {"/dev/video0", "/dev/video1"};
    for (int i = 0; i < 2; ++i)
        openers[i] = [devices, path = std::string(paths[i]), r] { return std::make_unique<V4l2Camera>(devices, path, r); };
    return std::make_unique<PairedCameraSource>(sensorInfo(r), "v4l2:emulated", std::move(openers), options);
}

std::shared_ptr<EmulatedV4l2> twoSensors() {
    auto devices = std::make_shared<EmulatedV4l2>();
    devices->add(sensor("/dev/video0"));
    devices->add(sensor("/dev/video1"));
    return devices;
}

PairingOptions fastPairing() {
    PairingOptions options;
    options.reopenFirst = 50ms;
    options.reopenMax = 200ms;
    options.pollMs = 20;
    return options;
}

}  // namespace

TEST(EmulatedCapture, StreamsEveryBayerFormatSingleAndMultiPlanar) {
    for (bool multiPlanar : {false, true})
        for (uint32_t fourcc : kAllBayerFourccs) {
            auto devices = std::make_shared<EmulatedV4l2>();
            EmulatedSensor spec = sensor("/dev/video0", fourcc, multiPlanar);
            spec.strideAlign = 64;  // rows padded for DMA, as many receivers do
            devices->add(spec);
            const BayerFormat format = *bayerFormatForV4l2(fourcc);
            const std::string name = format.toString() + (multiPlanar ? " mplane" : "");
            V4l2Camera camera(devices, "/dev/video0", request(format.toString()));
            EXPECT_EQ(camera.multiPlanar(), multiPlanar) << name;
            EXPECT_EQ(camera.stride() % 64, 0u) << name;
            const std::vector<uint16_t> expected = devices->expectedSamples("/dev/video0");
            for (int i = 0; i < 3; ++i) {
                const RawFrame frame = nextFrame(camera);
                ASSERT_EQ(frame.samples.size(), 320u * 240u) << name;
                EXPECT_TRUE(frame.samples == expected) << name << ": samples differ from what the device sent";
            }
            // Real content, not a constant: the scene spans most of the format's range.
            const auto [lo, hi] = std::minmax_element(expected.begin(), expected.end());
            EXPECT_GT(*hi - *lo, (1 << format.bitDepth()) / 4) << name;
        }
}

TEST(EmulatedCapture, RealBayerCropIsTheContent) {
    const cv::Mat scene = realBayerScene();
    ASSERT_FALSE(scene.empty()) << "../shared/data/raw/bayer_small.png";
    auto devices = std::make_shared<EmulatedV4l2>();
    EmulatedSensor spec = sensor("/dev/video0", V4L2_PIX_FMT_SGRBG10P);
    spec.sizes = {{256, 344}};
    spec.scene = scene;
    devices->add(spec);
    V4l2Camera camera(devices, "/dev/video0", request("GRBG10P", 256, 344));
    const RawFrame frame = nextFrame(camera);
    const cv::Mat raw = cv::imread(std::string(STEREOISP_DATA_DIR) + "/raw/bayer_small.png", cv::IMREAD_UNCHANGED);
    int same = 0;
    for (int y = 0; y < raw.rows; ++y)
        for (int x = 0; x < raw.cols; ++x)
            same += frame.samples[static_cast<std::size_t>(y) * 256 + x] == std::min<int>(raw.at<uint16_t>(y, x), 1023);
    EXPECT_EQ(same, raw.rows * raw.cols) << "every sample of the 10-bit crop arrives unchanged through CSI-2 packing";
}

TEST(EmulatedCapture, DriverAdjustmentsAreRefusedWithWhatItOffers) {
    auto devices = std::make_shared<EmulatedV4l2>();
    devices->add(sensor("/dev/video0", V4L2_PIX_FMT_SRGGB10));
    EXPECT_NE(errorOf([&] { V4l2Camera(devices, "/dev/video0", request("RGGB10", 1280, 720)); })
                  .find("driver refused 1280x720 RGGB10, offered 640x480"),
              std::string::npos);
    EXPECT_NE(errorOf([&] { V4l2Camera(devices, "/dev/video0", request("BGGR12P")); })
                  .find("driver refused BGGR12P (pBCC), offered RGGB10 (RG10)"),
              std::string::npos);
    EmulatedSensor output = sensor("/dev/video1");
    output.capture = false;
    devices->add(output);
    EXPECT_NE(errorOf([&] { V4l2Camera(devices, "/dev/video1", request()); }).find("/dev/video1: not a video capture device"),
              std::string::npos);
    EXPECT_NE(errorOf([&] { V4l2Camera(devices, "/dev/video7", request()); }).find("/dev/video7: no such device"),
              std::string::npos);
}

TEST(EmulatedCapture, FrameRateAndControlsAreSetAndReportedAsTheDriverChose) {
    auto devices = std::make_shared<EmulatedV4l2>();
    devices->add(sensor("/dev/video0"));
    CameraRequest r = request();
    r.fps = 100;
    r.exposureUs = 2000;
    r.analogueGain = 300;  // above the control's range: the driver clamps to 255
    devices->add(sensor("/dev/video1"));
    V4l2Camera camera(devices, "/dev/video0", r);
    EXPECT_DOUBLE_EQ(camera.fps(), 100);
    EXPECT_DOUBLE_EQ(camera.controls().exposureUs, 2000);
    EXPECT_DOUBLE_EQ(camera.controls().analogueGain, 255);
    const RawFrame first = nextFrame(camera);
    const RawFrame second = nextFrame(camera);
    EXPECT_DOUBLE_EQ(first.controls.exposureUs, 2000);
    // Consecutive frames, or one apart when the reader was late; timestamps follow the rate.
    const double periods = (second.captured.monotonicNs - first.captured.monotonicNs) / 1e7;
    EXPECT_NEAR(periods, static_cast<double>(second.sensorSequence - first.sensorSequence), 0.01);

    r.fps = 38;  // the driver offers 30, 50, 100 and 200: it picks 30
    EXPECT_DOUBLE_EQ(V4l2Camera(devices, "/dev/video1", r).fps(), 30) << "";

    EmulatedSensor bare = sensor("/dev/video2");
    bare.controls = false;
    bare.timePerFrame = false;
    devices->add(bare);
    CameraRequest plain = request();
    plain.fps = 30;  // refused politely: a warning, and the driver's rate
    EXPECT_DOUBLE_EQ(V4l2Camera(devices, "/dev/video2", plain).fps(), 200);
    plain.exposureUs = 1000;
    EXPECT_NE(errorOf([&] { V4l2Camera(devices, "/dev/video2", plain); }).find("/dev/video2: has no exposure control"),
              std::string::npos);
}

// The emulation itself must keep the kernel's rules, or the tests above prove nothing.
TEST(EmulatedCapture, BufferOwnershipFollowsTheKernelsRules) {
    EmulatedV4l2 devices;
    devices.add(sensor("/dev/video0"));
    const int fd = devices.open("/dev/video0", O_RDWR | O_NONBLOCK);
    ASSERT_GE(fd, 0);
    v4l2_format fmt {};
    fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE_MPLANE;
    EXPECT_EQ(devices.ioctl(fd, VIDIOC_G_FMT, &fmt), -1);
    EXPECT_EQ(errno, EINVAL) << "a single-planar device has no multi-planar format";
    v4l2_fmtdesc desc {};
    desc.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    desc.index = 1;
    EXPECT_EQ(devices.ioctl(fd, VIDIOC_ENUM_FMT, &desc), -1);
    EXPECT_EQ(errno, EINVAL) << "past the last format";
    v4l2_requestbuffers req {};
    req.count = 3;
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_USERPTR;
    EXPECT_EQ(devices.ioctl(fd, VIDIOC_REQBUFS, &req), -1) << "only MMAP is offered";
    req.memory = V4L2_MEMORY_MMAP;
    ASSERT_EQ(devices.ioctl(fd, VIDIOC_REQBUFS, &req), 0);
    EXPECT_EQ(req.count, 3u);
    v4l2_buffer buf {};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    buf.index = 0;
    ASSERT_EQ(devices.ioctl(fd, VIDIOC_QBUF, &buf), 0);
    EXPECT_EQ(devices.ioctl(fd, VIDIOC_QBUF, &buf), -1);
    EXPECT_EQ(errno, EINVAL) << "a buffer already queued";
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    ASSERT_EQ(devices.ioctl(fd, VIDIOC_STREAMON, &type), 0);
    EXPECT_EQ(devices.ioctl(fd, VIDIOC_REQBUFS, &req), -1);
    EXPECT_EQ(errno, EBUSY) << "buffers cannot change while streaming";
    EXPECT_EQ(devices.ioctl(fd, VIDIOC_DQBUF, &buf), -1);
    EXPECT_EQ(errno, EAGAIN) << "no frame is due yet";
    pollfd pfd {fd, POLLIN, 0};
    ASSERT_EQ(devices.poll(&pfd, 1, 1000), 1);
    ASSERT_EQ(devices.ioctl(fd, VIDIOC_DQBUF, &buf), 0);
    EXPECT_EQ(buf.index, 0u);
    EXPECT_EQ(buf.bytesused, 320u * 240u * 2u);
    EXPECT_TRUE(buf.flags & V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC);
    // Buffers 1 and 2 were never queued: the sensor's frames found nowhere to go and are lost,
    // which shows as a sequence gap once a buffer is back.
    std::this_thread::sleep_for(30ms);
    ASSERT_EQ(devices.ioctl(fd, VIDIOC_QBUF, &buf), 0);
    ASSERT_EQ(devices.poll(&pfd, 1, 1000), 1);
    const uint32_t first = buf.sequence;
    ASSERT_EQ(devices.ioctl(fd, VIDIOC_DQBUF, &buf), 0);
    EXPECT_GT(buf.sequence, first + 1);
    ASSERT_EQ(devices.ioctl(fd, VIDIOC_STREAMOFF, &type), 0);
    req.count = 0;
    EXPECT_EQ(devices.ioctl(fd, VIDIOC_REQBUFS, &req), 0);
    EXPECT_EQ(devices.close(fd), 0);
}

TEST(PairedCameras, TimestampPairingHoldsUnderPhaseOffsetAndJitter) {
    auto devices = std::make_shared<EmulatedV4l2>();
    EmulatedSensor left = sensor("/dev/video0"), right = sensor("/dev/video1");
    right.phaseNs = 1500000;  // 1.5 ms behind
    left.jitterNs = right.jitterNs = 300000;
    right.seed = 2;
    devices->add(left);
    devices->add(right);
    CameraRequest r = request();
    r.fps = 50;
    auto source = pairedSource(devices, r, fastPairing());
    EXPECT_EQ(source->toleranceNs(), 10000000) << "half a frame period at 50 fps";
    for (int i = 0; i < 40; ++i) {
        auto pair = source->next();
        ASSERT_TRUE(pair);
        EXPECT_EQ(pair->sequence, static_cast<uint64_t>(i));
        const int64_t skew = pair->secondary.captured.monotonicNs - pair->primary.captured.monotonicNs;
        EXPECT_LE(std::abs(skew), source->toleranceNs());
    }
    const SourceStats stats = source->stats();
    ASSERT_EQ(stats.cameras.size(), 2u);
    EXPECT_EQ(stats.skew.pairs, 40u);
    EXPECT_NEAR(stats.skew.meanUs, 1500, 300) << "the phase offset, measured";
    EXPECT_LE(stats.skew.p99AbsUs, 2100);
    EXPECT_EQ(stats.cameras[0].name, "/dev/video0");
    EXPECT_EQ(stats.cameras[0].state, CameraState::Streaming);
}

TEST(PairedCameras, FramesOneSensorLostLeaveTheOthersUnpairedAndCounted) {
    auto devices = std::make_shared<EmulatedV4l2>();
    EmulatedSensor left = sensor("/dev/video0"), right = sensor("/dev/video1");
    left.lostFrames = {5, 6, 7};
    devices->add(left);
    devices->add(right);
    CameraRequest r = request();
    r.fps = 50;
    auto source = pairedSource(devices, r, fastPairing());
    for (int i = 0; i < 30; ++i) {
        auto pair = source->next();
        ASSERT_TRUE(pair);
        // Both tick on one clock with no phase or jitter: a pair from the same instant.
        EXPECT_EQ(pair->primary.captured.monotonicNs, pair->secondary.captured.monotonicNs)
            << "pairs stay matched after the gap";
    }
    const SourceStats stats = source->stats();
    EXPECT_EQ(stats.cameras[0].sensorDrops, 3u);
    EXPECT_EQ(stats.cameras[1].unpaired, 3u) << "the secondary's frames at the primary's lost instants";
    // The secondary started streaming a moment later and may have missed the first instant.
    EXPECT_LE(stats.cameras[0].unpaired, 1u);
}

TEST(PairedCameras, SequencePairingForTriggeredSensors) {
    auto devices = std::make_shared<EmulatedV4l2>();
    EmulatedSensor left = sensor("/dev/video0"), right = sensor("/dev/video1");
    // A trigger line fires both; the secondary's timestamps are taken late (its driver stamps
    // at end of frame), so timestamp pairing with a small tolerance would fail.
    left.triggered = right.triggered = true;
    right.phaseNs = 4000000;
    right.lostFrames = {10};
    devices->add(left);
    devices->add(right);
    CameraRequest r = request();
    r.fps = 50;
    PairingOptions options = fastPairing();
    options.sync = SyncMode::Sequence;
    options.toleranceNs = 1000000;
    auto source = pairedSource(devices, r, options);
    for (int i = 0; i < 25; ++i) {
        auto pair = source->next();
        ASSERT_TRUE(pair);
        EXPECT_EQ(pair->primary.sensorSequence, pair->secondary.sensorSequence);
    }
    EXPECT_EQ(source->stats().cameras[0].unpaired, 1u) << "the primary's frame 10 had no partner";
    EXPECT_EQ(source->stats().cameras[1].sensorDrops, 1u);
}

TEST(PairedCameras, LostDeviceIsReopenedWithBackoffAndPairingResumes) {
    for (int error : {ENODEV, EIO}) {
        auto devices = std::make_shared<EmulatedV4l2>();
        EmulatedSensor left = sensor("/dev/video0"), right = sensor("/dev/video1");
        right.failAtFrame = 15;
        right.failErrno = error;
        right.goneFor = 250ms;  // unplugged for a quarter second: the first reopen attempts fail
        devices->add(left);
        devices->add(right);
        CameraRequest r = request();
        r.fps = 50;
        auto source = pairedSource(devices, r, fastPairing());
        int pairs = 0;
        uint64_t lastSequence = 0;
        while (pairs < 40) {
            auto pair = source->next();
            ASSERT_TRUE(pair);
            lastSequence = pair->secondary.sensorSequence;
            ++pairs;
        }
        const SourceStats stats = source->stats();
        EXPECT_EQ(stats.cameras[1].losses, 1u) << std::strerror(error);
        EXPECT_EQ(stats.cameras[1].reopens, 1u);
        EXPECT_EQ(stats.cameras[1].state, CameraState::Streaming);
        EXPECT_GE(devices->openCount("/dev/video1"), 2);
        EXPECT_LT(lastSequence, 30u) << "the secondary's sequence restarted with the reopened device";
        EXPECT_GT(stats.cameras[0].unpaired, 5u) << "the primary's frames while the secondary was gone";
    }
}

TEST(PairedCameras, StalledCameraIsReportedAndStopStillReturns) {
    auto devices = twoSensors();
    CameraRequest r = request();
    r.fps = 100;
    PairingOptions options = fastPairing();
    options.stallAfter = 100ms;
    auto source = pairedSource(devices, r, options);
    ASSERT_TRUE(source->next());
    devices->freeze("/dev/video1", true);
    std::this_thread::sleep_for(300ms);
    EXPECT_EQ(source->stats().cameras[1].state, CameraState::Stalled);
    EXPECT_EQ(source->stats().cameras[1].stalls, 1u);
    devices->freeze("/dev/video1", false);
    for (int i = 0; i < 5; ++i) ASSERT_TRUE(source->next());
    EXPECT_EQ(source->stats().cameras[1].state, CameraState::Streaming);
    // A consumer blocked in next() is released by stop() from another thread. Pairs the
    // secondary completed before it froze may still come first (a loaded machine lags behind
    // the emulated sensors): a few, then next() blocks until stop().
    devices->freeze("/dev/video1", true);
    std::atomic<bool> stopping{false};
    std::thread stopper([&] {
        std::this_thread::sleep_for(100ms);
        stopping = true;
        source->stop();
    });
    int buffered = 0;
    while (source->next() && ++buffered < 8) {
    }
    EXPECT_LT(buffered, 8) << "pairs kept coming from a frozen camera";
    EXPECT_TRUE(stopping) << "next() returned nothing before stop()";
    stopper.join();
}

TEST(PairedCameras, MissingDeviceAtStartIsAClearError) {
    auto devices = std::make_shared<EmulatedV4l2>();
    devices->add(sensor("/dev/video0"));
    EXPECT_NE(errorOf([&] { pairedSource(devices, request(), fastPairing()); }).find("/dev/video1: no such device"),
              std::string::npos);
}

TEST(DeviceList, ShowsFormatsSizesAndRatesLikeV4l2Ctl) {
    EmulatedV4l2 devices;
    EmulatedSensor csi = sensor("/dev/video0", V4L2_PIX_FMT_SRGGB10P, true);
    csi.fourccs.push_back(V4L2_PIX_FMT_SRGGB8);
    csi.card = "unicam";
    devices.add(csi);
    EmulatedSensor output = sensor("/dev/video1");
    output.capture = false;
    devices.add(output);
    const std::string text = formatDeviceList(listVideoDevices(devices));
    EXPECT_NE(text.find("/dev/video0: unicam (stereoisp-emu, platform:/dev/video0), multi-planar"), std::string::npos) << text;
    EXPECT_NE(text.find("pRAA  RGGB10P"), std::string::npos) << text;
    EXPECT_NE(text.find("RGGB  RGGB8"), std::string::npos) << text;
    EXPECT_NE(text.find("640x480 (200, 100, 50, 30 fps)"), std::string::npos) << text;
    EXPECT_NE(text.find("/dev/video1: emulated raw sensor (stereoisp-emu, platform:/dev/video1), not a capture device"),
              std::string::npos)
        << text;
    EmulatedV4l2 none;
    EXPECT_EQ(formatDeviceList(listVideoDevices(none)), "no V4L2 video devices (/dev/video*)\n");
    EXPECT_EQ(formatSubdeviceList(devices), "") << "no sub-devices, no section";
    EmulatedSensor mc = sensor("/dev/video2");
    mc.controlSubdevice = "/dev/v4l-subdev3";
    mc.sensorModes = {{640, 480, {0, 0, 640, 480}}, {320, 240, {160, 120, 320, 240}}};
    devices.add(mc);
    EXPECT_EQ(formatSubdeviceList(devices), "sub-devices (--v4l2-controls takes the two sensors'):\n"
                                            "  /dev/v4l-subdev3: imx219 10-0010, gain codes imx219: 256 / (256 - code)\n"
                                            "    RGGB10 modes: 640x480, 320x240\n"
                                            "    now 640x480 RGGB10, read from 640x480 at (0, 0) of 640x480 active pixels\n");
}

TEST(SourceSpec, V4l2SpecOpensBothCamerasThroughTheSeam) {
    auto devices = std::make_shared<EmulatedV4l2>();
    devices->add(sensor("/dev/video0", V4L2_PIX_FMT_SBGGR12P, true));
    devices->add(sensor("/dev/video1", V4L2_PIX_FMT_SBGGR12P, true));
    const char* args[] = {"x", "--source", "v4l2:/dev/video0,/dev/video1", "--width", "320", "--height", "240",
                          "--format", "BGGR12P", "--fps", "100", "--white-level", "4095", "--colour-matrix",
                          "1.6,-0.4,-0.2,-0.2,1.4,-0.2,0,-0.4,1.4"};
    CommandLine cli("x", sourceOptionSpecs());
    cli.parse(15, args);
    auto source = makeSource(parseSourceConfig(cli), devices);
    EXPECT_TRUE(source->isLive());
    EXPECT_EQ(source->sensor().format.toString(), "BGGR12P");
    ASSERT_TRUE(source->sensor().colour) << "linear raw: the colour stages will run";
    EXPECT_DOUBLE_EQ(source->sensor().colour->cameraToSrgb(1, 1), 1.4);
    auto pair = source->next();
    ASSERT_TRUE(pair);
    EXPECT_EQ(pair->primary.samples, devices->expectedSamples("/dev/video0"));
    EXPECT_EQ(source->stats().cameras.size(), 2u);
}

TEST(PairedCameras, PipelineOverTwoEmulatedCamerasPublishesPairsAndCameraStats) {
    auto devices = twoSensors();
    CameraRequest r = request();
    r.fps = 30;
    auto source = pairedSource(devices, r, fastPairing());
    auto matcher = makeSgbmRawMatcher({});
    auto restorer = makeFusedBilinearRestorer();
    CollectingSink sink;
    PipelineOptions options;
    options.overflow = Overflow::DropOldest;
    options.statsInterval = 100ms;
    Pipeline pipeline(*source, *matcher, *restorer, sink, options);
    // Until 10 pairs are through (1.5 s at 30 fps on an idle machine; far longer under ASan on
    // a loaded one, where drop-oldest keeps it live): a count, not a speed.
    std::thread stopper([&] {
        const auto deadline = std::chrono::steady_clock::now() + 60s;
        while (sink.count < 10 && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(20ms);
        pipeline.stop();
    });
    EXPECT_EQ(pipeline.run(), "");
    stopper.join();
    EXPECT_GE(sink.frames.size(), 10u) << "pairs stopped arriving";
    EXPECT_TRUE(std::is_sorted(sink.frames.begin(), sink.frames.end()));
    EXPECT_EQ(sink.size, cv::Size(320, 240));
    ASSERT_EQ(sink.last.source.cameras.size(), 2u);
    EXPECT_GE(sink.last.source.cameras[1].frames, sink.frames.size());
    EXPECT_EQ(sink.last.source.skew.pairs, sink.last.acquired);
}

namespace {

// The source options of a v4l2 pair at 320x240 plus `extra`.
SourceConfig parseCameraSource(std::vector<const char*> extra) {
    std::vector<const char*> args = {"x", "--source", "v4l2:/dev/video0,/dev/video1", "--width", "320", "--height", "240"};
    args.insert(args.end(), extra.begin(), extra.end());
    CommandLine cli("x", sourceOptionSpecs());
    cli.parse(static_cast<int>(args.size()), args.data());
    return parseSourceConfig(cli);
}

// Two sensors whose frames follow their exposure controls, `light` times the default scene.
std::shared_ptr<EmulatedV4l2> respondingSensors(double light) {
    auto devices = std::make_shared<EmulatedV4l2>();
    for (const char* path : {"/dev/video0", "/dev/video1"}) {
        EmulatedSensor spec = sensor(path);
        spec.respondsToExposure = true;
        spec.blackLevel = 16;  // sensorInfo()'s
        spec.light = light;
        devices->add(spec);
    }
    return devices;
}

PairingOptions autoExposurePairing(RigExposureOptions::Mode mode) {
    PairingOptions options = fastPairing();
    options.exposure.mode = mode;
    options.exposure.loop.maxExposureUs = 20000;  // so that the dim scene needs gain too
    return options;
}

CameraRequest drivenRequest() {
    CameraRequest r = request();
    r.externalExposure = true;
    return r;
}

// Pairs until `count` more arrived; the last one.
RawPair pairsUntil(PairSource& source, int count) {
    std::optional<RawPair> last;
    for (int i = 0; i < count; ++i) {
        last = source.next();
        if (!last) break;
    }
    EXPECT_TRUE(last);
    return last ? std::move(*last) : RawPair{};
}

double meanLevel(const RawPair& pair, const SensorInfo& info) {
    return meterExposure(pair.primary.samples.data(), info.width, info.height, info.blackLevel, info.whiteLevel, 0.98, 4)
        .mean;
}

}  // namespace

TEST(PairedCameras, AutoExposureDrivesBothCamerasToOneSettingAndHoldsIt) {
    auto devices = respondingSensors(0.05);  // dim: 20 ms at unity gain are not enough
    const PairingOptions options = autoExposurePairing(RigExposureOptions::Mode::Required);
    auto source = pairedSource(devices, drivenRequest(), options);
    ASSERT_TRUE(source->autoExposure());
    const SensorInfo info = source->sensor();
    const double startLevel = meanLevel(pairsUntil(*source, 1), info);
    EXPECT_LT(startLevel, options.exposure.loop.targetLevel / 4);

    // 200 fps: 300 pairs are 1.5 s, far more than the loop needs (a few changes of 4 frames).
    RawPair pair = pairsUntil(*source, 300);
    SourceStats stats = source->stats();
    ASSERT_TRUE(stats.exposure.automatic);
    EXPECT_TRUE(stats.exposure.converged);
    const double target = options.exposure.loop.targetLevel;
    EXPECT_NEAR(meanLevel(pair, info), target, target * (options.exposure.loop.deadBand + 0.05));
    EXPECT_NEAR(meanLevel(pair, info), stats.exposure.level, 0.01);
    EXPECT_DOUBLE_EQ(stats.exposure.exposure, 20000) << "exposure time first, up to its limit ...";
    EXPECT_GT(stats.exposure.gain, 2) << "... then gain";
    // One setting for both: the same control values on both sensors, and the same brightness.
    EXPECT_EQ(devices->frameControls("/dev/video0"), devices->frameControls("/dev/video1"));
    const auto secondaryLevel = meterExposure(pair.secondary.samples.data(), info.width, info.height, info.blackLevel,
                                              info.whiteLevel, 0.98, 4).mean;
    EXPECT_NEAR(secondaryLevel, meanLevel(pair, info), 1e-9);
    // The pair's noise is the sensor's at the gain the frames were taken with (unity = 16).
    const double gain = devices->frameControls("/dev/video0").second / 16.0;
    ASSERT_TRUE(pair.noise);
    EXPECT_NEAR(pair.noise->a, info.noise.a * gain, 1e-9);
    EXPECT_NEAR(pair.noise->b, info.noise.b * gain * gain, 1e-12);

    // A static scene: the settings never change again.
    const uint64_t changes = stats.exposure.changes;
    pairsUntil(*source, 100);
    EXPECT_EQ(source->stats().exposure.changes, changes);

    // Eight times the light: back to the target, gain first to unity.
    devices->setLight("/dev/video0", 0.4);
    devices->setLight("/dev/video1", 0.4);
    pair = pairsUntil(*source, 300);
    stats = source->stats();
    EXPECT_TRUE(stats.exposure.converged);
    EXPECT_NEAR(meanLevel(pair, info), target, target * (options.exposure.loop.deadBand + 0.05));
    EXPECT_LT(stats.exposure.gain, 2);
}

// Two lenses are never equally bright: the loop keeps the brighter view's highlights too.
TEST(PairedCameras, AutoExposureKeepsTheBrighterViewsHighlights) {
    auto devices = respondingSensors(0.05);
    devices->setLight("/dev/video1", 0.05 * 3);  // the secondary's lens passes three times the light
    const PairingOptions options = autoExposurePairing(RigExposureOptions::Mode::Required);
    auto source = pairedSource(devices, drivenRequest(), options);
    const SensorInfo info = source->sensor();
    const RawPair pair = pairsUntil(*source, 300);
    EXPECT_TRUE(source->stats().exposure.converged);
    auto meter = [&](const RawFrame& frame) {
        return meterExposure(frame.samples.data(), info.width, info.height, info.blackLevel, info.whiteLevel,
                             options.exposure.loop.highlightQuantile, 4);
    };
    const ExposureMeasurement primary = meter(pair.primary), secondary = meter(pair.secondary);
    EXPECT_LE(secondary.highlight, options.exposure.loop.highlightLevel * 1.1) << "the secondary's highlights kept";
    EXPECT_LT(primary.mean, options.exposure.loop.targetLevel * 0.9) << "at some cost to the primary's mean";
    EXPECT_GT(primary.mean, options.exposure.loop.targetLevel / 4) << "at most two stops";
}

TEST(PairedCameras, AutoExposureSettingsReachACameraThatCameBack) {
    auto devices = respondingSensors(0.05);
    auto source = pairedSource(devices, drivenRequest(), autoExposurePairing(RigExposureOptions::Mode::Required));
    pairsUntil(*source, 300);
    const auto settled = devices->frameControls("/dev/video0");
    ASSERT_NE(settled, (std::pair<int32_t, int32_t>{100, 16})) << "the loop changed the defaults";
    devices->fail("/dev/video1", ENODEV, 100ms);  // comes back with the driver's defaults
    for (int i = 0; i < 2000 && source->stats().cameras[1].reopens == 0; ++i) std::this_thread::sleep_for(5ms);
    ASSERT_EQ(source->stats().cameras[1].reopens, 1u);
    pairsUntil(*source, 50);
    EXPECT_EQ(devices->frameControls("/dev/video1"), devices->frameControls("/dev/video0"));
}

TEST(PairedCameras, AutoExposureWithoutControlsIsAnErrorWhenRequiredElseOff) {
    auto devices = std::make_shared<EmulatedV4l2>();
    for (const char* path : {"/dev/video0", "/dev/video1"}) {
        EmulatedSensor spec = sensor(path);
        spec.controls = false;
        devices->add(spec);
    }
    const std::string error =
        errorOf([&] { pairedSource(devices, drivenRequest(), autoExposurePairing(RigExposureOptions::Mode::Required)); });
    EXPECT_NE(error.find("auto exposure: /dev/video0: its exposure cannot be set"), std::string::npos) << error;
    auto source = pairedSource(devices, drivenRequest(), autoExposurePairing(RigExposureOptions::Mode::Auto));
    EXPECT_FALSE(source->autoExposure());
    EXPECT_TRUE(source->next());
    EXPECT_FALSE(source->stats().exposure.automatic);
}

TEST(SensorGainLaw, CodesMeanTheGainsOfTheSensorsDatasheets) {
    const auto imx219 = SensorGainLaw::forSensor("imx219");
    ASSERT_TRUE(imx219);
    EXPECT_DOUBLE_EQ(imx219->gain(0), 1);
    EXPECT_DOUBLE_EQ(imx219->gain(128), 2);
    EXPECT_DOUBLE_EQ(imx219->gain(232), 256.0 / 24);
    EXPECT_DOUBLE_EQ(imx219->code(4), 192);
    EXPECT_DOUBLE_EQ(SensorGainLaw::forSensor("imx477")->gain(512), 2);
    EXPECT_DOUBLE_EQ(SensorGainLaw::forSensor("ov5647")->gain(32), 2);
    EXPECT_NEAR(SensorGainLaw::forSensor("imx290")->gain(20), 1.9953, 1e-4) << "6 dB in 0.3 dB steps";
    EXPECT_NEAR(SensorGainLaw::forSensor("imx296")->gain(60), 1.9953, 1e-4) << "6 dB in 0.1 dB steps";
    EXPECT_DOUBLE_EQ(SensorGainLaw::linear(16).gain(48), 3);
    for (const char* name : {"imx219", "imx477", "imx290", "imx296", "ov5647"})
        for (double gain : {1.0, 1.7, 4.0, 8.0})
            EXPECT_NEAR(SensorGainLaw::forSensor(name)->gain(SensorGainLaw::forSensor(name)->code(gain)), gain, 1e-9) << name;
    // Names as users meet them: a tuning file's variant, a sub-device's entity name.
    EXPECT_TRUE(SensorGainLaw::forSensor("imx219_noir"));
    EXPECT_TRUE(SensorGainLaw::forSensor("IMX477 10-001a"));
    EXPECT_FALSE(SensorGainLaw::forSensor("imx999"));
    EXPECT_FALSE(SensorGainLaw::forSensor(""));
    EXPECT_NE(SensorGainLaw::knownSensors().find("imx219, imx477"), std::string::npos);
}

namespace {

// Two sensors with an IMX219's controls (lines, its gain codes), following them, as
// respondingSensors.
std::shared_ptr<EmulatedV4l2> imx219Sensors(double light) {
    auto devices = std::make_shared<EmulatedV4l2>();
    for (const char* path : {"/dev/video0", "/dev/video1"}) {
        EmulatedSensor spec = sensor(path);
        spec.imx219Controls = true;
        spec.respondsToExposure = true;
        spec.blackLevel = 16;
        spec.light = light;
        devices->add(spec);
    }
    return devices;
}

}  // namespace

TEST(EmulatedCapture, ACsi2SensorsLinesAndGainCodesAreReadThroughItsLaw) {
    auto devices = imx219Sensors(1);
    const double lineUs = 3448 / 182.4;  // the emulated IMX219's line: 3448 pixels at 182.4 MHz
    CameraRequest fixed = request();
    fixed.gainLaw = "imx219";
    fixed.exposureUs = 10000;
    fixed.analogueGain = 4;
    {
        V4l2Camera camera(devices, "/dev/video0", fixed);
        EXPECT_NEAR(camera.controls().exposureUs, 10000, lineUs / 2) << "microseconds, through the line length";
        EXPECT_DOUBLE_EQ(camera.controls().analogueGain, 4) << "code 192, read back as a multiplier";
    }
    CameraRequest driven = request();
    driven.externalExposure = true;
    driven.gainLaw = "imx219";
    V4l2Camera camera(devices, "/dev/video1", driven);
    const auto range = camera.exposureRange();
    ASSERT_TRUE(range);
    EXPECT_TRUE(range->microseconds);
    EXPECT_NEAR(range->minExposure, 4 * lineUs, 1e-9);
    EXPECT_NEAR(range->maxExposure, 1759 * lineUs, 1e-9);
    EXPECT_DOUBLE_EQ(range->maxGain, 256.0 / 24);
    EXPECT_DOUBLE_EQ(camera.exposureSettings().gain, 1) << "the driver's default code 0 is unity";
    const ExposureSettings set = camera.setExposure({5000, 2});
    EXPECT_NEAR(set.exposure, 5000, lineUs / 2);
    EXPECT_DOUBLE_EQ(set.gain, 2);
    EXPECT_EQ(devices->frameControls("/dev/video1").second, 0) << "applied two frames late";
    nextFrame(camera);
    nextFrame(camera);
    nextFrame(camera);
    EXPECT_EQ(devices->frameControls("/dev/video1"), (std::pair<int32_t, int32_t>{static_cast<int32_t>(std::lround(5000 / lineUs)), 128}));

    // Read as linear codes, the same sensor has no unity code (its default is 0): time alone.
    CameraRequest linear = driven;
    linear.gainLaw.clear();
    {
        V4l2Camera timeOnly(devices, "/dev/video0", linear);
        ASSERT_TRUE(timeOnly.exposureRange());
        EXPECT_DOUBLE_EQ(timeOnly.exposureRange()->maxGain, 1);
    }
    CameraRequest unknown = driven;
    unknown.gainLaw = "imx999";
    const std::string error = errorOf([&] { V4l2Camera(devices, "/dev/video0", unknown); });
    EXPECT_NE(error.find("/dev/video0: no gain law known for sensor 'imx999' (known: imx219"), std::string::npos) << error;
}

// A media-controller board: the video nodes stream, the sensors' sub-devices hold the controls
// (and name the sensors, so their gain law is known without being told).
TEST(PairedCameras, AutoExposureDrivesSensorsThroughTheirSubdevices) {
    auto devices = std::make_shared<EmulatedV4l2>();
    for (int i = 0; i < 2; ++i) {
        EmulatedSensor spec = sensor("/dev/video" + std::to_string(i));
        spec.imx219Controls = true;
        spec.respondsToExposure = true;
        spec.blackLevel = 16;
        spec.light = 0.25;
        spec.controlSubdevice = "/dev/v4l-subdev" + std::to_string(i);
        spec.subdeviceName = "imx219 " + std::to_string(10 + i) + "-0010";
        devices->add(spec);
    }
    // Without the sub-devices the video nodes have nothing to drive.
    EXPECT_NE(errorOf([&] { pairedSource(devices, drivenRequest(), autoExposurePairing(RigExposureOptions::Mode::Required)); })
                  .find("its exposure cannot be set"),
              std::string::npos);
    const SourceConfig config =
        parseCameraSource({"--auto-exposure", "on", "--black-level", "16", "--fps", "200", "--v4l2-controls",
                           "/dev/v4l-subdev0,/dev/v4l-subdev1", "--ae-max-exposure-us", "20000"});
    EXPECT_EQ(config.controlSubdevices.second, "/dev/v4l-subdev1");
    auto source = makeSource(config, devices);
    const RawPair pair = pairsUntil(*source, 300);
    const SourceStats stats = source->stats();
    EXPECT_TRUE(stats.exposure.converged);
    EXPECT_TRUE(stats.exposure.microseconds);
    const auto [lines, code] = devices->frameControls("/dev/video0");
    EXPECT_EQ(devices->frameControls("/dev/video1"), (std::pair{lines, code}));
    EXPECT_NEAR(stats.exposure.gain, 256.0 / (256 - code), 1e-9) << "the law from the sub-device's name";
    EXPECT_GT(code, 0);
    const double target = 0.15;
    EXPECT_NEAR(meanLevel(pair, source->sensor()), target, target * 0.13);
    source.reset();  // the emulated nodes take one user at a time

    const std::string missing = errorOf([&] {
        makeSource(parseCameraSource({"--v4l2-controls", "/dev/v4l-subdev0,/dev/v4l-subdev7"}), devices)->next();
    });
    EXPECT_NE(missing.find("/dev/video1: its control sub-device /dev/v4l-subdev7: no such device"), std::string::npos)
        << missing;
    EXPECT_NE(errorOf([&] { parseCameraSource({"--v4l2-controls", "/dev/v4l-subdev0"}); }).find("PRIMARY,SECONDARY"),
              std::string::npos);
}

// An IMX219 on a media-controller board, as its driver describes it: four modes, each reading a
// crop of the 3280x2464 active array (the 640x480 one the middle 1280x960, binned).
EmulatedSensor mediaControllerImx219(const std::string& path, const std::string& subdevice) {
    EmulatedSensor spec = sensor(path);
    spec.sizes = {{640, 480}, {1640, 1232}, {1920, 1080}, {3280, 2464}};
    spec.controlSubdevice = subdevice;
    spec.activeArray = {3280, 2464};
    spec.sensorModes = {{3280, 2464, {0, 0, 3280, 2464}},
                        {1920, 1080, {680, 692, 1920, 1080}},
                        {1640, 1232, {0, 0, 3280, 2464}},
                        {640, 480, {1008, 760, 1280, 960}}};
    return spec;
}

// The sensor's pad picks its mode: stereoispd sets it to the capture size (the video node alone
// fails link validation) and reads where the mode's frames lie on the sensor.
TEST(EmulatedCapture, AMediaControllerSensorIsSetToTheModeAndReportsItsCrop) {
    auto devices = std::make_shared<EmulatedV4l2>();
    devices->add(mediaControllerImx219("/dev/video0", "/dev/v4l-subdev0"));
    CameraRequest vga = request("RGGB10", 640, 480);
    // Without the sensor named, its pad stays in its full-array mode: streaming is refused.
    const std::string unset = errorOf([&] { V4l2Camera camera(devices, "/dev/video0", vga); });
    EXPECT_NE(unset.find("VIDIOC_STREAMON failed: the media pipeline's pad formats do not match the capture format "
                         "640x480 RGGB10"),
              std::string::npos)
        << unset;
    EXPECT_NE(unset.find("--v4l2-controls"), std::string::npos) << unset;
    vga.controlSubdevice = "/dev/v4l-subdev0";
    {
        V4l2Camera camera(devices, "/dev/video0", vga);
        ASSERT_TRUE(camera.sensorArea());
        EXPECT_EQ(*camera.sensorArea(), (SensorArea{{3280, 2464}, {1008, 760, 1280, 960}}));
        EXPECT_EQ(nextFrame(camera).samples.size(), 640u * 480u);
    }
    CameraRequest full = request("RGGB10", 1640, 1232);
    full.controlSubdevice = "/dev/v4l-subdev0";
    {
        V4l2Camera camera(devices, "/dev/video0", full);
        ASSERT_TRUE(camera.sensorArea());
        EXPECT_TRUE(camera.sensorArea()->coversWholeArray()) << "binned, the whole array";
    }
    CameraRequest odd = request("RGGB10", 1000, 700);
    odd.controlSubdevice = "/dev/v4l-subdev0";
    const std::string noMode = errorOf([&] { V4l2Camera camera(devices, "/dev/video0", odd); });
    EXPECT_NE(noMode.find("/dev/video0: the sensor /dev/v4l-subdev0 has no 1000x700 RGGB10 mode; it offered 640x480 "
                          "RGGB10 (its modes at this format: 3280x2464, 1920x1080, 1640x1232, 640x480)"),
              std::string::npos)
        << noMode;
}

// A board's graph: the sensor behind a CSI-2 receiver, both links disabled, as a media-controller
// board boots (Raspberry Pi 5's CFE, RK3588).
EmulatedSensor imx219BehindAReceiver(int index) {
    const std::string n = std::to_string(index);
    EmulatedSensor spec = mediaControllerImx219("/dev/video" + n, "/dev/v4l-subdev" + std::to_string(2 * index));
    spec.card = "rx" + n + "-video";
    spec.subdeviceName = "imx219 1" + n + "-0010";
    spec.mediaDevice = "/dev/media0";
    spec.receiverSubdevice = "/dev/v4l-subdev" + std::to_string(2 * index + 1);
    spec.receiverName = "csi2-receiver-" + n;
    return spec;
}

// stereoispd finds the sensor behind each video node in the media graph, takes its sub-device
// for the controls and the mode, enables the links and sets the receiver's pads: the part of a
// media-controller board's pipeline that media-ctl did before.
TEST(EmulatedCapture, AMediaControllerPipelineIsFoundLinkedAndSetToTheSensorsMode) {
    auto devices = std::make_shared<EmulatedV4l2>();
    devices->add(imx219BehindAReceiver(0));
    devices->add(imx219BehindAReceiver(1));
    devices->add(sensor("/dev/video9"));  // a camera no graph knows (USB)
    EXPECT_FALSE(findMediaPipeline(*devices, "/dev/video9"));
    const auto pipeline = findMediaPipeline(*devices, "/dev/video1");
    ASSERT_TRUE(pipeline);
    EXPECT_EQ(pipeline->describe(),
              "imx219 11-0010 (/dev/v4l-subdev2) -> csi2-receiver-1 (/dev/v4l-subdev3) -> rx1-video on /dev/media0");
    ASSERT_EQ(pipeline->links.size(), 2u);
    EXPECT_FALSE(pipeline->links[0].enabled || pipeline->links[1].enabled);
    EXPECT_EQ(pipeline->stages[1].sinkPad, 0u);
    EXPECT_EQ(pipeline->stages[1].sourcePad, 1u);

    CameraRequest vga = request("RGGB10", 640, 480);
    vga.configurePipeline = false;  // --v4l2-pipeline off: left as it booted
    vga.controlSubdevice = "/dev/v4l-subdev0";
    const std::string unlinked = errorOf([&] { V4l2Camera camera(devices, "/dev/video0", vga); });
    EXPECT_NE(unlinked.find("/dev/video0: VIDIOC_STREAMON failed: a link of the media pipeline to /dev/video0 is not enabled"),
              std::string::npos)
        << unlinked;
    {
        V4l2Camera camera(devices, "/dev/video0", request("RGGB10", 640, 480));  // nothing named
        EXPECT_EQ(devices->linksEnabled("/dev/video0"), std::pair(true, true));
        EXPECT_EQ(devices->linksEnabled("/dev/video1"), std::pair(false, false)) << "the other sensor's are its own";
        ASSERT_TRUE(camera.sensorArea()) << "the sensor's sub-device was found: its crop is read";
        EXPECT_EQ(camera.sensorArea()->crop, cv::Rect(1008, 760, 1280, 960));
        EXPECT_EQ(nextFrame(camera).samples.size(), 640u * 480u);
    }
    {  // another mode: the receiver follows
        V4l2Camera camera(devices, "/dev/video0", request("RGGB10", 1920, 1080));
        EXPECT_EQ(nextFrame(camera).samples.size(), 1920u * 1080u);
    }
    {  // a receiver whose source pad cannot be set (it follows the sink) is read instead
        auto routing = std::make_shared<EmulatedV4l2>();
        EmulatedSensor spec = imx219BehindAReceiver(0);
        spec.receiverSourceReadOnly = true;
        routing->add(spec);
        V4l2Camera camera(routing, "/dev/video0", request("RGGB10", 640, 480));
        EXPECT_EQ(nextFrame(camera).samples.size(), 640u * 480u);
    }
    // `stereoisp devices` shows each node's pipeline.
    const std::string listed = formatDeviceList(listVideoDevices(*devices));
    EXPECT_NE(listed.find("  media pipeline: imx219 10-0010 (/dev/v4l-subdev0) -> csi2-receiver-0 (/dev/v4l-subdev1) -> "
                          "rx0-video on /dev/media0\n"),
              std::string::npos)
        << listed;
    // A sub-device named by hand that is not the graph's sensor: the graph is left alone.
    CameraRequest other = request("RGGB10", 640, 480);
    other.controlSubdevice = "/dev/v4l-subdev0";
    const std::string mismatch = errorOf([&] { V4l2Camera camera(devices, "/dev/video1", other); });
    EXPECT_NE(mismatch.find("is not enabled"), std::string::npos) << mismatch;
}

// A stage that converts (a receiver that keeps its own code) is named, with the way out.
TEST(EmulatedCapture, AMediaPipelineStageThatConvertsIsNamed) {
    auto devices = std::make_shared<EmulatedV4l2>();
    EmulatedSensor spec = imx219BehindAReceiver(0);
    spec.receiverFixedCode = mediaBusCodeFor(BayerFormat(BayerFormat::Order::RGGB, 8));
    devices->add(spec);
    const std::string refused = errorOf([&] { V4l2Camera camera(devices, "/dev/video0", request("RGGB10", 640, 480)); });
    EXPECT_NE(refused.find("/dev/v4l-subdev1 (csi2-receiver-0) pad 0: asked for the sensor's 640x480 RGGB10, it took "
                           "640x480 RGGB8 (a pipeline that scales or converts is media-ctl's to set: --v4l2-pipeline off)"),
              std::string::npos)
        << refused;
}

// The rig on a media-controller board needs no more than its video nodes: the sensors' sub-devices
// come from the graph (their crop reaches the source), and --v4l2-pipeline off leaves it alone.
TEST(PairedCameras, AMediaControllerRigNeedsOnlyItsVideoNodes) {
    auto devices = std::make_shared<EmulatedV4l2>();
    devices->add(imx219BehindAReceiver(0));
    devices->add(imx219BehindAReceiver(1));
    auto source = makeSource(parseCameraSource({"--width", "640", "--height", "480", "--auto-exposure", "off"}), devices);
    ASSERT_TRUE(source->sensor().sensorArea) << "read from the graph's sensor sub-device";
    EXPECT_EQ(source->sensor().sensorArea->crop, cv::Rect(1008, 760, 1280, 960));
    EXPECT_EQ(source->next()->secondary.samples.size(), 640u * 480u);
    source.reset();
    auto fresh = std::make_shared<EmulatedV4l2>();
    fresh->add(imx219BehindAReceiver(0));
    fresh->add(imx219BehindAReceiver(1));
    const std::string off = errorOf([&] {
        makeSource(parseCameraSource({"--width", "640", "--height", "480", "--auto-exposure", "off", "--v4l2-pipeline", "off"}),
                   fresh)
            ->next();
    });
    EXPECT_NE(off.find("is not enabled"), std::string::npos) << off;
    EXPECT_NE(errorOf([&] { parseCameraSource({"--v4l2-pipeline", "manual"}); }).find("--v4l2-pipeline must be auto or off"),
              std::string::npos);
}

TEST(SourceSpec, TheMainsFrequencyGivesTheFlickerPeriod) {
    EXPECT_EQ(parseCameraSource({}).pairing.exposure.loop.flickerPeriodUs, 0.0) << "off by default";
    EXPECT_NEAR(parseCameraSource({"--ae-flicker", "60"}).pairing.exposure.loop.flickerPeriodUs, 8333.33, 0.01);
    EXPECT_DOUBLE_EQ(parseCameraSource({"--ae-flicker", "50"}).pairing.exposure.loop.flickerPeriodUs, 10000);
    EXPECT_NE(errorOf([&] { parseCameraSource({"--ae-flicker", "55"}); }).find("--ae-flicker must be 50, 60 or off"),
              std::string::npos);
    EXPECT_EQ(parseCameraSource({"--ae-metering", "centre"}).pairing.exposure.loop.metering, Metering::CentreWeighted);
    EXPECT_EQ(parseCameraSource({}).pairing.exposure.loop.metering, Metering::Average);
    EXPECT_NE(errorOf([&] { parseCameraSource({"--ae-metering", "matrix"}); }).find("must be average, centre or spot"),
              std::string::npos);
}

// The rig's source knows where the primary's frames lie, so a recording of it and the
// tuning's lens shading do too.
TEST(PairedCameras, TheSourceCarriesThePrimarysSensorArea) {
    auto devices = std::make_shared<EmulatedV4l2>();
    for (int i = 0; i < 2; ++i)
        devices->add(mediaControllerImx219("/dev/video" + std::to_string(i), "/dev/v4l-subdev" + std::to_string(i)));
    const char* args[] = {"x", "--source", "v4l2:/dev/video0,/dev/video1", "--width", "640", "--height", "480",
                          "--v4l2-controls", "/dev/v4l-subdev0,/dev/v4l-subdev1", "--auto-exposure", "off",
                          "--tuning", "imx219"};
    CommandLine cli("x", sourceOptionSpecs());
    cli.parse(13, args);
    auto source = makeSource(parseSourceConfig(cli), devices);
    ASSERT_TRUE(source->sensor().sensorArea);
    EXPECT_EQ(source->sensor().sensorArea->crop, cv::Rect(1008, 760, 1280, 960));
    EXPECT_EQ(source->next()->primary.samples.size(), 640u * 480u);
    // Without --noise-a / -b, the tuning's noise profile, for pixels that average 2x2 of the sensor's.
    EXPECT_NEAR(source->sensor().noise.a, 3.67 * 3.67 / 65536 / 4, 1e-12);
    EXPECT_EQ(source->sensor().noise.b, 0.0);
    source.reset();
    const char* measured[] = {"x", "--source", "v4l2:/dev/video0,/dev/video1", "--width", "640", "--height", "480",
                              "--v4l2-controls", "/dev/v4l-subdev0,/dev/v4l-subdev1", "--auto-exposure", "off",
                              "--tuning", "imx219", "--noise-a", "0.001"};
    CommandLine given("x", sourceOptionSpecs());
    given.parse(15, measured);
    EXPECT_DOUBLE_EQ(makeSource(parseSourceConfig(given), devices)->sensor().noise.a, 0.001) << "a measured model stays";
}

// A driver whose crop cannot hold its frames (smaller than them) is not believed: the whole sensor.
TEST(PairedCameras, ACropSmallerThanTheFramesIsTakenAsTheWholeSensor) {
    auto devices = std::make_shared<EmulatedV4l2>();
    for (int i = 0; i < 2; ++i) {
        EmulatedSensor spec = mediaControllerImx219("/dev/video" + std::to_string(i), "/dev/v4l-subdev" + std::to_string(i));
        spec.sensorModes.back().crop = {1008, 760, 320, 240};  // the 640x480 mode, said to read 320x240
        devices->add(spec);
    }
    const char* args[] = {"x", "--source", "v4l2:/dev/video0,/dev/video1", "--width", "640", "--height", "480",
                          "--v4l2-controls", "/dev/v4l-subdev0,/dev/v4l-subdev1", "--auto-exposure", "off"};
    CommandLine cli("x", sourceOptionSpecs());
    cli.parse(11, args);
    auto source = makeSource(parseSourceConfig(cli), devices);
    EXPECT_FALSE(source->sensor().sensorArea);
}

TEST(PairedCameras, AutoExposureDrivesTwoCsi2SensorsThroughTheirGainLaw) {
    auto devices = imx219Sensors(0.25);  // dim: 20 ms at unity are not enough
    CameraRequest driven = drivenRequest();
    driven.gainLaw = "imx219";
    PairingOptions options = autoExposurePairing(RigExposureOptions::Mode::Required);
    options.exposure.noiseReadAfterGain = sensorInfo(driven).noise.b / 4;  // a quarter of the read noise is not amplified
    auto source = pairedSource(devices, driven, options);
    ASSERT_TRUE(source->autoExposure());
    const SensorInfo info = source->sensor();
    RawPair pair = pairsUntil(*source, 300);
    const SourceStats stats = source->stats();
    EXPECT_TRUE(stats.exposure.converged);
    EXPECT_TRUE(stats.exposure.microseconds);
    const double target = options.exposure.loop.targetLevel;
    EXPECT_NEAR(meanLevel(pair, info), target, target * (options.exposure.loop.deadBand + 0.05))
        << stats.exposure.exposure << " us x " << stats.exposure.gain;
    EXPECT_NEAR(stats.exposure.exposure, 20000, 3448 / 182.4) << "the --ae-max-exposure-us limit, in lines";
    const auto [lines, code] = devices->frameControls("/dev/video0");
    EXPECT_EQ(devices->frameControls("/dev/video1"), (std::pair{lines, code}));
    // The level the sensor made (exposure time x 256 / (256 - code)) is the one the loop counts on:
    // the gain it reports is the code's under the law, not the code.
    EXPECT_NEAR(stats.exposure.gain, 256.0 / (256 - code), 1e-9);
    EXPECT_GT(stats.exposure.gain, 2);
    ASSERT_TRUE(pair.noise);
    const double g = stats.exposure.gain, post = info.noise.b / 4;
    EXPECT_NEAR(pair.noise->a, info.noise.a * g, 1e-9);
    EXPECT_NEAR(pair.noise->b, (info.noise.b - post) * g * g + post, 1e-12) << "the read noise after the gain stage stays";
}

TEST(SourceSpec, AutoExposureOptionsReachTheLoopAndConflictsAreNamed) {
    EXPECT_EQ(parseCameraSource({}).pairing.exposure.mode, RigExposureOptions::Mode::Auto);
    EXPECT_TRUE(parseCameraSource({}).camera.externalExposure);
    EXPECT_EQ(parseCameraSource({"--exposure-us", "5000"}).pairing.exposure.mode, RigExposureOptions::Mode::Off)
        << "a fixed exposure turns the loop off";
    EXPECT_FALSE(parseCameraSource({"--auto-exposure", "off"}).camera.externalExposure);
    const SourceConfig on = parseCameraSource({"--auto-exposure", "on", "--ae-target", "0.2", "--ae-max-exposure-us", "8000",
                                   "--ae-max-gain", "4", "--ae-settle-frames", "2", "--noise-gain", "2",
                                   "--v4l2-gain-unity", "256"});
    EXPECT_EQ(on.pairing.exposure.mode, RigExposureOptions::Mode::Required);
    EXPECT_DOUBLE_EQ(on.pairing.exposure.loop.targetLevel, 0.2);
    EXPECT_DOUBLE_EQ(on.pairing.exposure.loop.maxExposureUs, 8000);
    EXPECT_DOUBLE_EQ(on.pairing.exposure.loop.maxGain, 4);
    EXPECT_EQ(on.pairing.exposure.loop.settleFrames, 2u);
    EXPECT_DOUBLE_EQ(on.pairing.exposure.noiseGain, 2);
    EXPECT_DOUBLE_EQ(on.camera.gainUnity, 256);
    EXPECT_NE(errorOf([&] { parseCameraSource({"--auto-exposure", "on", "--analogue-gain", "2"}); }).find("--auto-exposure on sets"),
              std::string::npos);
    EXPECT_NE(errorOf([&] { parseCameraSource({"--auto-exposure", "sometimes"}); }).find("auto, on or off"), std::string::npos);
    EXPECT_NE(errorOf([&] { parseCameraSource({"--ae-target", "0.95"}); }).find("--ae-target"), std::string::npos);
    EXPECT_DOUBLE_EQ(parseCameraSource({"--noise-b", "0.001", "--noise-b-post", "0.0004"}).pairing.exposure.noiseReadAfterGain,
                     0.0004);
    EXPECT_NE(errorOf([&] { parseCameraSource({"--noise-b", "0.001", "--noise-b-post", "0.002"}); }).find("cannot exceed it"),
              std::string::npos);

    // Through makeSource: the loop runs on the emulated pair.
    auto devices = respondingSensors(0.05);
    auto source = makeSource(parseCameraSource({"--auto-exposure", "on", "--black-level", "16"}), devices);
    ASSERT_TRUE(source->next());
    EXPECT_TRUE(source->stats().exposure.automatic);
}

// A noisier secondary unit: its own model, measured beside the primary's, reaches the sensor the
// source reports; under auto exposure it moves with the primary's (isp/raw_pair.h secondaryNoiseOf).
TEST(SourceSpec, TheSecondaryCamerasOwnNoiseGoesWithAMeasuredPrimarys) {
    const SourceConfig both = parseCameraSource({"--noise-a", "0.001", "--noise-b", "0.00002", "--noise-secondary-a", "0.003"});
    ASSERT_TRUE(both.secondaryNoise);
    EXPECT_DOUBLE_EQ(both.secondaryNoise->a, 0.003);
    EXPECT_DOUBLE_EQ(both.secondaryNoise->b, 0.00002) << "b defaults to the primary's";
    EXPECT_FALSE(parseCameraSource({"--noise-a", "0.001"}).secondaryNoise);
    EXPECT_NE(errorOf([&] { parseCameraSource({"--noise-secondary-b", "0.001"}); }).find("go with the primary's measured"),
              std::string::npos);
    auto devices = respondingSensors(0.05);
    auto source = makeSource(parseCameraSource({"--auto-exposure", "on", "--ae-max-exposure-us", "10000", "--black-level",
                                                "16", "--noise-a", "0.001",
                                                "--noise-b", "0.00002", "--noise-secondary-a", "0.003",
                                                "--noise-secondary-b", "0.00004"}),
                             devices);
    ASSERT_TRUE(source->sensor().secondaryNoise);
    std::optional<RawPair> pair;
    for (int i = 0; i < 300 && (!pair || !pair->noise); ++i) pair = source->next();
    ASSERT_TRUE(pair && pair->noise) << "the loop raised the gain in the dim scene";
    const std::optional<NoiseParams> secondary = secondaryNoiseOf(source->sensor(), *pair);
    ASSERT_TRUE(secondary);
    EXPECT_NEAR(secondary->a / pair->noise->a, 3.0, 1e-9);
    EXPECT_NEAR(secondary->b / pair->noise->b, 2.0, 1e-9);
}

// A secondary whose read noise splits differently across the gain stage (`stereoisp noise`
// across gains prints its own noise-secondary-b-post): under the rig's auto exposure each pair
// carries the secondary's own model at the pair's gain, not the primary's ratio.
TEST(SourceSpec, TheSecondarysOwnReadNoiseSplitFollowsTheGainByItself) {
    EXPECT_NE(errorOf([&] {
                  parseCameraSource({"--noise-a", "0.001", "--noise-b", "0.00002", "--noise-secondary-b", "0.00004",
                                     "--noise-secondary-b-post", "0.00005"});
              }).find("--noise-secondary-b-post is part of the secondary's b"),
              std::string::npos);
    EXPECT_NE(errorOf([&] { parseCameraSource({"--noise-secondary-b-post", "0.00001"}); }).find("go with the primary's measured"),
              std::string::npos);
    auto devices = respondingSensors(0.05);
    auto source = makeSource(parseCameraSource({"--auto-exposure", "on", "--ae-max-exposure-us", "10000", "--black-level",
                                                "16", "--noise-a", "0.001", "--noise-b", "0.00002", "--noise-b-post",
                                                "0.00001", "--noise-secondary-a", "0.003", "--noise-secondary-b",
                                                "0.00004", "--noise-secondary-b-post", "0.00003"}),
                             devices);
    std::optional<RawPair> pair;
    for (int i = 0; i < 300 && (!pair || !pair->noise); ++i) pair = source->next();
    ASSERT_TRUE(pair && pair->noise) << "the loop raised the gain in the dim scene";
    const double gain = pair->noise->a / 0.001;
    ASSERT_GT(gain, 1.5);
    EXPECT_NEAR(pair->noise->b, 0.00001 * gain * gain + 0.00001, 1e-12);
    const std::optional<NoiseParams> secondary = secondaryNoiseOf(source->sensor(), *pair);
    ASSERT_TRUE(secondary);
    EXPECT_NEAR(secondary->a, 0.003 * gain, 1e-12);
    EXPECT_NEAR(secondary->b, 0.00001 * gain * gain + 0.00003, 1e-12) << "its own split, not 2x the primary's";
}

TEST(SourceSpec, ASensorTuningMakesTheCamerasLinearRawWithItsBlackLevel) {
    const SourceConfig tuned = parseCameraSource({"--tuning", "imx219"});
    ASSERT_TRUE(tuned.tuning);
    EXPECT_EQ(tuned.blackLevel, 64u) << "the file's 4096 of 65536, in 10 bits";
    EXPECT_EQ(parseCameraSource({"--tuning", "imx219", "--format", "RGGB12", "--white-level", "4095"}).blackLevel, 256u);
    EXPECT_EQ(parseCameraSource({"--tuning", "imx219", "--black-level", "60"}).blackLevel, 60u) << "an explicit level wins";
    auto devices = twoSensors();
    auto source = makeSource(tuned, devices);
    ASSERT_TRUE(source->sensor().colour) << "linear raw: the colour stages run";
    EXPECT_EQ(source->sensor().colour->cameraToSrgb, tuned.tuning->matrixAt(kUnknownLightKelvin));
    EXPECT_NE(errorOf([&] { parseCameraSource({"--tuning", "imx219", "--colour-matrix", "1,0,0,0,1,0,0,0,1"}); }).find("use one"),
              std::string::npos);
    const std::string unknown = errorOf([&] { parseCameraSource({"--tuning", "imx999"}); });
    EXPECT_NE(unknown.find("--tuning: no tuning file for sensor 'imx999' (installed: imx219"), std::string::npos) << unknown;
    EXPECT_NE(errorOf([&] { parseCameraSource({"--tuning", "imx296_mono"}); }).find("monochrome"), std::string::npos);

    // The tuning names the sensor, and so the law of its gain codes.
    EXPECT_EQ(tuned.camera.gainLaw, "imx219");
    EXPECT_EQ(parseCameraSource({"--tuning", "imx219_noir"}).camera.gainLaw, "imx219_noir");
    EXPECT_EQ(parseCameraSource({"--tuning", "imx219", "--v4l2-gain-unity", "16"}).camera.gainLaw, "linear")
        << "a unity code given: linear codes";
    EXPECT_EQ(parseCameraSource({"--tuning", "imx219", "--v4l2-gain-law", "linear"}).camera.gainLaw, "linear");
    EXPECT_EQ(parseCameraSource({"--v4l2-gain-law", "ov5647"}).camera.gainLaw, "ov5647");
    EXPECT_EQ(parseCameraSource({}).camera.gainLaw, "") << "the sub-device's sensor, if any, else linear";
    const std::string law = errorOf([&] { parseCameraSource({"--v4l2-gain-law", "imx999"}); });
    EXPECT_NE(law.find("--v4l2-gain-law: no gain law known for 'imx999' (known: imx219"), std::string::npos) << law;
    EXPECT_NE(errorOf([&] { parseCameraSource({"--v4l2-gain-law", "imx219", "--v4l2-gain-unity", "16"}); })
                  .find("--v4l2-gain-unity is for linear gain codes"),
              std::string::npos);
}

// The real publisher and the real subscriber over a real ZeroMQ ipc socket.
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <thread>

#include <gtest/gtest.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include "clients/subscriber.h"
#include "daemon/publisher.h"
#include "proto/image_message.h"
#include "stereoisp/v1/messages.pb.h"
#include "recording_fixture.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;

namespace {

ProcessedFrame frame(uint64_t sequence) {
    ProcessedFrame f;
    f.sequence = sequence;
    f.primaryCapture = {1000, 2000};
    f.secondaryCapture = {1500, 2500};
    f.acquiredNs = monotonicNowNs();
    f.rgb = cv::Mat(6, 10, CV_32FC3, cv::Scalar(0.0f, 0.5f, 1.0f));
    f.disparity.values = cv::Mat(6, 10, CV_32FC1, cv::Scalar(3.25f));
    f.disparity.valid = cv::Mat(6, 10, CV_8UC1, cv::Scalar(255));
    f.disparity.measured = f.disparity.valid.clone();
    f.disparity.measured.colRange(0, 3).setTo(0);  // filled holes
    f.disparity.valid.colRange(0, 1).setTo(0);     // and one column without disparity
    f.maxDisparity = 64;
    f.noise = {0.01, 0.0001};
    f.primarySensorSequence = 41;
    f.secondarySensorSequence = 40;
    f.primaryControls = {8000, 2.5};
    return f;
}

PublisherOptions ipcOptions(const TempDir& dir, int highWaterMark) {
    PublisherOptions options;
    options.endpoint = "ipc://" + (dir / "p.ipc").string();
    options.sendHighWaterMark = highWaterMark;
    return options;
}

}  // namespace

TEST(Publisher, SubscriberReceivesDecodableFramesAndStats) {
    TempDir dir;
    const std::string endpoint = "ipc://" + (dir / "p.ipc").string();
    PublisherOptions options;
    options.endpoint = endpoint;
    options.matcher = "sgbm-raw";
    options.restorer = "bilinear";
    options.source = "replay:test";
    options.camera = PublishedCamera{700, 700, 160, 120, 0.1, 2.5, "left_optical", true};
    ZmqPublisher publisher(options);
    FrameSubscriber subscriber(endpoint);
    ASSERT_EQ(publisher.waitForSubscribers(1, 5000), 1);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    ProcessedFrame linear = frame(7);
    linear.colour = ColourMetadata{{2.1, 1.0, 1.6}, cv::Matx33d(1.8, -0.6, -0.2, -0.3, 1.5, -0.2, 0.0, -0.5, 1.5), true, true, 3120};
    linear.secondaryNoise = NoiseParams{0.03, 2e-5};
    publisher.publish(linear);
    PipelineSnapshot stats;
    stats.published = 1;
    stats.defectsCorrected = 12;
    stats.endOfStream = true;
    stats.stages = {{"match", {1, 2.0, 2.0, 2.0}}};
    CameraStats lost;
    lost.name = "/dev/video1";
    lost.state = CameraState::Lost;
    lost.frames = 90;
    lost.unpaired = 3;
    lost.sensorDrops = 2;
    lost.losses = 1;
    stats.source.cameras = {CameraStats{}, lost};
    stats.source.skew.pairs = 88;
    stats.source.skew.p99AbsUs = 120;
    stats.source.skew.driftUsPerS = -0.5;
    stats.source.exposure = {true, true, 0.148, 0.15, 20000, true, 3.5, 7};
    publisher.publishStats(stats);

    auto rgbMessage = subscriber.receive(std::chrono::seconds(5));
    ASSERT_TRUE(rgbMessage);
    const auto& rgb = std::get<v1::RgbFrame>(*rgbMessage);
    EXPECT_EQ(rgb.info().schema_version(), v1::SCHEMA_VERSION_1);
    EXPECT_EQ(rgb.info().sequence(), 7u);
    EXPECT_EQ(rgb.info().pair_skew_ns(), 500);
    EXPECT_EQ(rgb.info().primary_capture().wall_ns(), 2000);
    EXPECT_GE(rgb.info().latency_ns(), 0);
    EXPECT_EQ(rgb.info().matcher(), "sgbm-raw");
    EXPECT_EQ(rgb.info().source(), "replay:test");
    EXPECT_DOUBLE_EQ(rgb.info().noise().a(), 0.01);
    ASSERT_TRUE(rgb.info().has_secondary_noise()) << "the secondary camera's own model, which the fusion weighed";
    EXPECT_DOUBLE_EQ(rgb.info().secondary_noise().a(), 0.03);
    EXPECT_DOUBLE_EQ(rgb.info().secondary_noise().b(), 2e-5);
    EXPECT_EQ(rgb.info().primary_meta().sensor_sequence(), 41u);
    EXPECT_EQ(rgb.info().secondary_meta().sensor_sequence(), 40u);
    EXPECT_DOUBLE_EQ(rgb.info().primary_meta().exposure_us(), 8000);
    EXPECT_DOUBLE_EQ(rgb.info().primary_meta().analogue_gain(), 2.5);
    // The colour stages the frame went through, for linear raw.
    EXPECT_EQ(rgb.info().colour().domain(), "linear");
    ASSERT_EQ(rgb.info().colour().white_balance_size(), 3);
    EXPECT_DOUBLE_EQ(rgb.info().colour().white_balance(2), 1.6);
    ASSERT_EQ(rgb.info().colour().camera_to_srgb_size(), 9);
    EXPECT_DOUBLE_EQ(rgb.info().colour().camera_to_srgb(7), -0.5);
    EXPECT_TRUE(rgb.info().colour().estimated());
    EXPECT_TRUE(rgb.info().colour().lens_shading());
    EXPECT_DOUBLE_EQ(rgb.info().colour().colour_temperature_k(), 3120);
    EXPECT_EQ(rgb.info().colour().transfer(), "srgb") << "display sRGB unless --rgb-transfer linear";
    EXPECT_EQ(rgb.image().encoding(), "rgb8");
    EXPECT_EQ(rgb.image().step(), 30u);
    const cv::Mat image = decodeImage(rgb.image());
    EXPECT_EQ(image.at<cv::Vec3b>(2, 2), cv::Vec3b(0, 128, 255));

    auto disparityMessage = subscriber.receive(std::chrono::seconds(5));
    ASSERT_TRUE(disparityMessage);
    const auto& disparity = std::get<v1::DisparityFrame>(*disparityMessage);
    EXPECT_EQ(disparity.disparity().encoding(), "32FC1");
    EXPECT_EQ(disparity.validity().encoding(), "mono8");
    EXPECT_EQ(decodeImage(disparity.disparity()).at<float>(5, 9), 3.25f);
    const cv::Mat validity = decodeImage(disparity.validity());
    EXPECT_EQ(validity.at<uint8_t>(2, 0), v1::DISPARITY_NONE);
    EXPECT_EQ(validity.at<uint8_t>(2, 1), v1::DISPARITY_FILLED);
    EXPECT_EQ(validity.at<uint8_t>(2, 5), v1::DISPARITY_MEASURED);
    EXPECT_EQ(disparity.max_disparity(), 64.f);
    EXPECT_DOUBLE_EQ(disparity.camera().fx(), 700);
    EXPECT_DOUBLE_EQ(disparity.camera().baseline_m(), 0.1);
    EXPECT_DOUBLE_EQ(disparity.camera().doffs(), 2.5);
    EXPECT_EQ(disparity.camera().frame_id(), "left_optical");
    EXPECT_TRUE(disparity.camera().native_geometry());
    // depth = fx * B / (d + doffs): 700 * 0.1 / (3.25 + 2.5) m at every pixel here.
    EXPECT_NEAR(disparity.camera().fx() * disparity.camera().baseline_m() / (3.25 + disparity.camera().doffs()), 12.17, 0.01);

    auto statsMessage = subscriber.receive(std::chrono::seconds(5));
    ASSERT_TRUE(statsMessage);
    const auto& received = std::get<v1::PipelineStats>(*statsMessage);
    EXPECT_TRUE(received.end_of_stream());
    EXPECT_EQ(received.defects_corrected(), 12u);
    ASSERT_EQ(received.stages_size(), 1);
    EXPECT_EQ(received.stages(0).stage(), "match");
    ASSERT_EQ(received.cameras_size(), 2);
    EXPECT_EQ(received.cameras(0).state(), "streaming");
    EXPECT_EQ(received.cameras(1).name(), "/dev/video1");
    EXPECT_EQ(received.cameras(1).state(), "lost");
    EXPECT_EQ(received.cameras(1).frames(), 90u);
    EXPECT_EQ(received.cameras(1).unpaired(), 3u);
    EXPECT_EQ(received.cameras(1).sensor_drops(), 2u);
    EXPECT_EQ(received.cameras(1).losses(), 1u);
    EXPECT_EQ(received.pair_skew().pairs(), 88u);
    EXPECT_DOUBLE_EQ(received.pair_skew().p99_abs_us(), 120);
    EXPECT_DOUBLE_EQ(received.pair_skew().drift_us_per_s(), -0.5);
    ASSERT_TRUE(received.has_auto_exposure());
    EXPECT_TRUE(received.auto_exposure().converged());
    EXPECT_DOUBLE_EQ(received.auto_exposure().level(), 0.148);
    EXPECT_DOUBLE_EQ(received.auto_exposure().exposure(), 20000);
    EXPECT_TRUE(received.auto_exposure().exposure_in_us());
    EXPECT_DOUBLE_EQ(received.auto_exposure().gain(), 3.5);
    EXPECT_EQ(received.auto_exposure().changes(), 7u);
}

TEST(Publisher, PublishingWithoutSubscribersReturnsAndLeavesTheSocketUsable) {
    TempDir dir;
    const PublisherOptions options = ipcOptions(dir, 2);
    ZmqPublisher publisher(options);
    for (uint64_t i = 0; i < 50; ++i) publisher.publish(frame(i));  // nobody listens: dropped
    FrameSubscriber subscriber(options.endpoint);
    ASSERT_EQ(publisher.waitForSubscribers(1, 5000), 1);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    publisher.publish(frame(50));
    auto message = subscriber.receive(std::chrono::seconds(5));
    ASSERT_TRUE(message);
    EXPECT_EQ(std::get<v1::RgbFrame>(*message).info().sequence(), 50u) << "earlier frames were not queued";
}

TEST(Publisher, SlowSubscriberLosesFramesButNotThePublisher) {
    TempDir dir;
    const PublisherOptions options = ipcOptions(dir, 4);
    ZmqPublisher publisher(options);
    FrameSubscriber subscriber(options.endpoint);
    ASSERT_EQ(publisher.waitForSubscribers(1, 5000), 1);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    for (uint64_t i = 0; i < 2000; ++i) publisher.publish(frame(i));  // nobody reads meanwhile
    int received = 0;
    while (subscriber.receive(std::chrono::milliseconds(300))) ++received;
    EXPECT_GT(received, 0);
    EXPECT_LT(received, 4000) << "the high-water mark must have dropped messages";
}

TEST(Publisher, BadEndpointIsNamed) {
    PublisherOptions options;
    options.endpoint = "tcp://not-an-address:x";
    try {
        ZmqPublisher publisher(options);
        FAIL();
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("cannot bind publish endpoint tcp://not-an-address:x"), std::string::npos);
    }
}

TEST(ImageMessage, RefusesInconsistentSizes) {
    v1::Image message;
    encodeImage(cv::Mat(4, 4, CV_8UC3, cv::Scalar::all(9)), message);
    message.set_height(5);
    EXPECT_THROW(decodeImage(message), std::invalid_argument);
    message.set_height(4);
    message.set_encoding("bgr8");
    EXPECT_THROW(decodeImage(message), std::invalid_argument);
}

TEST(Publisher, DepthAndRectifiedTopicsForACalibratedRig) {
    TempDir dir;
    PublisherOptions options = ipcOptions(dir, 16);
    options.camera = PublishedCamera{700, 700, 160, 120, 0.1, 2.5, "left", true};
    options.rectifiedCamera = PublishedCamera{700, 700, 150, 110, 0.1, 2.5, "left", false};
    options.depth = true;
    ZmqPublisher publisher(options);
    zmq::context_t context;
    zmq::socket_t sub(context, zmq::socket_type::sub);
    for (const char* topic : {"depth", "rectified_rgb", "rectified_disparity"}) sub.set(zmq::sockopt::subscribe, topic);
    sub.set(zmq::sockopt::rcvtimeo, 5000);
    sub.connect(options.endpoint);
    EXPECT_EQ(publisher.waitForSubscribers(1, 5000), 1) << "a subscriber of any topic counts, once";
    ProcessedFrame f = frame(3);
    f.rgbRectified = f.rgb.clone();
    f.disparityRectified = f.disparity;
    publisher.publish(f);
    std::map<std::string, std::string> received;
    for (int i = 0; i < 3; ++i) {
        zmq::message_t topic, payload;
        ASSERT_TRUE(sub.recv(topic));
        ASSERT_TRUE(sub.recv(payload));
        received[topic.to_string()] = payload.to_string();
    }
    v1::DepthFrame depth;
    ASSERT_TRUE(depth.ParseFromString(received["depth"]));
    const cv::Mat metres = decodeImage(depth.depth());
    EXPECT_NEAR(metres.at<float>(2, 5), 700 * 0.1 / (3.25 + 2.5), 1e-4) << "measured: fx B / (d + doffs)";
    EXPECT_TRUE(std::isnan(metres.at<float>(2, 1))) << "filled disparities are left out";
    EXPECT_TRUE(std::isnan(metres.at<float>(2, 0))) << "no disparity";
    EXPECT_EQ(depth.camera().frame_id(), "left");
    v1::DisparityFrame rectified;
    ASSERT_TRUE(rectified.ParseFromString(received["rectified_disparity"]));
    EXPECT_FALSE(rectified.camera().native_geometry());
    EXPECT_DOUBLE_EQ(rectified.camera().cx(), 150);
    v1::RgbFrame rgb;
    ASSERT_TRUE(rgb.ParseFromString(received["rectified_rgb"]));
    EXPECT_EQ(rgb.info().sequence(), 3u);
}

namespace {

long residentKiB() {
    std::ifstream status("/proc/self/status");
    std::string line;
    while (std::getline(status, line))
        if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
    return 0;
}

}  // namespace

// Issue: any local client could grow the daemon's memory without bound through subscriptions
// (measured: 400 topics of 50 KB, +440 MB, never returned).
TEST(Publisher, HostileSubscriptionsCostNoMemoryAndHurtNoOtherSubscriber) {
    TempDir dir;
    PublisherOptions options = ipcOptions(dir, 16);
    ZmqPublisher publisher(options);
    FrameSubscriber good(options.endpoint);
    ASSERT_EQ(publisher.waitForSubscribers(1, 5000), 1);
    const long before = residentKiB();
    zmq::context_t context;
    std::vector<zmq::socket_t> hostile;
    for (int client = 0; client < 4; ++client) {
        hostile.emplace_back(context, zmq::socket_type::sub);
        hostile.back().connect(options.endpoint);
        for (int i = 0; i < 100; ++i) {
            std::string topic(50000, 'x');
            topic += std::to_string(i);
            hostile.back().set(zmq::sockopt::subscribe, topic);  // far beyond the inbound limit
        }
    }
    zmq::socket_t many(context, zmq::socket_type::sub);
    many.connect(options.endpoint);
    for (int i = 0; i < 20000; ++i) many.set(zmq::sockopt::subscribe, "topic-" + std::to_string(i));  // small, unknown
    for (int i = 0; i < 50; ++i) {
        publisher.publish(frame(static_cast<uint64_t>(i)));
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    const long grown = residentKiB() - before;
    EXPECT_LT(grown, 30 * 1024) << "KiB; the hostile clients' subscriptions were 20 MB of topics and 20000 names";
    int frames = 0;
    while (auto message = good.receive(std::chrono::milliseconds(500)))
        if (std::holds_alternative<v1::RgbFrame>(*message)) ++frames;
    EXPECT_GE(frames, 10) << "the well-behaved subscriber still gets frames";
}

TEST(Publisher, EndpointsAreCheckedAndIpcSocketsOwned) {
    TempDir dir;
    auto bindError = [](const std::string& endpoint) {
        try {
            PublisherOptions options;
            options.endpoint = endpoint;
            ZmqPublisher publisher(options);
        } catch (const std::exception& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    EXPECT_NE(bindError("tcp://127.0.0.1:99999").find("port '99999' is not a number from 0 to 65535"), std::string::npos);
    EXPECT_NE(bindError("tcp://127.0.0.1:-1").find("port '-1'"), std::string::npos);
    const std::string endpoint = "ipc://" + (dir / "owned.ipc").string();
    {
        PublisherOptions options;
        options.endpoint = endpoint;
        ZmqPublisher first(options);
        EXPECT_NE(bindError(endpoint).find("in use by another process"), std::string::npos)
            << "a second daemon must not take the first one's subscribers";
    }
    EXPECT_FALSE(std::filesystem::exists(dir / "owned.ipc")) << "no stale socket left behind";
    // A stale socket file (its owner was killed) is replaced.
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un address {};
    address.sun_family = AF_UNIX;
    std::strcpy(address.sun_path, (dir / "owned.ipc").c_str());
    ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
    ::close(fd);
    ASSERT_TRUE(std::filesystem::exists(dir / "owned.ipc"));
    EXPECT_EQ(bindError(endpoint), "");
    writeFile(dir / "plain.ipc", "not a socket");
    EXPECT_NE(bindError("ipc://" + (dir / "plain.ipc").string()).find("exists and is not a socket"), std::string::npos);
}

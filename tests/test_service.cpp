// The daemon as a service, in this process: control endpoint (status, set, snapshot, record),
// the configuration re-read of SIGHUP, CURVE on the publisher, and config errors that name
// their file, line and key.
#include <gtest/gtest.h>

#include <fstream>
#include <thread>

#include <opencv2/imgcodecs.hpp>

#include "clients/subscriber.h"
#include "daemon/control.h"
#include "daemon/daemon.h"
#include "replay/recorder.h"
#include "replay/recording.h"
#include "temp_dir.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;

namespace {

const std::string kSample = std::string(STEREOISP_SOURCE_DIR) + "/data/sample/artl_p100.sisp";

// A daemon on the sample recording, looping at 20 fps, run on a thread of its own.
class RunningDaemon {
public:
    RunningDaemon(const TempDir& dir, std::vector<std::string> extra = {}, const std::string& recording = kSample) {
        std::vector<std::string> args{"--source", "replay:" + recording, "--rate", "20", "--loop",
                                      "--publish", "ipc://" + (dir / "frames.ipc").string(),
                                      "--control", "ipc://" + (dir / "control.ipc").string(),
                                      "--restorer", "fused-bilinear", "--threads", "1", "--stats-interval", "100"};
        args.insert(args.end(), extra.begin(), extra.end());
        daemon = std::make_unique<Daemon>(args);
        thread = std::thread([this] { exitStatus = daemon->run(); });
    }
    ~RunningDaemon() {
        daemon->stop();
        thread.join();
    }
    v1::ControlReply ask(const v1::ControlRequest& request) {
        return sendControlRequest(daemon->controlEndpoint(), request, 15000);
    }
    v1::DaemonStatus status() {
        v1::ControlRequest request;
        request.mutable_status();
        return ask(request).status();
    }
    // Waits until at least `count` pairs more than now have been published.
    bool waitForMorePairs(uint64_t count) {
        const uint64_t start = status().stats().pairs_published();
        for (int i = 0; i < 200; ++i) {
            if (status().stats().pairs_published() >= start + count) return true;
            std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
        return false;
    }
    // Whether an RGB frame made by `matcher` arrives within about 20 s.
    bool publishesFramesOf(const std::string& matcher) {
        FrameSubscriber subscriber(daemon->publishEndpoint());
        for (int i = 0; i < 100; ++i)
            if (auto message = subscriber.receive(std::chrono::milliseconds(200)))
                if (auto* rgb = std::get_if<v1::RgbFrame>(&*message); rgb && rgb->info().matcher() == matcher) return true;
        return false;
    }
    std::unique_ptr<Daemon> daemon;
    std::thread thread;
    int exitStatus = -1;
};

// A few pairs of linear raw (a sensor's domain, where the white balance is the daemon's): a
// textured grey scene, both views alike, under a warm light.
std::string linearRecording(const TempDir& dir) {
    SensorInfo sensor;
    sensor.width = 128;
    sensor.height = 96;
    sensor.format = BayerFormat(BayerFormat::Order::RGGB, 12);
    sensor.blackLevel = 256;
    sensor.whiteLevel = 4095;
    sensor.noise = {1e-3, 1e-5};
    sensor.colour = ColourMetadata{{1.8, 1, 1.4}, cv::Matx33d::eye(), false};
    const std::string path = (dir / "linear.sisp").string();
    RecorderOptions options;
    options.path = path;
    PairRecorder recorder(sensor, options);
    cv::RNG rng(3);
    for (int i = 0; i < 3; ++i) {
        RawPair pair;
        pair.primary.samples.resize(sensor.width * sensor.height);
        for (unsigned y = 0; y < sensor.height; ++y)
            for (unsigned x = 0; x < sensor.width; ++x) {
                const double level = 0.2 + 0.15 * std::sin(x * 0.3) * std::cos(y * 0.2) + rng.gaussian(0.01);
                const double tint = (x % 2 == 0 && y % 2 == 0) ? 1 / 1.8 : (x % 2 && y % 2) ? 1 / 1.4 : 1.0;
                pair.primary.samples[y * sensor.width + x] = static_cast<uint16_t>(256 + 3839 * std::clamp(level * tint, 0.0, 1.0));
            }
        pair.secondary = pair.primary;
        pair.primary.captured.monotonicNs = pair.secondary.captured.monotonicNs = (i + 1) * 50000000LL;
        recorder.append(pair);
    }
    return path;
}

v1::ControlRequest setRequest(const std::string& key, const std::string& value) {
    v1::ControlRequest request;
    request.mutable_set()->set_key(key);
    request.mutable_set()->set_value(value);
    return request;
}

}  // namespace

TEST(Service, ControlSetChangesTheMatcherLiveAndRefusesWhatNeedsARestart) {
    TempDir dir;
    RunningDaemon running(dir);
    ASSERT_TRUE(running.waitForMorePairs(2));
    EXPECT_EQ(running.status().matcher(), "sgbm-raw");
    EXPECT_EQ(running.status().source_state(), "streaming");

    const v1::ControlReply changed = running.ask(setRequest("matcher", "sgbm-raw-8path"));
    ASSERT_TRUE(changed.ok()) << changed.error();
    EXPECT_EQ(running.status().matcher(), "sgbm-raw-8path");
    // The frames say so too, and keep coming.
    EXPECT_TRUE(running.publishesFramesOf("sgbm-raw-8path")) << "no frame was made by the new matcher";

    const v1::ControlReply refused = running.ask(setRequest("publish", "ipc:///tmp/elsewhere.ipc"));
    EXPECT_FALSE(refused.ok());
    EXPECT_NE(refused.error().find("publish cannot change while the daemon runs"), std::string::npos) << refused.error();
    const v1::ControlReply bad = running.ask(setRequest("matcher", "no-such-matcher"));
    EXPECT_FALSE(bad.ok());
    EXPECT_NE(bad.error().find("no-such-matcher"), std::string::npos) << bad.error();
    EXPECT_EQ(running.status().matcher(), "sgbm-raw-8path") << "a refused change changes nothing";
    const v1::ControlReply unknown = running.ask(setRequest("no-such-key", "1"));
    EXPECT_FALSE(unknown.ok());
    EXPECT_TRUE(running.waitForMorePairs(2)) << "the stream went on through all of it";
}

// A live model change rebuilds the restorer only: the matcher (the same for every model since
// session 28) stays, and the stream goes on.
TEST(Service, SettingTheQualityModelLiveKeepsTheMatcherAndTheStream) {
    TempDir dir;
    RunningDaemon running(dir);
    ASSERT_TRUE(running.waitForMorePairs(2));
    const v1::ControlReply network = running.ask(setRequest("restorer", "fused-demosaicnet"));
    ASSERT_TRUE(network.ok()) << network.error();
    const v1::ControlReply quality = running.ask(setRequest("model", "quality"));
    ASSERT_TRUE(quality.ok()) << quality.error();
    EXPECT_NE(running.status().model().find("quality"), std::string::npos) << running.status().model();
    EXPECT_EQ(running.status().matcher(), "sgbm-raw");
    EXPECT_TRUE(running.publishesFramesOf("sgbm-raw"));
    EXPECT_TRUE(running.waitForMorePairs(2));
}

TEST(Service, SnapshotAndRecordingThroughTheControlEndpoint) {
    TempDir dir;
    RunningDaemon running(dir);
    ASSERT_TRUE(running.waitForMorePairs(1));

    v1::ControlRequest snapshot;
    snapshot.mutable_snapshot()->set_directory(dir.path().string());
    const v1::ControlReply taken = running.ask(snapshot);
    ASSERT_TRUE(taken.ok()) << taken.error();
    ASSERT_EQ(taken.files_size(), 4);
    const cv::Mat rgb = cv::imread(taken.files(0));
    const cv::Mat disparity = cv::imread(taken.files(1), cv::IMREAD_UNCHANGED);
    EXPECT_EQ(rgb.size(), cv::Size(346, 276));
    EXPECT_EQ(disparity.type(), CV_16UC1);
    EXPECT_GT(cv::countNonZero(disparity), 346 * 276 / 2);
    RecordingReader raw(taken.files(3));
    EXPECT_EQ(raw.size(), 1u);

    v1::ControlRequest badSnapshot;
    badSnapshot.mutable_snapshot()->set_directory((dir / "missing").string());
    EXPECT_FALSE(running.ask(badSnapshot).ok());

    v1::ControlRequest start;
    start.mutable_record_start()->set_path((dir / "live.sisp").string());
    ASSERT_TRUE(running.ask(start).ok());
    EXPECT_TRUE(running.status().recording());
    EXPECT_FALSE(running.ask(start).ok()) << "one recording at a time";
    ASSERT_TRUE(running.waitForMorePairs(6));  // up to three were in flight when it started
    v1::ControlRequest stop;
    stop.mutable_record_stop();
    const v1::ControlReply stopped = running.ask(stop);
    ASSERT_TRUE(stopped.ok()) << stopped.error();
    EXPECT_FALSE(running.status().recording());
    RecordingReader recorded((dir / "live.sisp").string());
    EXPECT_GE(recorded.size(), 3u);
    EXPECT_FALSE(running.ask(stop).ok()) << "nothing left to stop";
}

TEST(Service, AReloadReReadsTheConfigFileAppliesTheLiveKeysAndKeepsTheRest) {
    TempDir dir;
    const std::string config = (dir / "stereoispd.conf").string();
    std::ofstream(config) << "matcher = sgbm-raw\nstats-interval = 100\n";
    RunningDaemon running(dir, {"--config", config});
    ASSERT_TRUE(running.waitForMorePairs(2));
    const std::string endpoint = running.status().publish_endpoint();

    std::ofstream(config, std::ios::trunc) << "matcher = sgbm-raw-8path\nstats-interval = 100\nhwm = 4\n";
    running.daemon->reload();
    const v1::DaemonStatus after = running.status();
    EXPECT_EQ(after.matcher(), "sgbm-raw-8path");
    EXPECT_EQ(after.reloads(), 1u);
    EXPECT_EQ(after.publish_endpoint(), endpoint);
    EXPECT_TRUE(running.waitForMorePairs(2)) << "frames keep flowing through a reload";

    std::ofstream(config, std::ios::trunc) << "matcher = sgbm-raw\nhwm = lots\n";
    running.daemon->reload();  // refused as a whole, with the line named in the log
    EXPECT_EQ(running.status().matcher(), "sgbm-raw-8path");
    EXPECT_EQ(running.status().reloads(), 1u);
}

// The automatic white balance's estimator changes while the daemon runs; one that cannot be
// loaded is refused and the running one stays.
TEST(Service, TheWhiteBalanceEstimatorIsALiveSetting) {
    TempDir dir;
    RunningDaemon running(dir, {"--white-balance", "auto", "--max-disparity", "16"}, linearRecording(dir));
    ASSERT_TRUE(running.waitForMorePairs(2));
    auto awbSetting = [&] {
        v1::ControlRequest request;
        request.mutable_get();
        const v1::ControlReply reply = running.ask(request);
        for (const v1::Setting& setting : reply.settings())
            if (setting.key() == "awb-model") return setting;
        return v1::Setting();
    };
    EXPECT_TRUE(awbSetting().live());
    EXPECT_EQ(awbSetting().value(), "");
    const std::string missing = (dir / "missing.awb").string();
    const v1::ControlReply refused = running.ask(setRequest("awb-model", missing));
    EXPECT_FALSE(refused.ok());
    EXPECT_NE(refused.error().find(missing), std::string::npos) << refused.error();
    EXPECT_EQ(awbSetting().value(), "");
    const std::string imx219 = std::string(STEREOISP_SOURCE_DIR) + "/models/weights/awb_imx219.awb";
    const v1::ControlReply changed = running.ask(setRequest("awb-model", imx219));
    ASSERT_TRUE(changed.ok()) << changed.error();
    EXPECT_EQ(awbSetting().value(), imx219);
    EXPECT_TRUE(running.waitForMorePairs(2)) << "frames keep flowing with the new estimator";
}

TEST(Service, AControlEndpointCannotBeTakenFromALiveDaemon) {
    TempDir dir;
    RunningDaemon running(dir);
    std::vector<std::string> args{"--source", "replay:" + kSample, "--publish", "ipc://" + (dir / "other.ipc").string(),
                                  "--control", running.daemon->controlEndpoint(), "--restorer", "bilinear"};
    try {
        Daemon second(args);
        FAIL() << "a second daemon took the control endpoint";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("in use by another process"), std::string::npos) << e.what();
    }
    EXPECT_EQ(running.status().source_state(), "streaming");
}

TEST(Service, ConfigFileErrorsNameTheFileTheLineAndTheKey) {
    TempDir dir;
    const std::string config = (dir / "bad.conf").string();
    std::ofstream(config) << "# comment\nmatcher = sgbm-raw\nthreads = lots\n";
    CommandLine cli = daemonCommandLine();
    const char* argv[] = {"stereoispd", "--source", "replay:x.sisp"};
    cli.parse(3, argv, 1);
    cli.mergeFile(config);
    try {
        parseDaemonConfig(cli);
        FAIL() << "threads = lots was taken";
    } catch (const UsageError& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find(config + " line 3"), std::string::npos) << what;
        EXPECT_NE(what.find("'threads'"), std::string::npos) << what;
    }
    CommandLine levels = daemonCommandLine();
    const char* badLevel[] = {"stereoispd", "--source", "replay:x.sisp", "--log-level", "loud"};
    levels.parse(5, badLevel, 1);
    EXPECT_THROW(parseDaemonConfig(levels), UsageError);
}

TEST(Curve, OnlyAListedClientReceivesAndPlainOrUnknownClientsGetNothing) {
    const CurveKeyPair server = generateCurveKeyPair(), client = generateCurveKeyPair(), stranger = generateCurveKeyPair();
    PublisherOptions options;
    options.endpoint = "tcp://127.0.0.1:0";
    options.curve = CurveServerConfig{server, {client.publicKey}};
    ZmqPublisher publisher(options);
    FrameSubscriber listed(publisher.endpoint(), {server.publicKey, client});
    FrameSubscriber plain(publisher.endpoint());
    FrameSubscriber unknown(publisher.endpoint(), {server.publicKey, stranger});
    PipelineSnapshot stats;
    stats.published = 7;
    int received = 0;
    for (int i = 0; i < 40 && received == 0; ++i) {
        publisher.publishStats(stats);
        if (listed.receive(std::chrono::milliseconds(50))) ++received;
    }
    EXPECT_GT(received, 0) << "the client with a listed key got nothing";
    for (int i = 0; i < 10; ++i) publisher.publishStats(stats);
    EXPECT_FALSE(plain.receive(std::chrono::milliseconds(300))) << "a client without CURVE received";
    EXPECT_FALSE(unknown.receive(std::chrono::milliseconds(300))) << "a client whose key is not listed received";
}

TEST(Curve, BindingBeyondLoopbackNeedsKeys) {
    PublisherOptions options;
    options.endpoint = "tcp://0.0.0.0:0";
    try {
        ZmqPublisher publisher(options);
        FAIL() << "bound every interface without encryption";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("--curve-secret"), std::string::npos) << e.what();
    }
    EXPECT_TRUE(isLocalEndpoint("tcp://127.0.0.1:5560"));
    EXPECT_TRUE(isLocalEndpoint("tcp://[::1]:5560"));
    EXPECT_TRUE(isLocalEndpoint("ipc:///run/stereoispd/frames.ipc"));
    EXPECT_FALSE(isLocalEndpoint("tcp://*:5560"));
    EXPECT_FALSE(isLocalEndpoint("tcp://192.168.1.4:5560"));
}

TEST(Curve, KeyFilesRoundTripAndBadOnesAreNamed) {
    TempDir dir;
    const CurveKeyPair keys = generateCurveKeyPair();
    writeCurveKeyFiles((dir / "daemon.key").string(), keys);
    const CurveKeyPair secret = readCurveKeyFile((dir / "daemon.key").string(), true);
    EXPECT_EQ(secret.publicKey, keys.publicKey);
    EXPECT_EQ(secret.secretKey, keys.secretKey);
    EXPECT_EQ(readCurveKeyFile((dir / "daemon.key.pub").string(), false).publicKey, keys.publicKey);
    EXPECT_THROW(readCurveKeyFile((dir / "daemon.key.pub").string(), true), std::runtime_error);
    EXPECT_EQ(std::filesystem::status(dir / "daemon.key").permissions() & std::filesystem::perms::group_read,
              std::filesystem::perms::none);
    std::ofstream(dir / "bad.pub") << "public = not-a-key\n";
    try {
        readCurveKeyFile((dir / "bad.pub").string(), false);
        FAIL();
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("line 1"), std::string::npos) << e.what();
    }
    EXPECT_THROW(readCurveAllowedClients((dir / "daemon.key").string()), std::runtime_error) << "a secret is no client list";
}

TEST(Publisher, AStatsOnlySubscriberCountsForWaitSubscribers) {
    PublisherOptions options;
    options.endpoint = "tcp://127.0.0.1:0";
    ZmqPublisher publisher(options);
    zmq::context_t context(1);
    zmq::socket_t watcher(context, zmq::socket_type::sub);
    watcher.set(zmq::sockopt::subscribe, "stats");
    watcher.connect(publisher.endpoint());
    EXPECT_EQ(publisher.waitForSubscribers(1, 5000), 1);
    FrameSubscriber viewer(publisher.endpoint());  // rgb, disparity and stats: one more subscriber, not three
    EXPECT_EQ(publisher.waitForSubscribers(2, 5000), 2);
}

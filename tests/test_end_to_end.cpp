// The real programs, end to end: `stereoisp synth` makes a recording from Middlebury 2014,
// `stereoispd` replays it through the pipeline and publishes over a real ZeroMQ ipc socket,
// `stereoisp sub` writes what it receives; the images are then scored against the ground
// truth stored in the recording.
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <iterator>
#include <random>
#include <regex>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "isp/calibration_file.h"
#include "isp/demosaic.h"
#include "isp/mosaic.h"
#include "isp/noise.h"
#include "notify_listener.h"
#include "offline/metrics.h"
#include "process.h"
#include "recording_fixture.h"
#include "replay/recorder.h"
#include "vignette.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;
using namespace std::chrono_literals;

namespace {

const std::string kDaemon = STEREOISPD_PATH;
const std::string kTool = STEREOISP_PATH;
const std::filesystem::path kData = STEREOISP_DATA_DIR;

// Disparity bounds for SGBM on binned raw at P100 over the 9 Middlebury 2014 quarter scenes,
// all cropped to 346x276 with one search range of 178 px. Measured when this test was written:
// mean EPE 4.5 px, per scene 1.5-4.7 px and 15.2 px on Jadeplant (disparities up to 160 px
// in a 346 px wide image); density 39-88 %. A matcher or warp off by the binning factor
// gives a mean EPE above 15 px.
constexpr double kMeanEpeBoundPx = 6.0;
constexpr double kSceneEpeBoundPx = 20.0;
constexpr double kDensityBoundPercent = 30.0;

std::string fileName(const char* stem, int i, const char* suffix = "") {
    char name[64];
    std::snprintf(name, sizeof name, "%s_%06d%s.png", stem, i, suffix);
    return name;
}

class EndToEnd : public ::testing::Test {
protected:
    static void SetUpTestSuite() {
        dir_ = std::make_unique<TempDir>();
        const ProcessResult synth =
            runProcess({kTool, "synth", (kData / "stereo/middlebury2014q").string(), "--out", recording().string(),
                        "--condition", "P100"},
                       *dir_ / "synth");
        ASSERT_EQ(synth.status, 0) << synth.err;
        ASSERT_NE(synth.out.find("wrote 9 record(s)"), std::string::npos) << synth.out;
    }
    static void TearDownTestSuite() { dir_.reset(); }
    static std::filesystem::path recording() { return *dir_ / "middlebury2014q_P100.sisp"; }

    struct Run {
        ProcessResult daemon, subscriber;
    };
    // Starts the subscriber, then the daemon, which waits for it; returns both results.
    Run run(const std::filesystem::path& file, const std::filesystem::path& out, std::vector<std::string> extra = {}) {
        const std::string endpoint = "ipc://" + (*dir_ / "stream.ipc").string();
        ChildProcess sub({kTool, "sub", endpoint, "--out", out.string(), "--timeout", "60"}, out.string() + "-sub");
        std::vector<std::string> args{kDaemon, "--source", "replay:" + file.string(), "--rate", "max",
                                      "--publish", endpoint, "--wait-subscribers", "1", "--wait-timeout", "30"};
        args.insert(args.end(), extra.begin(), extra.end());
        ChildProcess daemon(args, out.string() + "-daemon");
        Run result;
        result.daemon = daemon.wait(300s);
        result.subscriber = sub.wait(60s);
        return result;
    }
    static inline std::unique_ptr<TempDir> dir_;
};

// stereoispd (default restorer) on `recording`, `stereoisp sub` writing what arrives; the mean
// PSNR of the published RGB against the truth `reference` stores, every pixel counted; -1 when
// a frame is missing.
double meanPsnrThroughDaemon(const TempDir& dir, const std::string& name, const std::filesystem::path& recording,
                             RecordingReader& reference, std::vector<std::string> extra) {
    const std::string endpoint = "ipc://" + (dir / (name + ".ipc")).string();
    ChildProcess sub({kTool, "sub", endpoint, "--out", (dir / name).string(), "--timeout", "60"}, dir / (name + "-sub"));
    // --hwm: a replay at full rate must not outrun a subscriber writing PNGs on a loaded machine
    // (ZeroMQ drops what exceeds the high-water mark; CI lost a last frame so once).
    std::vector<std::string> args{kDaemon, "--source", "replay:" + recording.string(), "--rate", "max", "--publish",
                                  endpoint, "--wait-subscribers", "1", "--wait-timeout", "30", "--hwm", "10000"};
    args.insert(args.end(), extra.begin(), extra.end());
    const ProcessResult daemon = runProcess(args, dir / (name + "-daemon"), 300s);
    const ProcessResult subscriber = sub.wait(60s);
    EXPECT_EQ(daemon.status, 0) << daemon.err;
    EXPECT_NE(subscriber.out.find("received " + std::to_string(reference.size()) + " frames"), std::string::npos)
        << name << ": " << subscriber.out << subscriber.err;
    double mean = 0;
    for (std::size_t i = 0; i < reference.size(); ++i) {
        const RawPair pair = reference.read(i);
        cv::Mat bgr = cv::imread((dir / name / fileName("rgb", static_cast<int>(i))).string(), cv::IMREAD_COLOR), rgb;
        if (bgr.empty()) return -1.0;
        cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
        mean += psnr8(rgb, pair.truth->primaryRgb, 0) / static_cast<double>(reference.size());
    }
    return mean;
}

// The nine Middlebury 2014 quarter scenes at LP100, cropped to one size, as `stereoisp synth`
// writes them (linear raw with its colour metadata and the truth), in `dir`.
std::filesystem::path synthesiseLp100(const TempDir& dir, std::vector<std::string> extra = {}) {
    const auto file = dir / "lp100.sisp";
    std::vector<std::string> args{kTool, "synth", (kData / "stereo/middlebury2014q").string(), "--out",
                                  file.string(), "--condition", "LP100", "--crop", "346x276"};
    args.insert(args.end(), extra.begin(), extra.end());
    const ProcessResult synth = runProcess(args, dir / "synth");
    EXPECT_EQ(synth.status, 0) << synth.err;
    return file;
}

// Every record of `reader` through `change`, into a new recording at `path` with the same sensor
// (or as `changeSensor` leaves it).
void rewriteRecording(RecordingReader& reader, const std::filesystem::path& path, const std::string& provenance,
                      const std::function<void(RawPair&)>& change,
                      const std::function<void(SensorInfo&)>& changeSensor = [](SensorInfo&) {}) {
    RecorderOptions options;
    options.path = path;
    options.provenance = provenance;
    SensorInfo sensor = reader.sensor();
    changeSensor(sensor);
    PairRecorder recorder(sensor, options);
    for (std::size_t i = 0; i < reader.size(); ++i) {
        RawPair pair = reader.read(i);
        change(pair);
        recorder.append(pair);
    }
}

}  // namespace

TEST_F(EndToEnd, EveryPairArrivesInOrderAndScoresAboveBilinear) {
    const std::filesystem::path out = *dir_ / "out";
    const Run result = run(recording(), out);
    ASSERT_FALSE(result.daemon.timedOut);
    EXPECT_EQ(result.daemon.status, 0) << result.daemon.err;
    EXPECT_EQ(result.subscriber.status, 0) << result.subscriber.out << result.subscriber.err;
    EXPECT_NE(result.subscriber.out.find("received 9 frames"), std::string::npos) << result.subscriber.out;
    EXPECT_EQ(result.subscriber.out.find("lost"), std::string::npos) << result.subscriber.out;
    EXPECT_EQ(result.subscriber.out.find("out of order"), std::string::npos) << result.subscriber.out;

    RecordingReader reader(recording());
    ASSERT_EQ(reader.size(), 9u);
    const SensorInfo& sensor = reader.sensor();
    double epeSum = 0;
    for (int i = 0; i < 9; ++i) {
        const RawPair pair = reader.read(static_cast<std::size_t>(i));
        ASSERT_TRUE(pair.truth);
        cv::Mat bgr = cv::imread((out / fileName("rgb", i)).string(), cv::IMREAD_COLOR);
        ASSERT_FALSE(bgr.empty()) << "missing " << fileName("rgb", i);
        ASSERT_EQ(bgr.size(), cv::Size(static_cast<int>(sensor.width), static_cast<int>(sensor.height)));
        cv::Mat rgb;
        cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);

        const cv::Mat noisy = normaliseSamples(pair.primary.samples, sensor.width, sensor.height, sensor.blackLevel,
                                               sensor.whiteLevel);
        const double bilinear = psnr8(demosaicBilinear(noisy, sensor.format), pair.truth->primaryRgb);
        const double published = psnr8(rgb, pair.truth->primaryRgb);
        EXPECT_GE(published, bilinear) << pair.scene;

        const cv::Mat kitti = cv::imread((out / fileName("disparity", i)).string(), cv::IMREAD_UNCHANGED);
        ASSERT_EQ(kitti.type(), CV_16UC1);
        ASSERT_FALSE(cv::imread((out / fileName("disparity", i, "_color")).string()).empty());
        cv::Mat disparity;
        kitti.convertTo(disparity, CV_32F, 1.0 / 256);
        const StereoScores scores = scoreDisparity(disparity, cv::Mat(kitti > 0), pair.truth->disparity);
        EXPECT_LT(scores.epe, kSceneEpeBoundPx) << pair.scene;
        EXPECT_GT(scores.density, kDensityBoundPercent) << pair.scene;
        epeSum += scores.epe;
        std::printf("  %-11s bilinear %.2f dB  published %.2f dB  EPE %.2f px  D1 %.1f %%  density %.1f %%\n",
                    pair.scene.c_str(), bilinear, published, scores.epe, scores.d1, scores.density);
    }
    std::printf("  mean EPE %.2f px\n", epeSum / 9);
    EXPECT_LT(epeSum / 9, kMeanEpeBoundPx);
}

// The learned stereo restorer through the real daemon with its shipped weights: every pair
// published, each better than bilinear demosaicking of the noisy primary.
TEST_F(EndToEnd, TheLearnedStereoRestorerPublishesEveryPairAboveBilinear) {
    const std::filesystem::path out = *dir_ / "learned-out";
    const Run result = run(recording(), out, {"--restorer", "fused-stereonet"});
    ASSERT_FALSE(result.daemon.timedOut);
    EXPECT_EQ(result.daemon.status, 0) << result.daemon.err;
    EXPECT_NE(result.daemon.err.find("fused_stereo_u3w16.sispnet"), std::string::npos) << result.daemon.err;
    EXPECT_NE(result.subscriber.out.find("received 9 frames"), std::string::npos) << result.subscriber.out;
    RecordingReader reader(recording());
    const SensorInfo& sensor = reader.sensor();
    for (int i = 0; i < 9; ++i) {
        const RawPair pair = reader.read(static_cast<std::size_t>(i));
        cv::Mat bgr = cv::imread((out / fileName("rgb", i)).string(), cv::IMREAD_COLOR);
        ASSERT_FALSE(bgr.empty()) << "missing " << fileName("rgb", i);
        cv::Mat rgb;
        cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
        const cv::Mat noisy = normaliseSamples(pair.primary.samples, sensor.width, sensor.height, sensor.blackLevel,
                                               sensor.whiteLevel);
        EXPECT_GT(psnr8(rgb, pair.truth->primaryRgb), psnr8(demosaicBilinear(noisy, sensor.format), pair.truth->primaryRgb))
            << pair.scene;
    }
}

TEST_F(EndToEnd, TruncatedRecordingPublishesEveryIntactPairThenFailsClearly) {
    const std::string bytes = readFile(recording());
    const std::filesystem::path cut = *dir_ / "cut.sisp";
    writeFile(cut, bytes.substr(0, bytes.size() * 6 / 10));  // kill -9 in the middle of a record
    RecordingReader reader(cut);
    const std::size_t intact = reader.size();
    ASSERT_GT(intact, 2u);

    const std::filesystem::path out = *dir_ / "cut-out";
    const Run result = run(cut, out);
    EXPECT_EQ(result.daemon.status, 1);
    EXPECT_NE(result.daemon.err.find("torn tail"), std::string::npos) << result.daemon.err;
    EXPECT_NE(result.subscriber.out.find("received " + std::to_string(intact) + " frames"), std::string::npos)
        << result.subscriber.out;
    EXPECT_NE(result.subscriber.out.find("stream ended with an error"), std::string::npos);
    for (std::size_t i = 0; i < intact; ++i) EXPECT_TRUE(std::filesystem::exists(out / fileName("rgb", static_cast<int>(i))));
}

TEST_F(EndToEnd, CorruptedRecordSkipsOnlyThatPair) {
    std::string bytes = readFile(recording());
    bytes[bytes.size() / 2] ^= 0x04;  // a bit flip in the middle of record 4
    const std::filesystem::path flipped = *dir_ / "flipped.sisp";
    writeFile(flipped, bytes);
    const ProcessResult info = runProcess({kTool, "info", flipped.string()}, *dir_ / "info-flipped");
    EXPECT_EQ(info.status, 1);
    EXPECT_NE(info.out.find("records:     8"), std::string::npos) << info.out;
    EXPECT_NE(info.out.find("checksum mismatch"), std::string::npos) << info.out;
    EXPECT_NE(info.err.find("is damaged"), std::string::npos);

    const Run result = run(flipped, *dir_ / "flipped-out");
    EXPECT_EQ(result.daemon.status, 1);
    EXPECT_NE(result.subscriber.out.find("received 8 frames"), std::string::npos) << result.subscriber.out;
}

TEST_F(EndToEnd, SigtermDrainsAndExitsZero) {
    const std::string endpoint = "ipc://" + (*dir_ / "sigterm.ipc").string();
    const std::filesystem::path out = *dir_ / "sigterm-out";
    ChildProcess sub({kTool, "sub", endpoint, "--out", out.string(), "--timeout", "60"}, out.string() + "-sub");
    ChildProcess daemon({kDaemon, "--source", "replay:" + recording().string(), "--rate", "20", "--loop", "--publish",
                         endpoint, "--wait-subscribers", "1"},
                        out.string() + "-daemon");
    // Let it run until the subscriber has written frames (bounded), then ask it to stop.
    for (int i = 0; i < 600 && !std::filesystem::exists(out / fileName("rgb", 3)); ++i) std::this_thread::sleep_for(50ms);
    daemon.signal(SIGTERM);
    const ProcessResult d = daemon.wait(60s);
    const ProcessResult s = sub.wait(60s);
    EXPECT_EQ(d.status, 0) << d.err;
    EXPECT_NE(d.err.find("SIGTERM received"), std::string::npos) << d.err;
    EXPECT_EQ(s.status, 0) << s.out;
    EXPECT_NE(s.out.find("end of stream"), std::string::npos) << s.out;
}

TEST_F(EndToEnd, PythonExampleSubscriberReadsTheStream) {
    const std::string endpoint = "ipc://" + (*dir_ / "python.ipc").string();
    const std::filesystem::path out = *dir_ / "python-out";
    ::setenv("PYTHONPATH", STEREOISP_PYTHON_DIR, 1);
    ChildProcess sub({"/usr/bin/python3", STEREOISP_PYTHON_EXAMPLE, endpoint, "--out", out.string()}, out.string() + "-sub");
    ChildProcess daemon({kDaemon, "--source", "replay:" + recording().string(), "--rate", "max", "--publish", endpoint,
                         "--wait-subscribers", "1"},
                        out.string() + "-daemon");
    const ProcessResult d = daemon.wait(120s);
    const ProcessResult s = sub.wait(60s);
    EXPECT_EQ(d.status, 0) << d.err;
    EXPECT_EQ(s.status, 0) << s.out << s.err;
    EXPECT_NE(s.out.find("end of stream after 9 pairs"), std::string::npos) << s.out;
    EXPECT_NE(s.out.find("rgb      8  346x276 rgb8"), std::string::npos) << s.out;
    EXPECT_TRUE(std::filesystem::exists(out / "rgb_000008.ppm"));
}

TEST(Evaluation, ProtocolRowsJsonAndDeterminism) {
    // The shipped single-view model on Middlebury 2003 cones (val split) at P10.
    TempDir dir;
    const std::vector<std::string> args{kTool, "eval", (kData / "stereo/middlebury2003").string(), "--single",
                                        STEREOISP_SINGLE_MODEL, "--condition", "P10", "--split", "val (cones)"};
    auto runWithJson = [&](const std::string& name) {
        std::vector<std::string> a = args;
        a.insert(a.end(), {"--json", (dir / name).string(), "--dump", (dir / "dump").string()});
        return runProcess(a, dir / name, 300s);
    };
    const ProcessResult first = runWithJson("a.json");
    ASSERT_EQ(first.status, 0) << first.err;
    EXPECT_NE(first.out.find("protocol v1"), std::string::npos);
    const ProcessResult second = runWithJson("b.json");
    ASSERT_EQ(second.status, 0) << second.err;
    const std::string json = readFile(dir / "a.json");
    EXPECT_EQ(json, readFile(dir / "b.json")) << "two runs must give the same numbers";
    for (const char* key : {"\"protocol\": \"v1\"", "\"condition\": \"P10\"", "\"split\": \"val (cones)\"",
                            "\"images\": 1", "\"per_image\"", "\"stereo\": {\"raw\"", "\"rgb\""})
        EXPECT_NE(json.find(key), std::string::npos) << key << " in " << json;
    auto rowPsnr = [&](const std::string& row) {
        const auto at = json.find("\"" + row + "\": {\"psnr\": ");
        EXPECT_NE(at, std::string::npos) << row;
        return at == std::string::npos ? 0.0 : std::stod(json.substr(at + row.size() + 13));
    };
    const double bilinear = rowPsnr("bilinear"), single = rowPsnr("single"), same = rowPsnr("same"),
                 oracle = rowPsnr("oracle"), gt = rowPsnr("stereo-gt");
    EXPECT_GT(single, bilinear + 2.0);
    EXPECT_GT(oracle, single);
    EXPECT_GT(same, single);
    EXPECT_GT(gt, single);
    EXPECT_LE(same, oracle + 0.2) << "a fusion cannot beat twice the photons by much";
    EXPECT_LE(rowPsnr("same-visible"), same + 0.05) << "the second view where the secondary sees the scene";
    EXPECT_GT(rowPsnr("same-visible"), single);
    EXPECT_TRUE(std::filesystem::exists(dir / "dump/middlebury2003_cones_P10.png"));
}

TEST(Evaluation, StereoOnlyScoresMatchingWithoutANetwork) {
    TempDir dir;
    const ProcessResult run = runProcess({kTool, "eval", "--stereo-only", (kData / "stereo/middlebury2003").string(),
                                          "--condition", "P100", "--matcher", "sgbm-raw-8path", "--json",
                                          (dir / "s.json").string()},
                                         dir / "s", 120s);
    ASSERT_EQ(run.status, 0) << run.err;
    EXPECT_NE(run.out.find("raw P100, measured"), std::string::npos) << run.out;
    EXPECT_EQ(run.out.find("PSNR"), std::string::npos) << "no restoration rows" << run.out;
    const std::string json = readFile(dir / "s.json");
    for (const char* key : {"\"rows\": {}", "\"stereo\": {\"raw\"", "\"raw_filled\"", "\"matcher\": \"sgbm-raw-8path\""})
        EXPECT_NE(json.find(key), std::string::npos) << key << " in " << json;
    const ProcessResult bad = runProcess({kTool, "eval", "--stereo-only", (kData / "stereo/middlebury2003").string(),
                                          "--rows", "single"},
                                         dir / "bad", 60s);
    EXPECT_EQ(bad.status, 2);
    EXPECT_NE(bad.err.find("--stereo-only runs section 3 alone"), std::string::npos) << bad.err;
}

TEST(NoiseCalibration, FitsTheModelARecordingOfAStillSceneWasMadeWith) {
    TempDir dir;
    const std::string still = (dir / "still.sisp").string();
    const ProcessResult synth = runProcess({kTool, "synth", (kData / "stereo/middlebury2003").string(), "--condition",
                                            "P100", "--repeat", "6", "--out", still},
                                           dir / "synth", 120s);
    ASSERT_EQ(synth.status, 0) << synth.err;
    const ProcessResult fit = runProcess({kTool, "noise", still}, dir / "noise", 120s);
    ASSERT_EQ(fit.status, 0) << fit.err;
    auto valueAfter = [&](const std::string& key) {
        const auto at = fit.out.find(key);
        EXPECT_NE(at, std::string::npos) << key << " in " << fit.out;
        return at == std::string::npos ? 0.0 : std::stod(fit.out.substr(at + key.size()));
    };
    const double recorded = valueAfter("recorded   a="), fitted = valueAfter("noise-a = ");
    EXPECT_NEAR(fitted, recorded, 0.05 * recorded) << fit.out;
    const ProcessResult one = runProcess({kTool, "noise", still, "--max-frames", "1"}, dir / "one", 60s);
    EXPECT_EQ(one.status, 2);
    // Beside it, a tuned sensor's profile (what stereoispd --tuning would start from).
    const ProcessResult tuned = runProcess({kTool, "noise", still, "--max-frames", "3", "--tuning", "imx219"}, dir / "t", 60s);
    ASSERT_EQ(tuned.status, 0) << tuned.err;
    EXPECT_NE(tuned.out.find("tuning     a=0.0002055 b=0 at unity gain"), std::string::npos) << tuned.out;
}

namespace {

// 16 captures of a still ramp (256x192 RGGB12) at `gain`, each camera with its own noise.
void writeStillScene(const std::string& path, double gain, const NoiseParams& primaryNoise,
                     const NoiseParams& secondaryNoise, std::mt19937_64& rng) {
    SensorInfo sensor;
    sensor.width = 256, sensor.height = 192;
    sensor.format = BayerFormat(BayerFormat::Order::RGGB, 12);
    sensor.blackLevel = 256, sensor.whiteLevel = 4095;
    cv::Mat scene(192, 256, CV_32FC1);
    for (int y = 0; y < scene.rows; ++y)
        for (int x = 0; x < scene.cols; ++x) scene.at<float>(y, x) = 0.02f + 0.78f * x / scene.cols + 0.02f * (y % 3);
    RecordingWriter writer(path, headerForSensor(sensor, {}));
    for (int i = 0; i < 16; ++i) {
        RawPair pair;
        pair.sequence = static_cast<uint64_t>(i);
        for (RawFrame* frame : {&pair.primary, &pair.secondary}) {
            cv::Mat noisy = scene.clone();
            addNoise(noisy, frame == &pair.primary ? primaryNoise : secondaryNoise, rng);
            for (int y = 0; y < noisy.rows; ++y)
                for (int x = 0; x < noisy.cols; ++x)
                    frame->samples.push_back(static_cast<uint16_t>(
                        std::clamp(std::lround(256 + noisy.at<float>(y, x) * (4095 - 256)), 0L, 4095L)));
            frame->controls.analogueGain = gain;
        }
        writer.append(recordForPair(pair, sensor));
    }
}

}  // namespace

// Captures of a still scene at four gains of a sensor whose read noise is partly after the gain
// stage: the fit separates the two parts, which one gain cannot, and prints the daemon's lines.
TEST(NoiseCalibration, FitsHowTheNoiseGrowsWithGainFromCapturesAtSeveralGains) {
    TempDir dir;
    const GainNoiseModel truth{2e-4, 2e-6, 2e-5};
    // A noisier secondary whose read noise is mostly after the gain stage: its own split.
    const GainNoiseModel secondaryTruth{4e-4, 1e-6, 6e-5};
    std::mt19937_64 rng(5);
    std::vector<std::string> files;
    for (double gain : {1.0, 2.0, 4.0, 8.0}) {
        files.push_back((dir / ("gain" + std::to_string(static_cast<int>(gain)) + ".sisp")).string());
        writeStillScene(files.back(), gain, truth.at(gain), secondaryTruth.at(gain), rng);
    }
    std::vector<std::string> args{kTool, "noise"};
    args.insert(args.end(), files.begin(), files.end());
    const ProcessResult fit = runProcess(args, dir / "noise", 120s);
    ASSERT_EQ(fit.status, 0) << fit.err;
    EXPECT_EQ(fit.out.find("warning:"), std::string::npos) << fit.out;
    auto valueAfter = [&](const std::string& key) {
        const auto at = fit.out.find(key);
        EXPECT_NE(at, std::string::npos) << key << " in " << fit.out;
        return at == std::string::npos ? 0.0 : std::stod(fit.out.substr(at + key.size()));
    };
    const auto across = fit.out.find("across 4 gains");
    ASSERT_NE(across, std::string::npos) << fit.out;
    std::printf("  %s\n", fit.out.substr(across, fit.out.find('\n', across) - across).c_str());
    EXPECT_NEAR(valueAfter("noise-gain = "), 1, 1e-9);
    EXPECT_NEAR(valueAfter("noise-a = "), truth.at(1).a, 0.1 * truth.at(1).a);
    EXPECT_NEAR(valueAfter("noise-b = "), truth.at(1).b, 0.15 * truth.at(1).b);
    EXPECT_NEAR(valueAfter("\nnoise-b-post = "), truth.readAfterGain, 0.15 * truth.readAfterGain)
        << "the read noise after the gain stage";
    EXPECT_NEAR(valueAfter("noise-secondary-b = "), secondaryTruth.at(1).b, 0.15 * secondaryTruth.at(1).b);
    EXPECT_NEAR(valueAfter("noise-secondary-b-post = "), secondaryTruth.readAfterGain, 0.15 * secondaryTruth.readAfterGain)
        << "the secondary's own split";
    // One gain alone cannot tell: no noise-b-post line.
    const ProcessResult one = runProcess({kTool, "noise", files[0]}, dir / "one", 60s);
    ASSERT_EQ(one.status, 0) << one.err;
    EXPECT_EQ(one.out.find("noise-b-post"), std::string::npos);
}

// Two cameras whose noise differs (one at twice the other's gain, or a different unit): the fit
// says so, since stereoispd takes one model for both and fuses them as equals.
TEST(NoiseCalibration, CamerasWhoseNoiseDiffersAreNamed) {
    TempDir dir;
    std::mt19937_64 rng(6);
    const std::string file = (dir / "unequal.sisp").string();
    writeStillScene(file, 1.0, {2e-4, 2e-5}, {4e-4, 8e-5}, rng);
    const ProcessResult fit = runProcess({kTool, "noise", file}, dir / "noise", 120s);
    ASSERT_EQ(fit.status, 0) << fit.err;
    const std::string note = "note: the secondary's noise variance at mid grey is ";
    const auto at = fit.out.find(note);
    ASSERT_NE(at, std::string::npos) << fit.out;
    const double ratio = std::stod(fit.out.substr(at + note.size()));
    EXPECT_NEAR(ratio, (4e-4 * 0.18 + 8e-5) / (2e-4 * 0.18 + 2e-5), 0.3) << fit.out;
    // Each camera's own model for the configuration, not their mean.
    auto value = [&](const std::string& key) {
        const auto line = fit.out.find("\n" + key + " = ");
        return line == std::string::npos ? NAN : std::stod(fit.out.substr(line + key.size() + 4));
    };
    EXPECT_NEAR(value("noise-a"), 2e-4, 0.5e-4) << fit.out;
    EXPECT_NEAR(value("noise-secondary-a"), 4e-4, 1e-4) << fit.out;
    EXPECT_NEAR(value("noise-secondary-b"), 8e-5, 2e-5) << fit.out;
}

TEST(CommandLine, BadInputGivesOneClearLineAndNonZeroExit) {
    TempDir dir;
    struct Case {
        std::vector<std::string> args;
        int status;
        std::string message;
    };
    writeFile(dir / "not.sisp", "GIF89a this is an image");
    writeFile(dir / "cfa.sisp", encodeFileHeader(smallHeader(16, 8, "RGBW")));
    std::filesystem::create_directories(dir / "empty");
    writeSmallRecording(dir / "small.sisp", 2);
    const std::string small = "replay:" + (dir / "small.sisp").string();
    const std::vector<Case> cases{
        {{kDaemon, "--source", small, "--device", "cuda"}, 2, "no CUDA"},
        {{kDaemon, "--source", small, "--model", (dir / "none.sispnet").string()}, 2, "weights file not found"},
        {{kDaemon, "--source", small, "--model", (dir / "not.sisp").string()}, 2, "not a stereoisp weights file"},
        {{kDaemon, "--source", "replay:" + (dir / "missing.sisp").string()}, 2, "recording not found"},
        {{kDaemon, "--source", "replay:" + (dir / "not.sisp").string()}, 2, "bad magic"},
        {{kDaemon, "--source", "replay:" + (dir / "cfa.sisp").string()}, 2, "unknown CFA order 'RGBW'"},
        {{kDaemon, "--source", "v4l2:/dev/stereoisp-none0,/dev/stereoisp-none1"}, 2, "/dev/stereoisp-none0: no such device"},
        {{kDaemon, "--rate", "max"}, 2, "--source is required"},
        {{kDaemon, "--source", "replay:x", "--frobnicate"}, 2, "unknown option --frobnicate"},
        {{kDaemon, "--source", "replay:x", "--config", (dir / "none.conf").string()}, 2, "cannot read config file"},
        {{kTool, "info", (dir / "missing.sisp").string()}, 2, "recording not found"},
        {{kTool, "info", (dir / "cfa.sisp").string()}, 2, "unknown CFA order"},
        {{kTool, "synth", (dir / "empty").string(), "--out", (dir / "x.sisp").string()}, 2, "no stereo scenes"},
        {{kTool, "synth", (kData / "stereo/middlebury2003").string(), "--out", (dir / "x.sisp").string(), "--cfa", "RGBW"},
         2, "unknown CFA 'RGBW'"},
        {{kTool, "synth", (kData / "stereo/middlebury2003").string(), "--out", (dir / "x.sisp").string(), "--condition",
          "P0"},
         2, "unknown condition"},
        {{kTool, "sub", "ipc://" + (dir / "nobody.ipc").string(), "--out", (dir / "o").string(), "--timeout", "0.3"}, 1,
         "no message from"},
        {{kTool, "frobnicate"}, 2, "unknown command 'frobnicate'"},
        {{kDaemon, "--source", small, "--log-level", "loud"}, 2, "--log-level must be"},
        {{kDaemon, "--source", small, "--publish", "tcp://0.0.0.0:0"}, 2, "beyond this machine without encryption"},
        {{kDaemon, "--source", small, "--curve-secret", (dir / "none.key").string()}, 2, "CURVE needs both"},
        {{kTool, "ctl", "ipc://" + (dir / "nobody.ipc").string(), "status", "--timeout", "0.3"}, 2, "no reply from"},
        {{kTool, "ctl", "ipc://" + (dir / "nobody.ipc").string(), "frobnicate"}, 2, "unknown ctl command"},
        {{kTool, "shading", (dir / "missing.sisp").string(), "--out", (dir / "s.yml").string()}, 2, "recording not found"},
        {{kTool, "shading", (dir / "small.sisp").string(), "--out", (dir / "s.yml").string()}, 2,
         "not a sensor's linear raw"},
        {{kTool, "shading", (dir / "small.sisp").string(), "--out", (dir / "s.yml").string(), "--grid", "1x1"}, 2,
         "--grid must be"},
        {{kTool, "shading", (dir / "small.sisp").string()}, 2, "shading needs --out"},
        {{kDaemon, "--source", small, "--lens-shading", (dir / "none.yml").string()}, 2,
         "--lens-shading corrects a sensor's linear raw"},
    };
    int n = 0;
    for (const Case& c : cases) {
        const ProcessResult result = runProcess(c.args, dir / ("case" + std::to_string(n++)), 60s);
        const std::string& text = c.args[0] == kTool && c.args[1] == "sub" ? result.out : result.err;
        EXPECT_EQ(result.status, c.status) << c.args[1] << ": " << result.err;
        EXPECT_NE(text.find(c.message), std::string::npos) << "expected '" << c.message << "' in: " << text;
        EXPECT_LT(result.status, 128) << "crashed";
    }
}

TEST(CommandLine, EveryCommandHasHelp) {
    TempDir dir;
    for (const auto& args : std::vector<std::vector<std::string>>{
             {kDaemon, "--help"}, {kTool, "--help"}, {kTool, "synth", "--help"}, {kTool, "sub", "--help"},
             {kTool, "info", "--help"}, {kTool, "ctl", "--help"}, {kTool, "keygen", "--help"}, {kTool, "shading", "--help"},
             {kDaemon, "-h"},
             {kTool, "sub", "-h"}}) {
        const ProcessResult result = runProcess(args, dir / "help", 30s);
        EXPECT_EQ(result.status, 0) << args.back();
        EXPECT_NE(result.out.find("usage:"), std::string::npos) << result.out;
    }
    for (const std::string& program : {kDaemon, kTool}) {
        const ProcessResult version = runProcess({program, "--version"}, dir / "version", 30s);
        EXPECT_EQ(version.status, 0);
        EXPECT_NE(version.out.find("0.2.0"), std::string::npos) << version.out;
    }
}

// systemd's view of the real daemon process: READY once streaming, WATCHDOG pings, STATUS with
// the stream's figures, RELOADING then READY around a SIGHUP (which re-reads the config file:
// `ctl status` shows the new matcher while frames keep flowing), STOPPING on SIGTERM.
TEST_F(EndToEnd, RunsAsANotifyServiceWithWatchdogReloadAndControl) {
    const std::filesystem::path out = *dir_ / "service";
    std::filesystem::create_directories(out);
    const std::string config = (out / "stereoispd.conf").string();
    writeFile(config, "matcher = sgbm-raw\nstats-interval = 200\n");
    const std::string control = "ipc://" + (out / "control.ipc").string();
    NotifyListener listener((out / "notify").string(), 2000000);
    ChildProcess daemon({kDaemon, "--source", "replay:" + recording().string(), "--rate", "10", "--loop", "--publish",
                         "ipc://" + (out / "frames.ipc").string(), "--control", control, "--config", config,
                         "--restorer", "fused-bilinear"},
                        (out / "daemon").string());
    ASSERT_TRUE(listener.waitFor("READY=1", 60s));
    EXPECT_TRUE(listener.waitFor("WATCHDOG=1", 5s));
    EXPECT_TRUE(listener.waitFor("STATUS=", 5s));
    EXPECT_NE(listener.seen.back().find("fps, latency p50"), std::string::npos) << listener.seen.back();

    writeFile(config, "matcher = sgbm-raw-8path\nstats-interval = 200\nhwm = 4\n");
    daemon.signal(SIGHUP);
    EXPECT_TRUE(listener.waitFor("RELOADING=1", 10s));
    EXPECT_TRUE(listener.waitFor("READY=1", 10s));
    const ProcessResult first = runProcess({kTool, "ctl", control, "status"}, out / "ctl1", 30s);
    ASSERT_EQ(first.status, 0) << first.err;
    EXPECT_NE(first.out.find("matcher:    sgbm-raw-8path"), std::string::npos) << first.out;
    EXPECT_NE(first.out.find("1 reloads"), std::string::npos) << first.out;
    std::smatch published;
    ASSERT_TRUE(std::regex_search(first.out, published, std::regex("(\\d+) published")));
    // At 10 fps a frame follows within 0.1 s; a loaded machine (ctest --parallel) may need a
    // few seconds for the slower matcher, so ask again for up to 15 s.
    unsigned long laterCount = 0;
    for (int attempt = 0; attempt < 15 && laterCount <= std::stoul(published[1]); ++attempt) {
        std::this_thread::sleep_for(1s);
        const ProcessResult second = runProcess({kTool, "ctl", control, "status"}, out / "ctl2", 30s);
        std::smatch later;
        ASSERT_TRUE(std::regex_search(second.out, later, std::regex("(\\d+) published")));
        laterCount = std::stoul(later[1]);
    }
    EXPECT_GT(laterCount, std::stoul(published[1])) << "frames stopped after the reload";

    daemon.signal(SIGTERM);
    EXPECT_TRUE(listener.waitFor("STOPPING=1", 30s));
    const ProcessResult result = daemon.wait(60s);
    EXPECT_EQ(result.status, 0) << result.err;
    EXPECT_NE(result.err.find("hwm changed in the configuration but cannot change while running"), std::string::npos)
        << result.err;
    EXPECT_FALSE(std::filesystem::exists(out / "control.ipc")) << "the control socket was left behind";
}

namespace {

struct RigRun {
    double meanEpe = 0, meanGainOverBilinear = 0;
};

// Scores what `sub` wrote for a recording against the truth stored in it.
RigRun scoreRun(const std::filesystem::path& file, const std::filesystem::path& out, int frames) {
    RecordingReader reader(file);
    const SensorInfo& sensor = reader.sensor();
    RigRun run;
    for (int i = 0; i < frames; ++i) {
        const RawPair pair = reader.read(static_cast<std::size_t>(i));
        cv::Mat bgr = cv::imread((out / fileName("rgb", i)).string(), cv::IMREAD_COLOR), rgb;
        if (bgr.empty()) return {1e9, -1e9};
        cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
        const cv::Mat noisy =
            normaliseSamples(pair.primary.samples, sensor.width, sensor.height, sensor.blackLevel, sensor.whiteLevel);
        run.meanGainOverBilinear +=
            (psnr8(rgb, pair.truth->primaryRgb) - psnr8(demosaicBilinear(noisy, sensor.format), pair.truth->primaryRgb)) / frames;
        const cv::Mat kitti = cv::imread((out / fileName("disparity", i)).string(), cv::IMREAD_UNCHANGED);
        cv::Mat disparity;
        kitti.convertTo(disparity, CV_32F, 1.0 / 256);
        run.meanEpe += scoreDisparity(disparity, cv::Mat(kitti > 0), pair.truth->disparity).epe / frames;
    }
    return run;
}

}  // namespace

// Middlebury 2014 un-rectified through a realistic rig (lens distortion, 1.5 degrees between
// the cameras, 1 % focal difference): the daemon takes the rig from the recording, matches on
// rectified views and publishes in the primary's native geometry. Measured when written (P100,
// 9 scenes, fused-bilinear): mean EPE 5.7 px and +0.86 dB over bilinear with the rig, 21.5 px
// and +0.35 dB with the pair taken as rectified.
TEST_F(EndToEnd, CalibratedRigIsRectifiedOnTheWayThrough) {
    const std::filesystem::path source = std::filesystem::path(STEREOISP_SOURCE_DIR);
    const auto rigFile = *dir_ / "rig_P100.sisp";
    const ProcessResult synth = runProcess({kTool, "synth", (kData / "stereo/middlebury2014q").string(), "--out",
                                            rigFile.string(), "--condition", "P100", "--calibration",
                                            (source / "data/calibration/val_rig.yaml").string()},
                                           *dir_ / "synth-rig");
    ASSERT_EQ(synth.status, 0) << synth.err;
    RecordingReader reader(rigFile);
    ASSERT_TRUE(reader.sensor().rig) << "the rig is stored in the header";
    EXPECT_EQ(reader.sensor().width, 312u);

    const Run rig = run(rigFile, *dir_ / "rig-out", {"--restorer", "fused-bilinear"});
    ASSERT_EQ(rig.daemon.status, 0) << rig.daemon.err;
    EXPECT_NE(rig.daemon.err.find("calibrated rig: rectified focal 700.0 px, baseline 0.1 m"), std::string::npos)
        << rig.daemon.err;
    const RigRun rectified = scoreRun(rigFile, *dir_ / "rig-out", 9);

    // The same rig as a ROS camera_info pair gives the same result.
    const Run ros = run(rigFile, *dir_ / "ros-out",
                        {"--restorer", "fused-bilinear", "--publish-rectified", "--publish-depth", "--calibration",
                         (source / "data/calibration/val_rig_left.yaml").string() + "," +
                             (source / "data/calibration/val_rig_right.yaml").string()});
    ASSERT_EQ(ros.daemon.status, 0) << ros.daemon.err;
    EXPECT_NEAR(scoreRun(rigFile, *dir_ / "ros-out", 9).meanEpe, rectified.meanEpe, 0.05);

    // A calibration that says the pair is rectified already: what the daemon did before.
    writeOpenCvCalibration(rectifiedRig({312, 248}, 700, 0.1, 155.5, 123.5), (*dir_ / "flat.yaml").string());
    const Run flat = run(rigFile, *dir_ / "flat-out", {"--restorer", "fused-bilinear", "--calibration",
                                                      (*dir_ / "flat.yaml").string()});
    ASSERT_EQ(flat.daemon.status, 0) << flat.daemon.err;
    const RigRun ignored = scoreRun(rigFile, *dir_ / "flat-out", 9);
    std::printf("  with the rig: mean EPE %.2f px, %+.2f dB over bilinear; taken as rectified: %.2f px, %+.2f dB\n",
                rectified.meanEpe, rectified.meanGainOverBilinear, ignored.meanEpe, ignored.meanGainOverBilinear);
    EXPECT_LT(rectified.meanEpe, kMeanEpeBoundPx);
    EXPECT_GT(ignored.meanEpe, 2 * rectified.meanEpe);
    EXPECT_GT(rectified.meanGainOverBilinear, ignored.meanGainOverBilinear);

    const ProcessResult depth = runProcess({kDaemon, "--source", "replay:" + recording().string(), "--publish-depth",
                                            "--publish", "ipc://" + (*dir_ / "depth.ipc").string()},
                                           *dir_ / "no-rig-depth");
    EXPECT_EQ(depth.status, 2);
    EXPECT_NE(depth.err.find("--publish-rectified and --publish-depth need a calibrated rig"), std::string::npos) << depth.err;
}

// PROTOCOL section 6 against the independent implementation it quotes: plain bilinear with
// the true metadata scores 17.98 dB at LP10 on the 9 Middlebury 2014 quarter scenes (20.30
// at P10). Random draws differ between implementations, so within 0.3 dB.
TEST(Evaluation, LinearRawConditionMatchesTheProtocolsReference) {
    TempDir dir;
    const ProcessResult r = runProcess({kTool, "eval", (kData / "stereo/middlebury2014q").string(), "--rows", "bilinear",
                                        "--condition", "LP10", "--json", (dir / "lp10.json").string()},
                                       dir / "lp10");
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.out.find("protocol v1.1, condition LP10"), std::string::npos) << r.out;
    double psnr = 0;
    const auto at = r.out.find("| bilinear |");
    ASSERT_NE(at, std::string::npos) << r.out;
    ASSERT_EQ(std::sscanf(r.out.c_str() + at, "| bilinear | %lf", &psnr), 1);
    EXPECT_NEAR(psnr, 17.98, 0.3);
    // --json writes the same mean for the scripts.
    std::ifstream jsonFile(dir / "lp10.json");
    const std::string json((std::istreambuf_iterator<char>(jsonFile)), {});
    EXPECT_NE(json.find("\"protocol\": \"v1.1\", \"condition\": \"LP10\""), std::string::npos) << json;
    double jsonPsnr = 0;
    const auto rowAt = json.find("\"bilinear\": {\"psnr\": ");
    ASSERT_NE(rowAt, std::string::npos) << json;
    ASSERT_EQ(std::sscanf(json.c_str() + rowAt, "\"bilinear\": {\"psnr\": %lf", &jsonPsnr), 1);
    EXPECT_NEAR(jsonPsnr, psnr, 0.006);
    // Through a real module's lens (--lens): the corners get fewer photons, so it scores lower,
    // but the primary is corrected (dark corners would cost far more).
    const ProcessResult lens = runProcess({kTool, "eval", (kData / "stereo/middlebury2014q").string(), "--rows", "bilinear",
                                           "--condition", "LP10", "--lens", "imx219"},
                                          dir / "lens");
    ASSERT_EQ(lens.status, 0) << lens.err;
    EXPECT_NE(lens.out.find("both views through the lens of imx219"), std::string::npos) << lens.out;
    double throughLens = 0;
    ASSERT_EQ(std::sscanf(lens.out.c_str() + lens.out.find("| bilinear |"), "| bilinear | %lf", &throughLens), 1);
    EXPECT_LT(throughLens, psnr - 0.5);
    EXPECT_GT(throughLens, psnr - 2.5);
    const ProcessResult noLens = runProcess({kTool, "eval", (kData / "stereo/middlebury2014q").string(), "--rows",
                                             "bilinear", "--condition", "LP10", "--lens", (dir / "none.json").string()},
                                            dir / "no-lens");
    EXPECT_NE(noLens.status, 0);
    EXPECT_NE(noLens.err.find("none.json"), std::string::npos) << noLens.err;
    const ProcessResult bad = runProcess({kTool, "eval", (kData / "stereo/middlebury2014q").string(), "--rows", "classic",
                                          "--condition", "LP10"},
                                         dir / "bad");
    EXPECT_NE(bad.err.find("row 'classic' is not one of section 6's"), std::string::npos) << bad.err;
    const ProcessResult unweighted = runProcess({kTool, "eval", (kData / "stereo/middlebury2014q").string(), "--rows",
                                                 "learned-stereo-est", "--condition", "LP10"},
                                                dir / "unweighted");
    EXPECT_NE(unweighted.status, 0);
    EXPECT_NE(unweighted.err.find("row 'learned-stereo-est' needs --learned-stereo WEIGHTS"), std::string::npos)
        << unweighted.err;
}

// The daemon's default restorer under automatic white balance has its own row: scored with the
// gains the white balance estimated, so below the true gains' row, and its colour error given.
TEST(Evaluation, TheLearnedStereoRestorerHasAnAutomaticWhiteBalanceRow) {
    TempDir dir;
    const std::string weights = std::string(STEREOISP_SOURCE_DIR) + "/models/weights/";
    const ProcessResult run = runProcess(
        {kTool, "eval", (kData / "stereo/middlebury2003").string(), "--single", weights + "realtime_u3w16_linear.sispnet",
         "--learned-stereo", weights + "fused_stereo_u3w16_linear.sispnet", "--rows",
         "single,learned-stereo-est,learned-stereo-est-awb", "--condition", "LP10", "--json", (dir / "awb.json").string()},
        dir / "eval", 300s);
    ASSERT_EQ(run.status, 0) << run.err;
    double single = 0, trueGains = 0, estimated = 0, deltaE = 0;
    ASSERT_EQ(std::sscanf(run.out.c_str() + run.out.find("| single |"), "| single | %lf", &single), 1) << run.out;
    ASSERT_EQ(std::sscanf(run.out.c_str() + run.out.find("| learned-stereo-est |"), "| learned-stereo-est | %lf", &trueGains), 1);
    ASSERT_EQ(std::sscanf(run.out.c_str() + run.out.find("| learned-stereo-est-awb |"), "| learned-stereo-est-awb | %lf",
                          &estimated),
              1);
    const auto deltaEAt = run.out.find("mean CIEDE2000 of learned-stereo-est-awb: ");
    ASSERT_NE(deltaEAt, std::string::npos) << run.out;
    ASSERT_EQ(std::sscanf(run.out.c_str() + deltaEAt, "mean CIEDE2000 of learned-stereo-est-awb: %lf", &deltaE), 1);
    EXPECT_GT(trueGains, single);
    EXPECT_LT(estimated, trueGains);
    EXPECT_GT(estimated, trueGains - 3);
    EXPECT_GT(deltaE, 0);
    EXPECT_LT(deltaE, 20);
    std::ifstream jsonFile(dir / "awb.json");
    const std::string json((std::istreambuf_iterator<char>(jsonFile)), {});
    EXPECT_NE(json.find("\"learned-stereo-est-awb\": {\"psnr\": "), std::string::npos) << json;
    EXPECT_NE(json.find("\"ciede2000_learned_awb\": "), std::string::npos) << json;
}

// Linear raw through the daemon: a recording synthesised per PROTOCOL section 6 (LP100) carries
// its camera's white balance and colour matrix; stereoispd balances, restores, corrects and
// tone-maps, so what subscribers get is an sRGB image close to the original, not a dark, green
// linear one.
TEST(EndToEnd_Linear, LinearRawIsDevelopedToSrgbWithTheRecordingsColour) {
    TempDir dir;
    const auto file = dir / "lp100.sisp";
    const ProcessResult synth = runProcess({kTool, "synth", (kData / "stereo/middlebury2014q").string(), "--out",
                                            file.string(), "--condition", "LP100", "--crop", "346x276"},
                                           dir / "synth");
    ASSERT_EQ(synth.status, 0) << synth.err;
    RecordingReader reader(file);
    ASSERT_TRUE(reader.sensor().colour);
    const SensorInfo& sensor = reader.sensor();
    auto runDaemon = [&](const std::string& name, std::vector<std::string> extra) {
        const std::string endpoint = "ipc://" + (dir / (name + ".ipc")).string();
        ChildProcess sub({kTool, "sub", endpoint, "--out", (dir / name).string(), "--timeout", "60"}, dir / (name + "-sub"));
        std::vector<std::string> args{kDaemon, "--source", "replay:" + file.string(), "--rate", "max", "--publish",
                                      endpoint, "--wait-subscribers", "1", "--wait-timeout", "30"};
        args.insert(args.end(), extra.begin(), extra.end());
        const ProcessResult daemon = runProcess(args, dir / (name + "-daemon"), 300s);
        sub.wait(60s);
        EXPECT_EQ(daemon.status, 0) << daemon.err;
        double mean = 0;
        for (int i = 0; i < 9; ++i) {
            const RawPair pair = reader.read(static_cast<std::size_t>(i));
            cv::Mat bgr = cv::imread((dir / name / fileName("rgb", i)).string(), cv::IMREAD_COLOR), rgb;
            if (bgr.empty()) return -1.0;
            cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
            mean += psnr8(rgb, pair.truth->primaryRgb) / 9;
        }
        return mean;
    };
    const double learned = runDaemon("learned", {"--restorer", "fused-demosaicnet"});
    const double awb = runDaemon("awb", {"--white-balance", "auto"});
    const double bilinear = runDaemon("bilinear", {"--restorer", "bilinear"});
    const double stereo = runDaemon("stereo", {"--restorer", "fused-stereonet"});
    // What the daemon published before it knew linear raw: the samples demosaicked as they are.
    double undeveloped = 0;
    for (int i = 0; i < 9; ++i) {
        const RawPair pair = reader.read(static_cast<std::size_t>(i));
        const cv::Mat mosaic = normaliseSamples(pair.primary.samples, sensor.width, sensor.height, sensor.blackLevel,
                                                sensor.whiteLevel);
        undeveloped += psnr8(demosaicBilinear(mosaic, sensor.format), pair.truth->primaryRgb) / 9;
    }
    std::printf("  LP100 through stereoispd: fused-demosaicnet %.2f dB, fused-stereonet %.2f dB, the latter with automatic "
                "white balance %.2f dB, bilinear %.2f dB; the linear samples undeveloped %.2f dB\n",
                learned, stereo, awb, bilinear, undeveloped);
    EXPECT_GT(bilinear, undeveloped + 5);
    EXPECT_GT(learned, bilinear + 2);
    // The learned stereo restorer's linear weights: at least the fusion's quality.
    EXPECT_GT(stereo, learned - 0.1);
    // The learned automatic white balance (with the default restorer, fused-stereonet) costs about
    // 1.4 dB here (re-weighted grey world: 6.3).
    EXPECT_GT(awb, stereo - 1.5);
}

// A rig's lens, end to end: the LP100 scenes seen through a vignetting lens (the samples
// darkened per colour towards the corners), a flat-field recording through the same lens,
// `stereoisp shading` on it, and stereoispd with and without the table. With it, what
// subscribers get is the scene again; without it, dark and tinted corners.
TEST(EndToEnd_Linear, ALensShadingTableFromAFlatFieldFlattensThePublishedImages) {
    TempDir dir;
    const auto clean = synthesiseLp100(dir);
    ASSERT_FALSE(::testing::Test::HasFailure());
    RecordingReader reader(clean);
    const SensorInfo sensor = reader.sensor();
    ASSERT_TRUE(sensor.colour);
    const cv::Size size(static_cast<int>(sensor.width), static_cast<int>(sensor.height));
    auto throughLens = [&](const std::vector<uint16_t>& samples) {
        // The noise is scaled with the light here, not drawn for the darker level: close enough
        // for the colour path, which is what this test is about.
        const cv::Mat mosaic = normaliseSamples(samples, sensor.width, sensor.height, sensor.blackLevel, sensor.whiteLevel);
        return quantiseMosaic(vignetted(mosaic, sensor.format), sensor.blackLevel, sensor.whiteLevel,
                              sensor.format.bitDepth());
    };
    const auto scenes = dir / "lens.sisp";
    rewriteRecording(reader, scenes, "LP100 scenes through the vignette of tests/vignette.h", [&](RawPair& pair) {
        pair.primary.samples = throughLens(pair.primary.samples);
        pair.secondary.samples = throughLens(pair.secondary.samples);
    });
    RecorderOptions flat;
    flat.path = dir / "flat.sisp";
    flat.provenance = "a white card through the same lens";
    {
        PairRecorder recorder(sensor, flat);
        std::mt19937_64 rng(3);
        const cv::Mat card = vignetted(cv::Mat(size, CV_32FC1, cv::Scalar(0.6)), sensor.format);
        for (int i = 0; i < 16; ++i) {
            cv::Mat noisy = card.clone();
            addNoise(noisy, {2e-4, 1e-6}, rng);
            RawPair pair;
            pair.sequence = static_cast<uint64_t>(i);
            pair.primary.samples = pair.secondary.samples =
                quantiseMosaic(noisy, sensor.blackLevel, sensor.whiteLevel, sensor.format.bitDepth());
            pair.primary.captured.monotonicNs = pair.secondary.captured.monotonicNs = i * 100000000LL;
            recorder.append(pair);
        }
    }
    const auto table = dir / "shading.yml";
    const ProcessResult measured = runProcess({kTool, "shading", flat.path.string(), "--out", table.string()}, dir / "shading");
    ASSERT_EQ(measured.status, 0) << measured.err << measured.out;

    const double noLens = meanPsnrThroughDaemon(dir, "no-lens", clean, reader, {});
    const double shaded = meanPsnrThroughDaemon(dir, "shaded", scenes, reader, {});
    const double corrected = meanPsnrThroughDaemon(dir, "corrected", scenes, reader, {"--lens-shading", table.string()});
    std::printf("  LP100 through a vignetting lens, stereoispd (default restorer): %.2f dB, with the measured table "
                "%.2f dB; the scenes without the lens %.2f dB (every pixel counts)\n", shaded, corrected, noLens);
    EXPECT_GT(corrected, shaded + 3);
    EXPECT_GT(corrected, noLens - 1);

    // The sRGB mosaics of the paper have no lens: refused at start with one line.
    const ProcessResult srgb = runProcess({kDaemon, "--source", "replay:" + std::string(STEREOISP_SAMPLE_RECORDING),
                                           "--lens-shading", table.string(), "--publish", "ipc://" + (dir / "s.ipc").string()},
                                          dir / "srgb");
    EXPECT_EQ(srgb.status, 2);
    EXPECT_NE(srgb.err.find("--lens-shading corrects a sensor's linear raw"), std::string::npos) << srgb.err;
}

// `synth --lens`: the scenes through a real module's lens (the IMX219's tuning table), which
// the recording carries for both cameras; the replay corrects with it by default, the
// secondary's bringing the fused view to the primary's shading, and `none` leaves the corners dark.
TEST(EndToEnd_Linear, ARecordingSynthesisedThroughALensCarriesBothTablesToTheReplay) {
    TempDir dir;
    const auto file = synthesiseLp100(dir, {"--lens", "imx219"});
    ASSERT_FALSE(::testing::Test::HasFailure());
    RecordingReader reader(file);
    ASSERT_TRUE(reader.sensor().lensShading && reader.sensor().secondaryLensShading);
    EXPECT_GT(reader.sensor().lensShading->gains[1].at<float>(0, 0), 1.5f) << "the module's corner, brightened";
    const double corrected = meanPsnrThroughDaemon(dir, "tables", file, reader, {"--restorer", "fused-bilinear"});
    const double dark =
        meanPsnrThroughDaemon(dir, "none", file, reader, {"--restorer", "fused-bilinear", "--lens-shading", "none"});
    std::printf("  LP100 through the IMX219's lens, stereoispd fused-bilinear: %.2f dB with the recording's tables, "
                "%.2f dB with --lens-shading none\n", corrected, dark);
    EXPECT_GT(corrected, dark + 1);
    const ProcessResult srgb = runProcess({kTool, "synth", (kData / "stereo/middlebury2014q").string(), "--out",
                                           (dir / "srgb.sisp").string(), "--lens", "imx219"},
                                          dir / "srgb");
    EXPECT_NE(srgb.status, 0);
    EXPECT_NE(srgb.err.find("--lens shades a sensor's linear raw"), std::string::npos) << srgb.err;
}

// A rig whose secondary is the noisier camera (4x the variance): the recording carries its
// model, and stereoispd weighs the views by it; the same pairs with the model taken out fuse
// as equals, and the agreement test refuses most of the noisier view. (The margin was above
// 0.2 dB until session 28's fusion, whose tests let less of a wrongly modelled view do harm:
// 25.24 / 25.06 dB then.)
TEST(EndToEnd_Linear, ANoisierSecondarysOwnModelLiftsTheFusedImage) {
    TempDir dir;
    const auto file = synthesiseLp100(dir, {"--secondary-noise", "4"});
    ASSERT_FALSE(::testing::Test::HasFailure());
    RecordingReader reader(file);
    ASSERT_TRUE(reader.sensor().secondaryNoise);
    EXPECT_NEAR(reader.sensor().secondaryNoise->a, 4 * reader.sensor().noise.a, 1e-12);
    const ProcessResult info = runProcess({kTool, "info", file.string()}, dir / "info");
    EXPECT_NE(info.out.find("secondary:   its own noise a="), std::string::npos) << info.out;
    const auto equal = dir / "equal.sisp";
    rewriteRecording(reader, equal, "the same pairs, the secondary's model left out", [](RawPair&) {},
                     [](SensorInfo& sensor) { sensor.secondaryNoise.reset(); });
    const double known = meanPsnrThroughDaemon(dir, "known", file, reader, {"--restorer", "fused-bilinear"});
    const double asEquals = meanPsnrThroughDaemon(dir, "equals", equal, reader, {"--restorer", "fused-bilinear"});
    const double single = meanPsnrThroughDaemon(dir, "single", file, reader, {"--restorer", "bilinear"});
    std::printf("  LP100, the secondary at 4x the variance, stereoispd fused-bilinear: %.2f dB weighed by its model, "
                "%.2f dB fused as equals; bilinear alone %.2f dB\n", known, asEquals, single);
    EXPECT_GT(known, asEquals + 0.1);
    EXPECT_GT(known, single + 0.2);
    // By default the daemon runs the fusion that weighs the noisier view, not the learned
    // stereo restorer trained on equal cameras (for linear raw the fusion runs in the colour
    // stages, around the single network); on the equal recording the learned one.
    auto restorerRun = [&](const std::filesystem::path& recording, const std::string& name) {
        const ProcessResult run = runProcess({kDaemon, "--source", "replay:" + recording.string(), "--rate", "max",
                                              "--publish", "ipc://" + (dir / (name + ".ipc")).string()},
                                             dir / name, 300s);
        EXPECT_EQ(run.status, 0) << run.err;
        return run.err;
    };
    const std::string unequalLog = restorerRun(file, "unequal-default");
    EXPECT_NE(unequalLog.find("restorer linear-fused(demosaicnet("), std::string::npos) << unequalLog;
    EXPECT_NE(unequalLog.find("the secondary camera is noisier than the primary"), std::string::npos) << unequalLog;
    const std::string equalLog = restorerRun(equal, "equal-default");
    EXPECT_NE(equalLog.find("restorer linear-fused(fused-stereonet("), std::string::npos) << equalLog;
    const ProcessResult srgb = runProcess({kTool, "synth", (kData / "stereo/middlebury2014q").string(), "--out",
                                           (dir / "srgb.sisp").string(), "--secondary-noise", "2"},
                                          dir / "srgb");
    EXPECT_NE(srgb.status, 0);
    EXPECT_NE(srgb.err.find("--secondary-noise models a sensor's linear raw"), std::string::npos) << srgb.err;
}

// Hot and dead samples, as every real sensor has a few (here 0.05 % of them, stuck at white or
// black), through stereoispd: corrected at ingest by default for linear raw, so the published
// images are as if the sensor had none; with --defect-correction off each leaves a blob.
TEST(EndToEnd_Linear, HotAndDeadSamplesAreCorrectedBeforeTheyReachTheImage) {
    TempDir dir;
    const auto clean = synthesiseLp100(dir);
    ASSERT_FALSE(::testing::Test::HasFailure());
    RecordingReader reader(clean);
    const SensorInfo sensor = reader.sensor();
    const auto defective = dir / "defective.sisp";
    std::mt19937_64 rng(8);
    std::uniform_int_distribution<std::size_t> sample(0, std::size_t{sensor.width} * sensor.height - 1);
    rewriteRecording(reader, defective, "LP100 scenes with 0.05 % of the samples stuck", [&](RawPair& pair) {
        for (auto* samples : {&pair.primary.samples, &pair.secondary.samples})
            for (std::size_t k = 0; k < samples->size() / 2000; ++k)
                (*samples)[sample(rng)] = static_cast<uint16_t>(k % 4 ? sensor.whiteLevel : sensor.blackLevel);
    });
    const double none = meanPsnrThroughDaemon(dir, "none", clean, reader, {});
    const double corrected = meanPsnrThroughDaemon(dir, "corrected", defective, reader, {});
    const double left = meanPsnrThroughDaemon(dir, "left", defective, reader, {"--defect-correction", "off"});
    std::printf("  LP100 with 0.05 %% stuck samples, stereoispd (default restorer): %.2f dB corrected, %.2f dB with "
                "--defect-correction off; without defects %.2f dB\n", corrected, left, none);
    EXPECT_GT(corrected, left + 1);
    EXPECT_GT(corrected, none - 0.3);
}

// `stereoisp record`, `stereoispd --record` and `stereoisp calibrate`, run as the real programs: a copy of a replay is
// bit-exact, rotation splits without losing a pair, SIGTERM closes cleanly, SIGKILL and a full
// disk leave every complete record readable, and missing cameras are named.
#include <random>
#include <thread>

#include <gtest/gtest.h>

#include "chessboard_recording.h"
#include "isp/calibration_file.h"
#include "isp/lens_shading.h"
#include "isp/noise.h"
#include "replay/recorder.h"
#include "process.h"
#include "recording_fixture.h"
#include "vignette.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;
using namespace std::chrono_literals;

namespace {

const std::string kDaemon = STEREOISPD_PATH;
const std::string kTool = STEREOISP_PATH;
const std::filesystem::path kSample = STEREOISP_SAMPLE_RECORDING;

void expectSamePairs(RecordingReader& in, std::size_t first, RecordingReader& out, std::size_t count) {
    for (std::size_t i = 0; i < count; ++i) {
        const RawPair a = in.read((first + i) % in.size());
        const RawPair b = out.read(i);
        EXPECT_TRUE(a.primary.samples == b.primary.samples) << "record " << i;
        EXPECT_TRUE(a.secondary.samples == b.secondary.samples) << "record " << i;
        if (first == 0) {
            EXPECT_EQ(a.primary.captured.monotonicNs, b.primary.captured.monotonicNs) << "record " << i;
            EXPECT_EQ(a.primary.captured.wallNs, b.primary.captured.wallNs) << "record " << i;
            EXPECT_EQ(a.secondary.captured.monotonicNs, b.secondary.captured.monotonicNs) << "record " << i;
            EXPECT_EQ(a.secondary.captured.wallNs, b.secondary.captured.wallNs) << "record " << i;
        }
        EXPECT_EQ(a.scene, b.scene);
        ASSERT_EQ(a.truth.has_value(), b.truth.has_value());
        if (a.truth) {
            EXPECT_EQ(cv::norm(a.truth->primaryRgb, b.truth->primaryRgb, cv::NORM_INF), 0.0);
            cv::Mat da = a.truth->disparity.clone(), db = b.truth->disparity.clone();
            cv::patchNaNs(da, -1);
            cv::patchNaNs(db, -1);
            EXPECT_EQ(cv::norm(da, db, cv::NORM_INF), 0.0);
        }
    }
}

// Damage a killed writer may leave: at most a torn tail; every record before it intact.
void expectOnlyATornTail(RecordingReader& reader) {
    ASSERT_LE(reader.damage().size(), 1u) << reader.damageSummary();
    if (!reader.damage().empty()) {
        EXPECT_EQ(reader.damage().front().what.rfind("torn tail", 0), 0u) << reader.damageSummary();
        EXPECT_EQ(reader.damage().front().offset + reader.damage().front().length, reader.fileSize());
    }
    for (std::size_t i = 0; i < reader.size(); ++i) EXPECT_NO_THROW(reader.read(i));
}

// Waits (bounded) until the file being recorded holds `bytes`.
void waitForSize(const std::filesystem::path& path, std::uintmax_t bytes) {
    std::error_code ec;
    for (int i = 0; i < 400 && (std::filesystem::file_size(path, ec) < bytes || ec); ++i) std::this_thread::sleep_for(50ms);
}

}  // namespace

TEST(Record, CopyOfAReplayIsBitExact) {
    TempDir dir;
    const auto out = dir / "copy.sisp";
    const ProcessResult r = runProcess({kTool, "record", "--source", "replay:" + kSample.string(), "--out", out.string()},
                                       dir / "record");
    ASSERT_EQ(r.status, 0) << r.err;
    RecordingReader in(kSample), copy(out);
    EXPECT_TRUE(copy.damage().empty()) << copy.damageSummary();
    ASSERT_EQ(copy.size(), in.size());
    expectSamePairs(in, 0, copy, in.size());
    const auto& a = in.header();
    const auto& b = copy.header();
    EXPECT_EQ(a.width(), b.width());
    EXPECT_EQ(a.height(), b.height());
    EXPECT_EQ(a.cfa(), b.cfa());
    EXPECT_EQ(a.bit_depth(), b.bit_depth());
    EXPECT_EQ(a.black_level(), b.black_level());
    EXPECT_EQ(a.white_level(), b.white_level());
    EXPECT_EQ(a.noise().a(), b.noise().a());
    EXPECT_EQ(a.condition(), b.condition());
    EXPECT_EQ(a.calibration().max_disparity(), b.calibration().max_disparity());
    EXPECT_NE(b.provenance().find("copied by stereoisp record"), std::string::npos);
}

TEST(Record, RotationSplitsWithoutLosingAPair) {
    TempDir dir;
    const ProcessResult r =
        runProcess({kTool, "record", "--source", "replay:" + kSample.string(), "--loop", "--frames", "7", "--out",
                    (dir / "run.sisp").string(), "--rotate-size", "1.5"},
                   dir / "record");
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.out.find("recorded 7 pair(s)"), std::string::npos) << r.out;
    RecordingReader in(kSample);
    std::size_t total = 0;
    for (int i = 0; std::filesystem::exists(dir / ("run-000" + std::to_string(i) + ".sisp")); ++i) {
        RecordingReader part(dir / ("run-000" + std::to_string(i) + ".sisp"));
        EXPECT_TRUE(part.damage().empty());
        EXPECT_LE(part.fileSize(), 1.5e6 + 1.1e6) << "a file closes at the first record past the size";
        expectSamePairs(in, total, part, part.size());
        total += part.size();
    }
    EXPECT_EQ(total, 7u);
    EXPECT_FALSE(std::filesystem::exists(dir / "run.sisp"));
}

TEST(Record, SigtermFinishesTheRecordAndClosesCleanly) {
    TempDir dir;
    const auto out = dir / "live.sisp";
    ChildProcess record({kTool, "record", "--source", "replay:" + kSample.string(), "--loop", "--rate", "20", "--out",
                         out.string()},
                        dir / "record");
    waitForSize(out, 5'500'000);  // five of the sample's ~1.05 MB records
    record.signal(SIGTERM);
    const ProcessResult r = record.wait(30s);
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.out.find("(stopped by signal)"), std::string::npos) << r.out;
    RecordingReader reader(out);
    EXPECT_TRUE(reader.damage().empty()) << reader.damageSummary();
    EXPECT_GE(reader.size(), 5u);
}

TEST(Record, SigkillAtRandomInstantsLeavesEveryCompleteRecordReadable) {
    TempDir dir;
    std::mt19937 rng(7);
    std::uniform_int_distribution<int> delayMs(0, 400);
    for (int round = 0; round < 6; ++round) {
        const auto out = dir / ("killed" + std::to_string(round) + ".sisp");
        ChildProcess record({kTool, "record", "--source", "replay:" + kSample.string(), "--loop", "--rate", "max",
                             "--out", out.string()},
                            dir / "record");
        waitForSize(out, 1'100'000);  // recording has begun
        std::this_thread::sleep_for(std::chrono::milliseconds(delayMs(rng)));
        record.signal(SIGKILL);
        const ProcessResult r = record.wait(30s);
        EXPECT_EQ(r.status, 128 + SIGKILL);
        RecordingReader reader(out);
        EXPECT_GE(reader.size(), 1u) << "round " << round;
        expectOnlyATornTail(reader);
    }
}

// The daemon too, killed while recording (--record) at random instants: the pipeline's
// threads and the publisher are busy beside the writer, and nothing flushes on the way out.
TEST(Record, DaemonSigkilledWhileRecordingLeavesEveryCompleteRecordReadable) {
    TempDir dir;
    std::mt19937 rng(11);
    std::uniform_int_distribution<int> delayMs(0, 600);
    for (int round = 0; round < 5; ++round) {
        const auto out = dir / ("daemon-killed" + std::to_string(round) + ".sisp");
        ChildProcess daemon({kDaemon, "--source", "replay:" + kSample.string(), "--loop", "--rate", "max", "--restorer",
                             "bilinear", "--publish", "ipc://" + (dir / "d.ipc").string(), "--record", out.string()},
                            dir / "daemon");
        waitForSize(out, 1'100'000);  // recording has begun
        std::this_thread::sleep_for(std::chrono::milliseconds(delayMs(rng)));
        daemon.signal(SIGKILL);
        EXPECT_EQ(daemon.wait(30s).status, 128 + SIGKILL);
        RecordingReader reader(out);
        EXPECT_GE(reader.size(), 1u) << "round " << round;
        expectOnlyATornTail(reader);
        // The samples are the sample's, looped; a loop's timestamps continue, so they are not compared.
        RecordingReader in(kSample);
        expectSamePairs(in, in.size(), reader, reader.size());
    }
}

TEST(Record, FullDiskNamesTheErrorAndKeepsWhatWasWritten) {
    TempDir dir;
    const auto out = dir / "limited.sisp";
    // A file-size limit stands in for a full disk: the write fails past 3.5 MB (EFBIG).
    const ProcessResult r = runProcess({"/usr/bin/prlimit", "--fsize=3500000", kTool, "record", "--source",
                                        "replay:" + kSample.string(), "--loop", "--out", out.string()},
                                       dir / "record");
    EXPECT_EQ(r.status, 1) << r.err;
    EXPECT_NE(r.err.find("cannot append to recording " + out.string() + ": File too large"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("the 3 complete record(s) written stay readable"), std::string::npos) << r.err;
    RecordingReader reader(out);
    EXPECT_TRUE(reader.damage().empty()) << "the partial record was cut off: " << reader.damageSummary();
    EXPECT_EQ(reader.size(), 3u);
    RecordingReader in(kSample);
    expectSamePairs(in, 0, reader, 3);

    const ProcessResult full = runProcess(
        {kTool, "record", "--source", "replay:" + kSample.string(), "--out", "/dev/full"}, dir / "full");
    EXPECT_NE(full.status, 0);
    EXPECT_NE(full.err.find("/dev/full: No space left on device"), std::string::npos) << full.err;
}

TEST(Record, DaemonRecordsItsRawInputWhileProcessing) {
    TempDir dir;
    const auto out = dir / "input.sisp";
    const ProcessResult r =
        runProcess({kDaemon, "--source", "replay:" + kSample.string(), "--rate", "max", "--restorer", "bilinear",
                    "--publish", "ipc://" + (dir / "d.ipc").string(), "--record", out.string()},
                   dir / "daemon");
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.err.find("recording the raw input to " + out.string()), std::string::npos) << r.err;
    RecordingReader in(kSample), recorded(out);
    ASSERT_EQ(recorded.size(), in.size());
    expectSamePairs(in, 0, recorded, in.size());
}

TEST(Record, DaemonKeepsPublishingWhenItsRecordingFails) {
    TempDir dir;
    const auto out = dir / "limited.sisp";
    // Room for two of the sample's three records.
    const ProcessResult r =
        runProcess({"/usr/bin/prlimit", "--fsize=2500000", kDaemon, "--source", "replay:" + kSample.string(), "--rate",
                    "max", "--restorer", "bilinear", "--publish", "ipc://" + (dir / "d.ipc").string(), "--record",
                    out.string()},
                   dir / "daemon");
    EXPECT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.err.find("recording stopped after 2 pairs: cannot append to recording " + out.string() +
                         ": File too large; processing and publishing go on"),
              std::string::npos)
        << r.err;
    EXPECT_NE(r.err.find("3 pairs in"), std::string::npos) << "every pair was still processed: " << r.err;
    RecordingReader recorded(out);
    EXPECT_EQ(recorded.size(), 2u);
    EXPECT_TRUE(recorded.damage().empty()) << recorded.damageSummary();
}

TEST(Record, MissingCamerasAreNamedAndExitTwo) {
    TempDir dir;
    const ProcessResult v4l2 = runProcess(
        {kTool, "record", "--source", "v4l2:/dev/stereoisp-none0,/dev/stereoisp-none1", "--out", (dir / "x.sisp").string()},
        dir / "v4l2");
    EXPECT_EQ(v4l2.status, 2);
    EXPECT_NE(v4l2.err.find("/dev/stereoisp-none0: no such device"), std::string::npos) << v4l2.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "x.sisp")) << "nothing is created before the source opens";
    const ProcessResult libcamera =
        runProcess({kDaemon, "--source", "libcamera:0,1", "--publish", "ipc://" + (dir / "l.ipc").string()}, dir / "lc");
    EXPECT_EQ(libcamera.status, 2);
    EXPECT_NE(libcamera.err.find("no camera '0' (available: none)"), std::string::npos) << libcamera.err;
    const ProcessResult devices = runProcess({kTool, "devices"}, dir / "devices");
    EXPECT_EQ(devices.status, 0) << devices.err;
    EXPECT_NE(devices.out.find("libcamera: no cameras"), std::string::npos) << devices.out;
}

// The known rig the calibration tests render their boards through: 640x480, f 800 px.
StereoRig calibrationTestRig() {
    RealisticRigOptions truth;
    truth.size = {640, 480};
    truth.focal = 800;
    truth.margin = 0;
    return realisticRig(truth);
}

// issue targets for `calibrate` on a rendered P100 chessboard recording of a known rig:
// focal lengths within 0.5 %, baseline within 1 %, RMS reprojection error below 0.3 px.
TEST(Calibrate, RecoversAKnownRigFromARenderedChessboardRecording) {
    TempDir dir;
    const StereoRig rig = calibrationTestRig();
    writeChessboardRecording(dir / "board.sisp", rig, 20, 11);
    const ProcessResult r = runProcess({kTool, "calibrate", (dir / "board.sisp").string(), "--board", "9x6", "--square",
                                        "0.03", "--out", (dir / "rig.yaml").string(), "--ros",
                                        (dir / "l.yaml").string() + "," + (dir / "r.yaml").string()},
                                       dir / "calibrate", 300s);
    ASSERT_EQ(r.status, 0) << r.err << r.out;
    std::printf("%s", r.out.c_str());
    const StereoRig found = readCalibration((dir / "rig.yaml").string());
    EXPECT_NEAR(found.primary.K(0, 0) / rig.primary.K(0, 0), 1.0, 0.005);
    EXPECT_NEAR(found.primary.K(1, 1) / rig.primary.K(1, 1), 1.0, 0.005);
    EXPECT_NEAR(found.secondary.K(0, 0) / rig.secondary.K(0, 0), 1.0, 0.005);
    EXPECT_NEAR(cv::norm(*found.T) / cv::norm(*rig.T), 1.0, 0.01);
    double rms = 0;
    ASSERT_EQ(std::sscanf(r.out.substr(r.out.find("RMS reprojection error")).c_str(), "RMS reprojection error %lf", &rms), 1);
    EXPECT_LT(rms, 0.3);
    EXPECT_TRUE(std::filesystem::exists(dir / "l.yaml"));

    // A recording without the board is refused with what was searched.
    const ProcessResult none = runProcess({kTool, "calibrate", kSample.string(), "--board", "9x6", "--square", "0.03",
                                           "--out", (dir / "none.yaml").string()},
                                          dir / "none");
    EXPECT_EQ(none.status, 2);
    EXPECT_NE(none.err.find("board was found in both views of 0 of 3 record(s); at least 8 are needed"), std::string::npos)
        << none.err;
    EXPECT_FALSE(std::filesystem::exists(dir / "none.yaml"));
}

// A ChArUco board, partly outside the view at some poses: the corners both cameras found count.
TEST(Calibrate, RecoversTheRigFromAChArUcoRecording) {
    TempDir dir;
    const StereoRig rig = calibrationTestRig();
    writeChessboardRecording(dir / "charuco.sisp", rig, 20, 5, charucoScene({10, 7}, 0.03, 0.022, cv::aruco::DICT_5X5_100));
    const ProcessResult r = runProcess({kTool, "calibrate", (dir / "charuco.sisp").string(), "--charuco", "10x7", "--square",
                                        "0.03", "--marker", "0.022", "--out", (dir / "rig.yaml").string()},
                                       dir / "calibrate", 300s);
    ASSERT_EQ(r.status, 0) << r.err << r.out;
    std::printf("%s", r.out.c_str());
    const StereoRig found = readCalibration((dir / "rig.yaml").string());
    EXPECT_NEAR(found.primary.K(0, 0) / rig.primary.K(0, 0), 1.0, 0.005);
    EXPECT_NEAR(found.secondary.K(1, 1) / rig.secondary.K(1, 1), 1.0, 0.005);
    EXPECT_NEAR(cv::norm(*found.T) / cv::norm(*rig.T), 1.0, 0.01);
    const ProcessResult bad = runProcess({kTool, "calibrate", (dir / "charuco.sisp").string(), "--charuco", "10x7",
                                          "--square", "0.03", "--marker", "0.022", "--dictionary", "DICT_9X9", "--out",
                                          (dir / "x.yaml").string()},
                                         dir / "bad");
    EXPECT_EQ(bad.status, 2);
    EXPECT_NE(bad.err.find("unknown --dictionary 'DICT_9X9'"), std::string::npos) << bad.err;
}

// Issue: a recording without one intact record exited 2, the code systemd does not restart.
// `stereoisp shading` on a flat-field recording of a rig whose lenses differ: each camera's
// table undoes its own lens; a recording that is no sensor's raw is refused and an older
// table stays as it was.
TEST(Shading, MeasuresEachLensFromAFlatFieldRecording) {
    TempDir dir;
    SensorInfo sensor;
    sensor.width = 320, sensor.height = 240;
    sensor.format = BayerFormat(BayerFormat::Order::RGGB, 12);
    sensor.blackLevel = 256, sensor.whiteLevel = 4095;
    sensor.noise = {2e-4, 1e-6};
    sensor.colour = ColourMetadata{};
    RecorderOptions options;
    options.path = dir / "flat.sisp";
    options.provenance = "a white card through two lenses (tests/vignette.h)";
    PairRecorder recorder(sensor, options);
    const cv::Size size(320, 240);
    const cv::Mat card(size, CV_32FC1, cv::Scalar(0.55));
    const cv::Mat primaryLens = vignetted(card, sensor.format);
    cv::Mat secondaryLens = 0.5 * (primaryLens + card);  // half the fall-off
    std::mt19937_64 rng(21);
    for (int i = 0; i < 8; ++i) {
        cv::Mat a = primaryLens.clone(), b = secondaryLens.clone();
        addNoise(a, sensor.noise, rng);
        addNoise(b, sensor.noise, rng);
        RawPair pair;
        pair.sequence = static_cast<uint64_t>(i);
        pair.primary.samples = quantiseMosaic(a, sensor.blackLevel, sensor.whiteLevel, 12);
        pair.secondary.samples = quantiseMosaic(b, sensor.blackLevel, sensor.whiteLevel, 12);
        pair.primary.captured.monotonicNs = pair.secondary.captured.monotonicNs = i * 100000000LL;
        recorder.append(pair);
    }
    const std::string out = (dir / "shading.yml").string();
    const ProcessResult r = runProcess({kTool, "shading", options.path.string(), "--out", out, "--grid", "16x12"},
                                       dir / "shading");
    ASSERT_EQ(r.status, 0) << r.err << r.out;
    std::printf("%s", r.out.c_str());
    const cv::Mat primary = lensShadingGainMap(readLensShading(out, "primary", size));
    const cv::Mat secondary = lensShadingGainMap(readLensShading(out, "secondary", size));
    for (const cv::Point corner : {cv::Point(0, 0), cv::Point(319, 239)})
        for (int c = 0; c < 3; ++c) {
            const double lens = vignette(c, corner.x, corner.y, size);
            EXPECT_NEAR(primary.at<cv::Vec3f>(corner)[c] * lens, 1.0, 0.03) << corner << " colour " << c;
            EXPECT_NEAR(secondary.at<cv::Vec3f>(corner)[c] * 0.5 * (lens + 1), 1.0, 0.03) << corner << " colour " << c;
        }

    const std::string before = readFile(out);
    const ProcessResult srgb = runProcess({kTool, "shading", kSample.string(), "--out", out}, dir / "srgb");
    EXPECT_EQ(srgb.status, 2);
    EXPECT_NE(srgb.err.find("holds the paper's sRGB mosaics, not a sensor's linear raw"), std::string::npos) << srgb.err;
    EXPECT_EQ(readFile(out), before);
}

TEST(Record, RecordingWithoutAnIntactRecordIsDamagedInputExitOne) {
    TempDir dir;
    std::string bytes = readFile(kSample);
    for (std::size_t i = 4096; i < bytes.size(); i += 4096) bytes[i] = static_cast<char>(bytes[i] ^ 0x5a);  // every record
    writeFile(dir / "broken.sisp", bytes);
    const ProcessResult daemon = runProcess({kDaemon, "--source", "replay:" + (dir / "broken.sisp").string(), "--publish",
                                             "ipc://" + (dir / "d.ipc").string()},
                                            dir / "daemon");
    EXPECT_EQ(daemon.status, 1) << daemon.err;
    EXPECT_NE(daemon.err.find("no intact record to replay"), std::string::npos) << daemon.err;
    const ProcessResult missing = runProcess({kDaemon, "--source", "replay:" + (dir / "none.sisp").string(), "--publish",
                                              "ipc://" + (dir / "d.ipc").string()},
                                             dir / "missing");
    EXPECT_EQ(missing.status, 2) << "a missing file is set-up, not damage";
}

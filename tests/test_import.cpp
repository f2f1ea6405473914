// Raw stills in: DNG files written through libtiff (as rpicam-still writes them) are read by
// LibRaw with their levels, CFA, white balance and colour matrix, imported into a recording,
// and developed by the daemon; bad stills are named and leave no file behind.
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "datasets/stereo_dataset.h"
#include "dng_writer.h"
#include "isp/demosaic.h"
#include "isp/mosaic.h"
#include "offline/metrics.h"
#include "offline/synthesis.h"
#include "process.h"
#include "recording_fixture.h"
#include "replay/raw_still.h"
#include "vignette.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;
using namespace std::chrono_literals;

namespace {

const std::string kDaemon = STEREOISPD_PATH;
const std::string kTool = STEREOISP_PATH;
const std::filesystem::path kScenes = std::filesystem::path(STEREOISP_DATA_DIR) / "stereo/middlebury2014q";

// sRGB D65 -> XYZ, to turn a camera's RGB matrix into the XYZ matrix a DNG stores.
const cv::Matx33d kRgbToXyz(0.4124564, 0.3575761, 0.1804375, 0.2126729, 0.7151522, 0.0721750, 0.0193339, 0.1191920,
                            0.9503041);

// A linear raw still of `rgb` as a 12-bit sensor with black 256 would deliver it (through
// the vignetting lens of tests/vignette.h when `lens`).
DngContent stillOf(const cv::Mat& rgb, const LinearRawMetadata& metadata, const NoiseParams& noise, uint64_t seed,
                   bool lens = false) {
    const BayerFormat rggb(BayerFormat::Order::RGGB, 12);
    cv::Mat mosaic = mosaicFromRgb(unprocessToLinear(rgb, metadata), rggb);
    if (lens) mosaic = vignetted(mosaic, rggb);
    std::mt19937_64 rng(seed);
    addNoise(mosaic, noise, rng);
    DngContent dng;
    dng.width = static_cast<unsigned>(mosaic.cols);
    dng.height = static_cast<unsigned>(mosaic.rows);
    dng.blackLevel = 256;
    dng.whiteLevel = 4095;
    for (int y = 0; y < mosaic.rows; ++y)
        for (int x = 0; x < mosaic.cols; ++x)
            dng.samples.push_back(static_cast<uint16_t>(
                std::clamp(std::lround(256 + mosaic.at<float>(y, x) * (4095 - 256)), 0L, 4095L)));
    for (int c = 0; c < 3; ++c) dng.asShotNeutral[c] = 1.0 / metadata.whiteBalance[c];
    const cv::Matx33d xyzToCamera = metadata.rgbToCamera * kRgbToXyz.inv();
    for (int i = 0; i < 9; ++i) dng.colorMatrix1[i] = xyzToCamera(i / 3, i % 3);
    return dng;
}

// The GainMaps a phone writes for that lens: one per CFA position (pitch 2), 9x7 points over
// the frame, each the inverse of the lens's fall-off for the position's colour (RGGB).
std::vector<uint8_t> lensGainMaps(unsigned width, unsigned height) {
    const BayerFormat rggb(BayerFormat::Order::RGGB, 12);
    std::vector<DngGainMap> maps;
    for (uint32_t py = 0; py < 2; ++py)
        for (uint32_t px = 0; px < 2; ++px) {
            DngGainMap m;
            m.top = py, m.left = px, m.bottom = height, m.right = width, m.rowPitch = 2, m.colPitch = 2;
            m.pointsV = 7, m.pointsH = 9, m.spacingV = 1.0 / 6, m.spacingH = 1.0 / 8;
            const int colour = static_cast<int>(rggb.colourAt(static_cast<int>(px), static_cast<int>(py)));
            for (uint32_t i = 0; i < m.pointsV; ++i)
                for (uint32_t j = 0; j < m.pointsH; ++j) {
                    // The map's point (i, j) sits at (i / 6, j / 8) of the image, relative.
                    const double y = i * m.spacingV * height - 0.5, x = j * m.spacingH * width - 0.5;
                    m.gains.push_back(static_cast<float>(1 / vignette(colour, x, y, cv::Size(static_cast<int>(width),
                                                                                              static_cast<int>(height)))));
                }
            maps.push_back(std::move(m));
        }
    return gainMapOpcodes(maps);
}

LinearRawMetadata cameraWithUnitGreenGain(uint64_t seed) {
    std::mt19937_64 rng(seed);
    LinearRawMetadata metadata = drawLinearRawMetadata(rng);
    // A DNG's neutral has no exposure gain (that is BaselineExposure): green's gain is 1.
    const double green = metadata.whiteBalance[1];
    for (double& gain : metadata.whiteBalance) gain /= green;
    return metadata;
}

}  // namespace

TEST(RawStill, ReadsTheLevelsPatternBalanceAndMatrixADngStates) {
    TempDir dir;
    const cv::Mat rgb = loadStereoScene(findStereoScenes(kScenes / "ArtL")[0]).left(cv::Rect(0, 0, 64, 48)).clone();
    const LinearRawMetadata metadata = cameraWithUnitGreenGain(3);
    DngContent dng = stillOf(rgb, metadata, {1e-3, 1e-5}, 1);
    dng.cfa = {1, 0, 2, 1};  // GRBG
    writeDng(dir / "a.dng", dng);
    const RawStill still = readRawStill(dir / "a.dng");
    EXPECT_EQ(still.width, 64u);
    EXPECT_EQ(still.height, 48u);
    EXPECT_EQ(still.format.order(), BayerFormat::Order::GRBG);
    EXPECT_EQ(still.format.bitDepth(), 12u);
    EXPECT_EQ(still.blackLevel, 256u);
    EXPECT_EQ(still.whiteLevel, 4095u);
    EXPECT_TRUE(still.samples == dng.samples);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(still.colour.whiteBalance[c], metadata.whiteBalance[c], 1e-3) << c;
    EXPECT_TRUE(still.hasColourMatrix);
    EXPECT_LT(cv::norm(still.colour.cameraToSrgb - metadata.cameraToSrgb), 1e-3);
    EXPECT_EQ(still.camera, "StereoISP Test Sensor");
}

TEST(RawStill, FilesThatAreNotBayerRawAreNamed) {
    TempDir dir;
    auto errorOf = [](const std::filesystem::path& file) {
        try {
            readRawStill(file);
        } catch (const RawStillError& e) {
            return std::string(e.what());
        }
        return std::string();
    };
    EXPECT_NE(errorOf(dir / "none.dng").find("none.dng: not found"), std::string::npos);
    cv::imwrite((dir / "photo.png").string(), cv::Mat(16, 16, CV_8UC3, cv::Scalar(1, 2, 3)));
    std::filesystem::rename(dir / "photo.png", dir / "photo.dng");
    EXPECT_NE(errorOf(dir / "photo.dng").find("photo.dng: cannot be read as a raw image"), std::string::npos);
    writeFile(dir / "cut.dng", "II*\0garbage");
    EXPECT_NE(errorOf(dir / "cut.dng").find("cut.dng"), std::string::npos);
}

// Debian's LibRaw 0.20.2 crashes on the files fuzz_dng found (fuzz/known-crashes/dng/: a
// strcat overflow in parseHassyModel that glibc aborts on, a wild read in parse_tiff_ifd).
// Decoded in a child process, each costs an error naming the file, and the import exits 1
// (damaged input) without leaving a recording.
TEST(RawStill, ALibRawCrashIsAnErrorNamingTheFile) {
    const std::filesystem::path folder = std::filesystem::path(STEREOISP_SOURCE_DIR) / "fuzz/known-crashes/dng";
    std::vector<std::filesystem::path> crashes;
    for (const auto& entry : std::filesystem::directory_iterator(folder))
        if (entry.path().extension() == ".dng") crashes.push_back(entry.path());
    ASSERT_GE(crashes.size(), 2u);
    TempDir dir;
    DngContent good;
    good.width = good.height = 32;
    good.samples.assign(32 * 32, 1000);
    writeDng(dir / "good.dng", good);
    for (const auto& crash : crashes) {
        try {
            readRawStill(crash);
            ADD_FAILURE() << crash << " was accepted";
        } catch (const RawStillError& e) {
            // Under AddressSanitizer the overflow is reported and the child exits 1 instead of
            // aborting; either way a named error.
            EXPECT_NE(std::string(e.what()).find(crash.string() + ": "), std::string::npos) << e.what();
            std::printf("  %s\n", e.what());
        }
        const auto out = dir / "x.sisp";
        const ProcessResult r =
            runProcess({kTool, "import", (dir / "good.dng").string(), crash.string(), "--out", out.string()}, dir / "r");
        EXPECT_EQ(r.status, 1) << r.err;
        EXPECT_NE(r.err.find(crash.filename().string()), std::string::npos) << r.err;
        EXPECT_FALSE(std::filesystem::exists(out));
    }
}

// A header that claims far more samples than its file holds is refused before LibRaw
// allocates by it (a damaged header would otherwise cost gigabytes for a few bytes).
TEST(RawStill, AHeaderClaimingMoreThanTheFileHoldsIsRefused) {
    TempDir dir;
    DngContent content;
    content.width = content.height = 32;
    content.samples.assign(32 * 32, 1000);
    writeDng(dir / "good.dng", content);
    EXPECT_NO_THROW(readRawStill(dir / "good.dng"));
    // Rewrite ImageWidth and ImageLength (tags 256, 257) in the first IFD to 60000.
    std::string bytes = readFile(dir / "good.dng");
    ASSERT_EQ(bytes.substr(0, 2), "II");
    auto u16 = [&](std::size_t at) { return static_cast<unsigned>(static_cast<uint8_t>(bytes[at]) | static_cast<uint8_t>(bytes[at + 1]) << 8); };
    auto u32 = [&](std::size_t at) { return u16(at) | u16(at + 2) << 16; };
    const std::size_t ifd = u32(4);
    int patched = 0;
    for (unsigned i = 0; i < u16(ifd); ++i) {
        const std::size_t entry = ifd + 2 + 12 * i;
        const unsigned tag = u16(entry), type = u16(entry + 2);
        if (tag != 256 && tag != 257) continue;
        const uint32_t huge = 60000;
        if (type == 3) bytes[entry + 8] = static_cast<char>(huge & 0xff), bytes[entry + 9] = static_cast<char>(huge >> 8);
        else for (int b = 0; b < 4; ++b) bytes[entry + 8 + b] = static_cast<char>(huge >> (8 * b));
        ++patched;
    }
    ASSERT_EQ(patched, 2);
    writeFile(dir / "huge.dng", bytes);
    try {
        readRawStill(dir / "huge.dng");
        FAIL() << "a 60000x60000 header in a few kilobytes was accepted";
    } catch (const RawStillError& e) {
        EXPECT_NE(std::string(e.what()).find("huge.dng: its header claims 60000x60000 samples"), std::string::npos) << e.what();
    }
}

TEST(Import, RawStillPairsReplayAsLinearRawThroughTheDaemon) {
    TempDir dir;
    const StereoScene scene = loadStereoScene(findStereoScenes(kScenes / "ArtL")[0]);
    const cv::Rect crop(10, 10, 320, 240);  // ArtL at quarter size is 347x277
    const LinearRawMetadata metadata = cameraWithUnitGreenGain(7);
    const NoiseParams noise{2e-3, 4e-5};
    writeDng(dir / "left0.dng", stillOf(scene.left(crop).clone(), metadata, noise, 1));
    writeDng(dir / "right0.dng", stillOf(scene.right(crop).clone(), metadata, noise, 2));
    writeDng(dir / "left1.dng", stillOf(scene.left(crop).clone(), metadata, noise, 3));
    writeDng(dir / "right1.dng", stillOf(scene.right(crop).clone(), metadata, noise, 4));
    const auto file = dir / "stills.sisp";
    const ProcessResult imported =
        runProcess({kTool, "import", (dir / "left0.dng").string(), (dir / "right0.dng").string(),
                    (dir / "left1.dng").string(), (dir / "right1.dng").string(), "--out", file.string(), "--max-disparity",
                    "64"},
                   dir / "import");
    ASSERT_EQ(imported.status, 0) << imported.err;
    RecordingReader reader(file);
    ASSERT_EQ(reader.size(), 2u);
    const SensorInfo& sensor = reader.sensor();
    ASSERT_TRUE(sensor.colour);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(sensor.colour->whiteBalance[c], metadata.whiteBalance[c], 1e-3);
    EXPECT_LT(cv::norm(sensor.colour->cameraToSrgb - metadata.cameraToSrgb), 1e-3);
    // The single-frame estimate sees pixel-scale texture as noise (1.7x here, on a quarter-size
    // Middlebury view full of fine detail): within a factor 2 of the truth, never below it by much.
    EXPECT_GT(sensor.noise.a, noise.a / 1.2);
    EXPECT_LT(sensor.noise.a, noise.a * 2.0);
    std::printf("  noise estimated from one still: a=%.3g b=%.3g (true %.3g, %.3g)\n", sensor.noise.a, sensor.noise.b,
                noise.a, noise.b);
    EXPECT_NE(imported.out.find("noise estimated"), std::string::npos);

    const std::string endpoint = "ipc://" + (dir / "import.ipc").string();
    ChildProcess sub({kTool, "sub", endpoint, "--out", (dir / "out").string(), "--timeout", "60"}, dir / "sub");
    const ProcessResult daemon = runProcess({kDaemon, "--source", "replay:" + file.string(), "--rate", "max", "--publish",
                                             endpoint, "--restorer", "fused-bilinear", "--wait-subscribers", "1",
                                             "--wait-timeout", "30"},
                                            dir / "daemon", 120s);
    sub.wait(60s);
    ASSERT_EQ(daemon.status, 0) << daemon.err;
    const cv::Mat bgr = cv::imread((dir / "out" / "rgb_000000.png").string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(bgr.empty());
    cv::Mat rgb;
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    // Developed with the stills' own colour, against the photo; and what the raw looks like
    // demosaicked as it is.
    const cv::Mat truth = toRgb8(scene.left(crop).clone());
    const RawPair pair = reader.read(0);
    const cv::Mat raw = normaliseSamples(pair.primary.samples, sensor.width, sensor.height, sensor.blackLevel,
                                         sensor.whiteLevel);
    const double developed = psnr8(rgb, truth), undeveloped = psnr8(demosaicBilinear(raw, sensor.format), truth);
    std::printf("  imported DNG pair through stereoispd (fused-bilinear): %.2f dB, undeveloped %.2f dB\n", developed,
                undeveloped);
    EXPECT_GT(developed, undeveloped + 5);
    EXPECT_GT(developed, 22.0);  // a wrong balance or matrix gives < 20 here
}

TEST(Import, MismatchedStillsAreNamedAndNoRecordingIsLeft) {
    TempDir dir;
    DngContent small;
    small.width = 32;
    small.height = 32;
    small.samples.assign(32 * 32, 1000);
    small.whiteLevel = 4095;
    DngContent large = small;
    large.width = 48;
    large.samples.assign(48 * 32, 1000);
    writeDng(dir / "p.dng", small);
    writeDng(dir / "s.dng", large);
    const auto out = dir / "x.sisp";
    const ProcessResult r =
        runProcess({kTool, "import", (dir / "p.dng").string(), (dir / "s.dng").string(), "--out", out.string()}, dir / "r");
    EXPECT_EQ(r.status, 2);
    EXPECT_NE(r.err.find("s.dng has size 48x32 but"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("p.dng has 32x32"), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(out));
    // Black levels a few codes apart (a phone's per-shot optical black) are one sensor: the
    // samples are brought to the first primary's; far apart, another setting, refused.
    DngContent near = small, far = small;
    near.blackLevel = 3;
    far.blackLevel = 400;
    writeDng(dir / "near.dng", near);
    writeDng(dir / "far.dng", far);
    const ProcessResult rebased =
        runProcess({kTool, "import", (dir / "p.dng").string(), (dir / "near.dng").string(), "--out", out.string(),
                    "--noise-a", "0.001", "--noise-b", "0.00001"},
                   dir / "n");
    ASSERT_EQ(rebased.status, 0) << rebased.err;
    EXPECT_NE(rebased.out.find("near.dng: black level 3 brought to the recording's 0"), std::string::npos) << rebased.out;
    EXPECT_EQ(RecordingReader(out).read(0).secondary.samples[0], 997) << "1000 - 3: the same light as the primary's";
    std::filesystem::remove(out);
    const ProcessResult refused =
        runProcess({kTool, "import", (dir / "p.dng").string(), (dir / "far.dng").string(), "--out", out.string()}, dir / "f");
    EXPECT_EQ(refused.status, 2);
    EXPECT_NE(refused.err.find("far.dng has levels 400..4095"), std::string::npos) << refused.err;
    EXPECT_FALSE(std::filesystem::exists(out));
    const ProcessResult odd = runProcess({kTool, "import", (dir / "p.dng").string(), "--out", out.string()}, dir / "o");
    EXPECT_EQ(odd.status, 2);
    EXPECT_NE(odd.err.find("stills come in pairs"), std::string::npos) << odd.err;
}

// A phone's DNG calibrates its colour under two lights (ColorMatrix1 under light A, 2 under
// D65): the import keeps both as the recording's tuning, and takes the matrix for the as-shot
// light, not LibRaw's single one; a calibration without a defined light is left out and said.
TEST(Import, ADngsTwoCalibrationsMakeATuningThatFollowsTheLight) {
    TempDir dir;
    const cv::Matx33d cameraA(0.70, 0.25, 0.05, 0.15, 0.75, 0.10, 0.05, 0.30, 0.65);
    const cv::Matx33d cameraD65(0.65, 0.28, 0.07, 0.12, 0.78, 0.10, 0.04, 0.26, 0.70);
    const cv::Matx33d xyzA = cameraA * kRgbToXyz.inv(), xyzD65 = cameraD65 * kRgbToXyz.inv();
    DngContent dng;
    dng.width = dng.height = 32;
    dng.whiteLevel = 4095;
    dng.samples.assign(32 * 32, 1000);
    for (int i = 0; i < 9; ++i) dng.colorMatrix1[i] = xyzA(i / 3, i % 3);
    dng.illuminant1 = 17;
    dng.colorMatrix2 = std::array<double, 9>{};
    for (int i = 0; i < 9; ++i) (*dng.colorMatrix2)[i] = xyzD65(i / 3, i % 3);
    dng.illuminant2 = 21;
    // Shot under tungsten: the neutral is the camera's response to light A's white.
    const cv::Vec3d neutral = xyzA * cv::Vec3d(0.44757 / 0.40745, 1, (1 - 0.44757 - 0.40745) / 0.40745);
    for (int c = 0; c < 3; ++c) dng.asShotNeutral[c] = neutral[c] / neutral[1];
    writeDng(dir / "p.dng", dng);
    writeDng(dir / "s.dng", dng);
    const RawStill still = readRawStill(dir / "p.dng");
    ASSERT_EQ(still.calibrations.size(), 2u);
    EXPECT_DOUBLE_EQ(still.calibrations[0].kelvin, 2856);
    EXPECT_DOUBLE_EQ(still.calibrations[1].kelvin, 6504);
    EXPECT_LT(cv::norm(still.calibrations[0].xyzToCamera - xyzA), 1e-5) << "ColorMatrix1 as written (floats)";
    EXPECT_LT(cv::norm(still.calibrations[1].xyzToCamera - xyzD65), 1e-5);

    const auto out = dir / "two.sisp";
    const ProcessResult r =
        runProcess({kTool, "import", (dir / "p.dng").string(), (dir / "s.dng").string(), "--out", out.string(),
                    "--noise-a", "0.001", "--noise-b", "0.00001"},
                   dir / "r");
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.out.find("calibrated under 2856 K and 6504 K; the as-shot light is 2856 K"), std::string::npos) << r.out;
    RecordingReader reader(out);
    const SensorInfo& sensor = reader.sensor();
    ASSERT_TRUE(sensor.colourTuning) << "the recording carries the tuning";
    EXPECT_TRUE(sensor.colourTuning->interpolateInMired);
    EXPECT_EQ(sensor.colourTuning->matrices.size(), 2u);
    EXPECT_NEAR(sensor.colourTuning->colourTemperatureOf(sensor.colour->whiteBalance), 2856, 5);
    const cv::Matx33d tungsten = sensor.colourTuning->matrixAt(2856);
    EXPECT_LT(cv::norm(sensor.colour->cameraToSrgb - tungsten), 1e-2);
    EXPECT_GT(cv::norm(still.colour.cameraToSrgb - tungsten), 0.02) << "LibRaw's one matrix is another light's";

    // One calibration of an undefined light (0, unknown): one matrix, as before, and the note.
    DngContent unknown = dng;
    unknown.colorMatrix2.reset();
    unknown.illuminant1 = 0;
    writeDng(dir / "u.dng", unknown);
    const RawStill plain = readRawStill(dir / "u.dng");
    EXPECT_TRUE(plain.calibrations.empty());
    EXPECT_NE(plain.calibrationNote.find("ColorMatrix1 left out: its CalibrationIlluminant1 (0) is not a defined light"),
              std::string::npos)
        << plain.calibrationNote;
    // Two calibrations of one light cannot make a tuning: the file and the problem, no recording.
    DngContent twice = dng;
    twice.illuminant2 = 17;
    writeDng(dir / "t.dng", twice);
    const auto none = dir / "none.sisp";
    const ProcessResult bad = runProcess({kTool, "import", (dir / "t.dng").string(), (dir / "t.dng").string(), "--out",
                                          none.string(), "--noise-a", "0.001", "--noise-b", "0.00001"},
                                         dir / "b");
    EXPECT_NE(bad.status, 0);
    EXPECT_NE(bad.err.find("t.dng: two colour calibrations are for the same light (2856 K)"), std::string::npos) << bad.err;
    EXPECT_FALSE(std::filesystem::exists(none));
}

// Phones' DNGs carry ForwardMatrix1 / 2 beside their colour matrices: LibRaw reads them, the
// import's tuning renders with them (test_colour_tuning checks the colours).
TEST(Import, ADngsForwardMatricesReachTheRecordingsTuning) {
    TempDir dir;
    const cv::Matx33d cameraA(0.70, 0.25, 0.05, 0.15, 0.75, 0.10, 0.05, 0.30, 0.65);
    const cv::Matx33d cameraD65(0.65, 0.28, 0.07, 0.12, 0.78, 0.10, 0.04, 0.26, 0.70);
    const cv::Matx33d xyzA = cameraA * kRgbToXyz.inv(), xyzD65 = cameraD65 * kRgbToXyz.inv();
    const cv::Matx33d forwardA(0.62, 0.25, 0.09, 0.27, 0.80, -0.07, 0.05, -0.18, 0.96);
    const cv::Matx33d forwardD65(0.64, 0.22, 0.10, 0.26, 0.82, -0.08, 0.04, -0.15, 0.94);
    DngContent dng;
    dng.width = dng.height = 32;
    dng.whiteLevel = 4095;
    dng.samples.assign(32 * 32, 1000);
    dng.illuminant1 = 17;
    dng.illuminant2 = 21;
    dng.colorMatrix2 = std::array<double, 9>{};
    dng.forwardMatrix1 = std::array<double, 9>{};
    dng.forwardMatrix2 = std::array<double, 9>{};
    for (int i = 0; i < 9; ++i) {
        dng.colorMatrix1[i] = xyzA(i / 3, i % 3);
        (*dng.colorMatrix2)[i] = xyzD65(i / 3, i % 3);
        (*dng.forwardMatrix1)[i] = forwardA(i / 3, i % 3);
        (*dng.forwardMatrix2)[i] = forwardD65(i / 3, i % 3);
    }
    writeDng(dir / "p.dng", dng);
    const RawStill still = readRawStill(dir / "p.dng");
    ASSERT_EQ(still.calibrations.size(), 2u);
    ASSERT_TRUE(still.calibrations[0].forwardMatrix && still.calibrations[1].forwardMatrix);
    EXPECT_LT(cv::norm(*still.calibrations[0].forwardMatrix - forwardA), 1e-5) << "ForwardMatrix1 as written, rows XYZ";
    EXPECT_LT(cv::norm(*still.calibrations[1].forwardMatrix - forwardD65), 1e-5);
    const auto out = dir / "f.sisp";
    const ProcessResult r = runProcess({kTool, "import", (dir / "p.dng").string(), (dir / "p.dng").string(), "--out",
                                        out.string(), "--noise-a", "0.001", "--noise-b", "0.00001"},
                                       dir / "r");
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.out.find("calibrated under 2856 K and 6504 K (forward matrices)"), std::string::npos) << r.out;
    RecordingReader reader(out);
    ASSERT_TRUE(reader.sensor().colourTuning);
    EXPECT_LT(cv::norm(reader.sensor().colourTuning->matrixAt(2856) -
                       colourOfCalibration(still.calibrations[0], "p.dng").cameraToSrgb),
              1e-9);
    // AnalogBalance belongs to XYZ -> camera like CameraCalibration: the white points move with it.
    DngContent balanced = dng;
    balanced.analogBalance = std::array<double, 3>{1.25, 1, 0.8};
    writeDng(dir / "b.dng", balanced);
    const RawStill withBalance = readRawStill(dir / "b.dng");
    ASSERT_EQ(withBalance.calibrations.size(), 2u);
    const cv::Matx33d ab = cv::Matx33d::diag({1.25, 1, 0.8});
    EXPECT_LT(cv::norm(withBalance.calibrations[0].cameraCalibration - ab), 1e-6);
    EXPECT_LT(cv::norm(withBalance.calibrations[0].xyzToCamera - ab * xyzA), 1e-5);
    const WhitePoint plainWhite = colourOfCalibration(still.calibrations[0], "p.dng").whitePoint;
    const WhitePoint balancedWhite = colourOfCalibration(withBalance.calibrations[0], "b.dng").whitePoint;
    EXPECT_NEAR(balancedWhite.redRatio, 1.25 * plainWhite.redRatio, 1e-5);
    EXPECT_NEAR(balancedWhite.blueRatio, 0.8 * plainWhite.blueRatio, 1e-5);
    // Without them the same colour matrices give other matrices.
    DngContent plain = dng;
    plain.forwardMatrix1.reset();
    plain.forwardMatrix2.reset();
    writeDng(dir / "c.dng", plain);
    const RawStill withoutForward = readRawStill(dir / "c.dng");
    ASSERT_EQ(withoutForward.calibrations.size(), 2u);
    EXPECT_FALSE(withoutForward.calibrations[0].forwardMatrix);
    EXPECT_GT(cv::norm(colourOfCalibration(withoutForward.calibrations[0], "c.dng").cameraToSrgb -
                       colourOfCalibration(still.calibrations[0], "p.dng").cameraToSrgb),
              0.05);
}

// A DNG that states its lens's shading as GainMaps (phones do): the import keeps them as the
// recording's table, and stereoispd applies it unless told `--lens-shading none`.
TEST(Import, ADngsGainMapsCorrectItsLensThroughTheDaemon) {
    TempDir dir;
    const StereoScene scene = loadStereoScene(findStereoScenes(kScenes / "ArtL")[0]);
    const cv::Rect crop(10, 10, 320, 240);
    const LinearRawMetadata metadata = cameraWithUnitGreenGain(7);
    const NoiseParams noise{2e-4, 1e-6};
    DngContent left = stillOf(scene.left(crop).clone(), metadata, noise, 1, true);
    DngContent right = stillOf(scene.right(crop).clone(), metadata, noise, 2, true);
    left.opcodeList2 = right.opcodeList2 = lensGainMaps(320, 240);
    writeDng(dir / "left.dng", left);
    writeDng(dir / "right.dng", right);

    const RawStill still = readRawStill(dir / "left.dng");
    EXPECT_EQ(still.gainMaps, 4);
    ASSERT_TRUE(still.lensShading) << still.lensShadingNote;
    const cv::Mat gains = lensShadingGainMap(*still.lensShading);
    const cv::Size size(320, 240);
    for (const cv::Point p : {cv::Point(0, 0), cv::Point(160, 120), cv::Point(300, 30), cv::Point(319, 239)})
        for (int c = 0; c < 3; ++c)
            EXPECT_NEAR(gains.at<cv::Vec3f>(p)[c] * vignette(c, p.x, p.y, size), 1.0, 0.02) << p << " colour " << c;

    const auto file = dir / "lens.sisp";
    const ProcessResult imported = runProcess({kTool, "import", (dir / "left.dng").string(), (dir / "right.dng").string(),
                                               "--out", file.string(), "--max-disparity", "64"},
                                              dir / "import");
    ASSERT_EQ(imported.status, 0) << imported.err;
    EXPECT_NE(imported.out.find("lens shading: 4 GainMap(s) in"), std::string::npos) << imported.out;
    RecordingReader reader(file);
    ASSERT_TRUE(reader.sensor().lensShading);
    ASSERT_TRUE(reader.sensor().secondaryLensShading);
    const ProcessResult info = runProcess({kTool, "info", file.string()}, dir / "info");
    EXPECT_NE(info.out.find("lens shading: primary, 32x24 cells"), std::string::npos) << info.out;

    auto developed = [&](const std::string& name, std::vector<std::string> extra) {
        const std::string endpoint = "ipc://" + (dir / (name + ".ipc")).string();
        ChildProcess sub({kTool, "sub", endpoint, "--out", (dir / name).string(), "--timeout", "60"}, dir / (name + "-sub"));
        std::vector<std::string> args{kDaemon, "--source", "replay:" + file.string(), "--rate", "max", "--publish", endpoint,
                                      "--restorer", "fused-bilinear", "--wait-subscribers", "1", "--wait-timeout", "30",
                                      "--hwm", "10000"};  // the subscriber must not be outrun (see test_end_to_end)
        args.insert(args.end(), extra.begin(), extra.end());
        const ProcessResult daemon = runProcess(args, dir / (name + "-daemon"), 120s);
        sub.wait(60s);
        EXPECT_EQ(daemon.status, 0) << daemon.err;
        const cv::Mat bgr = cv::imread((dir / name / "rgb_000000.png").string(), cv::IMREAD_COLOR);
        if (bgr.empty()) return -1.0;
        cv::Mat rgb;
        cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
        return psnr8(rgb, toRgb8(scene.left(crop).clone()), 0);
    };
    const double corrected = developed("corrected", {}), ignored = developed("ignored", {"--lens-shading", "none"});
    std::printf("  a vignetted DNG pair through stereoispd (fused-bilinear): %.2f dB with its GainMaps, %.2f dB without\n",
                corrected, ignored);
    EXPECT_GT(corrected, ignored + 3);

    // Maps that cannot be used cost the table, named, not the import.
    DngContent broken = left;
    broken.opcodeList2.resize(broken.opcodeList2.size() - 40);  // the last map's gains cut off
    writeDng(dir / "broken.dng", broken);
    const RawStill cut = readRawStill(dir / "broken.dng");
    EXPECT_FALSE(cut.lensShading);
    EXPECT_NE(cut.lensShadingNote.find("cut short"), std::string::npos) << cut.lensShadingNote;
    const ProcessResult partly = runProcess({kTool, "import", (dir / "broken.dng").string(), (dir / "right.dng").string(),
                                             "--out", (dir / "partly.sisp").string()},
                                            dir / "partly");
    EXPECT_EQ(partly.status, 0) << partly.err;
    EXPECT_NE(partly.out.find("lens shading: none kept from"), std::string::npos) << partly.out;
}

// A phone writes each shot's noise as its NoiseProfile: the import takes it instead of
// estimating one, gives a secondary whose profile differs its own model, and a pair shot at
// another gain its own noise; a profile that cannot be one is named and left out.
TEST(Import, TheFilesNoiseProfilesGiveEachCameraAndPairItsNoise) {
    TempDir dir;
    const StereoScene scene = loadStereoScene(findStereoScenes(kScenes / "ArtL")[0]);
    const cv::Rect crop(10, 10, 128, 96);
    const LinearRawMetadata metadata = cameraWithUnitGreenGain(7);
    const NoiseParams primaryNoise{2e-4, 1e-6}, secondaryNoise{6e-4, 3e-6};
    DngContent left = stillOf(scene.left(crop).clone(), metadata, primaryNoise, 1);
    DngContent right = stillOf(scene.right(crop).clone(), metadata, secondaryNoise, 2);
    left.noiseProfile = {primaryNoise.a, primaryNoise.b};
    // Per colour plane, as phones write it: R, G, B.
    right.noiseProfile = {5e-4, 2e-6, 6e-4, 3e-6, 7e-4, 4e-6};
    right.bigEndian = true;  // the doubles read in either byte order
    writeDng(dir / "left.dng", left);
    writeDng(dir / "right.dng", right);
    DngContent brighter = left;  // a second shot at twice the gain
    brighter.noiseProfile = {2 * primaryNoise.a, 4 * primaryNoise.b};
    writeDng(dir / "left2.dng", brighter);

    const RawStill still = readRawStill(dir / "right.dng");
    ASSERT_TRUE(still.noiseProfile) << still.noiseNote;
    EXPECT_NEAR(still.noiseProfile->a, 6e-4, 1e-12) << "the planes' mean";
    EXPECT_NEAR(still.noiseProfile->b, 3e-6, 1e-15);

    const auto out = dir / "n.sisp";
    const ProcessResult r = runProcess({kTool, "import", (dir / "left.dng").string(), (dir / "right.dng").string(),
                                        (dir / "left2.dng").string(), (dir / "right.dng").string(), "--out", out.string()},
                                       dir / "r");
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_NE(r.out.find("noise from the files' NoiseProfile"), std::string::npos) << r.out;
    RecordingReader reader(out);
    EXPECT_NEAR(reader.sensor().noise.a, primaryNoise.a, 1e-12);
    ASSERT_TRUE(reader.sensor().secondaryNoise);
    EXPECT_NEAR(reader.sensor().secondaryNoise->a, 6e-4, 1e-12);
    EXPECT_FALSE(reader.read(0).noise) << "the header's";
    const RawPair second = reader.read(1);
    ASSERT_TRUE(second.noise);
    EXPECT_NEAR(second.noise->b, 4 * primaryNoise.b, 1e-15);
    // The second pair's secondary was shot at the first's gain, not at twice it: its own noise,
    // not the header's ratio.
    ASSERT_TRUE(second.secondaryNoise);
    EXPECT_NEAR(secondaryNoiseOf(reader.sensor(), second)->a, 6e-4, 1e-12);
    EXPECT_FALSE(reader.read(0).secondaryNoise) << "the first pair is the header's";

    DngContent bad = left;
    bad.noiseProfile = {-1e-4, 1e-6};
    writeDng(dir / "bad.dng", bad);
    const RawStill refused = readRawStill(dir / "bad.dng");
    EXPECT_FALSE(refused.noiseProfile);
    EXPECT_NE(refused.noiseNote.find("not a noise model"), std::string::npos) << refused.noiseNote;
    const ProcessResult estimated = runProcess(
        {kTool, "import", (dir / "bad.dng").string(), (dir / "right.dng").string(), "--out", (dir / "e.sisp").string()},
        dir / "e");
    ASSERT_EQ(estimated.status, 0) << estimated.err;
    EXPECT_NE(estimated.out.find("noise: none taken from"), std::string::npos) << estimated.out;
    EXPECT_NE(estimated.out.find("noise estimated from"), std::string::npos) << estimated.out;
}

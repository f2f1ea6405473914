// Speed of each pipeline stage and of the whole pipeline (PROTOCOL.md section 5).
// Input: FlyingThings3D TEST/A/0000/0006 centre-cropped to the benchmark size, synthesised
// to raw at P10 (seed 1000). Run: build/bench/pipeline_bench [--benchmark_filter=...]
#include <cstdlib>
#include <filesystem>
#include <random>

#include <benchmark/benchmark.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/core/utility.hpp>
#include <unistd.h>

#include "common/allocator.h"
#include "daemon/pipeline.h"
#include "daemon/publisher.h"
#include "datasets/stereo_dataset.h"
#include "isp/auto_exposure.h"
#include "isp/colour.h"
#include "isp/colour_tuning.h"
#include "isp/defective_pixels.h"
#include "isp/fusion.h"
#include "isp/lens_shading.h"
#include "isp/mosaic.h"
#include "isp/rectification.h"
#include "isp/restorer.h"
#include "isp/self_ensemble.h"
#include "isp/stereo_matcher.h"
#include "isp/warp.h"
#include "isp/white_balance.h"
#include "learned/learned_restorer.h"
#include "offline/synthesis.h"
#include "replay/replay_source.h"

using namespace stereoisp;

namespace {

const std::filesystem::path kScene = std::filesystem::path(STEREOISP_DATA_DIR) / "stereo/flyingthings3d/frames_cleanpass/TEST/A/0000";
const BayerFormat kFormat(BayerFormat::Order::RGGB, 12);

struct Input {
    NoisyRawPair raw;
    Disparity disparity;
    WarpedView warped;
};

const Input& input(int width, int height) {
    static std::map<std::pair<int, int>, Input> cache;
    auto [it, fresh] = cache.try_emplace({width, height});
    if (fresh) {
        const StereoScene scene = loadStereoScene(findStereoScenes(kScene)[0]);
        // Sizes beyond the 960x540 scene are scaled up first; speed hardly depends on content.
        const double scale = std::max({1.0, static_cast<double>(width) / scene.left.cols,
                                       static_cast<double>(height) / scene.left.rows});
        cv::Mat left, right;
        cv::resize(scene.left, left, {}, scale, scale, cv::INTER_LINEAR);
        cv::resize(scene.right, right, {}, scale, scale, cv::INTER_LINEAR);
        const cv::Rect crop((left.cols - width) / 2, (left.rows - height) / 2, width, height);
        std::mt19937_64 rng(1000);
        it->second.raw = synthesiseRawPair(left(crop), right(crop), kFormat, *NoiseCondition::parse("P10"), rng);
        it->second.disparity = makeSgbmRawMatcher({})->match({it->second.raw.primary, it->second.raw.secondary, kFormat, it->second.raw.noise});
        it->second.warped = warpToPrimary(it->second.raw.secondary, it->second.disparity, kFormat);
    }
    return it->second;
}

// OpenCV's pool: both cores (STEREOISP_BENCH_THREADS=1 measures one stage's own work).
int benchThreads() {
    const char* threads = std::getenv("STEREOISP_BENCH_THREADS");
    return threads ? std::max(1, std::atoi(threads)) : 2;
}

void setSize(benchmark::State& state) {
    cv::setNumThreads(benchThreads());
    state.counters["threads"] = cv::getNumThreads();
    state.counters["fps"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

void BM_Ingest(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    const auto samples = quantiseMosaic(in.raw.primary, 256, 4095, 12);
    for (auto _ : state) {
        benchmark::DoNotOptimize(normaliseSamples(samples, in.raw.primary.cols, in.raw.primary.rows, 256, 4095));
        benchmark::DoNotOptimize(normaliseSamples(samples, in.raw.primary.cols, in.raw.primary.rows, 256, 4095));
    }
    setSize(state);
}

// Third argument: the matcher, 0 = sgbm-raw (the default), 1 = sgbm-raw-opencv,
// 2 = sgbm-raw-8path, 3 = sgbm-raw-nlm.
void BM_Match(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    static const char* const kNames[] = {"sgbm-raw", "sgbm-raw-opencv", "sgbm-raw-8path", "sgbm-raw-nlm"};
    // Fourth argument: the sub-pixel refinement's window (SgbmOptions::refineWindow; 0 off).
    SgbmOptions options;
    options.refineWindow = static_cast<int>(state.range(3));
    auto matcher = makeStereoMatcher(kNames[state.range(2)], options);
    state.SetLabel(matcher->name() + (options.refineWindow > 1 ? "" : ", no sub-pixel refinement"));
    for (auto _ : state) benchmark::DoNotOptimize(matcher->match({in.raw.primary, in.raw.secondary, kFormat, in.raw.noise}));
    setSize(state);
}

// Third argument: 1 = the secondary camera has its own noise (twice the primary's variance),
// weighed by it; 0 = equal cameras.
void BM_Fuse(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    WarpedView warped = in.warped;
    if (state.range(2)) warped.sourceNoise = NoiseParams{2 * in.raw.noise.a, 2 * in.raw.noise.b};
    state.SetLabel(state.range(2) ? "unequal cameras" : "equal cameras");
    for (auto _ : state) benchmark::DoNotOptimize(fuseViews(in.raw.primary, warped, kFormat, in.raw.noise));
    setSize(state);
}

void BM_Warp(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    for (auto _ : state) benchmark::DoNotOptimize(warpToPrimary(in.raw.secondary, in.disparity, kFormat));
    setSize(state);
}

// What a calibrated, unrectified rig adds per pair (issue target: at most 3 ms at 640x480):
// rectifying both binned views before matching, the composed warp instead of the row warp,
// and the disparity brought into the primary's native geometry for publishing.
const StereoRectifier& rectifierFor(int width, int height) {
    static std::map<std::pair<int, int>, std::unique_ptr<StereoRectifier>> cache;
    auto& rectifier = cache[{width, height}];
    if (!rectifier) {
        RealisticRigOptions options;
        options.size = {width, height};
        options.focal = 1.2 * width;
        rectifier = std::make_unique<StereoRectifier>(realisticRig(options));
    }
    return *rectifier;
}

void BM_RectifyBinnedViews(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    const StereoRectifier& rectifier = rectifierFor(in.raw.primary.cols, in.raw.primary.rows);
    const cv::Mat left = binnedLuminance(in.raw.primary, kFormat), right = binnedLuminance(in.raw.secondary, kFormat);
    for (auto _ : state) {
        benchmark::DoNotOptimize(rectifier.rectifyBinned(left, 0));
        benchmark::DoNotOptimize(rectifier.rectifyBinned(right, 1));
    }
    setSize(state);
}

void BM_WarpThroughRig(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    const StereoRectifier& rectifier = rectifierFor(in.raw.primary.cols, in.raw.primary.rows);
    for (auto _ : state) {
        benchmark::DoNotOptimize(warpThroughRectification(in.raw.secondary, in.disparity, rectifier, kFormat));
        benchmark::DoNotOptimize(rectifier.toPrimaryNative(in.disparity));
    }
    setSize(state);
}

void BM_RestoreBilinear(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    auto restorer = makeBilinearRestorer();
    for (auto _ : state) benchmark::DoNotOptimize(restorer->restore({in.raw.primary, nullptr, kFormat, in.raw.noise}));
    setSize(state);
}

void BM_RestoreFusedBilinear(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    auto restorer = makeFusedBilinearRestorer();
    for (auto _ : state) benchmark::DoNotOptimize(restorer->restore({in.raw.primary, &in.warped, kFormat, in.raw.noise}));
    setSize(state);
}

// Linear raw's colour stages around the restorer (isp/colour.h, isp/white_balance.h,
// isp/lens_shading.h): the automatic white balance's estimate (third argument bit 0; on every
// fourth-argument-th frame after the first kWhiteBalanceStartupFrames, as the restorer paces it),
// white balance on the mosaic, the lens shading gains (bit 1: on the restored RGB, and on the
// mosaic the estimate sees), then colour matrix, gamma and tone on the restored RGB.
void BM_ColourStages(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    const cv::Mat rgb = makeBilinearRestorer()->restore({in.raw.primary, nullptr, kFormat, in.raw.noise});
    std::array<double, 3> gains{2.1, 1.0, 1.7};
    const cv::Matx33d matrix(1.8, -0.6, -0.2, -0.3, 1.5, -0.2, 0.0, -0.5, 1.5);
    const bool automatic = (state.range(2) & 1) != 0, shaded = (state.range(2) & 2) != 0;
    const WhiteBalanceModel awb = WhiteBalanceModel::load(STEREOISP_AWB_MODEL);
    LensShading lens;
    lens.imageSize = rgb.size();
    for (int c = 0; c < 3; ++c) lens.gains[c] = cv::Mat(24, 32, CV_32FC1, cv::Scalar(1.5f));
    const cv::Mat correction = shaded ? lensShadingGainMap(lens) : cv::Mat();
    const cv::Mat mosaicGains = shaded ? lensShadingMosaicGains(lens, kFormat) : cv::Mat();
    const int64_t period = state.range(3);
    int64_t frame = 0;
    for (auto _ : state) {
        if (automatic && (frame < kWhiteBalanceStartupFrames || frame % period == 0))
            gains = awb.estimate(shaded ? cv::Mat(in.raw.primary.mul(mosaicGains)) : in.raw.primary, kFormat);
        ++frame;
        benchmark::DoNotOptimize(whiteBalanceMosaic(in.raw.primary, kFormat, gains));
        // The shading gains in the tone pass, as the restorer applies them.
        benchmark::DoNotOptimize(cameraToDisplay(rgb, matrix, correction));
    }
    setSize(state);
}

// A tuning's lens shading following the light: a new table when the light moves (LensShadingSource,
// once per 5-mired step), its full-resolution gains and the mosaic gains the next estimate sees.
// Third argument 1: an IMX219 1080p crop's mapping onto the whole array's table as well.
void BM_LensShadingFollowsLight(benchmark::State& state) {
    const cv::Size frame(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    const ColourTuning tuning = readRaspberryPiTuning(findTuningFile("imx219"));
    const std::optional<SensorArea> area =
        state.range(2) ? std::optional<SensorArea>(SensorArea{{3280, 2464}, {680, 692, 1920, 1080}}) : std::nullopt;
    LensShadingSource source(*tuning.lensShading, frame, area);
    double kelvin = 3000;
    for (auto _ : state) {
        kelvin = kelvin == 3000 ? 6000 : 3000;  // always a step: the table is remade each time
        source.follow(kelvin);
        benchmark::DoNotOptimize(lensShadingGainMap(source.table()));
        benchmark::DoNotOptimize(lensShadingMosaicGains(source.table(), kFormat));
    }
    setSize(state);
}

// What bringing the secondary to the primary lens's shading adds per pair: its lens's gains
// warped as the secondary is (match stage), and the ratio applied with the noise scale (restore).
void BM_SecondaryLensShading(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    const ColourTuning tuning = readRaspberryPiTuning(findTuningFile("imx219"));
    const cv::Mat gains = lensShadingMosaicGains(tuning.lensShading->at(kUnknownLightKelvin, in.raw.primary.size()), kFormat);
    WarpedView warped = in.warped;
    for (auto _ : state) {
        warped.sourceGains = warpToPrimary(gains, in.disparity, kFormat).mosaic;
        benchmark::DoNotOptimize(shadedLikePrimary(warped, gains, in.raw.noise));
    }
    setSize(state);
}

// Defective pixel correction of one view (at ingest, both views get it for linear raw).
void BM_DefectCorrection(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    for (auto _ : state) {
        cv::Mat mosaic = in.raw.primary.clone();
        benchmark::DoNotOptimize(correctDefectivePixels(mosaic, kFormat, in.raw.noise));
    }
    setSize(state);
}

// The rig's auto exposure metering one primary frame (the pairing thread does it per pair).
void BM_MeterExposure(benchmark::State& state) {
    const int width = static_cast<int>(state.range(0)), height = static_cast<int>(state.range(1));
    const Input& in = input(width, height);
    std::vector<uint16_t> samples(in.raw.primary.total());
    for (std::size_t i = 0; i < samples.size(); ++i)
        samples[i] = static_cast<uint16_t>(std::clamp(in.raw.primary.ptr<float>()[i], 0.f, 1.f) * 1023);
    const AutoExposureOptions options;
    for (auto _ : state)
        benchmark::DoNotOptimize(meterExposure(samples.data(), static_cast<unsigned>(width), static_cast<unsigned>(height),
                                               0, 1023, options.highlightQuantile, options.meterStep));
    setSize(state);
}

// The learned restorers with the shipped single-view model (STEREOISP_SINGLE_MODEL).
void learnedRestore(benchmark::State& state, LearnedKind kind) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    // Third argument: 0 the default network in fp32, 1 in bf16, 2 the previous default (D5xW32).
    const char* model = state.range(2) == 2 ? STEREOISP_PREVIOUS_MODEL : STEREOISP_SINGLE_MODEL;
    auto restorer = makeLearnedRestorer(kind, model, "cpu", 2, {}, state.range(2) == 1 ? "bf16" : "fp32");
    state.SetLabel(restorer->name());
    for (auto _ : state) benchmark::DoNotOptimize(restorer->restore({in.raw.primary, &in.warped, kFormat, in.raw.noise}));
    setSize(state);
}
void BM_RestoreDemosaicNet(benchmark::State& state) { learnedRestore(state, LearnedKind::Single); }

// fused-demosaicnet in bf16 in the self-ensemble (third argument: the maps, --self-ensemble),
// with the default network (fourth argument 0) or the quality one (1, --model quality: replay
// and offline).
void BM_RestoreEnsemble(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    const char* model = state.range(3) == 1 ? STEREOISP_QUALITY_MODEL : STEREOISP_SINGLE_MODEL;
    auto restorer = makeSelfEnsembleRestorer(makeLearnedRestorer(LearnedKind::Fused, model, "cpu", 2, {}, "bf16"),
                                             static_cast<int>(state.range(2)));
    state.SetLabel(restorer->name());
    for (auto _ : state) benchmark::DoNotOptimize(restorer->restore({in.raw.primary, &in.warped, kFormat, in.raw.noise}));
    setSize(state);
}
void BM_RestoreFusedDemosaicNet(benchmark::State& state) { learnedRestore(state, LearnedKind::Fused); }

void BM_Publish(benchmark::State& state) {
    const Input& in = input(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
    PublisherOptions options;
    options.endpoint = "ipc:///tmp/stereoisp-bench-" + std::to_string(getpid()) + ".ipc";
    ZmqPublisher publisher(options);
    ProcessedFrame frame;
    frame.rgb = makeBilinearRestorer()->restore({in.raw.primary, nullptr, kFormat, in.raw.noise});
    frame.disparity = in.disparity;
    for (auto _ : state) publisher.publish(frame);
    setSize(state);
}

// The real pipeline publishing through the real publisher; no subscriber is connected, so
// this measures the pipeline, not a client.
void BM_PipelineEndToEnd(benchmark::State& state) {
    const int width = static_cast<int>(state.range(0)), height = static_cast<int>(state.range(1));
    const Input& in = input(width, height);
    const std::string file = "/tmp/stereoisp-bench-" + std::to_string(getpid()) + ".sisp";
    constexpr int kFrames = 24;
    {
        v1::RecordingHeader header;
        header.set_width(width);
        header.set_height(height);
        header.set_cfa("RGGB");
        header.set_bit_depth(12);
        header.set_packing("none");
        header.set_black_level(256);
        header.set_white_level(4095);
        header.mutable_noise()->set_a(in.raw.noise.a);
        RecordingWriter writer(file, header);
        auto bytes = [](const cv::Mat& mosaic) {
            const auto packed = packSamples(quantiseMosaic(mosaic, 256, 4095, 12), static_cast<unsigned>(mosaic.cols),
                                            static_cast<unsigned>(mosaic.rows), BayerFormat(BayerFormat::Order::RGGB, 12));
            return std::string(packed.begin(), packed.end());
        };
        for (int i = 0; i < kFrames; ++i) {
            v1::RawPairRecord record;
            record.set_index(i);
            record.mutable_primary_time()->set_monotonic_ns(i * 33333333LL);
            record.set_primary(bytes(in.raw.primary));
            record.set_secondary(bytes(in.raw.secondary));
            writer.append(record);
        }
    }
    PublisherOptions options;
    options.endpoint = "ipc:///tmp/stereoisp-bench-pipe-" + std::to_string(getpid()) + ".ipc";
    ZmqPublisher publisher(options);
    for (auto _ : state) {
        ReplaySource source(file, {ReplayOptions::Rate::Max, 0, false});
        auto matcher = makeSgbmRawMatcher({});
        const int64_t variant = state.range(2);
        auto restorer = variant == 0 ? makeFusedBilinearRestorer()
                                     : makeSelfEnsembleRestorer(
                                           makeLearnedRestorer(LearnedKind::Fused,
                                                               variant == 3 ? STEREOISP_PREVIOUS_MODEL : STEREOISP_SINGLE_MODEL,
                                                               "cpu", 2, {}, variant == 2 || variant == 4 ? "bf16" : "fp32"),
                                           variant == 4 ? 2 : 1);
        state.SetLabel(restorer->name());
        PipelineOptions pipelineOptions;
        pipelineOptions.threads = 2;
        Pipeline pipeline(source, *matcher, *restorer, publisher, pipelineOptions);
        pipeline.run();
    }
    std::filesystem::remove(file);
    cv::setNumThreads(benchThreads());
    state.counters["threads"] = benchThreads();
    state.counters["fps"] = benchmark::Counter(static_cast<double>(state.iterations() * kFrames), benchmark::Counter::kIsRate);
}

#define SIZES ->Args({640, 480})->Args({1242, 374})->Args({1280, 720})->Unit(benchmark::kMillisecond)
BENCHMARK(BM_Ingest) SIZES;
BENCHMARK(BM_Match)->ArgsProduct({{640}, {480}, {0, 1, 2, 3}, {9}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Match)->ArgsProduct({{640}, {480}, {0}, {0}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Match)->ArgsProduct({{1242}, {374}, {0}, {9}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Match)->ArgsProduct({{1280}, {720}, {0}, {0, 9}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Fuse)->Args({640, 480, 0})->Args({640, 480, 1})->Args({1280, 720, 0})->Args({1280, 720, 1})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Warp) SIZES;
BENCHMARK(BM_RectifyBinnedViews) SIZES;
BENCHMARK(BM_WarpThroughRig) SIZES;
BENCHMARK(BM_RestoreBilinear) SIZES;
BENCHMARK(BM_RestoreFusedBilinear) SIZES;
#define LEARNED_SIZES ->ArgsProduct({{640}, {480}, {0, 1, 2}})->Args({1242, 374, 0})->Args({1242, 374, 1}) \
    ->Args({1280, 720, 0})->Args({1280, 720, 1})->Unit(benchmark::kMillisecond)
BENCHMARK(BM_RestoreDemosaicNet) LEARNED_SIZES;
BENCHMARK(BM_RestoreFusedDemosaicNet) LEARNED_SIZES;
BENCHMARK(BM_RestoreEnsemble)->ArgsProduct({{640}, {480}, {1, 2}, {0}})->ArgsProduct({{640}, {480}, {1, 2, 4, 8}, {1}})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Publish) SIZES;
BENCHMARK(BM_SecondaryLensShading)->Args({640, 480})->Args({1280, 720})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DefectCorrection)->Args({640, 480})->Args({1280, 720})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MeterExposure)->Args({640, 480})->Args({1280, 720})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_LensShadingFollowsLight)->Args({640, 480, 0})->Args({1280, 720, 0})->Args({1920, 1080, 1})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ColourStages)
    ->ArgsProduct({{640}, {480}, {0, 2}, {1}})
    ->ArgsProduct({{640}, {480}, {1, 3}, {1, kDefaultWhiteBalancePeriod}})
    ->ArgsProduct({{1280}, {720}, {0, 2}, {1}})
    ->ArgsProduct({{1280}, {720}, {1, 3}, {1, kDefaultWhiteBalancePeriod}})
    ->Unit(benchmark::kMillisecond);
// Third argument: 0 = fused-bilinear restorer, 1 = fused-demosaicnet (the daemon's default),
// 2 = the same in bf16, 3 = fused-demosaicnet with the previous default network (D5xW32),
// 4 = the default in bf16 with --self-ensemble 2.
BENCHMARK(BM_PipelineEndToEnd)
    ->ArgsProduct({{640}, {480}, {0, 1, 2, 3, 4}})
    ->ArgsProduct({{1280}, {720}, {0, 1, 2, 3}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(2.0);

}  // namespace

int main(int argc, char** argv) {
    keepFreedFrameBuffers();  // as stereoispd does
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}

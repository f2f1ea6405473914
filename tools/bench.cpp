#include "tools/bench.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>
#include <opencv2/imgproc.hpp>
#include <unistd.h>

#include "common/cli.h"
#include "common/machine.h"
#include "daemon/config.h"
#include "daemon/pipeline.h"
#include "datasets/stereo_dataset.h"
#include "isp/mosaic.h"
#include "isp/noise.h"
#include "models/demosaicnet.h"
#include "models/trainer.h"
#include "offline/metrics.h"
#include "replay/recorder.h"
#include "replay/replay_source.h"

namespace fs = std::filesystem;

namespace stereoisp {
namespace {

using Clock = std::chrono::steady_clock;

constexpr unsigned kBlack = 256, kWhite = 4095;
constexpr int kWarmUpFrames = 5;  // LibTorch and OpenCV build their kernels on the first frames

// The scene scaled up where the size needs it, centre-cropped, as raw pairs at P10 (a new
// noise draw per frame, seeded) in a temporary recording; the clean view for PSNR.
struct BenchInput {
    fs::path file;
    cv::Mat truth;  // rgb8
    float maxDisparity = 0;
    ~BenchInput() {
        std::error_code ec;
        if (!file.empty()) fs::remove(file, ec);
    }
};

std::unique_ptr<BenchInput> makeInput(const StereoScene& scene, int width, int height, int frames) {
    const double scale = std::max({1.0, static_cast<double>(width) / scene.left.cols,
                                   static_cast<double>(height) / scene.left.rows});
    cv::Mat left, right, disparity;
    cv::resize(scene.left, left, {}, scale, scale, cv::INTER_LINEAR);
    cv::resize(scene.right, right, {}, scale, scale, cv::INTER_LINEAR);
    cv::resize(scene.disparity, disparity, {}, scale, scale, cv::INTER_NEAREST);
    const cv::Rect crop((left.cols - width) / 2, (left.rows - height) / 2, width, height);
    left = left(crop).clone();
    right = right(crop).clone();
    disparity = disparity(crop) * scale;
    auto input = std::make_unique<BenchInput>();
    input->truth = toRgb8(left);
    double maxDisparity = 0;
    for (int y = 0; y < disparity.rows; ++y)
        for (int x = 0; x < disparity.cols; ++x)
            if (std::isfinite(disparity.at<float>(y, x))) maxDisparity = std::max<double>(maxDisparity, disparity.at<float>(y, x));
    input->maxDisparity = static_cast<float>(std::ceil(maxDisparity));

    const BayerFormat format(BayerFormat::Order::RGGB, 12);
    const cv::Mat cleanLeft = mosaicFromRgb(left, format), cleanRight = mosaicFromRgb(right, format);
    SensorInfo sensor;
    sensor.width = static_cast<unsigned>(width);
    sensor.height = static_cast<unsigned>(height);
    sensor.format = format;
    sensor.blackLevel = kBlack;
    sensor.whiteLevel = kWhite;
    sensor.noise = NoiseCondition::photons(10).paramsFor(cv::mean(cleanLeft)[0]);
    sensor.maxDisparity = input->maxDisparity;
    RecorderOptions options;
    options.path = fs::temp_directory_path() / ("stereoisp-bench-" + std::to_string(getpid()) + "-" +
                                                std::to_string(width) + "x" + std::to_string(height) + ".sisp");
    options.provenance = "stereoisp bench: " + scene.name;
    options.baseHeader.emplace().set_condition("P10");
    input->file = options.path;
    PairRecorder recorder(sensor, options);
    for (int i = 0; i < frames; ++i) {
        std::mt19937_64 rng(1000 + static_cast<uint64_t>(i));
        cv::Mat a = cleanLeft.clone(), b = cleanRight.clone();
        addNoise(a, sensor.noise, rng);
        addNoise(b, sensor.noise, rng);
        RawPair pair;
        pair.sequence = static_cast<uint64_t>(i);
        pair.primary.captured.monotonicNs = pair.secondary.captured.monotonicNs = i * 33333333LL;
        pair.primary.samples = quantiseMosaic(a, kBlack, kWhite, 12);
        pair.secondary.samples = quantiseMosaic(b, kBlack, kWhite, 12);
        recorder.append(pair);
    }
    return input;
}

double percentile(std::vector<double> values, double p) {
    if (values.empty()) return 0;
    std::sort(values.begin(), values.end());
    const std::size_t i = std::min(values.size() - 1, static_cast<std::size_t>(p * (values.size() - 1) + 0.5));
    return values[i];
}

// Receives what the pipeline publishes: quality and timing, no sockets in the way.
class BenchSink final : public FrameSink {
public:
    explicit BenchSink(const cv::Mat& truth) : truth_(truth) {}
    void publish(const ProcessedFrame& frame) override {
        const int64_t now = std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
        publishedAt_.push_back(Clock::now());
        if (publishedAt_.size() > kWarmUpFrames) latencyMs_.push_back((now - frame.acquiredNs) / 1e6);
        psnr_.push_back(psnr8(frame.rgb, truth_));
    }
    void publishStats(const PipelineSnapshot& stats) override { last_ = stats; }

    double fps() const {
        if (publishedAt_.size() <= kWarmUpFrames + 1) return 0;
        const double seconds =
            std::chrono::duration<double>(publishedAt_.back() - publishedAt_[kWarmUpFrames]).count();
        return (publishedAt_.size() - 1 - kWarmUpFrames) / seconds;
    }
    double meanPsnr() const {
        double sum = 0;
        for (double p : psnr_) sum += p;
        return psnr_.empty() ? 0 : sum / psnr_.size();
    }
    const std::vector<double>& latencyMs() const { return latencyMs_; }
    const PipelineSnapshot& stats() const { return last_; }
    std::size_t published() const { return publishedAt_.size(); }

private:
    const cv::Mat& truth_;
    std::vector<Clock::time_point> publishedAt_;
    std::vector<double> latencyMs_, psnr_;
    PipelineSnapshot last_;
};

struct RunResult {
    std::string pipeline, size, restorerName;
    double fps = 0, psnr = 0, latencyP50 = 0, latencyP99 = 0;
    double pacedP50 = 0, pacedP99 = 0, pacedFps = 0;
    uint64_t pacedDropped = 0;
    bool paced = false;
    std::map<std::string, double> stageP50;
    double macsPerFrame = 0, networkMs = 0, networkGmacs = 0;
};

DaemonConfig configFor(const std::string& pipeline) {
    DaemonConfig config;
    const auto at = pipeline.find('@');
    config.restorer = pipeline.substr(0, at);
    // Without a suffix the daemon's default (auto); the network figures name what it chose.
    config.precision = at == std::string::npos ? "auto" : pipeline.substr(at + 1);
    config.threads = 2;
    if (config.precision != "auto" && config.precision != "fp32" && config.precision != "bf16")
        throw UsageError("pipeline '" + pipeline + "': precision must be fp32 or bf16");
    static const char* const known[] = {"fused-demosaicnet", "fused-stereonet", "demosaicnet", "fused-bilinear",
                                        "bilinear", "classic"};
    if (std::find(std::begin(known), std::end(known), config.restorer) == std::end(known))
        throw UsageError("pipeline '" + pipeline + "': unknown restorer (fused-demosaicnet, fused-stereonet, demosaicnet, "
                         "fused-bilinear, bilinear, classic)");
    return config;
}

// One pass of the real pipeline over the recording; the sink sees every frame.
void runPipeline(const DaemonConfig& config, const BenchInput& input, ReplayOptions replay, Overflow overflow,
                 BenchSink& sink, std::string* restorerName) {
    ReplaySource source(input.file, replay);
    auto matcher = makeMatcher(config, source.sensor(), source.sensor().rig);
    auto restorer = makeRestorer(config, source.sensor());
    if (restorerName) *restorerName = restorer->name();
    PipelineOptions options;
    options.threads = 2;
    options.overflow = overflow;
    options.statsInterval = std::chrono::milliseconds(100000);
    options.correctDefects = correctsDefects(config, source.sensor());  // as stereoispd does
    Pipeline pipeline(source, *matcher, *restorer, sink, options);
    const std::string error = pipeline.run();
    if (!error.empty()) throw std::runtime_error("bench pipeline: " + error);
}

// The network alone on a frame of this size: its multiply-adds and the rate it reaches.
void measureNetwork(const DaemonConfig& config, int width, int height, RunResult& result) {
    if (!isLearnedRestorer(config.restorer)) return;
    models::DemosaicNet net = models::DemosaicNet::load(defaultModel(config.restorer, false));
    net.setPrecision(models::resolvePrecision(config.precision, "cpu"));
    const int h = height / 2, w = width / 2;
    std::vector<float> in(static_cast<std::size_t>(net.architecture().inputPlanes()) * h * w, 0.3f), out(3u * 4 * h * w);
    std::vector<double> ms;
    for (int i = 0; i < 13; ++i) {
        const auto start = Clock::now();
        net.infer(in.data(), h, w, out.data());
        if (i >= 3) ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - start).count());
    }
    result.networkMs = percentile(ms, 0.5);
    result.macsPerFrame = net.macsPerPixel() * width * height;
    result.networkGmacs = result.macsPerFrame / result.networkMs / 1e6;
}

std::string jsonString(const std::string& s) {
    std::string out = "\"";
    for (char c : s) out += c == '"' || c == '\\' ? std::string("\\") + c : std::string(1, c);
    return out + "\"";
}

void writeJson(const std::string& file, const std::vector<RunResult>& results, double peakFp32, double peakBf16) {
    std::ofstream out(file);
    out << "{\n  \"machine\": " << jsonString(machineDescription()) << ",\n  \"threads\": 2,\n"
        << "  \"convolution_peak_gmacs\": {\"fp32\": " << peakFp32 << ", \"bf16\": " << peakBf16 << "},\n  \"runs\": [\n";
    for (std::size_t i = 0; i < results.size(); ++i) {
        const RunResult& r = results[i];
        out << "    {\"pipeline\": " << jsonString(r.pipeline) << ", \"restorer\": " << jsonString(r.restorerName)
            << ", \"size\": " << jsonString(r.size) << ", \"fps\": " << r.fps << ", \"psnr_db\": " << r.psnr
            << ", \"latency_ms\": {\"p50\": " << r.latencyP50 << ", \"p99\": " << r.latencyP99 << "}";
        if (r.paced)
            out << ", \"paced\": {\"fps_in\": 30, \"fps_out\": " << r.pacedFps << ", \"latency_p50_ms\": " << r.pacedP50
                << ", \"latency_p99_ms\": " << r.pacedP99 << ", \"dropped\": " << r.pacedDropped << "}";
        out << ", \"stage_p50_ms\": {";
        bool first = true;
        for (const auto& [stage, ms] : r.stageP50) {
            out << (first ? "" : ", ") << jsonString(stage) << ": " << ms;
            first = false;
        }
        out << "}";
        if (r.macsPerFrame > 0)
            out << ", \"network\": {\"gmac_per_frame\": " << r.macsPerFrame / 1e9 << ", \"ms\": " << r.networkMs
                << ", \"gmacs\": " << r.networkGmacs << "}";
        out << "}" << (i + 1 < results.size() ? "," : "") << "\n";
    }
    out << "  ]\n}\n";
}

// Frames per second per pipeline, one group of bars per size.
void writePlot(const std::string& file, const std::vector<RunResult>& results, const std::vector<std::string>& sizes,
               const std::vector<std::string>& pipelines) {
    const int width = std::max(520, 200 + 160 * static_cast<int>(sizes.size())), height = 420, left = 60, top = 40,
              bottom = 60;
    cv::Mat plot(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
    double top_fps = 30;
    for (const auto& r : results) top_fps = std::max(top_fps, r.fps);
    top_fps = std::ceil(top_fps / 10) * 10;
    const cv::Scalar ink(40, 40, 40);
    auto yOf = [&](double fps) { return top + static_cast<int>((height - top - bottom) * (1 - fps / top_fps)); };
    for (double f = 0; f <= top_fps + 1e-9; f += 10) {
        cv::line(plot, {left, yOf(f)}, {width - 150, yOf(f)}, f == 30 ? cv::Scalar(120, 120, 255) : cv::Scalar(225, 225, 225));
        cv::putText(plot, std::to_string(static_cast<int>(f)), {left - 35, yOf(f) + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.4, ink);
    }
    const cv::Scalar colours[] = {{180, 90, 20}, {60, 160, 60}, {40, 120, 220}, {150, 60, 150}, {90, 90, 90}, {20, 180, 200}};
    const int group = 160, bar = std::max(6, (group - 20) / std::max<int>(1, static_cast<int>(pipelines.size())));
    for (std::size_t s = 0; s < sizes.size(); ++s) {
        const int x0 = left + 10 + static_cast<int>(s) * group;
        for (std::size_t p = 0; p < pipelines.size(); ++p)
            for (const auto& r : results)
                if (r.size == sizes[s] && r.pipeline == pipelines[p])
                    cv::rectangle(plot, {x0 + static_cast<int>(p) * bar, yOf(r.fps)},
                                  {x0 + static_cast<int>(p + 1) * bar - 2, yOf(0)}, colours[p % 6], cv::FILLED);
        cv::putText(plot, sizes[s], {x0, height - bottom + 20}, cv::FONT_HERSHEY_SIMPLEX, 0.45, ink);
    }
    for (std::size_t p = 0; p < pipelines.size(); ++p) {
        cv::rectangle(plot, {width - 140, top + 18 * static_cast<int>(p)}, {width - 128, top + 18 * static_cast<int>(p) + 12},
                      colours[p % 6], cv::FILLED);
        cv::putText(plot, pipelines[p], {width - 122, top + 18 * static_cast<int>(p) + 11}, cv::FONT_HERSHEY_SIMPLEX, 0.38, ink);
    }
    cv::putText(plot, "stereoisp bench: frames per second (red line: 30)", {left, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.5, ink);
    cv::putText(plot, machineDescription() + ", 2 threads", {left, height - 15}, cv::FONT_HERSHEY_SIMPLEX, 0.4, ink);
    cv::imwrite(file, plot);
}

}  // namespace

int runBench(const BenchOptions& options) {
    spdlog::set_level(spdlog::level::warn);  // the pipeline's own summaries would interleave with the table
    const auto files = findStereoScenes(options.scene);
    const StereoScene scene = loadStereoScene(files.front());
    models::setTorchThreads(2);
    const double peakFp32 = models::convolutionPeakGmacs(models::Precision::Float32);
    const double peakBf16 = models::convolutionPeakGmacs(models::Precision::BFloat16);
    std::printf("stereoisp bench: %s, 2 threads (OpenCV, LibTorch); scene %s at P10, %d frames per run\n",
                machineDescription().c_str(), scene.name.c_str(), options.frames);
    std::printf("convolution peak (64x64 3x3, 160x120, channels-last): fp32 %.0f GMAC/s, bf16 %.0f GMAC/s\n\n", peakFp32,
                peakBf16);
    std::vector<RunResult> results;
    for (std::size_t s = 0; s < options.sizes.size(); ++s) {
        unsigned w = 0, h = 0;
        if (!parseWxH(options.sizes[s], w, h) || w % 2 || h % 2 || w < 64 || h < 64 || w > 8192 || h > 8192)
            throw UsageError("--sizes: '" + options.sizes[s] + "' is not an even WxH of 64x64 to 8192x8192");
        const int width = static_cast<int>(w), height = static_cast<int>(h);
        const auto input = makeInput(scene, width, height, options.frames);
        std::printf("%dx%d (search range %.0f px)\n", width, height, input->maxDisparity);
        std::printf("  %-24s %6s %8s %9s %9s %8s %8s %8s %8s %10s\n", "pipeline", "fps", "PSNR dB", "lat p50", "lat p99",
                    "ingest", "match", "restore", "publish", "net GMAC/s");
        for (const std::string& name : options.pipelines) {
            const DaemonConfig config = configFor(name);
            RunResult result;
            result.pipeline = name;
            result.size = options.sizes[s];
            BenchSink sink(input->truth);
            runPipeline(config, *input, {ReplayOptions::Rate::Max, 0, false}, Overflow::Block, sink, &result.restorerName);
            result.fps = sink.fps();
            result.psnr = sink.meanPsnr();
            result.latencyP50 = percentile(sink.latencyMs(), 0.5);
            result.latencyP99 = percentile(sink.latencyMs(), 0.99);
            for (const auto& stage : sink.stats().stages) result.stageP50[stage.stage] = stage.timing.p50Ms;
            if (s == 0 && options.pacedFps > 0) {
                // Paced like a camera, dropping the oldest as a live source does.
                BenchSink paced(input->truth);
                runPipeline(config, *input, {ReplayOptions::Rate::Fixed, options.pacedFps, false}, Overflow::DropOldest,
                            paced, nullptr);
                result.paced = true;
                result.pacedFps = paced.fps();
                result.pacedP50 = percentile(paced.latencyMs(), 0.5);
                result.pacedP99 = percentile(paced.latencyMs(), 0.99);
                result.pacedDropped = paced.stats().dropped;
            }
            measureNetwork(config, width, height, result);
            auto stage = [&](const char* key) {
                const auto it = result.stageP50.find(key);
                return it == result.stageP50.end() ? 0.0 : it->second;
            };
            char network[48] = "";
            if (result.macsPerFrame > 0)
                std::snprintf(network, sizeof network, "%.0f (%.0f%%)", result.networkGmacs,
                              100 * result.networkGmacs /
                                  (models::resolvePrecision(config.precision, "cpu") == models::Precision::BFloat16
                                       ? peakBf16
                                       : peakFp32));
            std::printf("  %-24s %6.1f %8.2f %9.1f %9.1f %8.1f %8.1f %8.1f %8.1f %10s\n", name.c_str(), result.fps,
                        result.psnr, result.latencyP50, result.latencyP99, stage("ingest"), stage("match"),
                        stage("restore"), stage("publish"), network);
            results.push_back(result);
        }
        if (s == 0 && options.pacedFps > 0) {
            std::printf("  paced at %.0f fps (drop oldest):\n", options.pacedFps);
            for (const auto& r : results)
                if (r.paced && r.size == options.sizes[s])
                    std::printf("  %-24s %6.1f fps out, latency p50 %.1f ms, p99 %.1f ms, %lu dropped\n", r.pipeline.c_str(),
                                r.pacedFps, r.pacedP50, r.pacedP99, static_cast<unsigned long>(r.pacedDropped));
        }
        std::printf("\n");
    }
    for (const auto& r : results)
        if (r.macsPerFrame > 0 && r.size == options.sizes.front())
            std::printf("%s: %s, %.2f GMAC per %s frame, network alone %.1f ms\n", r.pipeline.c_str(), r.restorerName.c_str(),
                        r.macsPerFrame / 1e9, r.size.c_str(), r.networkMs);
    if (!options.json.empty()) writeJson(options.json, results, peakFp32, peakBf16);
    if (!options.plot.empty()) writePlot(options.plot, results, options.sizes, options.pipelines);
    return 0;
}

}  // namespace stereoisp

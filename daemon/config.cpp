#include "daemon/config.h"

#include <algorithm>
#include <sstream>
#include <stdexcept>

#include "capture/v4l2_camera.h"
#include "learned/learned_restorer.h"

namespace stereoisp {

CommandLine daemonCommandLine() {
    return CommandLine(
        "stereoispd: turns synchronised raw Bayer pairs into RGB + disparity and publishes them over ZeroMQ\n\n"
        "usage: stereoispd --source replay:FILE [--rate recorded|max|FPS] [--loop] --publish ENDPOINT [options]\n"
        "       stereoispd --source v4l2:/dev/videoA,/dev/videoB --width W --height H --format RGGB10 [options]",
        {
            {"config", "FILE", "read options from FILE (key = value); command-line options win"},
            {"source", "SOURCE", "replay:FILE or v4l2:PRIMARY,SECONDARY"},
            {"rate", "RATE", "replay pacing: recorded (default), max, or frames per second"},
            {"loop", "", "replay: start over at the end"},
            {"publish", "ENDPOINT", "ZeroMQ endpoint to bind (default tcp://127.0.0.1:5560; ipc://PATH works too)"},
            {"matcher", "NAME", "stereo matcher: sgbm-raw (default), sgbm-raw-8path (2x time), sgbm-raw-nlm (most accurate, not real time)"},
            {"no-fill", "", "matcher: publish and warp measured disparity only (default: holes filled, marked 128)"},
            {"restorer", "NAME", "demosaic/denoise: fused-demosaicnet, demosaicnet (primary only), stereo-demosaicnet, "
                                 "fused-bilinear, bilinear (primary only); default fused-demosaicnet"},
            {"model", "FILE", "weights for the learned restorers (default: the shipped models/weights/*.sispnet)"},
            {"max-disparity", "PX", "disparity search range in pixels (default: the recording's hint, else 128)"},
            {"device", "DEVICE", "where models run: cpu (default) or cuda"},
            {"threads", "N", "worker threads for parallel loops (default 2)"},
            {"drop", "POLICY", "when a stage falls behind: auto (drop oldest for live sources only), never, oldest"},
            {"wait-subscribers", "N", "hold the source until N subscribers joined (default 0)"},
            {"wait-timeout", "S", "give up waiting for subscribers after S seconds (default 10)"},
            {"rgb-encoding", "ENC", "rgb8 (default) or rgb16"},
            {"hwm", "N", "ZeroMQ send high-water mark in messages per subscriber (default 16)"},
            {"stats-interval", "MS", "stats message period (default 1000)"},
            {"log-level", "LEVEL", "trace, debug, info (default), warn, error"},
            {"width", "W", "v4l2: frame width (default 1280)"},
            {"height", "H", "v4l2: frame height (default 720)"},
            {"format", "FMT", "v4l2: Bayer format, e.g. RGGB10, RGGB12P (default RGGB10)"},
            {"black-level", "N", "v4l2: black level (default 64)"},
            {"white-level", "N", "v4l2: white level (default 1023)"},
            {"noise-a", "A", "v4l2: shot-noise gain a of variance a*x+b (default 0)"},
            {"noise-b", "B", "v4l2: read-noise variance b (default 0)"},
            {"max-skew-ms", "MS", "v4l2: largest capture-time difference within a pair (default 5)"},
            {"version", "", "print the version and exit"},
        });
}

DaemonConfig parseDaemonConfig(const CommandLine& cli) {
    DaemonConfig config;
    config.source = cli.get("source");
    if (config.source.empty()) throw UsageError("--source is required (replay:FILE or v4l2:PRIMARY,SECONDARY)");
    if (config.source.rfind("replay:", 0) != 0 && config.source.rfind("v4l2:", 0) != 0)
        throw UsageError("unknown source '" + config.source + "' (expected replay:FILE or v4l2:PRIMARY,SECONDARY)");
    const auto rate = parseReplayRate(cli.get("rate", "recorded"), config.replay.fps);
    if (!rate) throw UsageError("--rate must be recorded, max or a frame rate, got '" + cli.get("rate") + "'");
    config.replay.rate = *rate;
    config.replay.loop = cli.getBool("loop");
    config.publish = cli.get("publish", config.publish);
    config.matcher = cli.get("matcher", config.matcher);
    try {
        makeStereoMatcher(config.matcher, {});
    } catch (const std::invalid_argument& e) {
        throw UsageError(e.what());
    }
    config.fillHoles = !cli.getBool("no-fill");
    config.restorer = cli.get("restorer", config.restorer);
    static const char* const kRestorers[] = {"fused-demosaicnet", "demosaicnet", "stereo-demosaicnet", "fused-bilinear",
                                             "bilinear"};
    if (std::find(std::begin(kRestorers), std::end(kRestorers), config.restorer) == std::end(kRestorers))
        throw UsageError("unknown restorer '" + config.restorer +
                         "' (available: fused-demosaicnet, demosaicnet, stereo-demosaicnet, fused-bilinear, bilinear)");
    config.model = cli.get("model");
    config.maxDisparity = static_cast<float>(cli.getNumber("max-disparity", 0, 0, 1024));
    config.device = cli.get("device", config.device);
    if (config.device != "cpu" && config.device != "cuda")
        throw UsageError("--device must be cpu or cuda, got '" + config.device + "'");
    if (config.device == "cuda" && config.restorer.find("demosaicnet") == std::string::npos)
        throw UsageError("--device cuda: restorer " + config.restorer + " runs on the CPU only; the learned restorers "
                         "(fused-demosaicnet, demosaicnet, stereo-demosaicnet) run on CUDA");
    config.threads = static_cast<unsigned>(cli.getInteger("threads", config.threads, 1, 256));
    config.drop = cli.get("drop", config.drop);
    if (config.drop != "auto" && config.drop != "never" && config.drop != "oldest")
        throw UsageError("--drop must be auto, never or oldest, got '" + config.drop + "'");
    config.waitSubscribers = static_cast<int>(cli.getInteger("wait-subscribers", 0, 0, 1000));
    config.waitTimeoutS = cli.getNumber("wait-timeout", config.waitTimeoutS, 0, 3600);
    const std::string encoding = cli.get("rgb-encoding", "rgb8");
    if (encoding != "rgb8" && encoding != "rgb16") throw UsageError("--rgb-encoding must be rgb8 or rgb16");
    config.rgb16 = encoding == "rgb16";
    config.sendHighWaterMark = static_cast<int>(cli.getInteger("hwm", config.sendHighWaterMark, 1, 100000));
    config.statsIntervalMs = static_cast<int>(cli.getInteger("stats-interval", config.statsIntervalMs, 10, 3600000));
    config.logLevel = cli.get("log-level", config.logLevel);
    config.width = static_cast<unsigned>(cli.getInteger("width", config.width, 2, 16384));
    config.height = static_cast<unsigned>(cli.getInteger("height", config.height, 2, 16384));
    config.format = cli.get("format", config.format);
    if (!BayerFormat::fromString(config.format))
        throw UsageError("unknown Bayer format '" + config.format + "' (e.g. RGGB10, BGGR12, GRBG10P)");
    config.blackLevel = static_cast<unsigned>(cli.getInteger("black-level", config.blackLevel, 0, 65535));
    config.whiteLevel = static_cast<unsigned>(cli.getInteger("white-level", config.whiteLevel, 1, 65535));
    config.noise.a = cli.getNumber("noise-a", 0, 0, 1);
    config.noise.b = cli.getNumber("noise-b", 0, 0, 1);
    config.maxSkewMs = cli.getNumber("max-skew-ms", config.maxSkewMs, 0, 1000);
    return config;
}

std::unique_ptr<PairSource> makeSource(const DaemonConfig& config) {
    if (config.source.rfind("replay:", 0) == 0)
        return std::make_unique<ReplaySource>(config.source.substr(7), config.replay);
    const std::string devices = config.source.substr(5);
    const auto comma = devices.find(',');
    if (comma == std::string::npos)
        throw UsageError("v4l2 source needs two devices: v4l2:PRIMARY,SECONDARY, got '" + config.source + "'");
    V4l2PairConfig v4l2;
    const BayerFormat format = *BayerFormat::fromString(config.format);
    v4l2.primary = {devices.substr(0, comma), config.width, config.height, format, 4};
    v4l2.secondary = {devices.substr(comma + 1), config.width, config.height, format, 4};
    v4l2.maxSkewNs = static_cast<int64_t>(config.maxSkewMs * 1e6);
    v4l2.blackLevel = config.blackLevel;
    v4l2.whiteLevel = config.whiteLevel;
    v4l2.noise = config.noise;
    return std::make_unique<V4l2PairSource>(v4l2);
}

std::unique_ptr<StereoMatcher> makeMatcher(const DaemonConfig& config, const SensorInfo& sensor) {
    SgbmOptions options;
    if (config.maxDisparity > 0) options.maxDisparity = config.maxDisparity;
    else if (sensor.maxDisparity > 0) options.maxDisparity = sensor.maxDisparity;
    options.fillHoles = config.fillHoles;
    return makeStereoMatcher(config.matcher, options);
}

std::string defaultModel(const std::string& restorer) {
    const char* file = restorer == "stereo-demosaicnet" ? "stereo_d5w32.sispnet" : "single_d5w32.sispnet";
    return std::string(STEREOISP_MODEL_DIR) + "/" + file;
}

std::unique_ptr<Restorer> makeRestorer(const DaemonConfig& config) {
    if (config.restorer == "bilinear") return makeBilinearRestorer();
    if (config.restorer == "fused-bilinear") return makeFusedBilinearRestorer();
    const LearnedKind kind = config.restorer == "demosaicnet"  ? LearnedKind::Single
                             : config.restorer == "stereo-demosaicnet" ? LearnedKind::Stereo
                                                                       : LearnedKind::Fused;
    const std::string model = config.model.empty() ? defaultModel(config.restorer) : config.model;
    return makeLearnedRestorer(kind, model, config.device, static_cast<int>(config.threads));
}

Overflow overflowPolicy(const DaemonConfig& config, const PairSource& source) {
    if (config.drop == "oldest") return Overflow::DropOldest;
    if (config.drop == "never") return Overflow::Block;
    return source.isLive() ? Overflow::DropOldest : Overflow::Block;
}

}  // namespace stereoisp

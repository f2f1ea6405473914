#include "daemon/config.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include <spdlog/spdlog.h>

#include "replay/recorder.h"
#include "isp/self_ensemble.h"
#include "learned/learned_restorer.h"

namespace stereoisp {

namespace {

// "5600K": a light's colour temperature for --white-balance; nullopt for anything else.
std::optional<double> whiteBalanceKelvin(const std::string& text) {
    if (text.size() < 2 || (text.back() != 'K' && text.back() != 'k')) return std::nullopt;
    const std::string number = text.substr(0, text.size() - 1);
    if (number.find_first_not_of("0123456789.") != std::string::npos || number.front() == '.') return std::nullopt;
    char* end = nullptr;
    const double kelvin = std::strtod(number.c_str(), &end);
    return end && *end == '\0' ? std::optional<double>(kelvin) : std::nullopt;
}

// The restorers by name: one table gives the help, the validation and the error message.
struct RestorerEntry {
    const char* name;
    const char* note;  // shown in brackets, may be empty
    bool learned;      // runs a network: has a --model, runs on CUDA
};
constexpr RestorerEntry kRestorers[] = {
    {"fused-demosaicnet", "views averaged where they agree, then the network", true},
    {"fused-stereonet", "the fusion, the warped view and its validity into one learned stereo network", true},
    {"demosaicnet", "primary only", true},
    {"stereo-demosaicnet", "the paper's network", true},
    {"fused-bilinear", "", false},
    {"bilinear", "primary only", false},
    {"classic", "primary only: OpenCV demosaic + non-local means", false},
};

std::string restorerHelp(bool notes = true, bool learnedOnly = false) {
    std::string text;
    for (const auto& entry : kRestorers) {
        if (learnedOnly && !entry.learned) continue;
        if (!text.empty()) text += ", ";
        text += entry.name;
        if (notes && *entry.note) text += std::string(" (") + entry.note + ")";
    }
    return text;
}

}  // namespace

std::string restorerForModel(const std::string& model) {
    if (model.empty() || model == "realtime" || model == "quality") return "fused-stereonet";
    try {
        switch (learnedKindOf(model)) {
        case LearnedKind::FusedStereo: return "fused-stereonet";
        case LearnedKind::Stereo: return "stereo-demosaicnet";
        case LearnedKind::Single:
        case LearnedKind::Fused: break;
        }
    } catch (const std::runtime_error&) {
        // Unreadable: loading it names the file and the problem.
    }
    return "fused-demosaicnet";
}

std::string restorerForSource(const DaemonConfig& config, const SensorInfo& sensor) {
    if (config.restorerNamed || config.restorer != "fused-stereonet") return config.restorer;
    if (!sensor.secondaryNoise) return config.restorer;
    constexpr double kMidTone = 0.2;       // of the white level
    constexpr double kEqualWithin = 1.25;  // a calibration's spread between two units of one sensor
    const bool noisier = sensor.secondaryNoise->variance(kMidTone) > kEqualWithin * sensor.noise.variance(kMidTone);
    return noisier ? "fused-demosaicnet" : config.restorer;
}

CommandLine daemonCommandLine() {
    std::vector<OptionSpec> options{
        {"config", "FILE", "read options from FILE (key = value); command-line options win"},
    };
    for (auto& spec : sourceOptionSpecs()) options.push_back(std::move(spec));
    const std::vector<OptionSpec> daemon{
        {"record", "FILE", "also record the raw input to FILE (.sisp) while processing it"},
        {"publish", "ENDPOINT", "ZeroMQ endpoint to bind (default tcp://127.0.0.1:5560; ipc://PATH works too)"},
        {"control", "ENDPOINT", "control endpoint (ZeroMQ REP; `stereoisp ctl`): default ipc://$RUNTIME_DIRECTORY/control.ipc "
                                "under systemd, else none; none = off"},
        {"curve-secret", "FILE", "the daemon's CURVE secret key (`stereoisp keygen`): encrypts publish and control, "
                                 "needed to bind beyond loopback"},
        {"curve-clients", "FILE", "public keys of the clients allowed in (one per line) when CURVE is on"},
        {"matcher", "NAME", "stereo matcher: sgbm-raw (default, our own semi-global matching), sgbm-raw-opencv (OpenCV's, the default before session 27), sgbm-raw-8path (OpenCV's, 8 paths), sgbm-raw-nlm (OpenCV's, 8 paths and a non-local-means pre-filter, 2x time)"},
        {"no-fill", "", "matcher: publish and warp measured disparity only (default: holes filled, marked 128)"},
        {"restorer", "NAME", "demosaic/denoise: " + restorerHelp() + "; default: the one --model is for "
                              "(fused-stereonet with the shipped networks, fused-demosaicnet with a single-view "
                              "network's file or a noisier secondary camera)"},
        {"model", "FILE", "weights for the learned restorers: realtime (default: the shipped network for the domain), "
                          "quality (the shipped quality network for the domain, 5x the compute: replay and offline) or a .sispnet file"},
        {"max-disparity", "PX", "disparity search range in pixels (default: from --min-depth, else the recording's hint, else 128)"},
        {"min-depth", "M", "calibrated rig: the nearest distance to match, in metres; sets the search range to "
                           "focal x baseline / M, rounded up to the matcher's step (the recording's worst case may be far wider)"},
        {"device", "DEVICE", "where models run: cpu (default) or cuda"},
        {"precision", "P", "learned restorers' arithmetic: auto (default: bf16 where the CPU has AVX512-BF16 or AMX, "
                           "else fp32), fp32 or bf16"},
        {"self-ensemble", "N", "learned restorers: restore N transposed / flipped copies and average them (1 default, 2, 4, "
                               "8): N times the restore's compute, for replay and offline use (with --model quality)"},
        {"fusion-tolerance", "T,F,L[,PT,PF,PL]", "the fusion's agreement tests, in standard deviations of the noise: "
                                                 "measured disparity, filled disparity, low-pass (default: the model's own; "
                                                 "3,1.5,2.5, the quality networks 2,1,2), then optionally the same three "
                                                 "of the tests on the four CFA planes pooled (default 4,2,2.5)"},
        {"threads", "N", "worker threads for parallel loops (default 2)"},
        {"drop", "POLICY", "when a stage falls behind: auto (drop oldest for live sources only), never, oldest"},
        {"wait-subscribers", "N", "hold the source until N subscribers joined (default 0)"},
        {"wait-timeout", "S", "give up waiting for subscribers after S seconds (default 10)"},
        {"rgb-encoding", "ENC", "rgb8 (default) or rgb16"},
        {"hwm", "N", "ZeroMQ send high-water mark in messages per subscriber (default 16)"},
        {"stats-interval", "MS", "stats message period (default 1000)"},
        {"log-level", "LEVEL", "trace, debug, info (default), warn, error"},
        {"publish-rectified", "", "calibrated rigs: also publish rectified_rgb and rectified_disparity (rectified frame)"},
        {"publish-single", "", "debug: also publish single_rgb, the primary restored alone by the same restorer (the "
                               "stereo gain live, e.g. in `stereoisp view`; costs a second restore)"},
        {"publish-depth", "", "calibrated rigs: also publish depth (metres, 32FC1, NaN where unmeasured: REP 117)"},
        {"depth-filled", "", "depth: include the filled disparities too"},
        {"white-balance", "WB", "linear raw: auto (estimated per frame by the shipped awb_linear model, smoothed over time), "
                                "R,G,B gains, or a light's colour temperature, e.g. 5600K (the sensor tuning's white point "
                                "there; needs --tuning or a tuned source) (default: the recording's or --colour-matrix "
                                "camera's metadata)"},
        {"awb-model", "FILE", "--white-balance auto: the estimator (default: the shipped awb_SENSOR.awb for --tuning "
                              "SENSOR where there is one, else awb_linear.awb, fitted to PROTOCOL section 6's camera; "
                              "`stereoisp fit-awb --tuning SENSOR` fits one to a sensor)"},
        {"awb-period", "N", "--white-balance auto: estimate on every Nth frame after the first 10 (default 10, as "
                            "libcamera's AWB; 1: every frame); the gains move towards the latest estimate on every frame"},
        {"rgb-transfer", "T", "linear raw: srgb (default: gamma 1/2.2 and a tone curve, for display) or linear (linear "
                              "sRGB primaries, the colour matrix alone, clipped: for machine vision that wants light "
                              "in proportion; with --rgb-encoding rgb16 for the shadows)"},
        {"defect-correction", "MODE", "hot and dead samples replaced by their neighbours' median: auto (default: for "
                                      "linear raw, i.e. cameras, DNGs and linear recordings), on or off"},
        {"lens-shading", "FILE", "linear raw: correct the primary lens's vignetting and colour shading with this table "
                                 "(`stereoisp shading` from flat-field captures; its secondary camera brings a fused view "
                                 "to the primary's shading), tuning (the --tuning file's tables "
                                 "for the sensor's own lens module, or those a tuned rig's recording carries, following "
                                 "each frame's light and mapped onto the mode's crop where the source reports it), or none (default: the recording's table, e.g. a DNG's GainMap, when it has "
                                 "one)"},
        {"frame-id", "ID", "frame id of the primary camera in published camera models (default stereoisp_primary)"},
        {"version", "", "print the version and exit"},
    };
    options.insert(options.end(), daemon.begin(), daemon.end());
    return CommandLine(
        "stereoispd: turns synchronised raw Bayer pairs into RGB + disparity and publishes them over ZeroMQ\n\n"
        "usage: stereoispd --source replay:FILE [--rate recorded|max|FPS] [--loop] --publish ENDPOINT [options]\n"
        "       stereoispd --source v4l2:/dev/videoA,/dev/videoB --width W --height H --format RGGB10 [options]\n"
        "       stereoispd --source libcamera:0,1 --width W --height H --format RGGB10P [options]",
        std::move(options));
}

DaemonConfig parseDaemonConfig(const CommandLine& cli) {
    DaemonConfig config;
    config.source = parseSourceConfig(cli);
    config.record = cli.get("record");
    config.publish = cli.get("publish", config.publish);
    const char* runtimeDirectory = std::getenv("RUNTIME_DIRECTORY");
    config.control = cli.get("control", runtimeDirectory && *runtimeDirectory
                                            ? "ipc://" + std::string(runtimeDirectory) + "/control.ipc"
                                            : std::string("none"));
    if (config.control == "none") config.control.clear();
    config.curveSecret = cli.get("curve-secret");
    config.curveClients = cli.get("curve-clients");
    config.matcher = cli.get("matcher", config.matcher);
    try {
        if (!config.matcher.empty()) makeStereoMatcher(config.matcher, {});
    } catch (const std::invalid_argument& e) {
        throw cli.error("matcher", e.what());
    }
    config.fillHoles = !cli.getBool("no-fill");
    config.model = cli.get("model");
    config.restorerNamed = cli.has("restorer");
    config.restorer = config.restorerNamed ? cli.get("restorer") : restorerForModel(config.model);
    if (std::none_of(std::begin(kRestorers), std::end(kRestorers),
                     [&](const RestorerEntry& entry) { return config.restorer == entry.name; }))
        throw cli.error("restorer", "unknown restorer '" + config.restorer + "' (available: " + restorerHelp(false) + ")");
    config.maxDisparity = static_cast<float>(cli.getNumber("max-disparity", 0, 0, 1024));
    config.source.maxDisparity = config.maxDisparity;
    config.minDepth = cli.getNumber("min-depth", 0, 0, 1e6);
    config.device = cli.get("device", config.device);
    config.precision = cli.get("precision", config.precision);
    if (config.precision != "auto" && config.precision != "fp32" && config.precision != "bf16")
        throw cli.error("precision", "--precision must be auto, fp32 or bf16, got '" + config.precision + "'");
    if (config.device != "cpu" && config.device != "cuda")
        throw cli.error("device", "--device must be cpu or cuda, got '" + config.device + "'");
    if (config.device == "cuda" && !isLearnedRestorer(config.restorer))
        throw cli.error("device", "--device cuda: restorer " + config.restorer + " runs on the CPU only; the learned restorers "
                         "(" + restorerHelp(false, true) + ") run on CUDA");
    config.selfEnsemble = static_cast<int>(cli.getInteger("self-ensemble", 1, 1, 8));
    if (!isSelfEnsembleSize(config.selfEnsemble))
        throw cli.error("self-ensemble", "--self-ensemble must be 1, 2, 4 or 8, got " + std::to_string(config.selfEnsemble));
    if (config.selfEnsemble > 1 && !isLearnedRestorer(config.restorer))
        throw cli.error("self-ensemble", "--self-ensemble: restorer " + config.restorer + " has no network to ensemble; "
                        "the learned restorers (" + restorerHelp(false, true) + ") do");
    config.fusionTolerance = cli.get("fusion-tolerance");
    if (!config.fusionTolerance.empty()) {
        if (!parseFusionTolerances(config.fusionTolerance))
            throw cli.error("fusion-tolerance", "--fusion-tolerance is three numbers above zero (measured, filled, low-pass), "
                                                "or six (then the pooled tests' three), got '" + config.fusionTolerance + "'");
        if (!fusesViews(config.restorer))
            throw cli.error("fusion-tolerance", "--fusion-tolerance: restorer " + config.restorer + " does not fuse the views; "
                                                "the fused-* restorers do");
    }
    config.threads = static_cast<unsigned>(cli.getInteger("threads", config.threads, 1, 256));
    config.drop = cli.get("drop", config.drop);
    if (config.drop != "auto" && config.drop != "never" && config.drop != "oldest")
        throw cli.error("drop", "--drop must be auto, never or oldest, got '" + config.drop + "'");
    config.waitSubscribers = static_cast<int>(cli.getInteger("wait-subscribers", 0, 0, 1000));
    config.waitTimeoutS = cli.getNumber("wait-timeout", config.waitTimeoutS, 0, 3600);
    const std::string encoding = cli.get("rgb-encoding", "rgb8");
    if (encoding != "rgb8" && encoding != "rgb16") throw cli.error("rgb-encoding", "--rgb-encoding must be rgb8 or rgb16");
    config.rgb16 = encoding == "rgb16";
    config.rgbTransfer = cli.get("rgb-transfer", "srgb");
    if (config.rgbTransfer != "srgb" && config.rgbTransfer != "linear")
        throw cli.error("rgb-transfer", "--rgb-transfer must be srgb or linear, got '" + config.rgbTransfer + "'");
    config.sendHighWaterMark = static_cast<int>(cli.getInteger("hwm", config.sendHighWaterMark, 1, 100000));
    config.statsIntervalMs = static_cast<int>(cli.getInteger("stats-interval", config.statsIntervalMs, 10, 3600000));
    config.logLevel = cli.get("log-level", config.logLevel);
    if (config.logLevel != "trace" && config.logLevel != "debug" && config.logLevel != "info" &&
        config.logLevel != "warn" && config.logLevel != "error" && config.logLevel != "critical" && config.logLevel != "off")
        throw cli.error("log-level", "--log-level must be trace, debug, info, warn, error, critical or off, got '" +
                                         config.logLevel + "'");
    config.frameId = cli.get("frame-id", config.frameId);
    config.whiteBalance = cli.get("white-balance");
    if (const std::optional<double> kelvin = whiteBalanceKelvin(config.whiteBalance)) {
        if (!(*kelvin >= 1500 && *kelvin <= 15000))
            throw cli.error("white-balance", "--white-balance " + config.whiteBalance +
                                                 ": a light's colour temperature within 1500K..15000K");
    } else if (!config.whiteBalance.empty() && config.whiteBalance != "auto") {
        double r = 0, g = 0, b = 0;
        char extra = 0;
        if (std::sscanf(config.whiteBalance.c_str(), "%lf,%lf,%lf%c", &r, &g, &b, &extra) != 3 || !(r > 0) || !(g > 0) ||
            !(b > 0) || r > 100 || g > 100 || b > 100)
            throw cli.error("white-balance", "--white-balance must be auto, three gains R,G,B in (0, 100] or a colour "
                                             "temperature such as 5600K, got '" + config.whiteBalance + "'");
    }
    config.awbModel = cli.get("awb-model");
    if (!config.awbModel.empty() && config.whiteBalance != "auto")
        throw cli.error("awb-model", "--awb-model is the estimator of --white-balance auto; add --white-balance auto");
    config.awbPeriod = static_cast<int>(cli.getInteger("awb-period", config.awbPeriod, 1, 1000));
    if (cli.has("awb-period") && config.whiteBalance != "auto")
        throw cli.error("awb-period", "--awb-period paces the estimates of --white-balance auto; add --white-balance auto");
    config.lensShading = cli.get("lens-shading");
    config.defectCorrection = cli.get("defect-correction", config.defectCorrection);
    if (config.defectCorrection != "auto" && config.defectCorrection != "on" && config.defectCorrection != "off")
        throw cli.error("defect-correction", "--defect-correction must be auto, on or off, got '" +
                                                 config.defectCorrection + "'");
    config.publishRectified = cli.getBool("publish-rectified");
    config.publishSingle = cli.getBool("publish-single");
    config.publishDepth = cli.getBool("publish-depth");
    config.depthFilled = cli.getBool("depth-filled");
    return config;
}

std::unique_ptr<PairSource> makeSource(const DaemonConfig& config) {
    std::unique_ptr<PairSource> source = makeSource(config.source);
    if (config.record.empty()) return source;
    RecorderOptions options;
    options.path = config.record;
    options.provenance = "stereoispd --record from " + source->describe();
    return std::make_unique<RecordingTee>(std::move(source), options);
}

float searchRangeForMinDepth(const StereoRig& rig, double minDepth) {
    // depth = focal * baseline / (disparity + doffs)
    const double disparity = rig.focal() * rig.baseline() / minDepth - rig.doffs();
    return static_cast<float>(std::clamp(std::ceil(disparity), 16.0, 1024.0));
}

std::unique_ptr<StereoMatcher> makeMatcher(const DaemonConfig& config, const SensorInfo& sensor,
                                           const std::optional<StereoRig>& rig) {
    SgbmOptions options;
    if (config.maxDisparity > 0) {
        options.maxDisparity = config.maxDisparity;
    } else if (config.minDepth > 0) {
        if (!rig)
            throw UsageError("--min-depth needs a calibrated rig (--calibration FILE, or a recording that carries one); "
                             "use --max-disparity PX without one");
        options.maxDisparity = searchRangeForMinDepth(*rig, config.minDepth);
    } else if (sensor.maxDisparity > 0) {
        options.maxDisparity = sensor.maxDisparity;
    }
    options.fillHoles = config.fillHoles;
    return makeStereoMatcher(matcherName(config), options);
}

std::string matcherName(const DaemonConfig& config) {
    return config.matcher.empty() ? "sgbm-raw" : config.matcher;
}

bool isLearnedRestorer(const std::string& restorer) {
    return std::any_of(std::begin(kRestorers), std::end(kRestorers),
                       [&](const RestorerEntry& entry) { return entry.learned && restorer == entry.name; });
}

bool fusesViews(const std::string& restorer) { return restorer.rfind("fused-", 0) == 0; }

// The shipped default networks (models/weights/, each with its model card).
constexpr const char* kSrgbMosaicModel = "realtime_u3w16.sispnet";
constexpr const char* kLinearRawModel = "realtime_u3w16_linear.sispnet";
constexpr const char* kQualityModel = "quality_u4w32.sispnet";  // --model quality: replay and offline
constexpr const char* kQualityLinearModel = "quality_u4w32_linear.sispnet";
// The quality networks' fusion tests, chosen on the train split (NOTES.md, sessions 22, 24 and 28).
constexpr const char* kQualityFusionTolerance = "2,1,2";
constexpr const char* kFusedStereoModel = "fused_stereo_u3w16.sispnet";  // fused-stereonet
constexpr const char* kFusedStereoLinearModel = "fused_stereo_u3w16_linear.sispnet";
// fused-stereonet with --model quality.
constexpr const char* kQualityStereoModel = "fused_stereo_u4w32.sispnet";
constexpr const char* kQualityStereoLinearModel = "fused_stereo_u4w32_linear.sispnet";

std::string modelDirectory() {
    // Installed: PREFIX/bin/stereoispd and PREFIX/share/stereoisp/models, wherever PREFIX is.
    std::error_code ec;
    const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
    if (!ec) {
        const std::filesystem::path installed = exe.parent_path().parent_path() / "share/stereoisp/models";
        if (std::filesystem::exists(installed / kSrgbMosaicModel, ec)) return installed.string();
    }
    return STEREOISP_MODEL_DIR;
}

std::string whiteBalanceModelPath() { return modelDirectory() + "/awb_linear.awb"; }

std::string sensorWhiteBalanceModelPath(const std::string& tuningFile) {
    const std::string path = modelDirectory() + "/awb_" + std::filesystem::path(tuningFile).stem().string() + ".awb";
    std::error_code error;
    return std::filesystem::is_regular_file(path, error) ? path : "";
}

std::string defaultModel(const std::string& restorer, bool linearRaw) {
    const char* file = restorer == "stereo-demosaicnet"           ? "stereo_d5w32.sispnet"
                       : restorer == "fused-stereonet" && linearRaw ? kFusedStereoLinearModel
                       : restorer == "fused-stereonet"              ? kFusedStereoModel
                       : linearRaw                                  ? kLinearRawModel
                                                                    : kSrgbMosaicModel;
    return modelDirectory() + "/" + file;
}

namespace {
// The quality networks: single-view and learned stereo ones for both domains, no paper one.
bool hasQualityNetwork(const std::string& restorer) { return restorer != "stereo-demosaicnet"; }
}  // namespace

std::string modelPath(const DaemonConfig& config, bool linearRaw) {
    if (config.model.empty() || config.model == "realtime") return defaultModel(config.restorer, linearRaw);
    if (config.model == "quality") {
        if (!hasQualityNetwork(config.restorer))
            throw UsageError("--model quality: there is no quality network for " + config.restorer +
                             "; the quality networks serve fused-stereonet, fused-demosaicnet and demosaicnet; "
                             "use realtime (the default) with " + config.restorer);
        const bool stereo = config.restorer == "fused-stereonet";
        const char* file = stereo && linearRaw ? kQualityStereoLinearModel
                           : stereo            ? kQualityStereoModel
                           : linearRaw         ? kQualityLinearModel
                                               : kQualityModel;
        return modelDirectory() + "/" + file;
    }
    return config.model;
}

FusionOptions networkFusionOptions(const std::string& modelFile) {
    const std::string stem = std::filesystem::path(modelFile).stem().string();
    if (stem + ".sispnet" == kQualityModel || stem + ".sispnet" == kQualityLinearModel)
        return *parseFusionTolerances(kQualityFusionTolerance);
    return {};
}

FusionOptions fusionOptions(const DaemonConfig& config) {
    if (!config.fusionTolerance.empty()) {
        const std::optional<FusionOptions> options = parseFusionTolerances(config.fusionTolerance);
        if (!options) throw UsageError("--fusion-tolerance is three or six numbers above zero, got '" + config.fusionTolerance + "'");
        return *options;
    }
    if (!isLearnedRestorer(config.restorer)) return {};
    // The learned stereo networks learned on the default tests, the quality one too.
    if (config.model == "quality") return config.restorer == "fused-stereonet" ? FusionOptions{} : networkFusionOptions(kQualityModel);
    return networkFusionOptions(config.model);
}

// A network restores the domain it was trained on; the other one would give a wrong image
// without any error, so it is refused here with the model that fits.
std::unique_ptr<Restorer> checkedDomain(std::unique_ptr<Restorer> restorer, const std::string& model,
                                        const std::string& restorerName, bool linearRaw) {
    const bool linearModel = restorer->domain() == Restorer::Domain::LinearRaw;
    if (linearModel == linearRaw) return restorer;
    throw UsageError(model + " was trained on " + (linearModel ? "linear raw" : "the paper's sRGB mosaics") +
                     ", but this source delivers " + (linearRaw ? "linear raw" : "sRGB mosaics") + "; use " +
                     defaultModel(restorerName, linearRaw) +
                     (hasQualityNetwork(restorerName) ? ", --model quality (the larger network for it)" : "") +
                     " or leave --model out");
}

namespace {

// A learned restorer as configured: device, precision, and the self-ensemble around it.
std::unique_ptr<Restorer> learnedRestorer(const DaemonConfig& config, LearnedKind kind, const std::string& model) {
    return makeSelfEnsembleRestorer(
        makeLearnedRestorer(kind, model, config.device, static_cast<int>(config.threads), fusionOptions(config),
                            config.precision),
        config.selfEnsemble);
}

}  // namespace

std::unique_ptr<Restorer> makeRestorer(const DaemonConfig& requested, const SensorInfo& sensor) {
    DaemonConfig config = requested;
    config.restorer = restorerForSource(requested, sensor);
    if (sensor.colour) {
        if (config.restorer == "stereo-demosaicnet")
            throw UsageError(config.restorer + " has no linear-raw path; use fused-stereonet, fused-demosaicnet, "
                             "demosaicnet, fused-bilinear or bilinear for linear raw");
        const bool learned = isLearnedRestorer(config.restorer);
        const std::string model = modelPath(config, true);
        // fused-stereonet fuses the views itself; the others restore one view, fused here or not.
        const LearnedKind kind = config.restorer == "fused-stereonet" ? LearnedKind::FusedStereo : LearnedKind::Single;
        std::unique_ptr<Restorer> inner = learned ? checkedDomain(learnedRestorer(config, kind, model), model, config.restorer, true)
                                                  : makeBilinearRestorer();
        // --tuning names the sensor; else the source's own (a tuned rig's recording, a DNG's two calibrations).
        const std::optional<ColourTuning>& tuning = config.source.tuning ? config.source.tuning : sensor.colourTuning;
        ColourStageOptions stages;
        stages.tuning = tuning;
        stages.linearOutput = config.rgbTransfer == "linear";
        ColourMetadata colour = *sensor.colour;
        if (const std::optional<double> kelvin = whiteBalanceKelvin(config.whiteBalance)) {
            // The sensor's grey under that light, from its tuning's white-point curve; the
            // source's green gain (its brightness) stays.
            if (!tuning || tuning->whitePoints.empty())
                throw UsageError("--white-balance " + config.whiteBalance + " takes the light's gains from a sensor "
                                 "tuning's white-point curve: add --tuning SENSOR" +
                                 (tuning ? " (" + tuning->source + " has no curve)" : std::string()));
            const std::array<double, 3> gains = tuning->whiteBalanceAt(*kelvin);
            for (int c = 0; c < 3; ++c) colour.whiteBalance[c] = gains[c] * sensor.colour->whiteBalance[1];
        } else if (!config.whiteBalance.empty() && config.whiteBalance != "auto")
            std::sscanf(config.whiteBalance.c_str(), "%lf,%lf,%lf", &colour.whiteBalance[0], &colour.whiteBalance[1],
                        &colour.whiteBalance[2]);
        if (config.whiteBalance == "auto") {
            std::string path = config.awbModel;
            if (path.empty() && config.source.tuning) path = sensorWhiteBalanceModelPath(config.source.tuning->source);
            if (path.empty()) path = whiteBalanceModelPath();
            stages.automaticWhiteBalance = WhiteBalanceModel::load(path);
            stages.whiteBalancePeriod = config.awbPeriod;
        }
        // The recording's, when it has them; the secondary's brings the fused view to the primary's shading.
        if (sensor.lensShading) stages.lensShading = *sensor.lensShading;
        if (sensor.secondaryLensShading) stages.secondaryLensShading = *sensor.secondaryLensShading;
        const cv::Size frame(static_cast<int>(sensor.width), static_cast<int>(sensor.height));
        if (config.lensShading == "none") stages.lensShading.reset(), stages.secondaryLensShading.reset();
        else if (config.lensShading == "tuning") {
            // --tuning's file, else the one a recording of a tuned rig carries.
            if (!tuning)
                throw UsageError("--lens-shading tuning takes the table from the sensor's tuning file: add --tuning SENSOR");
            if (!tuning->lensShading)
                throw UsageError("--lens-shading tuning: " + tuning->source + " has no rpi.alsc tables" +
                                 (config.source.tuning ? "" : " (the recording's tuning; add --tuning SENSOR)"));
            // The table covers the whole sensor; a cropped mode sees its middle.
            if (!sensor.sensorArea)
                spdlog::warn("--lens-shading tuning: the source does not say where its frames lie on the sensor; "
                             "taken as the whole array (a cropped mode would be over-corrected at its edges)");
            stages.lensShading = LensShadingSource(*tuning->lensShading, frame, sensor.sensorArea);
            // One sensor model, one lens design: the same table, in the same mode.
            stages.secondaryLensShading = stages.lensShading->table();
        } else if (!config.lensShading.empty()) {
            stages.lensShading = readLensShading(config.lensShading, "primary", frame);
            stages.secondaryLensShading.reset();
            if (lensShadingFileHasCamera(config.lensShading, "secondary"))
                stages.secondaryLensShading = readLensShading(config.lensShading, "secondary", frame);
        }
        std::optional<FusionOptions> fusion;
        if (fusesViews(config.restorer)) fusion = fusionOptions(config);
        return makeLinearColourRestorer(std::move(inner), fusion, colour, std::move(stages));
    }
    if (config.rgbTransfer == "linear")
        throw UsageError("--rgb-transfer linear needs linear raw (cameras, DNGs, linear recordings); this source delivers "
                         "the paper's sRGB mosaics, restored to display sRGB");
    if (config.source.tuning)
        throw UsageError("--tuning gives a sensor's colour; this source delivers the paper's sRGB mosaics, which have "
                         "no sensor colour");
    if (!config.lensShading.empty() && config.lensShading != "none")
        throw UsageError("--lens-shading corrects a sensor's linear raw; this source delivers the paper's sRGB mosaics, "
                         "which have no lens");
    if (config.restorer == "bilinear") return makeBilinearRestorer();
    if (config.restorer == "fused-bilinear") return makeFusedBilinearRestorer(fusionOptions(config));
    if (config.restorer == "classic") return makeClassicRestorer();
    const LearnedKind kind = config.restorer == "demosaicnet"          ? LearnedKind::Single
                             : config.restorer == "stereo-demosaicnet" ? LearnedKind::Stereo
                             : config.restorer == "fused-stereonet"    ? LearnedKind::FusedStereo
                                                                       : LearnedKind::Fused;
    const std::string model = modelPath(config, false);
    return checkedDomain(learnedRestorer(config, kind, model), model, config.restorer, false);
}

bool correctsDefects(const DaemonConfig& config, const SensorInfo& sensor) {
    return config.defectCorrection == "on" || (config.defectCorrection == "auto" && sensor.colour.has_value());
}

Overflow overflowPolicy(const DaemonConfig& config, const PairSource& source) {
    if (config.drop == "oldest") return Overflow::DropOldest;
    if (config.drop == "never") return Overflow::Block;
    return source.isLive() ? Overflow::DropOldest : Overflow::Block;
}

}  // namespace stereoisp

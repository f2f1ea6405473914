#include "daemon/daemon.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <future>
#include <set>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "isp/calibration_file.h"
#include "isp/rgb8.h"
#include "replay/recording.h"

namespace stereoisp {

namespace {

// The options that can change while the daemon runs: what a change rebuilds, and the value in
// force (`ctl get`). One table, so that making a key live is one line.
enum class Rebuilds { Matcher, Restorer, Nothing };  // Nothing: applied in place (apply())
struct LiveKey {
    const char* key;
    Rebuilds rebuilds;
    std::string (*value)(const DaemonConfig& config, const SensorInfo& sensor);
};
using Config = const DaemonConfig&;
using Sensor = const SensorInfo&;
const LiveKey kLiveKeys[] = {
    {"matcher", Rebuilds::Matcher, [](Config c, Sensor) { return matcherName(c); }},
    {"no-fill", Rebuilds::Matcher, [](Config c, Sensor) { return std::string(c.fillHoles ? "false" : "true"); }},
    {"max-disparity", Rebuilds::Matcher, [](Config c, Sensor) { return std::to_string(static_cast<int>(c.maxDisparity)); }},
    {"min-depth", Rebuilds::Matcher, [](Config c, Sensor) { return c.minDepth > 0 ? std::to_string(c.minDepth) : std::string(); }},
    {"restorer", Rebuilds::Restorer, [](Config c, Sensor) { return c.restorer; }},
    {"model", Rebuilds::Restorer,
     [](Config c, Sensor s) { return isLearnedRestorer(c.restorer) ? modelPath(c, s.colour.has_value()) : c.model; }},
    {"device", Rebuilds::Restorer, [](Config c, Sensor) { return c.device; }},
    {"precision", Rebuilds::Restorer, [](Config c, Sensor) { return c.precision; }},
    {"self-ensemble", Rebuilds::Restorer, [](Config c, Sensor) { return std::to_string(c.selfEnsemble); }},
    {"fusion-tolerance", Rebuilds::Restorer,
     [](Config c, Sensor) { return fusesViews(c.restorer) ? fusionTolerancesText(fusionOptions(c)) : c.fusionTolerance; }},
    {"white-balance", Rebuilds::Restorer, [](Config c, Sensor) { return c.whiteBalance; }},
    {"awb-model", Rebuilds::Restorer, [](Config c, Sensor) { return c.awbModel; }},
    {"awb-period", Rebuilds::Restorer, [](Config c, Sensor) { return std::to_string(c.awbPeriod); }},
    {"lens-shading", Rebuilds::Restorer, [](Config c, Sensor) { return c.lensShading; }},
    {"rgb-transfer", Rebuilds::Restorer, [](Config c, Sensor) { return c.rgbTransfer; }},
    {"rgb-encoding", Rebuilds::Nothing, [](Config c, Sensor) { return std::string(c.rgb16 ? "rgb16" : "rgb8"); }},
    {"stats-interval", Rebuilds::Nothing, [](Config c, Sensor) { return std::to_string(c.statsIntervalMs); }},
    {"log-level", Rebuilds::Nothing, [](Config c, Sensor) { return c.logLevel; }},
};

bool isLive(const std::string& key) {
    return std::any_of(std::begin(kLiveKeys), std::end(kLiveKeys), [&](const LiveKey& live) { return key == live.key; });
}

std::set<std::string> changedKeys(const CommandLine& a, const CommandLine& b) {
    std::set<std::string> changed;
    for (const auto& [key, value] : a.values())
        if (b.get(key, "\x01") != value) changed.insert(key);
    for (const auto& [key, value] : b.values())
        if (a.get(key, "\x01") != value) changed.insert(key);
    changed.erase("config");
    return changed;
}

std::string joined(const std::set<std::string>& keys) {
    std::string text;
    for (const auto& key : keys) text += (text.empty() ? "" : ", ") + key;
    return text;
}

// PFM: the float disparity exactly, readable by most tools (bottom row first, little-endian).
void writePfm(const std::filesystem::path& path, const cv::Mat& values) {
    std::ofstream out(path, std::ios::binary);
    out << "Pf\n" << values.cols << " " << values.rows << "\n-1\n";
    for (int y = values.rows - 1; y >= 0; --y)
        out.write(reinterpret_cast<const char*>(values.ptr<float>(y)), static_cast<std::streamsize>(values.cols * sizeof(float)));
    if (!out.flush()) throw std::runtime_error("cannot write " + path.string());
}

void writePng(const std::filesystem::path& path, const cv::Mat& image) {
    if (!cv::imwrite(path.string(), image)) throw std::runtime_error("cannot write " + path.string());
}

}  // namespace

const std::vector<std::string>& Daemon::liveKeys() {
    static const std::vector<std::string> keys = [] {
        std::vector<std::string> names;
        for (const LiveKey& live : kLiveKeys) names.emplace_back(live.key);
        return names;
    }();
    return keys;
}

CommandLine Daemon::readCommandLine() const {
    CommandLine cli = daemonCommandLine();
    std::vector<const char*> argv{"stereoispd"};
    for (const auto& arg : args_) argv.push_back(arg.c_str());
    cli.parse(static_cast<int>(argv.size()), argv.data(), 1);
    if (cli.has("config")) cli.mergeFile(cli.get("config"));
    if (!cli.positional().empty()) throw UsageError("unexpected argument '" + cli.positional().front() + "'");
    return cli;
}

Daemon::Daemon(std::vector<std::string> args) : args_(std::move(args)), cli_(readCommandLine()) {
    config_ = parseDaemonConfig(cli_);
    spdlog::set_level(spdlog::level::from_str(config_.logLevel));

    auto tee = std::make_unique<RecordingTee>(makeSource(config_.source));
    tee_ = tee.get();
    if (!config_.record.empty()) {
        RecorderOptions options;
        options.path = config_.record;
        options.provenance = "stereoispd --record from " + tee->describe();
        tee_->startRecording(options);
    }
    source_ = std::move(tee);
    const SensorInfo& sensor = source_->sensor();
    // A recording carries its rig; --calibration overrides it (and is the only way for cameras).
    rig_ = sensor.rig;
    if (!config_.source.calibration.empty())
        rig_ = readCalibration(config_.source.calibration, {static_cast<int>(sensor.width), static_cast<int>(sensor.height)});
    matcher_ = makeMatcher(config_, sensor, rig_);
    if (rig_) {
        rectifier_ = std::make_unique<StereoRectifier>(*rig_);
        spdlog::info("calibrated rig: rectified focal {:.1f} px, baseline {:.4g} m, doffs {:.2f} px; matching on "
                     "rectified views, output in the primary's native geometry",
                     rig_->focal(), rig_->baseline(), rig_->doffs());
    }
    if (const std::string fitting = restorerForSource(config_, sensor); fitting != config_.restorer) {
        spdlog::info("the secondary camera is noisier than the primary: restorer {}, which weighs the views by "
                     "their noise ({} was trained on equal cameras; --restorer names one)", fitting, config_.restorer);
        config_.restorer = fitting;
    }
    restorer_ = makeRestorer(config_, sensor);
    if (isLearnedRestorer(config_.restorer))
        spdlog::info("model {}", modelPath(config_, sensor.colour.has_value()));

    const std::optional<CurveServerConfig> curve = readCurveServerConfig(config_.curveSecret, config_.curveClients);
    PublisherOptions publishOptions;
    publishOptions.endpoint = config_.publish;
    publishOptions.sendHighWaterMark = config_.sendHighWaterMark;
    publishOptions.rgb16 = config_.rgb16;
    publishOptions.matcher = matcher_->name();
    publishOptions.restorer = restorer_->name();
    publishOptions.source = source_->describe();
    publishOptions.curve = curve;
    if ((config_.publishRectified || config_.publishDepth) && !rig_)
        throw UsageError("--publish-rectified and --publish-depth need a calibrated rig (--calibration, or a "
                         "recording that carries one)");
    if (rig_) {
        publishOptions.camera = PublishedCamera{rig_->focal(), rig_->primary.P(1, 1), rig_->cx(), rig_->cy(),
                                                rig_->baseline(), rig_->doffs(), config_.frameId, true};
        const StereoRig& frame = rectifier_->rig();  // the rectified frame as published
        publishOptions.rectifiedCamera = PublishedCamera{frame.focal(), frame.primary.P(1, 1), frame.cx(), frame.cy(),
                                                         frame.baseline(), frame.doffs(), config_.frameId, false};
    }
    publishOptions.depth = config_.publishDepth;
    publishOptions.depthFilled = config_.depthFilled;
    publisher_ = std::make_unique<ZmqPublisher>(publishOptions);

    spdlog::info("source {}: {}x{} {}, black {} white {}, noise a={:.3g} b={:.3g}", source_->describe(), sensor.width,
                 sensor.height, sensor.format.toString(), sensor.blackLevel, sensor.whiteLevel, sensor.noise.a,
                 sensor.noise.b);
    if (sensor.secondaryNoise)
        spdlog::info("secondary camera's own noise a={:.3g} b={:.3g}: the fusion weighs the views by their noise",
                     sensor.secondaryNoise->a, sensor.secondaryNoise->b);
    if (sensor.colour)
        spdlog::info("linear raw: white balance {} ({:.3f}, {:.3f}, {:.3f}), colour matrix to sRGB, gamma and tone",
                     config_.whiteBalance == "auto" ? "automatic, from" : "fixed", sensor.colour->whiteBalance[0],
                     sensor.colour->whiteBalance[1], sensor.colour->whiteBalance[2]);
    if (sensor.noise.isClean() && config_.restorer != "bilinear")
        spdlog::warn("noise model a=0 b=0: {} will treat the frames as noise-free (no denoising, and the views "
                     "fuse only where they agree exactly); calibrate with `stereoisp noise RECORDING` and set "
                     "noise-a / noise-b",
                     restorer_->name());
    spdlog::info("matcher {} (range {} px), restorer {}, publishing on {}", matcher_->name(), matcher_->maxDisparity(),
                 restorer_->name(), publisher_->endpoint());

    PipelineOptions options;
    options.overflow = overflowPolicy(config_, *source_);
    options.statsInterval = std::chrono::milliseconds(config_.statsIntervalMs);
    options.threads = config_.threads;
    options.rectifier = rectifier_.get();
    options.rectifiedOutput = config_.publishRectified;
    options.singleViewOutput = config_.publishSingle;
    options.correctDefects = correctsDefects(config_, source_->sensor());
    spdlog::info("defect correction {}", options.correctDefects ? "on" : "off");
    options.onStats = [this](const PipelineSnapshot& stats) {
        {
            std::lock_guard lock(statsMutex_);
            lastStats_ = statsMessage(stats);
        }
        notifier_.status(statusLine(stats));
    };
    pipeline_ = std::make_unique<Pipeline>(*source_, *matcher_, *restorer_, *publisher_, options);
    if (!config_.control.empty()) {
        control_ = std::make_unique<ControlServer>(config_.control, curve, *this);
        spdlog::info("control endpoint {} (`stereoisp ctl {} status`)", control_->endpoint(), control_->endpoint());
    }
}

Daemon::~Daemon() {
    control_.reset();  // no request may reach a half-destroyed daemon
}

int Daemon::run() {
    // A stage stuck on one pair for a whole watchdog period stops the pings: systemd restarts us.
    notifier_.startWatchdog([this] {
        const std::string stage = pipeline_->stalledStage(notifier_.watchdogPeriod());
        return stage.empty() ? "" : "the " + stage + " stage has been busy with one pair for over a watchdog period";
    });
    if (config_.waitSubscribers > 0) {
        spdlog::info("waiting up to {} s for {} subscriber(s)", config_.waitTimeoutS, config_.waitSubscribers);
        const int joined = publisher_->waitForSubscribers(config_.waitSubscribers, static_cast<int>(config_.waitTimeoutS * 1000));
        if (joined < config_.waitSubscribers)
            spdlog::warn("only {} of {} subscriber(s) joined; starting anyway", joined, config_.waitSubscribers);
        // A subscription is registered before the connection is fully usable on every
        // transport; a short pause keeps the first frames from racing it.
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    notifier_.ready();
    const std::string error = pipeline_->run();
    sourceState_ = error.empty() ? 1 : 2;
    if (const std::vector<std::filesystem::path> files = tee_->stopRecording(); !files.empty())
        spdlog::info("recording closed: {}", files.front().string());
    if (!error.empty()) {
        spdlog::error("{}", error);
        return 1;
    }
    spdlog::info("stream ended");
    return 0;
}

void Daemon::stop() {
    notifier_.stopping();
    pipeline_->stop();
}

void Daemon::reload() {
    notifier_.reloading();
    try {
        const std::string note = apply(readCommandLine(), false);
        std::lock_guard lock(settingsMutex_);
        ++reloads_;
        spdlog::info("configuration re-read (SIGHUP): {}", note);
    } catch (const std::exception& e) {
        spdlog::error("configuration re-read (SIGHUP) refused, nothing changed: {}", e.what());
    }
    notifier_.ready();
}

std::string Daemon::apply(CommandLine next, bool strict) {
    std::lock_guard lock(settingsMutex_);
    const std::set<std::string> changed = changedKeys(cli_, next);
    std::set<std::string> fixed;
    for (const auto& key : changed)
        if (!isLive(key)) fixed.insert(key);
    if (strict && !fixed.empty())
        throw UsageError(joined(fixed) + " cannot change while the daemon runs (restart it); live: " +
                         [] {
                             std::string all;
                             for (const LiveKey& live : kLiveKeys) all += (all.empty() ? "" : ", ") + std::string(live.key);
                             return all;
                         }());
    if (!strict) parseDaemonConfig(next);  // a bad value anywhere refuses the whole file, named
    for (const auto& key : fixed) {  // keep what runs; the log names it
        if (cli_.has(key)) next.set(key, cli_.get(key));
        else next.unset(key);
    }
    DaemonConfig config = parseDaemonConfig(next);
    const SensorInfo& sensor = source_->sensor();
    config.restorer = restorerForSource(config, sensor);
    auto touches = [&](Rebuilds stage) {
        return std::any_of(std::begin(kLiveKeys), std::end(kLiveKeys),
                           [&](const LiveKey& live) { return live.rebuilds == stage && changed.count(live.key) > 0; });
    };
    // Build everything first: a model that fails to load leaves the running stages as they are.
    const bool newMatcher = touches(Rebuilds::Matcher);
    std::unique_ptr<StereoMatcher> matcher = newMatcher ? makeMatcher(config, sensor, rig_) : nullptr;
    std::unique_ptr<Restorer> restorer = touches(Rebuilds::Restorer) ? makeRestorer(config, sensor) : nullptr;
    std::set<std::string> applied;
    for (const auto& key : changed)
        if (!fixed.count(key)) applied.insert(key);
    if (matcher) {
        spdlog::info("matcher: {} (range {} px) from the next pair", matcher->name(), matcher->maxDisparity());
        pipeline_->replaceMatcher(std::move(matcher));
    }
    if (restorer) {
        spdlog::info("restorer: {} from the next pair", restorer->name());
        pipeline_->replaceRestorer(std::move(restorer));
    }
    if (changed.count("rgb-encoding")) publisher_->setRgb16(config.rgb16);
    if (changed.count("stats-interval")) pipeline_->setStatsInterval(std::chrono::milliseconds(config.statsIntervalMs));
    if (changed.count("log-level")) spdlog::set_level(spdlog::level::from_str(config.logLevel));
    cli_ = std::move(next);
    config_ = config;
    std::string note = applied.empty() ? "nothing to change" : "changed " + joined(applied);
    if (!fixed.empty()) {
        note += "; not applied (needs a restart): " + joined(fixed);
        spdlog::warn("{} changed in the configuration but cannot change while running; restart the service to apply",
                     joined(fixed));
    }
    return note;
}

std::vector<v1::Setting> Daemon::settings() const {
    std::lock_guard lock(settingsMutex_);
    std::vector<v1::Setting> out;
    auto add = [&](const std::string& key, const std::string& value) {
        v1::Setting setting;
        setting.set_key(key);
        setting.set_value(value);
        setting.set_live(isLive(key));
        out.push_back(setting);
    };
    // The live ones with their effective values, then whatever else was set.
    for (const LiveKey& live : kLiveKeys) add(live.key, live.value(config_, source_->sensor()));
    for (const auto& [key, value] : cli_.values())
        if (!isLive(key)) add(key, value);
    return out;
}

v1::DaemonStatus Daemon::status() const {
    v1::DaemonStatus status;
    {
        std::lock_guard lock(statsMutex_);
        *status.mutable_stats() = lastStats_;
    }
    status.set_source(source_->describe());
    static const char* const kStates[] = {"streaming", "ended", "failed"};
    status.set_source_state(kStates[sourceState_.load()]);
    {
        std::lock_guard lock(settingsMutex_);
        status.set_matcher(matcherName(config_));
        status.set_restorer(config_.restorer);
        if (isLearnedRestorer(config_.restorer))
            status.set_model(modelPath(config_, source_->sensor().colour.has_value()));
        status.set_reloads(reloads_);
    }
    status.set_publish_endpoint(publisher_->endpoint());
    status.set_uptime_s(std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count());
    const RecordingTee::State recording = tee_->state();
    status.set_recording(recording.recording);
    status.set_recording_path(recording.path);
    status.set_pairs_recorded(recording.recorded);
    status.set_recording_error(recording.error);
    return status;
}

v1::ControlReply Daemon::snapshot(const std::string& directory) {
    v1::ControlReply reply;
    if (directory.empty()) throw UsageError("snapshot needs a directory");
    std::error_code ec;
    if (!std::filesystem::is_directory(directory, ec))
        throw UsageError("snapshot directory " + directory + " does not exist (or is not a directory)");
    auto done = std::make_shared<std::promise<std::vector<std::string>>>();
    std::future<std::vector<std::string>> written = done->get_future();
    const SensorInfo sensor = source_->sensor();
    pipeline_->requestSnapshot([done, directory, sensor](const RawPair& raw, const ProcessedFrame& frame) {
        try {
            const std::filesystem::path stem =
                std::filesystem::path(directory) / ("snapshot_" + std::to_string(frame.sequence));
            std::vector<std::string> files;
            auto named = [&](const std::string& suffix) {
                files.push_back(stem.string() + suffix);
                return files.back();
            };
            cv::Mat bgr;
            cv::cvtColor(toRgb8(frame.rgb), bgr, cv::COLOR_RGB2BGR);
            writePng(named("_rgb.png"), bgr);
            cv::Mat disparity16;
            frame.disparity.values.convertTo(disparity16, CV_16U, 256.0);  // KITTI: d x 256, 0 = none
            disparity16.setTo(0, frame.disparity.valid == 0);
            writePng(named("_disparity.png"), disparity16);
            writePfm(named("_disparity.pfm"), frame.disparity.values);
            RecorderOptions options;
            options.path = named("_raw.sisp");
            options.provenance = "stereoispd snapshot";
            PairRecorder recorder(sensor, options);
            recorder.append(raw);
            done->set_value(files);
        } catch (...) {
            done->set_exception(std::current_exception());
        }
    });
    if (written.wait_for(std::chrono::seconds(10)) != std::future_status::ready)
        throw std::runtime_error("no pair was published within 10 s (is the stream running?)");
    for (const auto& file : written.get()) reply.add_files(file);
    reply.set_ok(true);
    reply.set_message("snapshot written");
    return reply;
}

v1::ControlReply Daemon::handle(const v1::ControlRequest& request) {
    v1::ControlReply reply;
    reply.set_ok(true);
    try {
        switch (request.command_case()) {
        case v1::ControlRequest::kStatus:
            *reply.mutable_status() = status();
            break;
        case v1::ControlRequest::kGet:
            for (auto& setting : settings()) *reply.add_settings() = std::move(setting);
            break;
        case v1::ControlRequest::kSet: {
            CommandLine next = [this] {
                std::lock_guard lock(settingsMutex_);
                return cli_;
            }();
            next.set(request.set().key(), request.set().value());
            reply.set_message(apply(std::move(next), true));
            for (auto& setting : settings()) *reply.add_settings() = std::move(setting);
            break;
        }
        case v1::ControlRequest::kRecordStart: {
            if (request.record_start().path().empty()) throw UsageError("record start needs a file");
            RecorderOptions options;
            options.path = request.record_start().path();
            options.provenance = "stereoispd (control: record start) from " + source_->describe();
            tee_->startRecording(options);
            reply.set_message("recording to " + tee_->state().path);
            break;
        }
        case v1::ControlRequest::kRecordStop: {
            const RecordingTee::State state = tee_->state();
            const std::vector<std::filesystem::path> files = tee_->stopRecording();
            if (files.empty()) throw UsageError("no recording is running");
            for (const auto& file : files) reply.add_files(file.string());
            reply.set_message("recorded " + std::to_string(state.recorded) + " pairs");
            break;
        }
        case v1::ControlRequest::kSnapshot:
            reply = snapshot(request.snapshot().directory());
            break;
        default:
            throw UsageError("unknown control request");
        }
    } catch (const std::exception& e) {
        reply.Clear();
        reply.set_ok(false);
        reply.set_error(e.what());
    }
    return reply;
}

}  // namespace stereoisp

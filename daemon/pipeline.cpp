#include "daemon/pipeline.h"

#include <pthread.h>

#include <thread>
#include <time.h>

#include <opencv2/core/utility.hpp>
#include <spdlog/spdlog.h>

#include "common/clock.h"
#include "isp/mosaic.h"
#include "isp/defective_pixels.h"
#include "isp/rectification.h"
#include "isp/warp.h"

namespace stereoisp {

int64_t monotonicNowNs() { return monotonicNs(); }

namespace {

class Stopwatch {
public:
    double elapsedMs() const {
        return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_).count();
    }

private:
    std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

// Cameras' counters and the pair skew, at the end and once a minute: drift shows in the log.
void logSourceStats(const SourceStats& source) {
    for (const auto& camera : source.cameras)
        spdlog::info("  camera {} {}: {} frames, {} unpaired, {} dropped by the driver, {} corrupt, lost {} times, back {} times",
                     camera.name, cameraStateName(camera.state), camera.frames, camera.unpaired, camera.sensorDrops,
                     camera.corrupt, camera.losses, camera.reopens);
    if (!source.cameras.empty())
        spdlog::info("  pair skew |p50| {:.0f} us |p99| {:.0f} us, mean {:.0f} us, drift {:.2f} us/s (tolerance {:.0f} us)",
                     source.skew.p50AbsUs, source.skew.p99AbsUs, source.skew.meanUs, source.skew.driftUsPerS,
                     source.skew.toleranceUs);
}

constexpr auto kSourceLogInterval = std::chrono::seconds(60);

// What the warp carries along for `restorer` (WarpedView::sourceGains): empty unless it wants
// the secondary's lens shading and the table fits the frames.
cv::Mat secondaryLensGains(const Restorer& restorer, const SensorInfo& sensor) {
    const std::optional<LensShading> table = restorer.secondaryLensShading();
    if (!table) return {};
    if (table->imageSize != cv::Size(static_cast<int>(sensor.width), static_cast<int>(sensor.height))) {
        spdlog::warn("the secondary lens's shading table is for {}x{} frames, these are {}x{}: not applied",
                     table->imageSize.width, table->imageSize.height, sensor.width, sensor.height);
        return {};
    }
    return lensShadingMosaicGains(*table, sensor.format);
}

}  // namespace

Pipeline::Pipeline(PairSource& source, StereoMatcher& matcher, Restorer& restorer, FrameSink& sink,
                   PipelineOptions options)
    : source_(source), matcher_(&matcher), restorer_(&restorer), sink_(sink), options_(std::move(options)),
      statsIntervalMs_(options_.statsInterval.count()), toMatch_(1, options_.overflow),
      toRestore_(1, options_.overflow), toPublish_(1, options_.overflow) {
    warpAhead_ = restorer.usesSecondary();
    secondaryGains_ = secondaryLensGains(restorer, source_.sensor());
}

void Pipeline::stop() {
    stopRequested_ = true;
    source_.stop();
}

Pipeline::BusyMark::BusyMark(Pipeline& pipeline, Stage stage) : since_(pipeline.busySinceNs_[stage]) {
    since_ = monotonicNs();
}

std::string Pipeline::stalledStage(std::chrono::nanoseconds limit) const {
    static const char* const kNames[kStages] = {"ingest", "match", "restore", "publish"};
    const int64_t now = monotonicNs();
    for (int stage = 0; stage < kStages; ++stage) {
        const int64_t since = busySinceNs_[stage];
        if (since != 0 && now - since > limit.count()) return kNames[stage];
    }
    return "";
}

void Pipeline::replaceMatcher(std::unique_ptr<StereoMatcher> matcher) {
    std::lock_guard lock(replaceMutex_);
    pendingMatcher_ = std::move(matcher);
    replacementsPending_ = true;
}

void Pipeline::replaceRestorer(std::unique_ptr<Restorer> restorer) {
    std::lock_guard lock(replaceMutex_);
    pendingRestorer_ = std::move(restorer);
    replacementsPending_ = true;
}

void Pipeline::requestSnapshot(SnapshotCallback done) {
    std::lock_guard lock(replaceMutex_);
    pendingSnapshot_ = std::move(done);
    replacementsPending_ = true;
}

void Pipeline::takeReplacements(Stage stage) {
    if (!replacementsPending_) return;
    std::unique_ptr<StereoMatcher> oldMatcher;
    std::unique_ptr<Restorer> oldRestorer;
    std::lock_guard lock(replaceMutex_);
    if (stage == kMatch && pendingMatcher_) {
        oldMatcher = std::move(ownedMatcher_);  // destroyed on this thread, the one that used it
        ownedMatcher_ = std::move(pendingMatcher_);
        matcher_ = ownedMatcher_.get();
    }
    if (stage == kRestore && pendingRestorer_) {
        oldRestorer = std::move(ownedRestorer_);
        ownedRestorer_ = std::move(pendingRestorer_);
        restorer_ = ownedRestorer_.get();
        warpAhead_ = restorer_->usesSecondary();
        secondaryGains_ = secondaryLensGains(*restorer_, source_.sensor());
    }
    replacementsPending_ = pendingMatcher_ || pendingRestorer_ || pendingSnapshot_;
}

constexpr int kMaxConsecutiveFailures = 8;

bool Pipeline::forEachPair(const char* stage, int& consecutiveFailures, const std::function<void()>& work) {
    try {
        work();
        consecutiveFailures = 0;
        return true;
    } catch (const std::exception& e) {
        const uint64_t failed = ++failed_;
        if (++consecutiveFailures >= kMaxConsecutiveFailures)
            throw std::runtime_error(std::string(e.what()) + " (" + std::to_string(consecutiveFailures) +
                                     " pairs in a row)");
        if (failed <= 10 || failed % 100 == 0)
            spdlog::warn("{} stage: pair dropped: {} ({} failed so far)", stage, e.what(), failed);
        return false;
    }
}

void Pipeline::ingestLoop() {
    const SensorInfo& sensor = source_.sensor();
    int failures = 0;
    while (!stopRequested_) {
        std::optional<RawPair> pair = source_.next();
        if (!pair) break;
        // A source that does not stamp its pairs (a new sensor's first driver, a test's fake)
        // gets the ingest instant, so latency stays capture-to-publish-or-less, never since boot.
        if (pair->acquiredNs == 0) pair->acquiredNs = monotonicNowNs();
        BusyMark busy(*this, kIngest);
        Stopwatch watch;
        FrameJob job;
        if (replacementsPending_) {
            std::lock_guard lock(replaceMutex_);
            job.snapshot = std::move(pendingSnapshot_);
            pendingSnapshot_ = nullptr;
            replacementsPending_ = pendingMatcher_ || pendingRestorer_;
        }
        if (!forEachPair("ingest", failures, [&] {
                job.primary = normaliseSamples(pair->primary.samples, sensor.width, sensor.height, sensor.blackLevel,
                                               sensor.whiteLevel);
                job.secondary = normaliseSamples(pair->secondary.samples, sensor.width, sensor.height,
                                                 sensor.blackLevel, sensor.whiteLevel);
                if (options_.correctDefects) {
                    const NoiseParams noise = pair->noise.value_or(sensor.noise);
                    defectsCorrected_ += static_cast<uint64_t>(correctDefectivePixels(job.primary, sensor.format, noise) +
                                                               correctDefectivePixels(job.secondary, sensor.format, noise));
                }
            }))
            continue;
        // The samples are no longer needed (unless for a snapshot); free them before the job
        // waits in a queue.
        if (!job.snapshot) {
            pair->primary.samples = {};
            pair->secondary.samples = {};
        }
        job.pair = std::move(*pair);
        ingestTime_.record(watch.elapsedMs());
        ++acquired_;
        busy.done();
        toMatch_.push(std::move(job));
    }
    toMatch_.close();
}

void Pipeline::matchLoop() {
    const SensorInfo& sensor = source_.sensor();
    int failures = 0;
    while (auto job = toMatch_.pop()) {
        takeReplacements(kMatch);
        BusyMark busy(*this, kMatch);
        Stopwatch watch;
        const NoiseParams noise = job->pair.noise.value_or(sensor.noise);
        if (!forEachPair("match", failures, [&] {
                job->disparity = matcher_->match({job->primary, job->secondary, sensor.format, noise, options_.rectifier});
                job->maxDisparity = matcher_->maxDisparity();
                job->matcher = matcher_->name();
                if (warpAhead_) job->warped = warpSecondary(*job, sensor);
            }))
            continue;
        matchTime_.record(watch.elapsedMs());
        busy.done();
        toRestore_.push(std::move(*job));
    }
    toRestore_.close();
}

void Pipeline::restoreLoop() {
    const SensorInfo& sensor = source_.sensor();
    int failures = 0;
    while (auto job = toRestore_.pop()) {
        takeReplacements(kRestore);
        BusyMark busy(*this, kRestore);
        Stopwatch watch;
        if (!forEachPair("restore", failures, [&] { restoreOne(*job, sensor); })) continue;
        restoreTime_.record(watch.elapsedMs());
        busy.done();
        toPublish_.push(std::move(*job));
    }
    toPublish_.close();
}

WarpedView Pipeline::warpSecondary(const FrameJob& job, const SensorInfo& sensor) const {
    auto warp = [&](const cv::Mat& mosaic) {
        return options_.rectifier ? warpThroughRectification(mosaic, job.disparity, *options_.rectifier, sensor.format)
                                  : warpToPrimary(mosaic, job.disparity, sensor.format);
    };
    WarpedView warped = warp(job.secondary);
    cv::Mat gains;
    {
        std::lock_guard lock(replaceMutex_);
        gains = secondaryGains_;  // a header: the table's gains are never written once made
    }
    if (!gains.empty()) warped.sourceGains = warp(gains).mosaic;
    warped.sourceNoise = secondaryNoiseOf(sensor, job.pair);
    return warped;
}

void Pipeline::restoreOne(FrameJob& job, const SensorInfo& sensor) {
    std::optional<WarpedView> warped;
    if (restorer_->usesSecondary()) {
        if (job.warped) warped = std::move(job.warped);
        else warped = warpSecondary(job, sensor);
    }
    job.warped.reset();
    // Subscribers get the disparity aligned with the RGB: the primary's native pixels.
    if (options_.rectifier) {
        if (options_.rectifiedOutput) job.disparityRectified = job.disparity;
        job.disparity = options_.rectifier->toPrimaryNative(job.disparity);
    }
    const NoiseParams noise = job.pair.noise.value_or(sensor.noise);
    job.rgb = restorer_->restore({job.primary, warped ? &*warped : nullptr, sensor.format, noise});
    job.colour = restorer_->colourUsed();
    job.secondaryNoise = warped ? warped->sourceNoise : std::nullopt;
    job.restorer = restorer_->name();
    if (options_.singleViewOutput && warped) job.rgbSingle = restorer_->restore({job.primary, nullptr, sensor.format, noise});
    if (options_.rectifier && options_.rectifiedOutput) job.rgbRectified = options_.rectifier->rectifyPrimary(job.rgb);
}

PipelineSnapshot Pipeline::snapshot(bool endOfStream) {
    PipelineSnapshot stats;
    stats.acquired = acquired_;
    stats.published = published_;
    stats.dropped = toMatch_.dropped() + toRestore_.dropped() + toPublish_.dropped();
    stats.failed = failed_;
    stats.defectsCorrected = defectsCorrected_;
    const auto now = std::chrono::steady_clock::now();
    const double seconds = std::chrono::duration<double>(now - lastStats_).count();
    if (seconds > 0) stats.fps = static_cast<double>(stats.published - publishedAtLastStats_) / seconds;
    publishedAtLastStats_ = stats.published;
    lastStats_ = now;
    stats.latency = latency_.summary();
    stats.stages = {{"ingest", ingestTime_.summary()},
                    {"match", matchTime_.summary()},
                    {"restore", restoreTime_.summary()},
                    {"publish", publishTime_.summary()}};
    stats.endOfStream = endOfStream;
    stats.threads = static_cast<unsigned>(cv::getNumThreads());
    stats.source = source_.stats();
    return stats;
}

void Pipeline::publishLoop() {
    const SensorInfo& sensor = source_.sensor();
    lastStats_ = std::chrono::steady_clock::now();
    auto lastSourceLog = lastStats_;
    for (;;) {
        bool closed = false;
        const std::chrono::milliseconds statsInterval(statsIntervalMs_.load());
        auto job = toPublish_.popFor(statsInterval, closed);
        if (job) {
            const BusyMark busy(*this, kPublish);
            Stopwatch watch;
            ProcessedFrame frame;
            frame.sequence = job->pair.sequence;
            frame.primaryCapture = job->pair.primary.captured;
            frame.secondaryCapture = job->pair.secondary.captured;
            frame.primaryControls = job->pair.primary.controls;
            frame.secondaryControls = job->pair.secondary.controls;
            frame.primarySensorSequence = job->pair.primary.sensorSequence;
            frame.secondarySensorSequence = job->pair.secondary.sensorSequence;
            frame.acquiredNs = job->pair.acquiredNs;
            frame.rgb = std::move(job->rgb);
            frame.disparity = std::move(job->disparity);
            frame.rgbRectified = std::move(job->rgbRectified);
            frame.rgbSingle = std::move(job->rgbSingle);
            frame.colour = job->colour;
            frame.disparityRectified = std::move(job->disparityRectified);
            frame.maxDisparity = job->maxDisparity;
            frame.matcher = std::move(job->matcher);
            frame.restorer = std::move(job->restorer);
            frame.noise = job->pair.noise.value_or(sensor.noise);
            frame.secondaryNoise = job->secondaryNoise;
            sink_.publish(frame);
            publishTime_.record(watch.elapsedMs());
            latency_.record(static_cast<double>(monotonicNowNs() - frame.acquiredNs) / 1e6);
            ++published_;
            if (job->snapshot) job->snapshot(job->pair, frame);
        }
        if (closed) break;
        if (std::chrono::steady_clock::now() - lastStats_ >= statsInterval) {
            const PipelineSnapshot stats = snapshot(false);
            sink_.publishStats(stats);
            if (options_.onStats) options_.onStats(stats);
            if (!stats.source.cameras.empty() && std::chrono::steady_clock::now() - lastSourceLog >= kSourceLogInterval) {
                lastSourceLog = std::chrono::steady_clock::now();
                spdlog::info("{} pairs, {} dropped in the pipeline, {:.1f} fps", stats.published, stats.dropped, stats.fps);
                logSourceStats(stats.source);
            }
        }
    }
}

std::string Pipeline::run() {
    if (options_.threads > 0) cv::setNumThreads(static_cast<int>(options_.threads));
    auto guarded = [this](const char* stage, void (Pipeline::*loop)()) {
        return [this, stage, loop] {
            // Named for top -H, perf and debuggers: "sisp-match" etc. (15 characters at most).
            pthread_setname_np(pthread_self(), (std::string("sisp-") + stage).c_str());
            try {
                (this->*loop)();
            } catch (const std::exception& e) {
                // A stage that fails stops the stream cleanly instead of taking the process down.
                spdlog::error("{} stage failed: {}", stage, e.what());
                {
                    std::lock_guard lock(errorMutex_);
                    if (stageError_.empty()) stageError_ = std::string(stage) + " stage failed: " + e.what();
                }
                stop();
                toMatch_.close();
                toRestore_.close();
                toPublish_.close();
            }
        };
    };
    const auto started = std::chrono::steady_clock::now();
    std::thread ingest(guarded("ingest", &Pipeline::ingestLoop));
    std::thread match(guarded("match", &Pipeline::matchLoop));
    std::thread restore(guarded("restore", &Pipeline::restoreLoop));
    std::thread publish(guarded("publish", &Pipeline::publishLoop));
    ingest.join();
    match.join();
    restore.join();
    publish.join();

    std::string error = stageError_.empty() ? source_.error() : stageError_;
    PipelineSnapshot last = snapshot(true);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    spdlog::info("{} pairs in {:.2f} s ({:.1f} fps), {} acquired, {} dropped, {} failed, latency p50 {:.1f} ms p99 {:.1f} ms",
                 last.published, seconds, static_cast<double>(last.published) / seconds, last.acquired, last.dropped, last.failed,
                 last.latency.p50Ms, last.latency.p99Ms);
    if (options_.correctDefects)
        spdlog::info("{} defective samples corrected ({:.1f} a pair)", last.defectsCorrected,
                     last.acquired ? static_cast<double>(last.defectsCorrected) / static_cast<double>(last.acquired) : 0.0);
    for (const auto& stage : last.stages)
        spdlog::info("  {:<8} mean {:6.2f} ms  p50 {:6.2f} ms  p99 {:6.2f} ms", stage.stage, stage.timing.meanMs,
                     stage.timing.p50Ms, stage.timing.p99Ms);
    logSourceStats(last.source);
    last.error = error;
    sink_.publishStats(last);
    if (options_.onStats) options_.onStats(last);
    return error;
}

}  // namespace stereoisp

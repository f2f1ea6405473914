#include "capture/paired_source.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <spdlog/spdlog.h>

#include "common/clock.h"

namespace stereoisp {
namespace {

constexpr std::size_t kSkewWindow = 512;

}  // namespace

PairedCameraSource::PairedCameraSource(const SensorInfo& sensor, std::string description,
                                       std::array<CameraOpener, 2> openers, const PairingOptions& options)
    : sensor_(sensor), description_(std::move(description)), options_(options),
      noiseModel_(GainNoiseModel::fromMeasurement(sensor.noise, options.exposure.noiseGain,
                                                  std::min(options.exposure.noiseReadAfterGain, sensor.noise.b))) {
    for (std::size_t i = 0; i < 2; ++i) {
        cameras_[i].open = std::move(openers[i]);
        cameras_[i].stream = cameras_[i].open();  // throws: nothing is running yet
        cameras_[i].stats.name = cameras_[i].stream->name();
    }
    // The primary's place on its sensor maps whole-array tables (a tuning's lens shading) onto it;
    // a crop that cannot hold the frames is a driver's mistake, and is taken as the whole sensor.
    const cv::Size frame(static_cast<int>(sensor_.width), static_cast<int>(sensor_.height));
    if (!sensor_.sensorArea) sensor_.sensorArea = cameras_[0].stream->sensorArea();
    if (sensor_.sensorArea) {
        try {
            validateSensorArea(*sensor_.sensorArea, frame);
        } catch (const std::invalid_argument& e) {
            spdlog::warn("{}: {} reports a crop that cannot hold its frames ({}); taken as the whole sensor", description_,
                         cameras_[0].stats.name, e.what());
            sensor_.sensorArea.reset();
        }
    }
    if (sensor_.sensorArea) {
        const auto secondary = cameras_[1].stream->sensorArea();
        spdlog::info("{}: the primary's frames come from {} active pixels of its sensor{}", description_, sensor_.sensorArea->toString(),
                     secondary && *secondary != *sensor_.sensorArea ? "; the secondary's " + secondary->toString() : "");
    }
    if (options.noiseAtFullResolution) {
        if (sensor_.sensorArea) sensor_.noise = noiseOfMode(sensor_.noise, *sensor_.sensorArea, frame);
        noiseModel_ = GainNoiseModel::fromMeasurement(sensor_.noise, options.exposure.noiseGain,
                                                      std::min(options.exposure.noiseReadAfterGain, sensor_.noise.b));
        spdlog::info("{}: noise from the sensor's tuning, a={:.3g} b={:.3g} at unity gain{} (a start: measure the rig "
                     "with `stereoisp noise`)",
                     description_, sensor_.noise.a, sensor_.noise.b,
                     sensor_.sensorArea ? " for this mode's binning" : ", taken as full resolution (the crop is unknown)");
    }
    if (sensor_.secondaryNoise && options.exposure.secondaryNoiseReadAfterGain)
        secondaryNoiseModel_ = GainNoiseModel::fromMeasurement(
            *sensor_.secondaryNoise, options.exposure.noiseGain,
            std::min(*options.exposure.secondaryNoiseReadAfterGain, sensor_.secondaryNoise->b));
    double fps = options.fps;
    if (fps <= 0) fps = std::max(cameras_[0].stream->fps(), cameras_[1].stream->fps());
    if (fps <= 0) fps = 30;
    toleranceNs_ = options.toleranceNs > 0 ? options.toleranceNs : static_cast<int64_t>(0.5e9 / fps);
    stallAfter_ = options.stallAfter.count() > 0
                      ? options.stallAfter
                      : std::max(std::chrono::milliseconds(500), std::chrono::milliseconds(static_cast<int64_t>(1e4 / fps)));
    skewWindow_.reserve(kSkewWindow);
    spdlog::info("{}: pairing by {} ({} fps nominal, tolerance {:.2f} ms), stall after {} ms", description_,
                 options.sync == SyncMode::Timestamp ? "timestamp" : "sequence number", fps, toleranceNs_ / 1e6,
                 stallAfter_.count());
    startAutoExposure();
    for (std::size_t i = 0; i < 2; ++i) cameras_[i].thread = std::thread([this, i] { cameraLoop(i); });
}

void PairedCameraSource::startAutoExposure() {
    const RigExposureOptions& options = options_.exposure;
    if (options.mode == RigExposureOptions::Mode::Off) return;
    const bool required = options.mode == RigExposureOptions::Mode::Required;
    std::optional<ExposureRange> range;
    std::string problem;
    for (const Camera& camera : cameras_) {
        const auto own = camera.stream->exposureRange();
        if (!own) {
            problem = camera.stats.name + ": its exposure cannot be set";
            break;
        }
        if (!range) {
            range = own;
            continue;
        }
        if (own->microseconds != range->microseconds) {
            problem = "the cameras count exposure in different units (microseconds and driver units)";
            break;
        }
        range->minExposure = std::max(range->minExposure, own->minExposure);
        range->maxExposure = std::min(range->maxExposure, own->maxExposure);
        range->minGain = std::max(range->minGain, own->minGain);
        range->maxGain = std::min(range->maxGain, own->maxGain);
        if (range->maxExposure < range->minExposure || range->maxGain < range->minGain)
            problem = "the cameras' exposure or gain ranges do not overlap";
    }
    if (!problem.empty()) {
        if (required) throw CaptureError(description_ + ": auto exposure: " + problem);
        spdlog::info("{}: the rig's auto exposure is off ({})", description_, problem);
        return;
    }
    autoExposure_ = std::make_unique<AutoExposure>(options.loop, *range, cameras_[0].stream->exposureSettings());
    const ExposureRange& used = autoExposure_->range();
    const ExposureSettings& start = autoExposure_->settings();
    // Both cameras start from the primary's settings, so the views match from the first pairs.
    const ExposureSettings applied = cameras_[0].stream->setExposure(start);
    cameras_[1].stream->setExposure(start);
    autoExposure_->adopt(applied);
    changeAtNs_ = monotonicNs();
    rigExposure_ = autoExposure_->settings();
    framesGain_ = autoExposure_->settings().gain;
    exposureStats_.automatic = true;
    exposureStats_.targetLevel = options.loop.targetLevel;
    exposureStats_.microseconds = used.microseconds;
    exposureStats_.exposure = rigExposure_->exposure;
    exposureStats_.gain = rigExposure_->gain;
    const char* unit = used.microseconds ? "us" : "driver units";
    spdlog::info("{}: the rig's auto exposure drives both cameras: exposure {:.0f}-{:.0f} {}, gain {:.3g}-{:.3g}x, "
                 "target level {:.3g}, starting at {:.0f} {} x {:.3g}", description_, used.minExposure, used.maxExposure, unit,
                 used.minGain, used.maxGain, options.loop.targetLevel, rigExposure_->exposure, unit, rigExposure_->gain);
}

void PairedCameraSource::runAutoExposure(RawPair& pair) {
    const SensorInfo& sensor = sensor_;
    const AutoExposureOptions& options = options_.exposure.loop;
    auto meter = [&](const RawFrame& frame) {
        return meterExposure(frame.samples.data(), sensor.width, sensor.height, sensor.blackLevel, sensor.whiteLevel,
                             options.highlightQuantile, options.meterStep, options.metering);
    };
    const ExposureMeasurement measured = combineRigViews(meter(pair.primary), meter(pair.secondary));
    bool taken = true;  // with the current settings, or at least after they were set
    {
        std::lock_guard lock(mutex_);
        // What the driver really set for the last change, once its camera thread set it.
        if (auto applied = std::exchange(cameras_[0].appliedExposure, std::nullopt)) {
            autoExposure_->adopt(*applied);
            changeAtNs_ = cameras_[0].appliedAtNs;
            exposureStats_.exposure = applied->exposure;  // the stats say what runs, not what was asked
            exposureStats_.gain = applied->gain;
        }
        if (cameras_[0].pendingExposure) taken = false;
    }
    // Frames queued before the change (the pairing queue, the driver's buffers) say nothing
    // about it: only frames captured since count, and then after the sensor's delay.
    if (pair.primary.captured.monotonicNs < changeAtNs_) taken = false;
    std::optional<ExposureSettings> next;
    if (taken) {
        // Past the sensor's delay, the frames carry the settings the loop last set.
        if (autoExposure_->settled()) framesGain_ = autoExposure_->settings().gain;
        next = autoExposure_->update(measured);
    }
    if ((sensor.noise.a > 0 || sensor.noise.b > 0) && std::abs(framesGain_ / options_.exposure.noiseGain - 1) > 1e-6) {
        pair.noise = noiseModel_.at(framesGain_);
        if (secondaryNoiseModel_) pair.secondaryNoise = secondaryNoiseModel_->at(framesGain_);
    }
    std::lock_guard lock(mutex_);
    exposureStats_.converged = autoExposure_->converged();
    exposureStats_.level = measured.mean;
    if (!next) return;
    rigExposure_ = next;
    for (auto& camera : cameras_) {
        camera.pendingExposure = next;
        camera.appliedExposure.reset();  // a previous change's, now superseded
    }
    ++exposureStats_.changes;
    exposureStats_.exposure = next->exposure;
    exposureStats_.gain = next->gain;
}

PairedCameraSource::~PairedCameraSource() {
    stop();
    for (auto& camera : cameras_)
        if (camera.thread.joinable()) camera.thread.join();
}

void PairedCameraSource::stop() {
    std::lock_guard lock(mutex_);
    stopped_ = true;
    wake_.notify_all();
}

bool PairedCameraSource::waitStop(std::chrono::milliseconds duration) {
    std::unique_lock lock(mutex_);
    return wake_.wait_for(lock, duration, [this] { return stopped_; });
}

bool PairedCameraSource::reopen(std::size_t index, std::chrono::milliseconds& delay) {
    Camera& camera = cameras_[index];
    if (waitStop(delay)) return false;
    try {
        auto stream = camera.open();
        std::lock_guard lock(mutex_);
        camera.stream = std::move(stream);
        camera.pendingExposure = rigExposure_;  // a fresh device starts from its defaults
        camera.haveSequence = false;
        camera.stats.state = CameraState::Streaming;
        ++camera.stats.reopens;
        // Sequence numbers restart with the device: pair afresh.
        sequenceBaseValid_ = false;
        for (auto& other : cameras_) other.queue.clear();
        spdlog::info("{}: camera back, streaming again", camera.stats.name);
        delay = options_.reopenFirst;
        return true;
    } catch (const std::exception& e) {
        delay = std::min(delay * 2, options_.reopenMax);
        spdlog::warn("{}: still unavailable ({}); next try in {:.1f} s", camera.stats.name, e.what(), delay.count() / 1e3);
        return false;
    }
}

void PairedCameraSource::cameraLoop(std::size_t index) {
    Camera& camera = cameras_[index];
    std::chrono::milliseconds delay = options_.reopenFirst;
    auto lastFrame = std::chrono::steady_clock::now();
    for (;;) {
        {
            std::lock_guard lock(mutex_);
            if (stopped_) return;
        }
        if (!camera.stream) {
            if (reopen(index, delay)) lastFrame = std::chrono::steady_clock::now();
            continue;
        }
        try {
            std::optional<ExposureSettings> exposure;
            {
                std::lock_guard lock(mutex_);
                exposure = std::exchange(camera.pendingExposure, std::nullopt);
            }
            if (exposure) {
                const ExposureSettings applied = camera.stream->setExposure(*exposure);
                std::lock_guard lock(mutex_);
                if (!camera.pendingExposure) {  // unless superseded meanwhile
                    camera.appliedExposure = applied;
                    camera.appliedAtNs = monotonicNs();
                }
            }
            std::optional<RawFrame> frame = camera.stream->next(options_.pollMs);
            const auto now = std::chrono::steady_clock::now();
            std::lock_guard lock(mutex_);
            if (!frame) {
                if (camera.stats.state == CameraState::Streaming && now - lastFrame > stallAfter_) {
                    camera.stats.state = CameraState::Stalled;
                    ++camera.stats.stalls;
                    spdlog::warn("{}: no frame for {:.1f} s (camera stalled; pairs wait for it)", camera.stats.name,
                                 std::chrono::duration<double>(now - lastFrame).count());
                }
                continue;
            }
            if (camera.stats.state == CameraState::Stalled)
                spdlog::info("{}: frames again after {:.1f} s", camera.stats.name,
                             std::chrono::duration<double>(now - lastFrame).count());
            camera.stats.state = CameraState::Streaming;
            lastFrame = now;
            if (camera.haveSequence && frame->sensorSequence > camera.lastSequence + 1)
                camera.stats.sensorDrops += frame->sensorSequence - camera.lastSequence - 1;
            camera.haveSequence = true;
            camera.lastSequence = frame->sensorSequence;
            ++camera.stats.frames;
            camera.stats.exposureUs = frame->controls.exposureUs;
            camera.stats.analogueGain = frame->controls.analogueGain;
            if (camera.queue.size() >= options_.queueFrames) {
                camera.queue.pop_front();  // its partner never came: the oldest goes
                ++camera.stats.unpaired;
            }
            camera.queue.push_back(std::move(*frame));
            wake_.notify_all();
        } catch (const CorruptFrame& e) {
            std::lock_guard lock(mutex_);
            if (camera.stats.corrupt++ % 100 == 0) spdlog::warn("{} (skipped; {} so far)", e.what(), camera.stats.corrupt);
        } catch (const std::exception& e) {
            // Anything else mid-stream is a lost device: close it and come back for it.
            {
                std::lock_guard lock(mutex_);
                ++camera.stats.losses;
                camera.stats.state = CameraState::Lost;
                camera.queue.clear();
            }
            spdlog::error("{}: camera lost: {}; reopening in {:.1f} s", camera.stats.name, e.what(), delay.count() / 1e3);
            camera.stream.reset();
        }
    }
}

void PairedCameraSource::recordSkew(int64_t atNs, int64_t skewNs) {
    if (skewWindow_.size() < kSkewWindow) skewWindow_.emplace_back(atNs, skewNs);
    else skewWindow_[skewNext_] = {atNs, skewNs};
    skewNext_ = (skewNext_ + 1) % kSkewWindow;
}

std::optional<RawPair> PairedCameraSource::next() {
    std::optional<RawPair> pair = nextPair();
    if (pair && autoExposure_) runAutoExposure(*pair);
    return pair;
}

std::optional<RawPair> PairedCameraSource::nextPair() {
    std::unique_lock lock(mutex_);
    auto& left = cameras_[0].queue;
    auto& right = cameras_[1].queue;
    for (;;) {
        if (stopped_) return std::nullopt;
        while (!left.empty() && !right.empty()) {
            const RawFrame& l = left.front();
            const RawFrame& r = right.front();
            int order = 0;  // < 0: drop the primary's frame, > 0: the secondary's, 0: a pair
            if (options_.sync == SyncMode::Timestamp) {
                const int64_t skew = r.captured.monotonicNs - l.captured.monotonicNs;
                // The older frame of a pair too far apart can no longer find a partner: every
                // later frame of the other camera is later still.
                if (skew > toleranceNs_) order = -1;
                else if (-skew > toleranceNs_) order = 1;
            } else {
                if (!sequenceBaseValid_) {
                    sequenceBase_ = {l.sensorSequence, r.sensorSequence};
                    sequenceBaseValid_ = true;
                }
                const int64_t kl = static_cast<int64_t>(l.sensorSequence - sequenceBase_[0]);
                const int64_t kr = static_cast<int64_t>(r.sensorSequence - sequenceBase_[1]);
                order = kl < kr ? -1 : kl > kr ? 1 : 0;
            }
            if (order < 0) {
                left.pop_front();
                ++cameras_[0].stats.unpaired;
                continue;
            }
            if (order > 0) {
                right.pop_front();
                ++cameras_[1].stats.unpaired;
                continue;
            }
            RawPair pair;
            pair.sequence = pairs_++;
            pair.primary = std::move(left.front());
            pair.secondary = std::move(right.front());
            left.pop_front();
            right.pop_front();
            pair.acquiredNs = std::max(pair.primary.captured.monotonicNs, pair.secondary.captured.monotonicNs);
            if (pair.acquiredNs > monotonicNs()) pair.acquiredNs = monotonicNs();  // a driver's clock ahead of ours
            recordSkew(pair.primary.captured.monotonicNs,
                       pair.secondary.captured.monotonicNs - pair.primary.captured.monotonicNs);
            return pair;
        }
        wake_.wait(lock);
    }
}

SourceStats PairedCameraSource::stats() const {
    std::lock_guard lock(mutex_);
    SourceStats stats;
    for (const auto& camera : cameras_) stats.cameras.push_back(camera.stats);
    SkewStats& skew = stats.skew;
    stats.exposure = exposureStats_;
    skew.pairs = pairs_;
    skew.toleranceUs = toleranceNs_ / 1e3;
    if (skewWindow_.empty()) return stats;
    std::vector<double> absolute;
    double sumT = 0, sumS = 0;
    const double t0 = static_cast<double>(skewWindow_.front().first);
    for (const auto& [at, value] : skewWindow_) {
        absolute.push_back(std::abs(value) / 1e3);
        sumT += (at - t0) / 1e9;
        sumS += value / 1e3;
    }
    const double n = static_cast<double>(skewWindow_.size());
    std::sort(absolute.begin(), absolute.end());
    auto quantile = [&](double q) { return absolute[std::min(absolute.size() - 1, static_cast<std::size_t>(q * n))]; };
    skew.p50AbsUs = quantile(0.5);
    skew.p99AbsUs = quantile(0.99);
    skew.meanUs = sumS / n;
    // Least-squares slope of skew (us) over capture time (s).
    double sxx = 0, sxy = 0;
    for (const auto& [at, value] : skewWindow_) {
        const double dt = (at - t0) / 1e9 - sumT / n;
        sxx += dt * dt;
        sxy += dt * (value / 1e3 - skew.meanUs);
    }
    skew.driftUsPerS = sxx > 0 ? sxy / sxx : 0;
    return stats;
}

}  // namespace stereoisp

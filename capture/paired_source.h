#pragma once
// Two cameras as one PairSource: each camera runs on its own thread and queues its frames;
// next() pairs them, by capture timestamp within a tolerance or by the drivers' sequence
// numbers (hardware-triggered sensors). This one component does, for every camera stack:
//   - pairing, with the frames left without a partner dropped and counted per camera;
//   - pair skew statistics (p50 / p99, drift) for the stats message;
//   - stall detection: a camera that stops delivering is logged and reported, never a silent
//     stall of the stream;
//   - device loss: the camera is closed and reopened with back-off (1 s doubling to 30 s by
//     default) until it returns, while next() keeps waiting and stats keep flowing;
//   - the rig's auto exposure: one loop (isp/auto_exposure.h) meters the paired primary frames
//     and sets both cameras alike; each pair then carries the noise of the gain it was taken at.
//
// Thread rules: next() on one thread (the pipeline's ingest), stop() and stats() from any.
// Frames are moved from the camera threads to next() under one mutex; no buffer is shared.

#include <array>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "capture/camera_stream.h"
#include "isp/auto_exposure.h"

namespace stereoisp {

enum class SyncMode { Timestamp, Sequence };

struct RigExposureOptions {
    enum class Mode {
        Off,       // the cameras keep their own settings (libcamera: its AE, per camera)
        Auto,      // the rig's loop where both cameras can be driven, else off with a line
        Required,  // the rig's loop; a camera that cannot be driven is a CaptureError
    } mode = Mode::Off;
    AutoExposureOptions loop;
    // The analogue gain (multiplier) at which the sensor's noise model was measured, and the
    // part of its read-noise variance from after the gain stage: a pair at gain g gets the
    // model's noise there (isp/noise.h GainNoiseModel: shot a * g / noiseGain, read
    // (b - readAfterGain) * (g / noiseGain)^2 + readAfterGain).
    double noiseGain = 1;
    double noiseReadAfterGain = 0;
    // The same part of the secondary camera's own model (SensorInfo::secondaryNoise) where
    // `stereoisp noise` measured its split across gain; none: the primary's share of its b
    // (each part of the secondary's noise then moves in the primary's ratio, secondaryNoiseOf).
    std::optional<double> secondaryNoiseReadAfterGain;
};

struct PairingOptions {
    SyncMode sync = SyncMode::Timestamp;
    int64_t toleranceNs = 0;   // timestamp sync: 0 = half a frame period
    double fps = 0;            // nominal frame rate; 0 = what the cameras report, else 30
    std::chrono::milliseconds reopenFirst{1000};
    std::chrono::milliseconds reopenMax{30000};
    std::chrono::milliseconds stallAfter{0};  // 0 = 10 frame periods, at least 500 ms
    std::size_t queueFrames = 4;              // per camera, waiting for a partner
    int pollMs = 50;                          // camera threads' wait per attempt (bounds stop latency)
    RigExposureOptions exposure;
    // The sensor's noise is for full-resolution pixels (a tuning's profile): scaled to the mode's
    // binning once the primary's crop is known (isp/noise.h noiseOfMode).
    bool noiseAtFullResolution = false;
};

class PairedCameraSource final : public PairSource {
public:
    // Opens both cameras now (a missing device is a CaptureError here, before anything runs)
    // and starts their threads.
    PairedCameraSource(const SensorInfo& sensor, std::string description, std::array<CameraOpener, 2> openers,
                       const PairingOptions& options);
    ~PairedCameraSource() override;
    PairedCameraSource(const PairedCameraSource&) = delete;
    PairedCameraSource& operator=(const PairedCameraSource&) = delete;

    const SensorInfo& sensor() const override { return sensor_; }
    std::optional<RawPair> next() override;
    void stop() override;
    bool isLive() const override { return true; }
    std::string describe() const override { return description_; }
    SourceStats stats() const override;
    int64_t toleranceNs() const { return toleranceNs_; }
    bool autoExposure() const { return autoExposure_ != nullptr; }

private:
    struct Camera {
        CameraOpener open;
        std::unique_ptr<CameraStream> stream;
        std::deque<RawFrame> queue;      // guarded by mutex_
        CameraStats stats;               // guarded by mutex_
        bool haveSequence = false;       // camera thread only
        uint64_t lastSequence = 0;
        std::optional<ExposureSettings> pendingExposure;  // guarded by mutex_: for the camera thread to set
        std::optional<ExposureSettings> appliedExposure;  // guarded by mutex_: what the device set
        int64_t appliedAtNs = 0;                          // guarded by mutex_: when (monotonic)
        std::thread thread;
    };
    std::optional<RawPair> nextPair();
    void cameraLoop(std::size_t index);
    bool reopen(std::size_t index, std::chrono::milliseconds& delay);
    bool waitStop(std::chrono::milliseconds duration);  // true when stopped meanwhile
    void recordSkew(int64_t atNs, int64_t skewNs);      // caller holds mutex_
    void startAutoExposure();
    void runAutoExposure(RawPair& pair);                  // ingest thread, mutex_ not held

    SensorInfo sensor_;
    std::string description_;
    PairingOptions options_;
    int64_t toleranceNs_ = 0;
    std::chrono::milliseconds stallAfter_{500};
    std::array<Camera, 2> cameras_;

    mutable std::mutex mutex_;
    std::condition_variable wake_;
    bool stopped_ = false;
    bool sequenceBaseValid_ = false;
    std::array<uint64_t, 2> sequenceBase_{};
    uint64_t pairs_ = 0;
    // Recent (capture time, skew) samples for the skew statistics.
    std::vector<std::pair<int64_t, int64_t>> skewWindow_;
    std::size_t skewNext_ = 0;

    // The rig's exposure loop, used by the ingest thread (next()); what it asked for last is
    // kept under mutex_ for a camera that reopens, and its state for stats().
    std::unique_ptr<AutoExposure> autoExposure_;
    std::optional<ExposureSettings> rigExposure_;  // guarded by mutex_
    ExposureStats exposureStats_;                  // guarded by mutex_
    double framesGain_ = 1;                        // ingest thread: the gain the frames now carry
    GainNoiseModel noiseModel_;                    // the sensor's noise across gain
    std::optional<GainNoiseModel> secondaryNoiseModel_;  // the secondary's own, where its split was measured
    int64_t changeAtNs_ = 0;                       // ingest thread: frames captured before are older
};

}  // namespace stereoisp

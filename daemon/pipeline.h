#pragma once
// The daemon's processing pipeline, one thread per stage:
//
//   source --ingest--> [1] --match--> [2] --warp+restore--> [3] --publish--> sink
//
// Each [n] is a Channel of capacity 1: with the item its consumer is working on, every stage
// pair is double-buffered, so stage s works on frame k while stage s-1 works on frame k+1.
// Live sources drop the oldest waiting pair when a stage falls behind (counted); replays
// block instead, so nothing is lost unless asked.
//
// Ownership: a FrameJob is owned by exactly one stage at a time and moved between them;
// no buffer is shared between threads. The matcher, the restorer and the sink are each used
// by one stage thread at a time: a replacement (replaceMatcher, replaceRestorer) is handed
// over between two pairs and taken by that stage's thread.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "daemon/channel.h"
#include "daemon/stage_timer.h"
#include "isp/raw_pair.h"
#include "isp/restorer.h"
#include "isp/stereo_matcher.h"

namespace stereoisp {

struct ProcessedFrame {
    uint64_t sequence = 0;
    Timestamp primaryCapture, secondaryCapture;
    int64_t acquiredNs = 0;
    FrameControls primaryControls, secondaryControls;
    uint64_t primarySensorSequence = 0, secondarySensorSequence = 0;
    cv::Mat rgb;  // CV_32FC3, RGB order
    Disparity disparity;  // in the geometry of `rgb`
    // With a calibrated rig and --publish-rectified: both in the rectified frame.
    cv::Mat rgbRectified;
    Disparity disparityRectified;
    cv::Mat rgbSingle;  // --publish-single: the same restorer on the primary alone (debug, viewer)
    std::optional<ColourMetadata> colour;  // linear raw: the white balance and matrix applied
    float maxDisparity = 0;
    NoiseParams noise;
    std::optional<NoiseParams> secondaryNoise;  // the secondary camera's, where the fusion weighed its own
    std::string matcher, restorer;  // names of the ones that made this frame (they can change live)
};

struct StageStats {
    std::string stage;
    TimingSummary timing;
};

struct PipelineSnapshot {
    uint64_t acquired = 0, published = 0, dropped = 0;
    uint64_t failed = 0;  // pairs a stage threw on: dropped, the stream went on
    uint64_t defectsCorrected = 0;  // samples replaced at ingest (PipelineOptions::correctDefects)
    double fps = 0;  // since the previous snapshot
    TimingSummary latency;
    std::vector<StageStats> stages;
    bool endOfStream = false;
    std::string error;
    unsigned threads = 0;
    SourceStats source;  // cameras and pair skew of a live source
};

// Where finished frames go. Called from the publish thread only.
class FrameSink {
public:
    virtual ~FrameSink() = default;
    virtual void publish(const ProcessedFrame& frame) = 0;
    virtual void publishStats(const PipelineSnapshot& stats) = 0;
};

class StereoRectifier;

struct PipelineOptions {
    Overflow overflow = Overflow::Block;
    // A calibrated rig whose frames are not rectified: matching on rectified views, the
    // secondary mapped through the rig, disparity published in the primary's native geometry.
    const StereoRectifier* rectifier = nullptr;
    bool rectifiedOutput = false;  // also the RGB and disparity in the rectified frame
    bool singleViewOutput = false;  // also the primary restored alone (costs a second restore)
    // Hot and dead samples replaced in both views at ingest (isp/defective_pixels.h).
    bool correctDefects = false;
    std::chrono::milliseconds statsInterval{1000};
    unsigned threads = 0;  // for OpenCV's parallel loops; 0 = leave as is
    // Called on the publish thread after each stats message (the service status, control).
    std::function<void(const PipelineSnapshot&)> onStats;
};

// What a snapshot request receives, on the publish thread: the raw pair as it arrived
// (samples kept) and the frame made from it.
using SnapshotCallback = std::function<void(const RawPair& raw, const ProcessedFrame& frame)>;

class Pipeline {
public:
    Pipeline(PairSource& source, StereoMatcher& matcher, Restorer& restorer, FrameSink& sink,
             PipelineOptions options);

    // Runs until the source is exhausted or stop() is called, then drains the frames in
    // flight and publishes a final end-of-stream stats message. Returns the source's error,
    // empty when the stream ended normally.
    std::string run();
    // Safe from any thread, including a signal-handling thread.
    void stop();

    // Live changes, safe from any thread: each takes effect from the next pair its stage
    // starts, so the stream goes on. The pipeline owns what it is given.
    void replaceMatcher(std::unique_ptr<StereoMatcher> matcher);
    void replaceRestorer(std::unique_ptr<Restorer> restorer);
    void setStatsInterval(std::chrono::milliseconds interval) { statsIntervalMs_ = interval.count(); }
    // The next pair to enter the pipeline is handed to `done` once published (a pair that is
    // dropped on the way is not; the caller bounds its wait).
    void requestSnapshot(SnapshotCallback done);

    // The watchdog's question: a stage busy with one pair for longer than `limit` (stuck in a
    // matcher, a network, a socket) is named; "" when every stage works or waits for input.
    std::string stalledStage(std::chrono::nanoseconds limit) const;

private:
    struct FrameJob {
        RawPair pair;
        cv::Mat primary, secondary;  // normalised mosaics
        Disparity disparity;         // the matcher's (rectified frame with a rectifier), then as published
        Disparity disparityRectified;
        // The secondary on the primary's grid, made by the match stage when the restorer uses
        // it (the restore stage is the busier one); the restore stage warps when it is missing.
        std::optional<WarpedView> warped;
        cv::Mat rgbRectified;
        cv::Mat rgbSingle;
        std::optional<ColourMetadata> colour;
        std::optional<NoiseParams> secondaryNoise;  // the secondary's own, where the restore fused with it
        cv::Mat rgb;
        float maxDisparity = 0;      // of the matcher that matched this pair
        std::string matcher, restorer;
        SnapshotCallback snapshot;   // set on the pair a snapshot was requested for
    };

    enum Stage { kIngest, kMatch, kRestore, kPublish, kStages };
    // Marks a stage busy with one pair for the watchdog, from construction to destruction.
    class BusyMark {
    public:
        BusyMark(Pipeline& pipeline, Stage stage);
        ~BusyMark() { done(); }
        void done() { since_ = 0; }  // before waiting to hand the pair on: waiting is no stall
        BusyMark(const BusyMark&) = delete;
        BusyMark& operator=(const BusyMark&) = delete;

    private:
        std::atomic<int64_t>& since_;
    };
    void takeReplacements(Stage stage);

    void ingestLoop();
    void matchLoop();
    void restoreLoop();
    void publishLoop();
    // One pair's work in a stage. A pair the stage throws on is counted and dropped; only a
    // run of failures (a stage that cannot work at all) ends the stream. Returns false when
    // the pair was dropped.
    bool forEachPair(const char* stage, int& consecutiveFailures, const std::function<void()>& work);
    void restoreOne(FrameJob& job, const SensorInfo& sensor);
    WarpedView warpSecondary(const FrameJob& job, const SensorInfo& sensor) const;
    PipelineSnapshot snapshot(bool endOfStream);

    PairSource& source_;
    StereoMatcher* matcher_;  // the match thread's; the given one or ownedMatcher_
    Restorer* restorer_;      // the restore thread's; the given one or ownedRestorer_
    // Whether restorer_ uses the secondary, for the match thread to warp ahead (a hint: a
    // restorer swapped in meanwhile warps for itself).
    std::atomic<bool> warpAhead_{false};
    std::unique_ptr<StereoMatcher> ownedMatcher_, pendingMatcher_;
    std::unique_ptr<Restorer> ownedRestorer_, pendingRestorer_;
    SnapshotCallback pendingSnapshot_;
    // The secondary lens's mosaic gains when restorer_ brings the secondary to the primary's
    // shading (Restorer::secondaryLensShading), warped along with each secondary. Set when a
    // restorer is taken, read by the match thread; guarded by replaceMutex_.
    cv::Mat secondaryGains_;
    mutable std::mutex replaceMutex_;  // guards the pending* members and secondaryGains_
    std::atomic<bool> replacementsPending_{false};
    std::atomic<int64_t> busySinceNs_[kStages] = {};  // 0 = waiting for input
    FrameSink& sink_;
    PipelineOptions options_;
    std::atomic<int64_t> statsIntervalMs_;

    Channel<FrameJob> toMatch_, toRestore_, toPublish_;
    StageTimer ingestTime_, matchTime_, restoreTime_, publishTime_, latency_;
    std::atomic<uint64_t> acquired_{0}, published_{0}, failed_{0}, defectsCorrected_{0};
    std::atomic<bool> stopRequested_{false};
    uint64_t publishedAtLastStats_ = 0;
    std::chrono::steady_clock::time_point lastStats_;
    std::mutex errorMutex_;
    std::string stageError_;  // guarded by errorMutex_ while the stage threads run
};

int64_t monotonicNowNs();

}  // namespace stereoisp

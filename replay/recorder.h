#pragma once
// Recording raw pairs as they arrive, from any source: `stereoisp record` and
// `stereoispd --record` both go through PairRecorder.
//
// Files rotate by size or by capture time: with rotation on, FILE.sisp becomes FILE-0000.sisp,
// FILE-0001.sisp, ... Each file is a complete recording with the full header.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "isp/raw_pair.h"
#include "replay/recording.h"

namespace stereoisp {

struct RecorderOptions {
    std::filesystem::path path;
    uint64_t rotateBytes = 0;  // start a new file once one holds this much; 0 = never
    int64_t rotateNs = 0;      // or once it spans this much capture time; 0 = never
    std::string provenance;    // e.g. "stereoisp record from v4l2:/dev/video0,/dev/video1"
    // Header fields to keep (a replayed recording's condition, seed, calibration); the sensor
    // fields are always set from the source.
    std::optional<v1::RecordingHeader> baseHeader;
};

// The header describing `sensor`: size, CFA, bit depth (samples stored unpacked), levels,
// noise model and the disparity hint.
v1::RecordingHeader headerForSensor(const SensorInfo& sensor, const RecorderOptions& options);
// One pair as a record: samples, timestamps, per-frame metadata, scene, noise and truth.
v1::RawPairRecord recordForPair(const RawPair& pair, const SensorInfo& sensor);

// Not thread-safe: one thread appends.
class PairRecorder {
public:
    // Creates the first file; throws RecordingError naming it when it cannot.
    PairRecorder(const SensorInfo& sensor, RecorderOptions options);
    // Throws RecordingError naming the file and the reason (no space left, file too large);
    // everything appended before stays readable.
    void append(const RawPair& pair);
    uint64_t records() const { return records_; }
    const std::vector<std::filesystem::path>& files() const { return files_; }

private:
    void openNext();
    std::filesystem::path nameOf(std::size_t index) const;

    SensorInfo sensor_;
    RecorderOptions options_;
    v1::RecordingHeader header_;
    std::unique_ptr<RecordingWriter> writer_;
    std::vector<std::filesystem::path> files_;
    int64_t fileStartNs_ = 0;
    uint64_t records_ = 0;
};

// A PairSource that passes another's pairs through and records each on the way while a
// recording runs (from the start, or started and stopped live). A failed write ends the
// recording (logged once, see state().error), never the stream.
//
// Thread rules: next() runs on one thread (the pipeline's ingest); startRecording,
// stopRecording and state may be called from any other.
class RecordingTee final : public PairSource {
public:
    explicit RecordingTee(std::unique_ptr<PairSource> source, std::optional<RecorderOptions> options = std::nullopt);
    const SensorInfo& sensor() const override { return source_->sensor(); }
    std::optional<RawPair> next() override;
    void stop() override { source_->stop(); }
    bool isLive() const override { return source_->isLive(); }
    std::string error() const override { return source_->error(); }
    std::string describe() const override { return source_->describe(); }
    SourceStats stats() const override { return source_->stats(); }

    // Throws RecordingError when the file cannot be created or a recording already runs.
    void startRecording(RecorderOptions options);
    // The files the recording wrote; empty when none ran.
    std::vector<std::filesystem::path> stopRecording();
    struct State {
        bool recording = false;
        std::string path;       // the current (or last) recording's first file
        uint64_t recorded = 0;  // pairs in the current (or last) recording
        std::string error;      // why the last recording stopped on its own
    };
    State state() const;

private:
    std::unique_ptr<PairSource> source_;
    mutable std::mutex mutex_;  // guards everything below
    std::unique_ptr<PairRecorder> recorder_;
    State state_;
};

}  // namespace stereoisp

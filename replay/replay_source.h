#pragma once
// Replays a recording as a PairSource, paced like the original capture, at a fixed rate or
// as fast as the pipeline takes pairs.

#include <condition_variable>
#include <filesystem>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "isp/raw_pair.h"
#include "replay/recording.h"

namespace stereoisp {

struct ReplayOptions {
    enum class Rate { Recorded, Fixed, Max };
    Rate rate = Rate::Recorded;
    double fps = 0;     // with Rate::Fixed
    bool loop = false;  // start over at the end, with timestamps continuing
};

// "recorded", "max" or a number of frames per second.
std::optional<ReplayOptions::Rate> parseReplayRate(const std::string& text, double& fps);

class ReplaySource final : public PairSource {
public:
    // Throws RecordingError when the file cannot be opened or holds no intact record.
    ReplaySource(const std::filesystem::path& path, const ReplayOptions& options);

    const SensorInfo& sensor() const override { return reader_.sensor(); }
    std::optional<RawPair> next() override;
    void stop() override;
    bool isLive() const override { return false; }
    std::string error() const override;
    std::string describe() const override;
    const RecordingReader& reader() const { return reader_; }

private:
    bool waitUntil(int64_t dueNs);  // false when stopped

    RecordingReader reader_;
    ReplayOptions options_;
    std::size_t position_ = 0;
    uint64_t emitted_ = 0;
    int64_t loopOffsetNs_ = 0;   // added to recorded timestamps on each pass after the first
    int64_t firstRecordedNs_ = 0;
    int64_t lastRecordedNs_ = 0;
    int64_t startNs_ = 0;        // monotonic instant of the first pair

    mutable std::mutex mutex_;
    std::condition_variable wake_;
    bool stopped_ = false;
    // Records that passed the opening scan but could not be used (guarded by mutex_): skipped,
    // the replay going on, and named by error().
    std::vector<std::string> unusable_;
};

}  // namespace stereoisp

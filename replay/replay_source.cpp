#include "replay/replay_source.h"

#include <chrono>
#include <cstdlib>
#include "common/cli.h"
#include "common/clock.h"

namespace stereoisp {
namespace {

}  // namespace

std::optional<ReplayOptions::Rate> parseReplayRate(const std::string& text, double& fps) {
    if (text == "recorded") return ReplayOptions::Rate::Recorded;
    if (text == "max") return ReplayOptions::Rate::Max;
    char* end = nullptr;
    const double value = std::strtod(text.c_str(), &end);
    if (!isPlainDecimal(text) || end == text.c_str() || *end != '\0' || !(value > 0) || value > 10000) return std::nullopt;
    fps = value;
    return ReplayOptions::Rate::Fixed;
}

ReplaySource::ReplaySource(const std::filesystem::path& path, const ReplayOptions& options)
    : reader_(path), options_(options) {
    if (reader_.size() == 0)
        throw DamagedRecording(path.string() + ": no intact record to replay" +
                             (reader_.damage().empty() ? "" : " (" + reader_.damage().front().what + ")"));
    firstRecordedNs_ = reader_.primaryTimeNs(0);
    lastRecordedNs_ = reader_.primaryTimeNs(reader_.size() - 1);
}

bool ReplaySource::waitUntil(int64_t dueNs) {
    std::unique_lock lock(mutex_);
    while (!stopped_) {
        const int64_t now = monotonicNs();
        if (now >= dueNs) return true;
        wake_.wait_for(lock, std::chrono::nanoseconds(dueNs - now));
    }
    return false;
}

std::optional<RawPair> ReplaySource::next() {
    {
        std::lock_guard lock(mutex_);
        if (stopped_) return std::nullopt;
    }
    // A record whose contents cannot be used (changed on disk since the scan, a noise model
    // that is no number) costs that pair, not the rest of the replay.
    std::optional<RawPair> read;
    for (std::size_t failedInARow = 0; !read;) {
        if (position_ == reader_.size()) {
            if (!options_.loop) return std::nullopt;
            const int64_t span = lastRecordedNs_ - firstRecordedNs_;
            const int64_t period = reader_.size() > 1 ? span / static_cast<int64_t>(reader_.size() - 1) : 33333333;
            loopOffsetNs_ += span + period;
            position_ = 0;
        }
        try {
            read = reader_.read(position_++);
        } catch (const RecordingError& e) {
            std::lock_guard lock(mutex_);
            if (unusable_.size() < 100) unusable_.push_back(e.what());
            if (++failedInARow >= reader_.size()) return std::nullopt;  // a loop of nothing usable
        }
    }
    RawPair pair = std::move(*read);
    pair.primary.captured.monotonicNs += loopOffsetNs_;
    pair.secondary.captured.monotonicNs += loopOffsetNs_;

    if (emitted_ == 0) startNs_ = monotonicNs();
    int64_t due = startNs_;
    if (options_.rate == ReplayOptions::Rate::Recorded)
        due += pair.primary.captured.monotonicNs - firstRecordedNs_;
    else if (options_.rate == ReplayOptions::Rate::Fixed)
        due += static_cast<int64_t>(1e9 * static_cast<double>(emitted_) / options_.fps);
    if (options_.rate != ReplayOptions::Rate::Max && !waitUntil(due)) return std::nullopt;

    pair.sequence = emitted_++;
    pair.acquiredNs = monotonicNs();
    return pair;
}

void ReplaySource::stop() {
    std::lock_guard lock(mutex_);
    stopped_ = true;
    wake_.notify_all();
}

std::string ReplaySource::error() const {
    std::string text = reader_.damageSummary();  // empty for an intact file
    if (!text.empty() && text.back() == '\n') text.pop_back();
    std::lock_guard lock(mutex_);
    for (const std::string& why : unusable_) text += (text.empty() ? "" : "; ") + why;
    return text;
}

std::string ReplaySource::describe() const {
    return "replay:" + reader_.path().string();
}

}  // namespace stereoisp

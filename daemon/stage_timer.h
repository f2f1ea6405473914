#pragma once
// Durations of recent frames for one stage, summarised as mean / p50 / p99.
// Thread rules: record() and summary() may be called from different threads.

#include <algorithm>
#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

namespace stereoisp {

struct TimingSummary {
    uint64_t count = 0;  // all frames recorded, not just the recent window
    double meanMs = 0, p50Ms = 0, p99Ms = 0;
};

class StageTimer {
public:
    explicit StageTimer(std::size_t window = 512) : window_(window) {}

    void record(double ms) {
        std::lock_guard lock(mutex_);
        if (recent_.size() < window_) recent_.push_back(ms);
        else recent_[next_ % window_] = ms;
        ++next_;
    }

    TimingSummary summary() const {
        std::vector<double> sorted;
        TimingSummary out;
        {
            std::lock_guard lock(mutex_);
            sorted = recent_;
            out.count = next_;
        }
        if (sorted.empty()) return out;
        std::sort(sorted.begin(), sorted.end());
        double sum = 0;
        for (double v : sorted) sum += v;
        out.meanMs = sum / static_cast<double>(sorted.size());
        auto at = [&](double q) { return sorted[std::min(sorted.size() - 1, static_cast<std::size_t>(q * static_cast<double>(sorted.size())))]; };
        out.p50Ms = at(0.5);
        out.p99Ms = at(0.99);
        return out;
    }

private:
    const std::size_t window_;
    mutable std::mutex mutex_;
    std::vector<double> recent_;
    uint64_t next_ = 0;
};

}  // namespace stereoisp

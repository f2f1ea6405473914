#pragma once
// A FrameSink that keeps what the pipeline hands it, for pipeline tests.

#include <atomic>
#include <vector>

#include "daemon/pipeline.h"

namespace stereoisp::fixtures {

class CollectingSink final : public FrameSink {
public:
    CollectingSink() = default;
    // Copied after the pipeline finished (tests return them by value).
    CollectingSink(const CollectingSink& other)
        : FrameSink(), count(other.count.load()), frames(other.frames), matchers(other.matchers), size(other.size),
          secondaryNoise(other.secondaryNoise), last(other.last) {}
    void publish(const ProcessedFrame& frame) override {
        frames.push_back(frame.sequence);
        matchers.push_back(frame.matcher);
        size = frame.rgb.size();
        secondaryNoise.push_back(frame.secondaryNoise);
        ++count;
    }
    void publishStats(const PipelineSnapshot& stats) override { last = stats; }
    std::atomic<std::size_t> count{0};  // frames.size(), readable from any thread
    std::vector<uint64_t> frames;
    std::vector<std::string> matchers;  // the matcher that made each frame
    cv::Size size;
    std::vector<std::optional<NoiseParams>> secondaryNoise;  // what each frame says of the secondary's noise
    PipelineSnapshot last;
};

}  // namespace stereoisp::fixtures

#pragma once
// A FrameSink that keeps what the pipeline hands it, for pipeline tests.

#include <vector>

#include "daemon/pipeline.h"

namespace stereoisp::fixtures {

class CollectingSink final : public FrameSink {
public:
    void publish(const ProcessedFrame& frame) override {
        frames.push_back(frame.sequence);
        matchers.push_back(frame.matcher);
        size = frame.rgb.size();
    }
    void publishStats(const PipelineSnapshot& stats) override { last = stats; }
    std::vector<uint64_t> frames;
    std::vector<std::string> matchers;  // the matcher that made each frame
    cv::Size size;
    PipelineSnapshot last;
};

}  // namespace stereoisp::fixtures

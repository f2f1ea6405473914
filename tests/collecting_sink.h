#pragma once
// A FrameSink that keeps what the pipeline hands it, for pipeline tests.

#include <vector>

#include "daemon/pipeline.h"

namespace stereoisp::fixtures {

class CollectingSink final : public FrameSink {
public:
    void publish(const ProcessedFrame& frame) override {
        frames.push_back(frame.sequence);
        size = frame.rgb.size();
    }
    void publishStats(const PipelineSnapshot& stats) override { last = stats; }
    std::vector<uint64_t> frames;
    cv::Size size;
    PipelineSnapshot last;
};

}  // namespace stereoisp::fixtures

// The pipeline itself, fed by an in-memory source: order, draining, and a stage that throws.
#include <gtest/gtest.h>

#include "collecting_sink.h"
#include "daemon/pipeline.h"
#include "isp/restorer.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;

namespace {

// `count` pairs of a flat 32x16 grey.
class MemorySource final : public PairSource {
public:
    explicit MemorySource(uint64_t count) : count_(count) {
        sensor_.width = 32;
        sensor_.height = 16;
        sensor_.format = BayerFormat(BayerFormat::Order::RGGB, 12);
        sensor_.blackLevel = 0;
        sensor_.whiteLevel = 4095;
    }
    const SensorInfo& sensor() const override { return sensor_; }
    std::optional<RawPair> next() override {
        if (next_ == count_ || stopped_) return std::nullopt;
        RawPair pair;
        pair.sequence = next_++;
        pair.primary.samples.assign(32 * 16, 2000);
        pair.secondary.samples.assign(32 * 16, 2000);
        return pair;
    }
    void stop() override { stopped_ = true; }
    bool isLive() const override { return false; }
    std::string describe() const override { return "memory"; }

private:
    SensorInfo sensor_;
    uint64_t count_, next_ = 0;
    std::atomic<bool> stopped_{false};
};

// Throws on the calls listed (0-based), or on every call.
class FlakyMatcher final : public StereoMatcher {
public:
    FlakyMatcher(std::vector<int> failOn, bool always = false) : failOn_(std::move(failOn)), always_(always) {}
    std::string name() const override { return "flaky"; }
    Disparity match(const MatchInput& input) override {
        const int call = calls_++;
        if (always_ || std::find(failOn_.begin(), failOn_.end(), call) != failOn_.end())
            throw std::runtime_error("matcher failed on call " + std::to_string(call));
        return {cv::Mat::zeros(input.primary.size(), CV_32FC1), cv::Mat(input.primary.size(), CV_8UC1, cv::Scalar(255)), {}};
    }
    Disparity matchRgb(const cv::Mat&, const cv::Mat&) override { return {}; }
    float maxDisparity() const override { return 16; }

private:
    std::vector<int> failOn_;
    bool always_;
    int calls_ = 0;
};

struct Result {
    std::string error;
    CollectingSink sink;
};

Result runPipeline(PairSource& source, StereoMatcher& matcher) {
    Result result;
    auto restorer = makeFusedBilinearRestorer();
    PipelineOptions options;
    options.statsInterval = std::chrono::milliseconds(20);
    Pipeline pipeline(source, matcher, *restorer, result.sink, options);
    result.error = pipeline.run();
    return result;
}

}  // namespace

TEST(Pipeline, EveryPairOfAReplayArrivesInOrderAndTheLastStatsSayEndOfStream) {
    MemorySource source(25);
    FlakyMatcher matcher({});
    const Result result = runPipeline(source, matcher);
    EXPECT_EQ(result.error, "");
    ASSERT_EQ(result.sink.frames.size(), 25u);
    for (uint64_t i = 0; i < 25; ++i) EXPECT_EQ(result.sink.frames[i], i);
    EXPECT_EQ(result.sink.size, cv::Size(32, 16));
    EXPECT_TRUE(result.sink.last.endOfStream);
    EXPECT_EQ(result.sink.last.published, 25u);
    EXPECT_EQ(result.sink.last.failed, 0u);
}

TEST(Pipeline, APairAStageThrowsOnIsCountedAndTheStreamGoesOn) {
    MemorySource source(20);
    FlakyMatcher matcher({3, 11});
    const Result result = runPipeline(source, matcher);
    EXPECT_EQ(result.error, "") << "two failed pairs are no reason to stop";
    ASSERT_EQ(result.sink.frames.size(), 18u);
    EXPECT_EQ(std::count(result.sink.frames.begin(), result.sink.frames.end(), 3u), 0);
    EXPECT_EQ(result.sink.last.failed, 2u);
    EXPECT_EQ(result.sink.last.published, 18u);
}

TEST(Pipeline, AStageThatFailsEveryPairEndsTheStreamWithTheReason) {
    MemorySource source(100);
    FlakyMatcher matcher({}, true);
    const Result result = runPipeline(source, matcher);
    EXPECT_NE(result.error.find("match stage failed: matcher failed on call 7 (8 pairs in a row)"), std::string::npos)
        << result.error;
    EXPECT_TRUE(result.sink.frames.empty());
    EXPECT_TRUE(result.sink.last.endOfStream);
}

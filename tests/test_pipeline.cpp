// The pipeline itself, fed by an in-memory source: order, draining, a stage that throws, a stage
// that is stuck (the watchdog), live replacement and snapshots.
#include <gtest/gtest.h>

#include <condition_variable>
#include <future>
#include <mutex>
#include <thread>

#include "collecting_sink.h"
#include "daemon/pipeline.h"
#include "daemon/service.h"
#include "isp/restorer.h"
#include "notify_listener.h"
#include "temp_dir.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;

namespace {

// `count` pairs of a flat 32x16 grey (with one hot sample in the primary when asked).
class MemorySource final : public PairSource {
public:
    explicit MemorySource(uint64_t count, bool hotSample = false) : count_(count), hot_(hotSample) {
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
        if (hot_) pair.primary.samples[5 * 32 + 10] = 4095;
        if (pairNoiseFrom_ && pair.sequence >= *pairNoiseFrom_) pair.noise = pairNoise_;
        return pair;
    }
    // Cameras of their own noise; from pair `from` on, the pairs carry `pairNoise` (an exposure change).
    void setNoise(NoiseParams primary, std::optional<NoiseParams> secondary, uint64_t from = 0, NoiseParams pairNoise = {}) {
        sensor_.noise = primary;
        sensor_.secondaryNoise = secondary;
        if (pairNoise.a > 0 || pairNoise.b > 0) pairNoiseFrom_ = from, pairNoise_ = pairNoise;
    }
    void stop() override { stopped_ = true; }
    bool isLive() const override { return false; }
    std::string describe() const override { return "memory"; }

private:
    SensorInfo sensor_;
    uint64_t count_, next_ = 0;
    bool hot_;
    std::optional<uint64_t> pairNoiseFrom_;
    NoiseParams pairNoise_;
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
    // The source stamps no acquisition time: latency counts from ingest, not from boot.
    EXPECT_GE(result.sink.last.latency.p99Ms, 0.0);
    EXPECT_LT(result.sink.last.latency.p99Ms, 60e3);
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

namespace {

// Blocks in restore() on pair `blockOn` until released: a stage stuck on one pair.
class StuckRestorer final : public Restorer {
public:
    explicit StuckRestorer(int blockOn) : blockOn_(blockOn), inner_(makeFusedBilinearRestorer()) {}
    std::string name() const override { return "stuck"; }
    bool usesSecondary() const override { return false; }
    cv::Mat restore(const RestoreInput& input) override {
        if (calls_++ == blockOn_) {
            std::unique_lock lock(mutex_);
            blocked_ = true;
            released_.wait(lock, [&] { return release_; });
        }
        return inner_->restore(input);
    }
    void release() {
        std::lock_guard lock(mutex_);
        release_ = true;
        released_.notify_all();
    }

private:
    int blockOn_, calls_ = 0;
    std::unique_ptr<Restorer> inner_;
    std::mutex mutex_;
    std::condition_variable released_;
    bool blocked_ = false, release_ = false;
};

}  // namespace

TEST(Pipeline, AStageStuckOnOnePairStopsTheWatchdogAndOnlyThen) {
    TempDir dir;
    NotifyListener listener((dir / "notify").string(), 100000);  // WatchdogSec=100ms
    MemorySource source(1000);
    FlakyMatcher matcher({});
    StuckRestorer restorer(30);
    CollectingSink sink;
    PipelineOptions options;
    Pipeline pipeline(source, matcher, restorer, sink, options);
    ServiceNotifier notifier;
    ASSERT_EQ(notifier.watchdogPeriod(), std::chrono::microseconds(100000));
    notifier.startWatchdog([&] { return pipeline.stalledStage(notifier.watchdogPeriod()); });
    std::thread running([&] { pipeline.run(); });

    // Healthy (working or waiting for pairs): pinged about every 50 ms.
    EXPECT_TRUE(listener.waitFor("WATCHDOG=1", std::chrono::seconds(2)));
    // Stuck for longer than the period: named, and no more pings.
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (pipeline.stalledStage(std::chrono::milliseconds(100)).empty() && std::chrono::steady_clock::now() < deadline)
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    EXPECT_EQ(pipeline.stalledStage(std::chrono::milliseconds(100)), "restore");
    listener.receiveFor(std::chrono::milliseconds(120));  // what was sent before the stall showed
    const std::vector<std::string> whileStuck = listener.receiveFor(std::chrono::milliseconds(400));
    EXPECT_EQ(std::count(whileStuck.begin(), whileStuck.end(), "WATCHDOG=1"), 0);
    // Unstuck: the pings come back.
    restorer.release();
    EXPECT_TRUE(listener.waitFor("WATCHDOG=1", std::chrono::seconds(2)));
    pipeline.stop();
    running.join();
}

TEST(Pipeline, AReplacedMatcherTakesOverBetweenTwoPairsWithoutLosingOne) {
    MemorySource source(2000);
    FlakyMatcher first({});
    auto restorer = makeFusedBilinearRestorer();
    CollectingSink sink;
    PipelineOptions options;
    Pipeline pipeline(source, first, *restorer, sink, options);
    std::thread running([&] { pipeline.run(); });
    // Replaced mid-stream: after the first frames are out (however fast this build runs).
    const auto giveUp = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (sink.count < 10 && std::chrono::steady_clock::now() < giveUp) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    class Named final : public StereoMatcher {
    public:
        std::string name() const override { return "second"; }
        Disparity match(const MatchInput& input) override { return inner_.match(input); }
        Disparity matchRgb(const cv::Mat&, const cv::Mat&) override { return {}; }
        float maxDisparity() const override { return 16; }
        FlakyMatcher inner_{{}};
    };
    pipeline.replaceMatcher(std::make_unique<Named>());
    running.join();
    ASSERT_EQ(sink.frames.size(), 2000u) << "a replay loses nothing, replaced stage or not";
    const auto firstSecond = std::find(sink.matchers.begin(), sink.matchers.end(), "second");
    ASSERT_NE(firstSecond, sink.matchers.end()) << "the replacement never ran";
    EXPECT_NE(firstSecond, sink.matchers.begin()) << "the first matcher ran first";
    EXPECT_TRUE(std::all_of(firstSecond, sink.matchers.end(), [](const std::string& m) { return m == "second"; }));
    EXPECT_TRUE(std::all_of(sink.matchers.begin(), firstSecond, [](const std::string& m) { return m == "flaky"; }));
}

TEST(Pipeline, ASnapshotGetsTheRawSamplesAndTheFrameOfOnePair) {
    MemorySource source(100000);
    FlakyMatcher matcher({});
    auto restorer = makeFusedBilinearRestorer();
    CollectingSink sink;
    Pipeline pipeline(source, matcher, *restorer, sink, PipelineOptions{});
    std::promise<std::pair<uint64_t, std::size_t>> taken;
    std::thread running([&] { pipeline.run(); });
    pipeline.requestSnapshot([&](const RawPair& raw, const ProcessedFrame& frame) {
        EXPECT_EQ(raw.sequence, frame.sequence);
        EXPECT_EQ(frame.rgb.size(), cv::Size(32, 16));
        taken.set_value({frame.sequence, raw.primary.samples.size()});
    });
    auto result = taken.get_future();
    ASSERT_EQ(result.wait_for(std::chrono::seconds(10)), std::future_status::ready);
    EXPECT_EQ(result.get().second, 32u * 16u) << "the samples were kept for the snapshot";
    pipeline.stop();
    running.join();
}

// The match stage warps the secondary ahead for a restorer that uses it (the restore stage is
// the busier one). A restorer swapped in that needs the warp while the match stage still
// thought it was not needed gets it all the same: every pair it restores has its warped view.
TEST(Pipeline, ARestorerSwappedInThatUsesBothViewsGetsTheWarpedViewForEveryPair) {
    class NeedsWarp final : public Restorer {
    public:
        std::string name() const override { return "needs-warp"; }
        bool usesSecondary() const override { return true; }
        cv::Mat restore(const RestoreInput& input) override {
            ++restored;
            if (!input.warped || input.warped->mosaic.size() != input.primary.size()) ++withoutWarp;
            return cv::Mat::zeros(input.primary.size(), CV_32FC3);
        }
        std::atomic<int> restored{0}, withoutWarp{0};
    };
    MemorySource source(2000);
    FlakyMatcher matcher({});
    auto single = makeBilinearRestorer();
    CollectingSink sink;
    Pipeline pipeline(source, matcher, *single, sink, PipelineOptions{});
    std::thread running([&] { pipeline.run(); });
    const auto giveUp = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (sink.count < 10 && std::chrono::steady_clock::now() < giveUp) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    auto replacement = std::make_unique<NeedsWarp>();
    NeedsWarp& needsWarp = *replacement;
    pipeline.replaceRestorer(std::move(replacement));
    running.join();
    ASSERT_EQ(sink.frames.size(), 2000u);
    EXPECT_GT(needsWarp.restored.load(), 0) << "the replacement never ran";
    EXPECT_EQ(needsWarp.withoutWarp.load(), 0);
}

// A restorer that brings the secondary to the primary lens's shading gets, with every warped
// view, the secondary lens's gains warped the same way; one swapped in that does not gets none;
// a table of another frame size is left out with a warning, the stream going on.
TEST(Pipeline, TheSecondaryLensGainsTravelWithTheWarpedViewForARestorerThatAsks) {
    class WantsSecondaryLens final : public Restorer {
    public:
        explicit WantsSecondaryLens(std::optional<LensShading> table) : table_(std::move(table)) {}
        std::string name() const override { return "wants-secondary-lens"; }
        bool usesSecondary() const override { return true; }
        std::optional<LensShading> secondaryLensShading() const override { return table_; }
        cv::Mat restore(const RestoreInput& input) override {
            ++restored;
            double low = 0, high = 0;
            if (input.warped && !input.warped->sourceGains.empty()) {
                cv::minMaxLoc(input.warped->sourceGains, &low, &high);
                if (low == 2.0 && high == 2.0) ++withGains;
            }
            return cv::Mat::zeros(input.primary.size(), CV_32FC3);
        }
        std::atomic<int> restored{0}, withGains{0};

    private:
        std::optional<LensShading> table_;
    };
    auto table = [](cv::Size size) {
        LensShading shading;
        shading.imageSize = size;
        for (auto& gains : shading.gains) gains = cv::Mat(2, 2, CV_32FC1, cv::Scalar(2.f));
        return shading;
    };
    for (const auto& [shading, expectGains] :
         std::vector<std::pair<std::optional<LensShading>, bool>>{{table({32, 16}), true}, {std::nullopt, false},
                                                                  {table({64, 32}), false}}) {
        MemorySource source(5);
        FlakyMatcher matcher({});
        WantsSecondaryLens restorer(shading);
        CollectingSink sink;
        Pipeline pipeline(source, matcher, restorer, sink, PipelineOptions{});
        EXPECT_EQ(pipeline.run(), "");
        ASSERT_EQ(sink.frames.size(), 5u);
        EXPECT_EQ(restorer.restored.load(), 5);
        EXPECT_EQ(restorer.withGains.load(), expectGains ? 5 : 0);
    }
}

// The secondary camera's own noise reaches the fusion with every warped view, moved along
// when a pair's noise changes, and each published frame says what it was; a restorer of the
// primary alone says nothing of it.
TEST(Pipeline, TheSecondaryCamerasNoiseTravelsWithTheWarpedViewAndIsPublished) {
    class SeesSecondaryNoise final : public Restorer {
    public:
        explicit SeesSecondaryNoise(bool fuses) : fuses_(fuses) {}
        std::string name() const override { return "sees-secondary-noise"; }
        bool usesSecondary() const override { return fuses_; }
        cv::Mat restore(const RestoreInput& input) override {
            std::lock_guard lock(mutex);
            seen.push_back(input.warped ? input.warped->sourceNoise : std::nullopt);
            return cv::Mat::zeros(input.primary.size(), CV_32FC3);
        }
        std::mutex mutex;
        std::vector<std::optional<NoiseParams>> seen;

    private:
        bool fuses_;
    };
    for (const bool fuses : {true, false}) {
        MemorySource source(4);
        source.setNoise({1e-3, 1e-5}, NoiseParams{3e-3, 2e-5}, 2, {2e-3, 4e-5});
        FlakyMatcher matcher({});
        SeesSecondaryNoise restorer(fuses);
        CollectingSink sink;
        Pipeline pipeline(source, matcher, restorer, sink, PipelineOptions{});
        EXPECT_EQ(pipeline.run(), "");
        ASSERT_EQ(restorer.seen.size(), 4u);
        ASSERT_EQ(sink.secondaryNoise.size(), 4u);
        for (std::size_t i = 0; i < 4; ++i) {
            if (!fuses) {
                EXPECT_FALSE(restorer.seen[i]);
                EXPECT_FALSE(sink.secondaryNoise[i]);
                continue;
            }
            ASSERT_TRUE(restorer.seen[i] && sink.secondaryNoise[i]) << "pair " << i;
            // Pairs 2 and 3 were taken at twice the primary's shot noise and four times its read noise.
            EXPECT_DOUBLE_EQ(restorer.seen[i]->a, i < 2 ? 3e-3 : 6e-3) << "pair " << i;
            EXPECT_DOUBLE_EQ(restorer.seen[i]->b, i < 2 ? 2e-5 : 8e-5) << "pair " << i;
            EXPECT_DOUBLE_EQ(sink.secondaryNoise[i]->a, restorer.seen[i]->a);
        }
    }
}

// With defect correction the stages after ingest never see a hot sample; without, they do.
TEST(Pipeline, DefectCorrectionAtIngestHidesAHotSampleFromEveryStage) {
    class Brightest final : public Restorer {
    public:
        std::string name() const override { return "brightest"; }
        bool usesSecondary() const override { return false; }
        cv::Mat restore(const RestoreInput& input) override {
            double high = 0;
            cv::minMaxLoc(input.primary, nullptr, &high);
            brightest = std::max(brightest.load(), high);
            return cv::Mat::zeros(input.primary.size(), CV_32FC3);
        }
        std::atomic<double> brightest{0};
    };
    for (const bool correct : {false, true}) {
        MemorySource source(3, true);
        FlakyMatcher matcher({});
        Brightest restorer;
        CollectingSink sink;
        PipelineOptions options;
        options.correctDefects = correct;
        Pipeline pipeline(source, matcher, restorer, sink, options);
        EXPECT_EQ(pipeline.run(), "");
        ASSERT_EQ(sink.frames.size(), 3u);
        if (correct) EXPECT_NEAR(restorer.brightest.load(), 2000.0 / 4095, 1e-3);
        else EXPECT_DOUBLE_EQ(restorer.brightest.load(), 1.0);
        EXPECT_EQ(sink.last.defectsCorrected, correct ? 3u : 0u) << "one a pair, counted in the stats";
    }
}

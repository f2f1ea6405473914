#include <cmath>
#include <thread>

#include <gtest/gtest.h>

#include "recording_fixture.h"
#include "replay/replay_source.h"

using namespace stereoisp;
using namespace stereoisp::fixtures;

TEST(ReplayRate, Parses) {
    double fps = 0;
    EXPECT_EQ(parseReplayRate("recorded", fps), ReplayOptions::Rate::Recorded);
    EXPECT_EQ(parseReplayRate("max", fps), ReplayOptions::Rate::Max);
    EXPECT_EQ(parseReplayRate("12.5", fps), ReplayOptions::Rate::Fixed);
    EXPECT_DOUBLE_EQ(fps, 12.5);
    EXPECT_FALSE(parseReplayRate("fast", fps));
    EXPECT_FALSE(parseReplayRate("-3", fps));
    EXPECT_FALSE(parseReplayRate("0", fps));
}

TEST(ReplaySource, ReplaysEveryRecordInOrderThenEnds) {
    TempDir dir;
    writeSmallRecording(dir / "a.sisp", 5);
    ReplaySource source(dir / "a.sisp", {ReplayOptions::Rate::Max, 0, false});
    EXPECT_FALSE(source.isLive());
    for (uint64_t i = 0; i < 5; ++i) {
        auto pair = source.next();
        ASSERT_TRUE(pair);
        EXPECT_EQ(pair->sequence, i);
        EXPECT_EQ(pair->primary.samples[0], 1000 + i);
        EXPECT_GT(pair->acquiredNs, 0);
    }
    EXPECT_FALSE(source.next());
    EXPECT_TRUE(source.error().empty());
}

TEST(ReplaySource, LoopsWithIncreasingSequenceAndTimestamps) {
    TempDir dir;
    writeSmallRecording(dir / "a.sisp", 3);
    ReplaySource source(dir / "a.sisp", {ReplayOptions::Rate::Max, 0, true});
    int64_t lastTime = -1;
    for (uint64_t i = 0; i < 10; ++i) {
        auto pair = source.next();
        ASSERT_TRUE(pair);
        EXPECT_EQ(pair->sequence, i);
        EXPECT_EQ(pair->primary.samples[0], 1000 + i % 3);
        EXPECT_GT(pair->primary.captured.monotonicNs, lastTime);
        lastTime = pair->primary.captured.monotonicNs;
    }
}

TEST(ReplaySource, StopWakesAPacedWait) {
    TempDir dir;
    RecordingWriter writer(dir / "slow.sisp", smallHeader());
    writer.append(smallRecord(0));
    v1::RawPairRecord late = smallRecord(1);
    late.mutable_primary_time()->set_monotonic_ns(3600LL * 1000000000LL);  // an hour later
    writer.append(late);
    ReplaySource source(dir / "slow.sisp", {ReplayOptions::Rate::Recorded, 0, false});
    ASSERT_TRUE(source.next());
    std::thread stopper([&] {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
        source.stop();
    });
    EXPECT_FALSE(source.next()) << "stop() must end the wait for the second pair";
    stopper.join();
}

TEST(ReplaySource, DamagedRecordingStillReplaysIntactPairsAndReportsTheDamage) {
    TempDir dir;
    writeSmallRecording(dir / "a.sisp", 3);
    const std::string bytes = readFile(dir / "a.sisp");
    writeFile(dir / "a.sisp", bytes.substr(0, bytes.size() - 10));
    ReplaySource source(dir / "a.sisp", {ReplayOptions::Rate::Max, 0, false});
    EXPECT_TRUE(source.next());
    EXPECT_TRUE(source.next());
    EXPECT_FALSE(source.next());
    EXPECT_NE(source.error().find("torn tail"), std::string::npos) << source.error();
}

TEST(ReplaySource, RecordingWithoutIntactRecordsIsRefused) {
    TempDir dir;
    writeFile(dir / "a.sisp", encodeFileHeader(smallHeader()));
    EXPECT_THROW(ReplaySource(dir / "a.sisp", {}), RecordingError);
}

// A record intact as bytes whose contents cannot be used (here a noise model that is no number)
// costs that pair: the replay goes on and error() names the record; a loop of nothing usable ends.
TEST(ReplaySource, ARecordThatCannotBeUsedIsSkippedAndNamed) {
    TempDir dir;
    v1::RawPairRecord bad = smallRecord(1);
    bad.mutable_noise()->set_a(std::nan(""));
    writeFile(dir / "a.sisp", encodeFileHeader(smallHeader()) + encodeRecord(smallRecord(0)) + encodeRecord(bad) +
                                  encodeRecord(smallRecord(2)));
    ReplaySource source(dir / "a.sisp", {ReplayOptions::Rate::Max, 0, false});
    auto first = source.next(), second = source.next();
    ASSERT_TRUE(first && second);
    EXPECT_EQ(first->primary.samples[0], 1000u);
    EXPECT_EQ(second->primary.samples[0], 1002u);
    EXPECT_EQ(second->sequence, 1u) << "the published sequence has no gap to explain";
    EXPECT_FALSE(source.next());
    EXPECT_NE(source.error().find("a.sisp: record 1: noise model a=nan"), std::string::npos) << source.error();

    writeFile(dir / "b.sisp", encodeFileHeader(smallHeader()) + encodeRecord(bad));
    ReplaySource looping(dir / "b.sisp", {ReplayOptions::Rate::Max, 0, true});
    EXPECT_FALSE(looping.next());
}

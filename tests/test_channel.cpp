#include <thread>

#include <gtest/gtest.h>

#include "daemon/channel.h"
#include "daemon/stage_timer.h"

using namespace stereoisp;

TEST(Channel, DropOldestKeepsTheNewestAndCounts) {
    Channel<int> channel(1, Overflow::DropOldest);
    EXPECT_TRUE(channel.push(1));
    EXPECT_TRUE(channel.push(2));
    EXPECT_TRUE(channel.push(3));
    EXPECT_EQ(channel.dropped(), 2u);
    EXPECT_EQ(channel.pop(), 3);
}

TEST(Channel, BlockWaitsForTheConsumerAndLosesNothing) {
    Channel<int> channel(1, Overflow::Block);
    std::vector<int> received;
    std::thread consumer([&] {
        while (auto item = channel.pop()) received.push_back(*item);
    });
    for (int i = 0; i < 100; ++i) channel.push(i);
    channel.close();
    consumer.join();
    ASSERT_EQ(received.size(), 100u);
    for (int i = 0; i < 100; ++i) EXPECT_EQ(received[i], i);
    EXPECT_EQ(channel.dropped(), 0u);
}

TEST(Channel, CloseDeliversWhatIsInsideThenEnds) {
    Channel<std::unique_ptr<int>> channel(2, Overflow::Block);
    channel.push(std::make_unique<int>(7));
    channel.close();
    EXPECT_FALSE(channel.push(std::make_unique<int>(8)));
    auto item = channel.pop();
    ASSERT_TRUE(item);
    EXPECT_EQ(**item, 7);
    EXPECT_FALSE(channel.pop());
    bool closed = false;
    EXPECT_FALSE(channel.popFor(std::chrono::milliseconds(1), closed));
    EXPECT_TRUE(closed);
}

TEST(Channel, PopForTellsATimeoutFromClosing) {
    Channel<int> channel(1, Overflow::Block);
    bool closed = true;
    EXPECT_FALSE(channel.popFor(std::chrono::milliseconds(5), closed));
    EXPECT_FALSE(closed);
}

TEST(StageTimer, SummarisesRecentDurations) {
    StageTimer timer(100);
    for (int i = 1; i <= 100; ++i) timer.record(i);
    const TimingSummary summary = timer.summary();
    EXPECT_EQ(summary.count, 100u);
    EXPECT_DOUBLE_EQ(summary.meanMs, 50.5);
    EXPECT_DOUBLE_EQ(summary.p50Ms, 51);
    EXPECT_DOUBLE_EQ(summary.p99Ms, 100);
    timer.record(1000);  // replaces the oldest sample
    EXPECT_EQ(timer.summary().count, 101u);
    EXPECT_DOUBLE_EQ(timer.summary().p99Ms, 1000);
}

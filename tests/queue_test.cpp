// The pipeline's bounded SPSC queue: both overflow policies, with a real
// producer thread and a real consumer thread.
#include "deptrack/pipeline/queue.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

namespace deptrack::pipeline {
namespace {

TEST(BoundedQueue, BlockNeverDropsAndDeliversInOrderThenEnds) {
  BoundedQueue<int> q(4, OverflowPolicy::kBlock);
  constexpr int kN = 20000;
  std::thread producer([&] {
    for (int i = 0; i < kN; ++i) EXPECT_TRUE(q.Push(i));
    q.Close();
  });
  std::vector<int> got;
  while (auto v = q.Pop()) {
    got.push_back(*v);
    if (got.size() % 1000 == 0) std::this_thread::yield();  // a consumer slower at times
  }
  producer.join();
  ASSERT_EQ(got.size(), static_cast<size_t>(kN));
  for (int i = 0; i < kN; ++i) ASSERT_EQ(got[i], i);
  const auto c = q.counters();
  EXPECT_EQ(c.pushed, kN);
  EXPECT_EQ(c.popped, kN);
  EXPECT_EQ(c.dropped, 0);
  EXPECT_LE(c.high_water, 4u);
  EXPECT_FALSE(q.Pop().has_value());  // stays ended
}

TEST(BoundedQueue, DropOldestKeepsTheNewestAndCountsEveryDrop) {
  BoundedQueue<int> q(4, OverflowPolicy::kDropOldest);
  // A stalled consumer: the producer never waits; beyond twice the capacity
  // new items are dropped. Only the end marker waits for room.
  std::atomic<bool> pushed_all{false};
  int accepted = 0;
  std::thread producer([&] {
    for (int i = 0; i < 100; ++i) accepted += q.Push(i);
    pushed_all = true;
    q.Close();
  });
  while (!pushed_all) std::this_thread::yield();
  // The consumer wakes up and skips to the `capacity` most recent it holds.
  std::vector<int> got;
  while (auto v = q.Pop()) got.push_back(*v);
  producer.join();
  EXPECT_EQ(accepted, 8);
  // The newest items, in order, and no more than the capacity (the end
  // marker, arriving while the consumer skips, may cost one more item).
  ASSERT_GE(got.size(), 3u);
  EXPECT_LE(got.size(), 4u);
  for (size_t i = 0; i < got.size(); ++i) EXPECT_EQ(got[i], 8 - static_cast<int>(got.size() - i));
  const auto c = q.counters();
  EXPECT_EQ(c.pushed, 100);
  EXPECT_EQ(c.popped, static_cast<std::int64_t>(got.size()));
  EXPECT_EQ(c.pushed, c.popped + c.dropped);
}

TEST(BoundedQueue, DropOldestWithAConsumerThatKeepsUpDropsNothing) {
  // The consumer keeps up by construction (the producer offers the next
  // item only when the consumer has taken the one before; no timing), so
  // the queue never holds more than the capacity and nothing is dropped.
  BoundedQueue<int> q(2, OverflowPolicy::kDropOldest);
  std::atomic<int> taken{0};
  std::thread consumer([&] {
    int expect = 0;
    while (auto v = q.Pop()) {
      EXPECT_EQ(*v, expect++);
      taken.fetch_add(1);
    }
  });
  for (int i = 0; i < 500; ++i) {
    EXPECT_TRUE(q.Push(i));
    while (taken.load() <= i) std::this_thread::yield();
  }
  q.Close();
  consumer.join();
  EXPECT_EQ(q.counters().dropped, 0);
  EXPECT_EQ(q.counters().popped, 500);
}

TEST(BoundedQueue, PopForTellsATimeoutFromTheEnd) {
  BoundedQueue<int> q(2, OverflowPolicy::kBlock);
  bool timed_out = false;
  EXPECT_FALSE(q.PopFor(std::chrono::milliseconds(5), timed_out).has_value());
  EXPECT_TRUE(timed_out);
  q.Push(7);
  q.Close();
  auto v = q.PopFor(std::chrono::milliseconds(5), timed_out);
  ASSERT_TRUE(v.has_value());
  EXPECT_EQ(*v, 7);
  EXPECT_FALSE(q.PopFor(std::chrono::milliseconds(5), timed_out).has_value());
  EXPECT_FALSE(timed_out);
}

TEST(BoundedQueue, ZeroCapacityIsRefused) {
  EXPECT_THROW(BoundedQueue<int>(0, OverflowPolicy::kBlock), std::invalid_argument);
}

}  // namespace
}  // namespace deptrack::pipeline

// The pipeline's bounded SPSC queue: both overflow policies, with a real
// producer thread and a real consumer thread, and deterministically in one
// thread (exactly which items survive the drop-oldest policy).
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

// Drains everything the consumer is handed now (single thread: the queue
// is SPSC, one thread may play both roles when they never wait on each
// other). Stops before the end marker would block.
std::vector<int> PopN(BoundedQueue<int>& q, int n) {
  std::vector<int> got;
  for (int i = 0; i < n; ++i) {
    auto v = q.Pop();
    if (!v) break;
    got.push_back(*v);
  }
  return got;
}

TEST(BoundedQueue, DropOldestSurvivorsAreExactlyTheNewestCapacityItems) {
  // Capacity 3: the buffer holds 2 × 3 = 6. Deterministic, one thread.
  constexpr std::size_t kCap = 3;
  BoundedQueue<int> q(kCap, OverflowPolicy::kDropOldest);
  // 0..5 fill the buffer; 6 and 7 find it full and are dropped on push.
  for (int i = 0; i < 8; ++i) EXPECT_EQ(q.Push(i), i < static_cast<int>(2 * kCap)) << i;
  EXPECT_EQ(q.size_approx(), 2 * kCap);
  EXPECT_EQ(q.counters().dropped, 2);
  EXPECT_EQ(q.counters().high_water, 2 * kCap);
  // The consumer finds 6 > 3 queued: it discards the oldest (0, 1, 2) until
  // 3 remain, and is handed 3.
  EXPECT_EQ(PopN(q, 1), std::vector<int>({3}));
  EXPECT_EQ(q.counters().dropped, 2 + 3);
  EXPECT_EQ(q.size_approx(), kCap - 1);
  // 4 and 5 are still queued; 8, 9, 10, 11 fit (6 in all), 12 does not.
  for (int i = 8; i <= 12; ++i) EXPECT_EQ(q.Push(i), i <= 11) << i;
  // 4, 5, 8 are the oldest of 6: discarded; 9 is handed out, then 10, 11
  // with no more skipping (no more than the capacity queued).
  EXPECT_EQ(PopN(q, 3), std::vector<int>({9, 10, 11}));
  EXPECT_EQ(q.size_approx(), 0u);
  // With the end marker exactly the capacity is queued: nothing is skipped
  // (the marker counts: see DropOldestNeverDropsTheEndMarker).
  for (int i = 20; i < 20 + static_cast<int>(kCap) - 1; ++i) EXPECT_TRUE(q.Push(i));
  q.Close();
  std::vector<int> rest;
  while (auto v = q.Pop()) rest.push_back(*v);
  EXPECT_EQ(rest, std::vector<int>({20, 21}));
  const QueueCounters c = q.counters();
  EXPECT_EQ(c.pushed, 8 + 5 + 2);
  EXPECT_EQ(c.popped, 1 + 3 + 2);
  EXPECT_EQ(c.dropped, 2 + 3 + 1 + 3);
  EXPECT_EQ(c.pushed, c.popped + c.dropped);
  EXPECT_FALSE(q.Pop().has_value());
}

TEST(BoundedQueue, DropOldestNeverDropsTheEndMarker) {
  // The end arrives while more than the capacity is queued: the consumer
  // skips the oldest, is handed the newest, and then learns of the end.
  BoundedQueue<int> q(2, OverflowPolicy::kDropOldest);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(q.Push(i));
  q.Close();  // 0, 1, 2, end: 4 slots, the buffer's size
  std::vector<int> got;
  while (auto v = q.Pop()) got.push_back(*v);
  EXPECT_EQ(got, std::vector<int>({2}));
  EXPECT_EQ(q.counters().dropped, 2);
  EXPECT_EQ(q.counters().popped, 1);
}

TEST(BoundedQueue, BlockKeepsEverythingInOrderWithoutAConsumerThread) {
  BoundedQueue<int> q(3, OverflowPolicy::kBlock);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(q.Push(i));
  EXPECT_EQ(q.size_approx(), 3u);  // the capacity, not twice it
  EXPECT_EQ(PopN(q, 2), std::vector<int>({0, 1}));
  EXPECT_TRUE(q.Push(3));
  q.Close();  // room for the end marker: 2, 3, end
  std::vector<int> rest;
  while (auto v = q.Pop()) rest.push_back(*v);
  EXPECT_EQ(rest, std::vector<int>({2, 3}));
  EXPECT_EQ(q.counters().dropped, 0);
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

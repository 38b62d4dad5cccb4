// The ordered merge of the cameras' streams: strict time order with real
// producer threads at unequal speeds (replay), and, live, a silent camera
// that costs one wait and not one per item, and a camera that comes back
// with items older than what was released (handed out marked late). No
// assertion depends on the machine's speed: where a wait must run out, the
// silent input is one that nothing ever feeds.
#include "deptrack/pipeline/merge.hpp"

#include <gtest/gtest.h>

#include <stdexcept>
#include <thread>
#include <vector>

namespace deptrack::pipeline {
namespace {

using std::chrono::microseconds;
using std::chrono::milliseconds;

struct Stamped {
  TimeNs t = 0;
  int seq = 0;
};
TimeNs StampOf(int, const Stamped& s) { return s.t; }

TEST(OrderedMerge, StrictMergeOfThreeProducersIsInTimeOrderAndComplete) {
  // Three cameras at 15, 25 and 30 Hz, offset in phase, produced by threads
  // that run at different speeds into small queues.
  constexpr int kFrames = 3000;
  const std::vector<TimeNs> period = {66'666'667, 40'000'000, 33'333'333};
  const std::vector<TimeNs> phase = {0, 11'000'000, 5'000'000};
  std::vector<std::unique_ptr<BoundedQueue<Stamped>>> queues;
  std::vector<BoundedQueue<Stamped>*> inputs;
  for (int i = 0; i < 3; ++i) {
    queues.push_back(std::make_unique<BoundedQueue<Stamped>>(3, OverflowPolicy::kBlock));
    inputs.push_back(queues.back().get());
  }
  std::vector<std::thread> producers;
  for (int i = 0; i < 3; ++i) {
    producers.emplace_back([&, i] {
      for (int k = 0; k < kFrames; ++k) {
        queues[i]->Push({phase[i] + k * period[i], k});
        if (k % (50 * (i + 1)) == 0) std::this_thread::yield();
      }
      queues[i]->Close();
    });
  }
  OrderedMerge<Stamped> merge(inputs, StampOf, microseconds(0));
  std::vector<int> next_seq(3, 0);
  TimeNs last = std::numeric_limits<TimeNs>::min();
  int n = 0;
  while (auto item = merge.Next()) {
    ASSERT_FALSE(item->late);
    ASSERT_GE(item->t, last);
    last = item->t;
    ASSERT_EQ(item->value.seq, next_seq[static_cast<std::size_t>(item->input)]++);
    ++n;
  }
  for (auto& p : producers) p.join();
  EXPECT_EQ(n, 3 * kFrames);
  EXPECT_FALSE(merge.Next().has_value());  // stays ended
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(merge.counters(i).released, kFrames);
    EXPECT_EQ(merge.counters(i).late, 0);
    EXPECT_EQ(merge.counters(i).stalls, 0);
  }
}

TEST(OrderedMerge, TheStampFunctionPutsTheInputsOnOneClock) {
  // Camera 1's clock runs 0.25 s behind: its stamp 0.9 s is 1.15 s.
  BoundedQueue<Stamped> a(8, OverflowPolicy::kBlock), b(8, OverflowPolicy::kBlock);
  for (const TimeNs t : {1'000'000'000LL, 1'100'000'000LL, 1'200'000'000LL}) a.Push({t, 0});
  b.Push({900'000'000, 1});
  a.Close();
  b.Close();
  OrderedMerge<Stamped> merge(
      {&a, &b}, [](int input, const Stamped& s) { return s.t + (input == 1 ? 250'000'000 : 0); },
      microseconds(0));
  std::vector<TimeNs> order;
  while (auto item = merge.Next()) order.push_back(item->t);
  EXPECT_EQ(order,
            (std::vector<TimeNs>{1'000'000'000, 1'100'000'000, 1'150'000'000, 1'200'000'000}));
}

TEST(OrderedMerge, ASilentLiveCameraCostsOneWaitNotOnePerItem) {
  // Camera 1 never delivers and never closes (a dead live camera); camera
  // 0's 200 items all come through, in order, and camera 1 is given up on
  // once.
  BoundedQueue<Stamped> a(256, OverflowPolicy::kDropOldest), silent(8, OverflowPolicy::kDropOldest);
  for (int k = 0; k < 200; ++k) a.Push({k * 40'000'000LL, k});
  a.Close();
  OrderedMerge<Stamped> merge({&a, &silent}, StampOf, milliseconds(20));
  int n = 0;
  for (int k = 0; k < 200; ++k) {
    const auto item = merge.Next();
    ASSERT_TRUE(item.has_value());
    EXPECT_EQ(item->input, 0);
    EXPECT_EQ(item->value.seq, k);
    ++n;
  }
  EXPECT_EQ(n, 200);
  EXPECT_TRUE(merge.lagging(1));
  EXPECT_EQ(merge.counters(1).stalls, 1);
  // Once the dead camera's stream is closed, the merge ends.
  silent.Close();
  EXPECT_FALSE(merge.Next().has_value());
}

TEST(OrderedMerge, ACameraThatComesBackHandsOutItsOldItemsMarkedLateThenRejoins) {
  BoundedQueue<Stamped> a(64, OverflowPolicy::kBlock), b(64, OverflowPolicy::kBlock);
  for (int k = 0; k < 10; ++k) a.Push({k * 100, k});
  OrderedMerge<Stamped> merge({&a, &b}, StampOf, milliseconds(10));
  // b is silent: a's items go out once b has been waited for.
  for (int k = 0; k < 10; ++k) {
    const auto item = merge.Next();
    ASSERT_TRUE(item.has_value());
    EXPECT_EQ(item->input, 0);
    EXPECT_FALSE(item->late);
  }
  EXPECT_TRUE(merge.lagging(1));
  // b delivers what it held back (stamps 50..450, older than a's 900) and
  // then newer items; a goes on.
  for (int k = 0; k < 5; ++k) b.Push({50 + k * 100, k});
  for (int k = 0; k < 3; ++k) b.Push({1050 + k * 100, 5 + k});
  for (int k = 10; k < 13; ++k) a.Push({k * 100, k});
  a.Close();
  b.Close();
  std::vector<std::pair<int, bool>> got;  // input, late
  std::vector<TimeNs> in_order;
  while (auto item = merge.Next()) {
    got.emplace_back(item->input, item->late);
    if (!item->late) in_order.push_back(item->t);
  }
  int late = 0;
  for (const auto& [input, is_late] : got) late += is_late && input == 1 ? 1 : 0;
  EXPECT_EQ(late, 5);
  EXPECT_EQ(merge.counters(1).late, 5);
  EXPECT_EQ(merge.counters(1).released, 3);
  EXPECT_EQ(merge.counters(0).released, 13);
  EXPECT_TRUE(std::is_sorted(in_order.begin(), in_order.end()));
  EXPECT_EQ(in_order, (std::vector<TimeNs>{1000, 1050, 1100, 1150, 1200, 1250}));
  EXPECT_FALSE(merge.lagging(1));
}

TEST(OrderedMerge, EndsWhenEveryInputHasEndedAndRefusesBadArguments) {
  BoundedQueue<Stamped> a(4, OverflowPolicy::kBlock), b(4, OverflowPolicy::kBlock);
  a.Close();
  b.Push({5, 0});
  b.Close();
  OrderedMerge<Stamped> merge({&a, &b}, StampOf, microseconds(0));
  const auto only = merge.Next();
  ASSERT_TRUE(only.has_value());
  EXPECT_EQ(only->input, 1);
  EXPECT_FALSE(merge.Next().has_value());

  EXPECT_THROW(OrderedMerge<Stamped>({}, StampOf, microseconds(0)), std::invalid_argument);
  EXPECT_THROW(OrderedMerge<Stamped>({&a, nullptr}, StampOf, microseconds(0)),
               std::invalid_argument);
  EXPECT_THROW(OrderedMerge<Stamped>({&a}, nullptr, microseconds(0)), std::invalid_argument);
  EXPECT_THROW(OrderedMerge<Stamped>({&a}, StampOf, microseconds(-1)), std::invalid_argument);
}

}  // namespace
}  // namespace deptrack::pipeline

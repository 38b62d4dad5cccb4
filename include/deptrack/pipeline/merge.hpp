#pragma once
// The ordered merge of several time-ordered streams (the cameras' 2-D
// observations) into one, by a stamp on a common clock (a camera's stamp
// plus its clock offset): what the fusion stage consumes.
//
//  - max_wait == 0 (replay): strict. An item is released only when every
//    input that has not ended has an item queued, the oldest first, so the
//    output is in time order whatever the stages' speeds.
//  - max_wait > 0 (live): a camera that has gone silent must not stall the
//    others. An input with nothing queued is waited for at most max_wait
//    from when the merge first found it empty while another input had an
//    item; then it is *lagging*: it is no longer waited for (a dead camera
//    costs one wait, not one per item), only polled, until it delivers
//    again. Its items older than the last released stamp are then handed
//    out marked `late` (out of order: for the record, not for the filter),
//    and it rejoins the strict merge.
//
// Inputs are not owned and must outlive the merge; each input's items must
// be in stamp order. Next() is called from one thread only (the queues'
// consumer side); the counters may be read from that thread.

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <stdexcept>
#include <utility>
#include <vector>

#include "deptrack/core/time.hpp"
#include "deptrack/pipeline/queue.hpp"

namespace deptrack::pipeline {

struct MergeCounters {
  std::int64_t released = 0;  // items handed out in order
  std::int64_t late = 0;      // ... handed out marked late
  std::int64_t stalls = 0;    // times the input was given up on (became lagging)
};

template <typename T>
class OrderedMerge {
 public:
  // The item's time on the common clock; `input` is its queue's index.
  using Stamp = std::function<TimeNs(int input, const T& item)>;
  struct Item {
    int input = 0;
    TimeNs t = 0;
    bool late = false;  // older than an item already released
    T value;
  };

  OrderedMerge(std::vector<BoundedQueue<T>*> inputs, Stamp stamp,
               std::chrono::microseconds max_wait)
      : inputs_(std::move(inputs)), stamp_(std::move(stamp)), max_wait_(max_wait) {
    if (inputs_.empty()) throw std::invalid_argument("ordered merge: no input");
    for (const auto* q : inputs_)
      if (q == nullptr) throw std::invalid_argument("ordered merge: null input");
    if (!stamp_) throw std::invalid_argument("ordered merge: no stamp function");
    if (max_wait_.count() < 0) throw std::invalid_argument("ordered merge: max_wait < 0");
    in_.resize(inputs_.size());
  }

  // The next item; nullopt once every input has ended and been drained.
  std::optional<Item> Next() {
    for (;;) {
      if (auto late = TakeLate()) return late;
      // Strict: wait for each input; live: look at what is there.
      for (std::size_t i = 0; i < in_.size(); ++i) {
        if (in_[i].ended || in_[i].head) continue;
        if (max_wait_.count() == 0)
          Accept(i, inputs_[i]->Pop(), false);
        else
          Fill(i, std::chrono::microseconds(0));
      }
      if (auto late = TakeLate()) return late;
      const std::optional<std::size_t> oldest = Oldest();
      if (!oldest) {
        if (AllEnded()) return std::nullopt;
        WaitForAny();  // nothing to release: any input's next item will do
        continue;
      }
      // Inputs that still owe an item before the oldest can go out.
      bool owed = false;
      for (std::size_t i = 0; i < in_.size(); ++i) {
        Input& x = in_[i];
        if (x.ended || x.head || x.lagging) continue;
        const auto now = std::chrono::steady_clock::now();
        if (!x.empty_since) x.empty_since = now;
        const auto deadline = *x.empty_since + max_wait_;
        if (now < deadline) {
          Fill(i, std::chrono::duration_cast<std::chrono::microseconds>(deadline - now));
        }
        if (!x.head && !x.ended) {
          x.lagging = true;
          ++x.counters.stalls;
        }
        owed = true;
      }
      if (owed) continue;  // look again with what arrived
      Input& x = in_[*oldest];
      Item out{static_cast<int>(*oldest), x.head_t, false, std::move(*x.head)};
      x.head.reset();
      released_ = out.t;
      ++x.counters.released;
      return out;
    }
  }

  const MergeCounters& counters(int input) const {
    return in_.at(static_cast<std::size_t>(input)).counters;
  }
  bool lagging(int input) const { return in_.at(static_cast<std::size_t>(input)).lagging; }

 private:
  struct Input {
    std::optional<T> head;
    TimeNs head_t = 0;
    bool ended = false;
    bool lagging = false;
    std::optional<std::chrono::steady_clock::time_point> empty_since;
    MergeCounters counters;
  };
  // The input's next item within `timeout` (0: only what is queued).
  void Fill(std::size_t i, std::chrono::microseconds timeout) {
    bool timed_out = false;
    auto item = inputs_[i]->PopFor(timeout, timed_out);
    Accept(i, std::move(item), timed_out);
  }
  void Accept(std::size_t i, std::optional<T> item, bool timed_out) {
    Input& x = in_[i];
    if (!item) {
      if (!timed_out) x.ended = true;
      return;
    }
    x.head_t = stamp_(static_cast<int>(i), *item);
    x.head = std::move(item);
    x.empty_since.reset();
    x.lagging = false;  // it delivers again
  }
  // A head older than what was released goes out at once, marked late.
  std::optional<Item> TakeLate() {
    for (std::size_t i = 0; i < in_.size(); ++i) {
      Input& x = in_[i];
      if (x.head && x.head_t < released_) {
        Item out{static_cast<int>(i), x.head_t, true, std::move(*x.head)};
        x.head.reset();
        ++x.counters.late;
        return out;
      }
    }
    return std::nullopt;
  }
  std::optional<std::size_t> Oldest() const {
    std::optional<std::size_t> best;
    for (std::size_t i = 0; i < in_.size(); ++i)
      if (in_[i].head && (!best || in_[i].head_t < in_[*best].head_t)) best = i;
    return best;
  }
  bool AllEnded() const {
    return std::all_of(in_.begin(), in_.end(), [](const Input& x) { return x.ended; });
  }
  // Every input is empty (some not ended): wait on each in turn a short
  // while, so that whichever delivers first is seen soon.
  void WaitForAny() {
    const auto slice =
        std::chrono::microseconds(std::clamp<std::int64_t>(max_wait_.count() / 4, 1000, 20000));
    for (std::size_t i = 0; i < in_.size(); ++i) {
      if (!in_[i].ended && !in_[i].head) {
        Fill(i, slice);
        if (in_[i].head) return;
      }
    }
  }

  std::vector<BoundedQueue<T>*> inputs_;
  Stamp stamp_;
  std::chrono::microseconds max_wait_;
  std::vector<Input> in_;
  TimeNs released_ = std::numeric_limits<TimeNs>::min();  // nothing is older
};

}  // namespace deptrack::pipeline

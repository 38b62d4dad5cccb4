#pragma once
// The bounded single-producer/single-consumer queue between two pipeline
// stages, on moodycamel's lock-free BlockingReaderWriterCircularBuffer, with
// an explicit overflow policy and counters of what went through and what was
// dropped.
//
//  - kBlock (replay): a full queue makes the producer wait, so nothing is
//    ever dropped and the pipeline runs at the pace of its slowest stage.
//  - kDropOldest (live): the producer never waits for a slow consumer. The
//    buffer holds twice the capacity; whenever the consumer finds more than
//    `capacity` items queued it discards the oldest until `capacity` remain,
//    so a consumer that falls behind skips to recent frames. If the consumer
//    has stalled completely and the buffer is full, the new item is dropped
//    (counted the same way): a camera must never wait.
//
// End of stream is an item of its own (Close()), queued after everything
// else and never dropped, so the consumer drains the queue and then learns
// that its input has ended.
//
// Thread safety: exactly one thread calls Push/Close and exactly one other
// thread calls Pop; the counters may be read from any thread.

#include <readerwriterqueue/readerwritercircularbuffer.h>

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string_view>

namespace deptrack::pipeline {

enum class OverflowPolicy { kBlock, kDropOldest };

inline std::string_view ToString(OverflowPolicy p) {
  return p == OverflowPolicy::kBlock ? "block" : "drop-oldest";
}

struct QueueCounters {
  std::int64_t pushed = 0;   // items offered by the producer (end marker excluded)
  std::int64_t popped = 0;   // items handed to the consumer
  std::int64_t dropped = 0;  // items discarded by the overflow policy
  std::size_t high_water = 0;
};

template <typename T>
class BoundedQueue {
 public:
  BoundedQueue(std::size_t capacity, OverflowPolicy policy)
      : capacity_(CheckCapacity(capacity)),
        policy_(policy),
        buffer_(policy == OverflowPolicy::kBlock ? capacity : 2 * capacity) {}

  BoundedQueue(const BoundedQueue&) = delete;
  BoundedQueue& operator=(const BoundedQueue&) = delete;

  // Producer. Returns false when the item was dropped (kDropOldest only).
  bool Push(T item) {
    pushed_.fetch_add(1, std::memory_order_relaxed);
    if (policy_ == OverflowPolicy::kBlock) {
      buffer_.wait_enqueue(std::optional<T>(std::move(item)));
    } else if (!buffer_.try_enqueue(std::optional<T>(std::move(item)))) {
      dropped_.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    NoteSize();
    return true;
  }

  // Producer: no more items. Waits for room, because the end must arrive.
  void Close() { buffer_.wait_enqueue(std::optional<T>()); }

  // Consumer: the next item, or nullopt once the producer has closed the
  // queue and everything before the end has been handed out (or dropped).
  std::optional<T> Pop() {
    if (ended_) return std::nullopt;
    std::optional<T> item;
    if (SkipOverflow(item)) return End();
    buffer_.wait_dequeue(item);
    if (!item) return End();
    popped_.fetch_add(1, std::memory_order_relaxed);
    return item;
  }

  // Consumer: like Pop() but gives up after `timeout`; `timed_out` tells a
  // timeout from the end of the stream.
  std::optional<T> PopFor(std::chrono::microseconds timeout, bool& timed_out) {
    timed_out = false;
    if (ended_) return std::nullopt;
    std::optional<T> item;
    if (SkipOverflow(item)) return End();
    if (!buffer_.wait_dequeue_timed(item, timeout)) {
      timed_out = true;
      return std::nullopt;
    }
    if (!item) return End();
    popped_.fetch_add(1, std::memory_order_relaxed);
    return item;
  }

  QueueCounters counters() const {
    return {pushed_.load(), popped_.load(), dropped_.load(), high_water_.load()};
  }
  std::size_t capacity() const { return capacity_; }
  OverflowPolicy policy() const { return policy_; }
  std::size_t size_approx() const { return buffer_.size_approx(); }

 private:
  static std::size_t CheckCapacity(std::size_t c) {
    if (c == 0) throw std::invalid_argument("queue capacity must be at least 1");
    return c;
  }
  // drop-oldest: skips what is beyond the capacity, counting each drop;
  // true when the end of the stream was among them.
  bool SkipOverflow(std::optional<T>& item) {
    if (policy_ != OverflowPolicy::kDropOldest) return false;
    while (buffer_.size_approx() > capacity_ && buffer_.try_dequeue(item)) {
      if (!item) return true;
      dropped_.fetch_add(1, std::memory_order_relaxed);
    }
    return false;
  }
  std::optional<T> End() {
    ended_ = true;
    return std::nullopt;
  }
  void NoteSize() {
    const std::size_t n = buffer_.size_approx();
    std::size_t seen = high_water_.load(std::memory_order_relaxed);
    while (n > seen && !high_water_.compare_exchange_weak(seen, n, std::memory_order_relaxed)) {
    }
  }

  const std::size_t capacity_;
  const OverflowPolicy policy_;
  moodycamel::BlockingReaderWriterCircularBuffer<std::optional<T>> buffer_;
  std::atomic<std::int64_t> pushed_{0}, popped_{0}, dropped_{0};
  std::atomic<std::size_t> high_water_{0};
  bool ended_ = false;  // consumer-side only
};

}  // namespace deptrack::pipeline

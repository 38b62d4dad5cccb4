#pragma once
// For the live sources' tests: time since a moment, a poll with a deadline,
// and a LiveSource read on a thread of its own (for the cases where Next()
// must block).
#include <atomic>
#include <chrono>
#include <thread>

#include "deptrack/video/live_source.hpp"

namespace deptrack::testing {

inline double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Polls until pred() or timeout_s; the time it took, or -1.
template <typename P>
double WaitFor(P pred, double timeout_s) {
  const auto t0 = std::chrono::steady_clock::now();
  while (Since(t0) < timeout_s) {
    if (pred()) return Since(t0);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return -1;
}

// Reads every frame of `source` on its own thread, counting them; the
// destructor (or Stop) interrupts the source and joins.
struct SourceReader {
  video::LiveSource& source;
  std::atomic<int> frames{0};
  std::atomic<bool> ended{false};
  std::thread thread;
  explicit SourceReader(video::LiveSource& s) : source(s) {
    thread = std::thread([this] {
      while (source.Next()) ++frames;
      ended = true;
    });
  }
  ~SourceReader() { Stop(); }
  SourceReader(const SourceReader&) = delete;
  SourceReader& operator=(const SourceReader&) = delete;
  void Stop() {
    source.Interrupt();
    if (thread.joinable()) thread.join();
  }
};

}  // namespace deptrack::testing

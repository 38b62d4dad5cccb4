#pragma once
// Stamps for a live camera whose stream has no clock of its own (HTTP
// MJPEG, RTSP without sender reports): the system clock when each picture
// was decoded, smoothed against the picture count, so that pictures a
// late reader collects in a burst are not stamped in a bunch and the
// network's jitter does not reach the track.
//
// The pictures are captured on a grid, c_k = b + k·T (slot k, period T),
// and each arrives after its capture by a latency that is never negative:
// a_i = c_k(i) + L + d_i, d_i >= 0. Over the last window_s of arrivals the
// clock fits the line under every arrival that is nearest them on
// average, the lower-envelope fit of Moon, Skelly and Towsley's one-way
// delay skew estimation (an edge of the arrivals' lower convex hull,
// the one spanning their mean slot), and stamps each picture on that line
// at its slot: b + L + k·T, never later than its arrival. The constant L is
// not observable here; it is the camera's configured latency.
//
// Slots count on by one per picture; a camera that skipped pictures shows
// as every arrival of the last skip_window_s lying at least half a period
// above the line, and its slots then move on by the whole periods skipped
// (the pictures of that window before it are stamped up to that much
// early). A reconnect (Reset) starts the slots afresh.

#include <cstdint>
#include <deque>

#include "deptrack/core/time.hpp"

namespace deptrack::video {

struct ArrivalClockOptions {
  double window_s = 4.0;       // arrivals the line is fitted to, seconds
  double skip_window_s = 0.5;  // arrivals that all lie late before a skip is taken, seconds
  int min_fit = 8;             // before this many arrivals the stamp is the arrival
  double min_span_s = 1.0;     // ... and before they span this long, seconds
};

class ArrivalClock {
 public:
  explicit ArrivalClock(ArrivalClockOptions o = {}) : o_(o) {}
  // The stamp of the picture that arrived at `arrival` (UTC ns): strictly
  // after the previous stamp and, but for that, never after `arrival`.
  TimeNs Stamp(TimeNs arrival);
  // A new connection: what came before says nothing of its grid.
  void Reset();
  // The period in use, s (0 before the first fit).
  double period_s() const { return period_ns_ / 1e9; }
  // Pictures found skipped by the camera, since construction.
  std::int64_t skipped() const { return skipped_; }

 private:
  struct Point {
    double k;  // slot
    double a;  // arrival, ns after origin_
  };
  bool Fit();  // base_ns_, period_ns_ from points_; false: too few
  ArrivalClockOptions o_;
  std::deque<Point> points_;
  TimeNs origin_ = 0;  // the first arrival since Reset: points are relative to it
  double slot_ = -1;
  double base_ns_ = 0, period_ns_ = 0;
  bool fitted_ = false;
  TimeNs last_ = 0;
  bool started_ = false;
  // A run of late arrivals (a skip, once it lasts skip_window_s).
  bool late_ = false;
  double late_since_a_ = 0, late_since_k_ = 0, late_min_ = 0;
  std::int64_t skipped_ = 0;
};

}  // namespace deptrack::video

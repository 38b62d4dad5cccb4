#include "deptrack/video/arrival_clock.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace deptrack::video {
namespace {

// More points than this are never kept, whatever the frame rate.
constexpr std::size_t kMaxPoints = 2000;
// More pictures than this missed at once is no skip but a jump of the
// stream (the clock starts on a new grid).
constexpr double kMaxSkip = 50;

}  // namespace

void ArrivalClock::Reset() {
  points_.clear();
  started_ = false;
  slot_ = -1;
  late_ = false;
}

bool ArrivalClock::Fit() {
  if (points_.size() < 2) return false;
  // The lower convex hull, slots increasing (Andrew's monotone chain).
  std::vector<Point> hull;
  hull.reserve(points_.size());
  double mean_k = 0;
  for (const Point& p : points_) {
    mean_k += p.k;
    while (hull.size() >= 2) {
      const Point& o = hull[hull.size() - 2];
      const Point& q = hull.back();
      // q is above the segment o–p (or on it): not on the lower hull.
      if ((q.k - o.k) * (p.a - o.a) - (q.a - o.a) * (p.k - o.k) <= 0)
        hull.pop_back();
      else
        break;
    }
    hull.push_back(p);
  }
  mean_k /= static_cast<double>(points_.size());
  // The edge spanning the mean slot minimises the mean distance above the
  // line among the lines under every point.
  std::size_t j = 0;
  while (j + 2 < hull.size() && hull[j + 1].k <= mean_k) ++j;
  const Point& p = hull[j];
  const Point& q = hull[j + 1];
  const double period = (q.a - p.a) / (q.k - p.k);
  if (!(period > 0) || !std::isfinite(period)) return false;
  // A window that opens with a burst (the pictures a server had waiting
  // when it was connected) has its mean slot inside the burst for a while:
  // a line much flatter than the window's mean rate is the burst's, not
  // the camera's.
  const double span_a = points_.back().a - points_.front().a;
  const double span_k = points_.back().k - points_.front().k;
  if (span_a < o_.min_span_s * 1e9 || period < 0.5 * span_a / span_k) return false;
  period_ns_ = period;
  base_ns_ = p.a - period * p.k;
  return true;
}

TimeNs ArrivalClock::Stamp(TimeNs arrival) {
  if (!started_) {
    started_ = true;
    origin_ = arrival;
    slot_ = -1;
  }
  slot_ += 1;
  const double a = static_cast<double>(arrival - origin_);
  // A camera that skipped pictures: every arrival of the last
  // skip_window_s at least half a period late on the line's grid.
  if (fitted_ && points_.size() >= static_cast<std::size_t>(o_.min_fit)) {
    const double r = a - (base_ns_ + period_ns_ * slot_);
    if (r >= 0.5 * period_ns_) {
      if (!late_) {
        late_ = true;
        late_since_a_ = a;
        late_since_k_ = slot_;
        late_min_ = r;
      }
      late_min_ = std::min(late_min_, r);
      if (a - late_since_a_ >= o_.skip_window_s * 1e9) {
        const double m = std::max(1.0, std::floor(late_min_ / period_ns_ + 0.5));
        if (m > kMaxSkip) {  // not a skip: the stream jumped; a new grid from here
          Reset();
          return Stamp(arrival);
        }
        for (Point& p : points_)
          if (p.k >= late_since_k_) p.k += m;
        slot_ += m;
        skipped_ += static_cast<std::int64_t>(m);
        late_ = false;
      }
    } else {
      late_ = false;
    }
  }
  points_.push_back({slot_, a});
  while (points_.size() > kMaxPoints ||
         (points_.size() > 2 && a - points_.front().a > o_.window_s * 1e9))
    points_.pop_front();
  fitted_ = points_.size() >= static_cast<std::size_t>(o_.min_fit) && Fit();
  TimeNs stamp = arrival;
  if (fitted_)
    stamp = std::min(arrival,
                     origin_ + static_cast<TimeNs>(std::llround(base_ns_ + period_ns_ * slot_)));
  stamp = std::max(stamp, last_ + 1);
  last_ = stamp;
  return stamp;
}

}  // namespace deptrack::video

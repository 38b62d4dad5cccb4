// Several trackers per camera (tracker.hpp, MultiTracker).
#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>

#include "deptrack/track/tracker.hpp"

namespace deptrack::track {
namespace {

io::PixelBox Grown(const io::PixelBox& b, int by) {
  return {b.x - by, b.y - by, b.width + 2 * by, b.height + 2 * by};
}

Eigen::Vector2d Centre(const io::PixelBox& b) {
  return {b.x + 0.5 * b.width, b.y + 0.5 * b.height};
}

}  // namespace

struct MultiTracker::Impl {
  struct Slot {
    Tracker tracker;
    int id = -1;               // the running track's id; -1 when idle
    std::int64_t started = 0;  // tracker.stats().tracks_started when id was given
    int duplicate_run = 0;     // consecutive frames on another track's object
  };
  TrackerOptions opts;
  std::vector<Slot> slots;
  int next_id = 0;
  std::deque<io::Observation2d> held;  // sorted by t
  TimeNs last_utc = 0;
  bool have_last = false;
  // Every observation released from now on is stamped at or after this.
  TimeNs watermark = std::numeric_limits<TimeNs>::min();
  double period_s = 0;

  void Hold(io::Observation2d o) {
    auto at = std::upper_bound(held.begin(), held.end(), o.t,
                               [](TimeNs t, const io::Observation2d& h) { return t < h.t; });
    held.insert(at, std::move(o));
  }

  // Boxes of every running track but slot `self`'s, grown by the window
  // margin: what the others already follow.
  std::vector<io::PixelBox> OthersBoxes(std::size_t self) const {
    std::vector<io::PixelBox> boxes;
    const int margin = static_cast<int>(std::ceil(opts.window_margin_px));
    for (std::size_t i = 0; i < slots.size(); ++i) {
      if (i == self) continue;
      if (const auto b = slots[i].tracker.track_box()) boxes.push_back(Grown(*b, margin));
    }
    return boxes;
  }

  // Two tracks on one object: each centre inside the other's box, moving
  // at one velocity (within a fifth of its speed, or 0.3 px per frame).
  bool SameObject(const Slot& a, const Slot& b) const {
    const auto ba = a.tracker.track_box(), bb = b.tracker.track_box();
    const auto va = a.tracker.track_velocity_px_s(), vb = b.tracker.track_velocity_px_s();
    if (!ba || !bb || !va || !vb) return false;
    if (!bb->Contains(Centre(*ba)) || !ba->Contains(Centre(*bb))) return false;
    const double tolerance = std::max(0.3 / period_s, 0.2 * std::max(va->norm(), vb->norm()));
    return (*va - *vb).norm() <= tolerance;
  }

  // The younger of two tracks on one object for kDuplicateFrames frames
  // ends.
  void MergeDuplicates() {
    if (period_s <= 0) return;
    for (std::size_t j = 0; j < slots.size(); ++j) {
      bool duplicate = false;
      for (std::size_t i = 0; slots[j].id >= 0 && i < slots.size() && !duplicate; ++i) {
        if (i == j || slots[i].id < 0 || slots[i].id > slots[j].id) continue;
        duplicate = SameObject(slots[i], slots[j]);
      }
      slots[j].duplicate_run = duplicate ? slots[j].duplicate_run + 1 : 0;
      if (slots[j].duplicate_run >= kDuplicateFrames) {
        slots[j].tracker.DropTrack();
        slots[j].duplicate_run = 0;
      }
    }
  }

  std::vector<io::Observation2d> Process(const video::Frame& frame) {
    if (have_last && frame.utc > last_utc) {
      const double p = ToSeconds(frame.utc - last_utc);
      period_s = period_s <= 0 ? p : std::min(period_s, p);
    }
    bool acquirer_chosen = false;
    int max_gap = 1;
    for (std::size_t i = 0; i < slots.size(); ++i) {
      Slot& s = slots[i];
      const bool idle = !s.tracker.tracking();
      s.tracker.SetAcquiring(idle && !acquirer_chosen);
      if (idle) acquirer_chosen = true;
      s.tracker.SetExclusions(OthersBoxes(i));
      auto obs = s.tracker.Process(frame);
      const std::int64_t started = s.tracker.stats().tracks_started;
      if (started != s.started) {  // a new track (perhaps right after one ended)
        s.started = started;
        s.id = next_id++;
        s.duplicate_run = 0;
      }
      if (obs) {
        obs->track = s.id;
        Hold(std::move(*obs));
      }
      if (!s.tracker.tracking()) s.id = -1;
      max_gap = std::max(max_gap, s.tracker.frame_gap() + 1);
    }
    MergeDuplicates();
    have_last = true;
    last_utc = frame.utc;

    // The next frame's earliest stamp: the midpoint of a pair max_gap
    // frames apart ending at the next frame. Half a period of margin
    // absorbs stamp jitter.
    max_gap = std::min(max_gap, opts.frame_gap_max);
    const TimeNs next_earliest =
        period_s <= 0
            ? std::numeric_limits<TimeNs>::min()
            : frame.utc + FromSeconds(period_s * (0.5 - 0.5 * static_cast<double>(max_gap)));
    const TimeNs bound = slots.size() == 1 ? std::numeric_limits<TimeNs>::max() : next_earliest;
    std::vector<io::Observation2d> out;
    while (!held.empty() && held.front().t < bound) {
      out.push_back(std::move(held.front()));
      held.pop_front();
    }
    // What is still held, and the next frame's detections, come at or after
    // both.
    TimeNs w = next_earliest;
    if (!held.empty()) w = std::min(w, held.front().t);
    watermark = std::max(watermark, w);
    return out;
  }
};

MultiTracker::MultiTracker(camera::ImageSize image, const TrackerOptions& opts)
    : impl_(std::make_unique<Impl>()) {
  impl_->opts = opts;
  for (int i = 0; i < std::max(1, opts.max_tracks); ++i) {
    impl_->slots.push_back(Impl::Slot{Tracker(image, opts)});
  }
}
MultiTracker::~MultiTracker() = default;
MultiTracker::MultiTracker(MultiTracker&&) noexcept = default;
MultiTracker& MultiTracker::operator=(MultiTracker&&) noexcept = default;

std::vector<io::Observation2d> MultiTracker::Process(const video::Frame& frame) {
  return impl_->Process(frame);
}

std::vector<io::Observation2d> MultiTracker::Flush() {
  std::vector<io::Observation2d> out(impl_->held.begin(), impl_->held.end());
  impl_->held.clear();
  return out;
}

TrackerStats MultiTracker::stats() const {
  TrackerStats sum;
  for (const auto& s : impl_->slots) {
    const TrackerStats& t = s.tracker.stats();
    sum.detections += t.detections;
    sum.coasted += t.coasted;
    sum.tracks_started += t.tracks_started;
    sum.tracks_dropped += t.tracks_dropped;
    sum.rejected_candidates += t.rejected_candidates;
    sum.silhouette_detections += t.silhouette_detections;
    sum.background_candidates += t.background_candidates;
  }
  const TrackerStats& first = impl_->slots.front().tracker.stats();
  sum.frames = first.frames;
  sum.illumination_skips = first.illumination_skips;
  return sum;
}

TimeNs MultiTracker::watermark() const { return impl_->watermark; }

int MultiTracker::tracking() const {
  return static_cast<int>(std::count_if(impl_->slots.begin(), impl_->slots.end(),
                                        [](const Impl::Slot& s) { return s.tracker.tracking(); }));
}

}  // namespace deptrack::track

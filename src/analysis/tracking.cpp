#include "deptrack/analysis/tracking.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <optional>

#include "deptrack/core/error.hpp"

namespace deptrack::analysis {
namespace {

// The truth at time t by linear interpolation between the bracketing
// frames; nullopt outside the truth or when either frame is not visible.
std::optional<TruthFrame> TruthAt(const CameraTruth& truth, TimeNs t) {
  const auto& f = truth.frames;
  const auto it = std::lower_bound(f.begin(), f.end(), t,
                                   [](const TruthFrame& a, TimeNs x) { return a.t < x; });
  if (it == f.end()) return std::nullopt;
  if (it->t == t) return it->visible ? std::optional(*it) : std::nullopt;
  if (it == f.begin()) return std::nullopt;
  const auto& b = *it;
  const auto& a = *(it - 1);
  if (!a.visible || !b.visible) return std::nullopt;
  const double w = static_cast<double>(t - a.t) / static_cast<double>(b.t - a.t);
  TruthFrame out = a;
  out.t = t;
  out.px = (1 - w) * a.px + w * b.px;
  out.area_px = (1 - w) * a.area_px + w * b.area_px;
  out.whole = a.whole && b.whole;
  return out;
}

}  // namespace

std::string TrackingOptions::Validate() const {
  if (!(min_area_px >= 0)) return "min_area_px must be >= 0";
  if (!(match_px > 0)) return "match_px must be > 0";
  if (max_gap_frames < 1) return "max_gap_frames must be >= 1";
  return {};
}

TrackingEvaluation EvaluateTracking(const std::vector<io::Track2d>& tracks,
                                    const std::vector<CameraTruth>& truth,
                                    const TrackingOptions& options) {
  if (const auto why = options.Validate(); !why.empty())
    throw ConfigError("tracking evaluation: " + why);
  auto truth_of = [&](const std::string& name) -> const CameraTruth& {
    for (const auto& t : truth)
      if (t.camera == name) return t;
    throw InputError(fmt::format("no per-frame truth for camera '{}'", name));
  };
  TrackingEvaluation e;
  e.continuity = tracks.empty() ? 0.0 : 1.0;
  for (const auto& track : tracks) {
    const CameraTruth& mine = truth_of(track.camera);
    CameraTracking c;
    c.camera = track.camera;

    // Detections, judged against the truth at their own stamps.
    std::vector<const io::Observation2d*> det;
    for (const auto& o : track.obs)
      if (o.state == io::DetectionState::kDetected) det.push_back(&o);
    std::vector<bool> correct(det.size(), false);
    for (size_t i = 0; i < det.size(); ++i) {
      const auto at = TruthAt(mine, det[i]->t);
      correct[i] = at && (det[i]->px - at->px).norm() <= options.match_px;
      ++c.detections;
      (correct[i] ? c.correct_detections : c.false_detections)++;
    }

    // Tracks: per hypothesis (Observation2d::track), runs of detections
    // without long gaps; false when most of their detections are.
    std::vector<size_t> by_track(det.size());
    for (size_t i = 0; i < det.size(); ++i) by_track[i] = i;
    std::stable_sort(by_track.begin(), by_track.end(),
                     [&](size_t a, size_t b) { return det[a]->track < det[b]->track; });
    for (size_t i = 0; i < by_track.size();) {
      size_t j = i + 1;
      auto same_run = [&](size_t k) {
        const auto* a = det[by_track[k - 1]];
        const auto* b = det[by_track[k]];
        return a->track == b->track && b->frame - a->frame <= options.max_gap_frames;
      };
      while (j < by_track.size() && same_run(j)) ++j;
      std::ptrdiff_t n_false = 0, n_fused = 0;
      for (size_t k = i; k < j; ++k) {
        n_false += correct[by_track[k]] ? 0 : 1;
        n_fused += det[by_track[k]]->fused == 1 ? 1 : 0;
      }
      ++c.tracks;
      if (2 * n_false > static_cast<std::ptrdiff_t>(j - i)) {
        ++c.false_tracks;
        if (n_fused > 0) ++c.false_fused_tracks;
      }
      i = j;
    }

    // Continuity over the frames in which the aircraft was trackable in
    // every camera (the others' truth interpolated to this frame's time).
    std::vector<std::int64_t> tracked;
    for (size_t i = 0; i < det.size(); ++i)
      if (correct[i]) tracked.push_back(det[i]->frame);
    std::sort(tracked.begin(), tracked.end());
    for (const auto& f : mine.frames) {
      if (!f.visible || f.area_px < options.min_area_px) continue;
      bool everywhere = true, whole = f.whole;
      for (const auto& other : truth) {
        if (other.camera == mine.camera) continue;
        const auto at = TruthAt(other, f.t);
        everywhere = everywhere && at && at->area_px >= options.min_area_px;
        whole = whole && at && at->whole;
      }
      if (!everywhere) continue;
      if (!whole) {
        ++c.partial_frames;
        continue;
      }
      ++c.trackable_frames;
      const bool hit = std::binary_search(tracked.begin(), tracked.end(), f.frame);
      if (hit) ++c.tracked_frames;
      if (f.range_m >= 0) {
        // Departures recede: "first" is the nearest range, "last" the farthest.
        auto widen = [&](double& lo, double& hi) {
          lo = lo < 0 ? f.range_m : std::min(lo, f.range_m);
          hi = std::max(hi, f.range_m);
        };
        widen(c.first_trackable_m, c.last_trackable_m);
        if (hit) widen(c.first_tracked_m, c.last_tracked_m);
        for (int b = 0; b < kRangeBands; ++b) {
          if (f.range_m >= kRangeBandEdgesM[b] && f.range_m < kRangeBandEdgesM[b + 1]) {
            ++c.band_trackable[b];
            if (hit) ++c.band_tracked[b];
          }
        }
      }
    }
    e.false_tracks += c.false_tracks;
    e.false_fused_tracks += c.false_fused_tracks;
    e.continuity = std::min(e.continuity, c.continuity());
    e.cameras.push_back(c);
  }
  return e;
}

std::string FormatTracking(const TrackingEvaluation& e) {
  std::string s =
      "| camera | trackable frames | tracked | continuity | partly out of view | detections | "
      "false detections | tracks | false tracks | of them fused |\n"
      "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& c : e.cameras)
    s += fmt::format("| {} | {} | {} | {:.2f} % | {} | {} | {} | {} | {} | {} |\n", c.camera,
                     c.trackable_frames, c.tracked_frames, 100 * c.continuity(), c.partial_frames,
                     c.detections, c.false_detections, c.tracks, c.false_tracks,
                     c.false_fused_tracks);
  s += fmt::format(
      "continuity (worst camera) {:.2f} %, false tracks {} ({} of them taken by the fusion)\n",
      100 * e.continuity, e.false_tracks, e.false_fused_tracks);
  bool ranges = false;
  for (const auto& c : e.cameras) ranges = ranges || c.first_trackable_m >= 0;
  if (!ranges) return s;
  s += "\ncontinuity by range from the camera (trackable frames in brackets):\n\n| camera |";
  for (int b = 0; b < kRangeBands; ++b)
    s += fmt::format(" {:g}–{:g} km |", kRangeBandEdgesM[b] / 1000, kRangeBandEdgesM[b + 1] / 1000);
  s += " trackable from–to km | tracked from–to km |\n|---|";
  for (int b = 0; b < kRangeBands; ++b) s += "---:|";
  s += "---:|---:|\n";
  auto km = [](double m) { return m < 0 ? std::string("–") : fmt::format("{:.2f}", m / 1000); };
  for (const auto& c : e.cameras) {
    s += fmt::format("| {} |", c.camera);
    for (int b = 0; b < kRangeBands; ++b) {
      s += c.band_trackable[b]
               ? fmt::format(" {:.1f} % ({}) |", 100 * c.band_continuity(b), c.band_trackable[b])
               : std::string(" – |");
    }
    s += fmt::format(" {}–{} | {}–{} |\n", km(c.first_trackable_m), km(c.last_trackable_m),
                     km(c.first_tracked_m), km(c.last_tracked_m));
  }
  return s;
}

}  // namespace deptrack::analysis

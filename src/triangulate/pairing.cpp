#include "deptrack/triangulate/pairing.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "deptrack/core/error.hpp"

namespace deptrack::triangulate {
namespace {

struct Detection {
  TimeNs t;
  Eigen::Vector2d px;
  double sigma_px;  // 0 = unknown
};

// The usable detections of a track, sorted by stamp, first of each stamp.
std::vector<Detection> UsableDetections(const io::Track2d& track, const PairingOptions& opts,
                                        int& ignored) {
  std::vector<Detection> d;
  d.reserve(track.obs.size());
  for (const io::Observation2d& o : track.obs) {
    const bool usable = o.state == io::DetectionState::kDetected ||
                        (o.state == io::DetectionState::kCoasting && opts.use_coasting);
    // fused == 0: another object the camera's tracker followed beside the
    // one the fusion took as the departure.
    if (!usable || !o.px.allFinite() || o.fused == 0) {
      ++ignored;
      continue;
    }
    d.push_back({o.t, o.px, std::isfinite(o.sigma_px) && o.sigma_px > 0 ? o.sigma_px : 0.0});
  }
  std::stable_sort(d.begin(), d.end(),
                   [](const Detection& a, const Detection& b) { return a.t < b.t; });
  d.erase(std::unique(d.begin(), d.end(),
                      [](const Detection& a, const Detection& b) { return a.t == b.t; }),
          d.end());
  return d;
}

// The camera's sample at t, and which detections it used (indices, -1 none).
CameraSample SampleAt(const std::vector<Detection>& d, TimeNs t, TimeNs max_gap, int& used_lo,
                      int& used_hi) {
  used_lo = used_hi = -1;
  CameraSample s;
  const auto it =
      std::lower_bound(d.begin(), d.end(), t, [](const Detection& a, TimeNs x) { return a.t < x; });
  if (it != d.end() && it->t == t) {
    s.kind = SampleKind::kMeasured;
    s.px = it->px;
    s.sigma_px = it->sigma_px;
    used_lo = used_hi = static_cast<int>(it - d.begin());
    return s;
  }
  if (it == d.begin() || it == d.end()) return s;  // not bracketed
  const Detection& hi = *it;
  const Detection& lo = *(it - 1);
  if (t - lo.t > max_gap || hi.t - t > max_gap) return s;
  const double a = static_cast<double>(t - lo.t) / static_cast<double>(hi.t - lo.t);
  s.kind = SampleKind::kInterpolated;
  s.px = (1.0 - a) * lo.px + a * hi.px;
  s.sigma_scale = std::sqrt((1.0 - a) * (1.0 - a) + a * a);
  if (lo.sigma_px > 0 && hi.sigma_px > 0)
    s.sigma_px = std::sqrt(0.5 * (lo.sigma_px * lo.sigma_px + hi.sigma_px * hi.sigma_px));
  used_lo = static_cast<int>(it - d.begin()) - 1;
  used_hi = used_lo + 1;
  return s;
}

}  // namespace

int Instant::CountPresent() const {
  return static_cast<int>(std::count_if(samples.begin(), samples.end(),
                                        [](const CameraSample& s) { return s.present(); }));
}

std::string PairingOptions::Validate() const {
  if (max_gap < 0) return "max_gap must not be negative";
  return {};
}

PairedTracks PairByTime(const std::vector<io::Track2d>& tracks, const PairingOptions& opts) {
  if (const std::string msg = opts.Validate(); !msg.empty()) {
    throw InputError("pairing options: " + msg);
  }
  if (tracks.empty()) throw InputError("pairing: no 2-D tracks given");
  PairedTracks out;
  out.base = tracks.front().base;
  for (const io::Track2d& t : tracks) {
    if (t.base != out.base) {
      throw InputError(fmt::format(
          "pairing: track '{}' has {} stamps but track '{}' has {} stamps; they cannot be "
          "paired (give both with full dates, or both as times of day)",
          t.camera, t.base == TimeBase::kUnixEpoch ? "dated UTC" : "time-of-day",
          tracks.front().camera, out.base == TimeBase::kUnixEpoch ? "dated UTC" : "time-of-day"));
    }
    out.cameras.push_back(t.camera);
  }

  std::vector<std::vector<Detection>> det;
  det.reserve(tracks.size());
  for (const io::Track2d& t : tracks) det.push_back(UsableDetections(t, opts, out.ignored_none));

  std::vector<TimeNs> stamps;
  const size_t n_ref = opts.reference == PairingReference::kFirstTrack ? 1 : det.size();
  for (size_t k = 0; k < n_ref; ++k) {
    for (const Detection& d : det[k]) stamps.push_back(d.t);
  }
  std::sort(stamps.begin(), stamps.end());
  stamps.erase(std::unique(stamps.begin(), stamps.end()), stamps.end());

  std::vector<std::vector<char>> used(det.size());
  for (size_t k = 0; k < det.size(); ++k) used[k].assign(det[k].size(), 0);
  out.instants.reserve(stamps.size());
  for (const TimeNs t : stamps) {
    Instant inst;
    inst.t = t;
    inst.samples.reserve(det.size());
    for (size_t k = 0; k < det.size(); ++k) {
      int lo = -1, hi = -1;
      inst.samples.push_back(SampleAt(det[k], t, opts.max_gap, lo, hi));
      if (lo >= 0) used[k][static_cast<size_t>(lo)] = 1;
      if (hi >= 0) used[k][static_cast<size_t>(hi)] = 1;
    }
    out.instants.push_back(std::move(inst));
  }
  for (const auto& u : used)
    out.unused_detections += static_cast<int>(std::count(u.begin(), u.end(), 0));
  return out;
}

}  // namespace deptrack::triangulate

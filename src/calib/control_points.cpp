// Control points (detections paired with interpolated truth), the truth
// curve used by the clock residual, time-base alignment, and the priors from
// a site file.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "calib/internal.hpp"
#include "deptrack/calib/calibrate.hpp"
#include "deptrack/calib/residuals.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::calib {

TruthCurve::TruthCurve(const io::TruthTrack& truth, const geo::LocalFrame& frame, TimeNs t_ref,
                       TimeNs max_gap)
    : t_ref_(t_ref), max_gap_s_(ToSeconds(max_gap)) {
  t_s_.reserve(truth.samples.size());
  p_enu_m_.reserve(truth.samples.size());
  for (const auto& s : truth.samples) {
    // Strictly increasing times only: a repeated stamp cannot bracket.
    const double t = ToRelativeS(s.t);
    if (!t_s_.empty() && !(t > t_s_.back())) continue;
    t_s_.push_back(t);
    p_enu_m_.push_back(frame.EnuFromLla(s.lla));
  }
}

bool TruthCurve::Covers(double t0_s, double t1_s) const {
  if (t_s_.size() < 2 || t0_s < t_s_.front() || t1_s > t_s_.back()) return false;
  // Every bracketing interval that overlaps [t0, t1] must be short.
  size_t i = static_cast<size_t>(std::upper_bound(t_s_.begin(), t_s_.end(), t0_s) - t_s_.begin());
  i = std::clamp<size_t>(i, 1, t_s_.size() - 1);
  for (; i < t_s_.size(); ++i) {
    if (t_s_[i] - t_s_[i - 1] > max_gap_s_) return false;
    if (t_s_[i] >= t1_s) break;
  }
  return true;
}

namespace internal {

TimeNs VideoToTruthShift(const io::Track2d& track, const io::TruthTrack& truth, std::string* note) {
  if (track.base == truth.base || track.obs.empty() || truth.samples.empty()) return 0;
  const TimeNs truth_mid = truth.samples.front().t / 2 + truth.samples.back().t / 2;
  const TimeNs video_first = track.obs.front().t;
  // Whole days that bring the first video stamp nearest the truth's middle.
  const auto floor_div = [](TimeNs a, TimeNs b) { return a >= 0 ? a / b : -((-a + b - 1) / b); };
  const TimeNs days = floor_div(truth_mid - video_first, kNsPerDay);
  TimeNs best = days * kNsPerDay;
  for (TimeNs d : {days - 1, days, days + 1}) {
    const TimeNs shift = d * kNsPerDay;
    if (std::llabs(video_first + shift - truth_mid) < std::llabs(video_first + best - truth_mid)) {
      best = shift;
    }
  }
  if (note) {
    *note = fmt::format(
        "video stamps are {} and truth stamps {}: video placed on the truth's day (shift {} d)",
        track.base == TimeBase::kTimeOfDay ? "time of day" : "full dates",
        truth.base == TimeBase::kTimeOfDay ? "time of day" : "full dates", best / kNsPerDay);
  }
  return best;
}

}  // namespace internal

std::vector<ControlPoint> BuildControlPoints(const std::vector<Flight>& flights,
                                             const geo::LocalFrame& frame, double offset_s,
                                             TimeNs max_gap, double covered_range_s,
                                             ControlPointStats* stats) {
  ControlPointStats local;
  ControlPointStats& st = stats ? *stats : local;
  std::vector<ControlPoint> out;
  const TimeNs offset =
      FromSecondsOrThrow(offset_s, "clock offset (video stamp + offset = GPS time)");
  for (size_t f = 0; f < flights.size(); ++f) {
    const Flight& fl = flights[f];
    std::string note;
    const TimeNs shift = internal::VideoToTruthShift(fl.track, fl.truth, &note);
    if (!note.empty()) st.notes.push_back(fl.name + ": " + note);
    std::optional<TruthCurve> curve;
    if (covered_range_s > 0.0 && !fl.truth.samples.empty()) {
      curve.emplace(fl.truth, frame, fl.truth.samples.front().t, max_gap);
    }
    for (const auto& o : fl.track.obs) {
      if (o.state != io::DetectionState::kDetected) {
        ++st.not_detected;
        continue;
      }
      ++st.detections;
      const TimeNs t_video = o.t + shift;
      const auto p = io::InterpolateTruthEnu(fl.truth, frame, t_video + offset, max_gap);
      bool ok = p.has_value() && o.px.allFinite();
      if (ok && curve) {
        const double c = curve->ToRelativeS(t_video + offset);
        ok = curve->Covers(c - covered_range_s, c + covered_range_s);
      }
      if (!ok) {
        ++st.without_truth;
        continue;
      }
      out.push_back({static_cast<int>(f), t_video, o.px, *p});
    }
  }
  return out;
}

CameraPriors PriorsFromSite(const site::Site& site, const std::string& camera,
                            const CalibrationOptions& options) {
  const site::CameraInstall& cam = site.Camera(camera);
  CameraPriors p;
  if (options.use_position_prior) {
    geo::Lla lens = site.Point(cam.point).lla;
    lens.h_ellipsoid_m += cam.mount_height_m;
    p.position_enu_m = site.Frame().EnuFromLla(lens);
    p.position_sigma_m = options.position_sigma_m;
  }
  if (options.use_hardware_prior) {
    p.focal_px = cam.focal_px();
    p.focal_sigma_px = options.focal_sigma_frac * cam.focal_px();
    p.principal_point_px =
        Eigen::Vector2d(0.5 * (cam.image_width - 1), 0.5 * (cam.image_height - 1));
    p.principal_point_sigma_px = options.principal_point_sigma_px;
    p.distortion_sigma = options.distortion_sigma;
  }
  return p;
}

// ---------------------------------------------------------------------------
// Options
// ---------------------------------------------------------------------------

std::optional<RobustLoss> ParseRobustLoss(const std::string& text) {
  if (text == "none") return RobustLoss::kNone;
  if (text == "huber") return RobustLoss::kHuber;
  if (text == "cauchy") return RobustLoss::kCauchy;
  return std::nullopt;
}

std::string ToString(RobustLoss loss) {
  switch (loss) {
    case RobustLoss::kNone:
      return "none";
    case RobustLoss::kHuber:
      return "huber";
    case RobustLoss::kCauchy:
      return "cauchy";
  }
  return "?";
}

std::string CalibrationOptions::Validate() const {
  const auto positive = [](double x) { return std::isfinite(x) && x > 0.0; };
  if (method != "ceres" && method != "dissertation") {
    return "method must be \"ceres\" or \"dissertation\", not \"" + method + "\"";
  }
  if (robust != RobustLoss::kNone && !positive(robust_scale_px)) {
    return "robust_scale_px must be > 0 (pixels)";
  }
  if (!(std::isfinite(pixel_sigma_px) && pixel_sigma_px >= 0.0)) {
    return "pixel_sigma_px must be >= 0 (0 = estimate)";
  }
  if (!positive(outlier_k)) return "outlier_k must be > 0";
  if (outlier_rounds < 0) return "outlier_rounds must be >= 0";
  if (report_worst < 0) return "report_worst must be >= 0";
  if (use_position_prior && !positive(position_sigma_m)) return "position_sigma_m must be > 0 (m)";
  if (use_hardware_prior) {
    if (!positive(focal_sigma_frac)) return "focal_sigma_frac must be > 0";
    if (!positive(principal_point_sigma_px)) return "principal_point_sigma_px must be > 0 (px)";
    if (!positive(distortion_sigma)) return "distortion_sigma must be > 0";
  }
  if (!std::isfinite(clock_offset_s)) return "clock_offset_s must be finite (s)";
  if (estimate_clock_offset) {
    if (method == "dissertation") return "estimate_clock_offset needs method \"ceres\"";
    if (!positive(clock_search_s)) return "clock_search_s must be > 0 (s)";
    if (!positive(clock_scan_step_s) || clock_scan_step_s > clock_search_s) {
      return "clock_scan_step_s must be in (0, clock_search_s] (s)";
    }
    if (clock_scan_points < 20) return "clock_scan_points must be >= 20";
  }
  if (!positive(truth_max_gap_s)) return "truth_max_gap_s must be > 0 (s)";
  if (!positive(collinear_ratio) || collinear_ratio >= 1)
    return "collinear_ratio must be in (0, 1)";
  if (!positive(coplanar_ratio) || coplanar_ratio >= 1) return "coplanar_ratio must be in (0, 1)";
  if (!positive(dlt_null_ratio) || dlt_null_ratio > 1) return "dlt_null_ratio must be in (0, 1]";
  if (min_points < 6) return "min_points must be >= 6";
  if (!positive(max_rms_px)) return "max_rms_px must be > 0 (px)";
  if (!(std::isfinite(dlt_preference_margin) && dlt_preference_margin >= 0 &&
        dlt_preference_margin < 1)) {
    return "dlt_preference_margin must be in [0, 1)";
  }
  if (max_iterations < 1) return "max_iterations must be >= 1";
  return "";
}

std::string CalibrationOptions::Describe() const {
  std::string s;
  const auto b = [](bool x) { return x ? "true" : "false"; };
  s += fmt::format("method = \"{}\"\n", method);
  s += fmt::format("robust = \"{}\"\nrobust_scale_px = {:g}\n", ToString(robust), robust_scale_px);
  s += fmt::format("pixel_sigma_px = {:g}  # 0 = estimate\n", pixel_sigma_px);
  s += fmt::format("outlier_k = {:g}\noutlier_rounds = {}\nreport_worst = {}\n", outlier_k,
                   outlier_rounds, report_worst);
  s += fmt::format("use_position_prior = {}\nposition_sigma_m = {:g}\n", b(use_position_prior),
                   position_sigma_m);
  s += fmt::format("use_hardware_prior = {}\nfocal_sigma_frac = {:g}\n", b(use_hardware_prior),
                   focal_sigma_frac);
  s += fmt::format("principal_point_sigma_px = {:g}\ndistortion_sigma = {:g}\n",
                   principal_point_sigma_px, distortion_sigma);
  s += fmt::format("estimate_distortion = {}\n", b(estimate_distortion));
  s += fmt::format("clock_offset_s = {:g}\nestimate_clock_offset = {}\n", clock_offset_s,
                   b(estimate_clock_offset));
  s += fmt::format("clock_search_s = {:g}\nclock_scan_step_s = {:g}\nclock_scan_points = {}\n",
                   clock_search_s, clock_scan_step_s, clock_scan_points);
  s += fmt::format("truth_max_gap_s = {:g}\n", truth_max_gap_s);
  s += fmt::format("collinear_ratio = {:g}\ncoplanar_ratio = {:g}\ndlt_null_ratio = {:g}\n",
                   collinear_ratio, coplanar_ratio, dlt_null_ratio);
  s += fmt::format("min_points = {}\nmax_rms_px = {:g}\n", min_points, max_rms_px);
  s += fmt::format("refine_dlt = {}\ndlt_preference_margin = {:g}\nmax_iterations = {}\n",
                   b(refine_dlt), dlt_preference_margin, max_iterations);
  return s;
}

}  // namespace deptrack::calib

// Calibrate(): control points → diagnosis → (clock scan) → starting camera
// → robust pinhole fit with priors → outlier rounds → covariance → DLT fit
// when the data determine it → model choice → CameraCalibration.
#include "deptrack/calib/calibrate.hpp"

#include <ceres/rotation.h>
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

#include "calib/internal.hpp"
#include "deptrack/core/error.hpp"

namespace deptrack::calib {
namespace {

using internal::EffectivePriors;
using internal::FitData;
using internal::PinholeFitConfig;
using internal::PinholeFitOutput;
using internal::PinholeState;

CalibrationResult& Refuse(CalibrationResult& r, const std::string& reason) {
  r.report.status = Status::kRefused;
  r.report.refusal = reason;
  r.calibration.reset();
  return r;
}

EffectivePriors Effective(const CameraPriors& p, const CalibrationOptions& o) {
  EffectivePriors e;
  if (o.use_position_prior && p.position_enu_m && p.position_sigma_m > 0) {
    e.position_enu_m = p.position_enu_m;
    e.position_sigma_m = p.position_sigma_m;
  }
  if (o.use_hardware_prior) {
    if (p.focal_px && p.focal_sigma_px > 0) {
      e.focal_px = p.focal_px;
      e.focal_sigma_px = p.focal_sigma_px;
    }
    if (p.principal_point_px && p.principal_point_sigma_px > 0) {
      e.principal_point_px = p.principal_point_px;
      e.principal_point_sigma_px = p.principal_point_sigma_px;
    }
    if (o.estimate_distortion && p.distortion_sigma && *p.distortion_sigma > 0) {
      e.distortion_sigma = p.distortion_sigma;
    }
  }
  return e;
}

std::string DescribePriors(const EffectivePriors& p) {
  std::vector<std::string> parts;
  if (p.position_enu_m) parts.push_back(fmt::format("position ±{:g} m", p.position_sigma_m));
  if (p.focal_px)
    parts.push_back(fmt::format("focal {:.0f} ± {:.0f} px", *p.focal_px, p.focal_sigma_px));
  if (p.principal_point_px) {
    parts.push_back(fmt::format("principal point ({:.1f}, {:.1f}) ± {:g} px",
                                p.principal_point_px->x(), p.principal_point_px->y(),
                                p.principal_point_sigma_px));
  }
  if (p.distortion_sigma) parts.push_back(fmt::format("k1 = k2 = 0 ± {:g}", *p.distortion_sigma));
  if (parts.empty()) return "none";
  std::string s = parts[0];
  for (size_t i = 1; i < parts.size(); ++i) s += ", " + parts[i];
  return s;
}

double WrapDeg(double d) {
  while (d > 180.0) d -= 360.0;
  while (d <= -180.0) d += 360.0;
  return d;
}

// d(yaw, pitch, roll)/d(angle-axis), degrees per radian, by central
// differences of the attitude conversion.
Eigen::Matrix3d AttitudeJacobianDeg(const std::array<double, 3>& aa) {
  const Eigen::Vector3d a0(aa[0], aa[1], aa[2]);
  Eigen::Matrix3d j;
  const double h = 1e-7;
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d ap = a0, am = a0;
    ap(k) += h;
    am(k) -= h;
    const camera::Attitude p = camera::AttitudeFromCameraFromWorldAngleAxis(ap);
    const camera::Attitude m = camera::AttitudeFromCameraFromWorldAngleAxis(am);
    j(0, k) = WrapDeg(p.yaw_deg - m.yaw_deg) / (2 * h);
    j(1, k) = WrapDeg(p.pitch_deg - m.pitch_deg) / (2 * h);
    j(2, k) = WrapDeg(p.roll_deg - m.roll_deg) / (2 * h);
  }
  return j;
}

std::vector<double> Norms(const std::vector<Eigen::Vector2d>& r, const std::vector<int>& use) {
  std::vector<double> n;
  n.reserve(use.size());
  for (int i : use) n.push_back(r[static_cast<size_t>(i)].norm());
  return n;
}

std::vector<int> Evenly(size_t n, size_t k) {
  std::vector<int> out;
  if (n == 0) return out;
  k = std::min(n, k);
  for (size_t i = 0; i < k; ++i) out.push_back(static_cast<int>(i * n / k));
  return out;
}

// A starting camera and where it came from (for the failure message).
struct Start {
  PinholeState state;
  std::string name;
};

// Starting cameras: from the survey and the hardware (rotation by Wahba),
// and from the linear DLT when the data determine it.
std::vector<Start> StartingCameras(const std::vector<Eigen::Vector3d>& p_enu,
                                   const std::vector<Eigen::Vector2d>& px,
                                   const EffectivePriors& pri, bool dlt_determined,
                                   const camera::ImageSize& image, double offset_s) {
  std::vector<Start> out;
  if (pri.position_enu_m && pri.focal_px) {
    const Eigen::Vector2d pp = pri.principal_point_px.value_or(
        Eigen::Vector2d(0.5 * (image.width - 1), 0.5 * (image.height - 1)));
    const Eigen::Matrix3d r =
        CameraFromWorldFromBearings(p_enu, px, *pri.position_enu_m, *pri.focal_px, pp);
    PinholeState s;
    ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(r.data()), s.aa.data());
    s.center = {pri.position_enu_m->x(), pri.position_enu_m->y(), pri.position_enu_m->z()};
    s.intrinsics = {*pri.focal_px, pp.x(), pp.y(), 0.0, 0.0};
    s.offset_s = offset_s;
    out.push_back({s, "the start from the survey and the hardware"});
  }
  if (dlt_determined && p_enu.size() >= 6) {
    try {
      const camera::Dlt dlt(LinearDltHartley(p_enu, px).matrix);
      const camera::PinholeParams p = dlt.ToPinhole().params;
      const camera::Pinhole cam(p);
      int in_front = 0;
      for (const auto& x : p_enu) in_front += cam.Project(x).has_value() ? 1 : 0;
      if (p.focal_px > 0 && std::isfinite(p.focal_px) &&
          in_front * 2 > static_cast<int>(p_enu.size())) {
        out.push_back({PinholeState::FromParams(p, offset_s), "the start from the linear DLT"});
      }
    } catch (const std::exception&) {
      // The DLT cannot be normalised or decomposed: no start from it.
    }
  }
  return out;
}

// "the pinhole fit failed: <what Ceres said about each start>".
std::string FitFailure(const std::vector<std::string>& failures) {
  std::string s = "the pinhole fit failed";
  if (failures.empty()) return s + " (no starting camera gave a usable solution)";
  s += ": ";
  for (size_t i = 0; i < failures.size(); ++i) s += (i ? "; " : "") + failures[i];
  return s;
}

// A fitted pinhole further than kMaxPriorDeviationSigma prior σ from a
// prior: the reason in words, or "" when every prior agrees.
std::string PriorDeviation(const camera::PinholeParams& p, const EffectivePriors& pri,
                           const std::string& camera) {
  const double k = kMaxPriorDeviationSigma;
  std::vector<std::string> why;
  if (pri.position_enu_m) {
    const double d = (p.position_enu_m - *pri.position_enu_m).norm();
    if (d > k * pri.position_sigma_m) {
      why.push_back(fmt::format(
          "the fitted position of camera '{}' lies {:.2f} m from its surveyed position (the "
          "survey prior is ±{:g} m per axis: {:.1f}σ, more than the {:g}σ allowed); the tracks "
          "are probably another camera's, or the site's survey point or mount height for '{}' is "
          "wrong",
          camera, d, pri.position_sigma_m, d / pri.position_sigma_m, k, camera));
    }
  }
  if (pri.focal_px) {
    const double d = std::abs(p.focal_px - *pri.focal_px);
    if (d > k * pri.focal_sigma_px) {
      why.push_back(fmt::format(
          "the fitted focal length {:.1f} px is {:.1f} px from the nominal {:.1f} px (the "
          "hardware prior is ±{:.1f} px: {:.1f}σ, more than the {:g}σ allowed); the site's "
          "focal_length_mm or pixel_pitch_um for '{}' is probably wrong, or the tracks are "
          "another camera's",
          p.focal_px, d, *pri.focal_px, pri.focal_sigma_px, d / pri.focal_sigma_px, k, camera));
    }
  }
  if (pri.principal_point_px) {
    const double d = (p.principal_point_px - *pri.principal_point_px).norm();
    if (d > k * pri.principal_point_sigma_px) {
      why.push_back(fmt::format(
          "the fitted principal point ({:.1f}, {:.1f}) px is {:.1f} px from the image centre "
          "(the hardware prior is ±{:g} px per axis: {:.1f}σ, more than the {:g}σ allowed); the "
          "site's image size for '{}' is probably wrong, or the tracks are another camera's",
          p.principal_point_px.x(), p.principal_point_px.y(), d, pri.principal_point_sigma_px,
          d / pri.principal_point_sigma_px, k, camera));
    }
  }
  if (pri.distortion_sigma) {
    const double d = std::max(std::abs(p.k1), std::abs(p.k2));
    if (d > k * *pri.distortion_sigma) {
      why.push_back(fmt::format(
          "the fitted distortion (k1 {:.3g}, k2 {:.3g}) is more than {:g}σ from the hardware "
          "prior k1 = k2 = 0 ± {:g}; the model is being bent to fit data it cannot explain",
          p.k1, p.k2, k, *pri.distortion_sigma));
    }
  }
  std::string s;
  for (size_t i = 0; i < why.size(); ++i) s += (i ? "; and " : "") + why[i];
  return s;
}

std::vector<OutlierRecord> WorstOutliers(const std::vector<Flight>& flights,
                                         const std::vector<ControlPoint>& pts,
                                         const std::vector<Eigen::Vector2d>& res,
                                         const std::vector<char>& inlier, int keep) {
  std::vector<OutlierRecord> out;
  for (size_t k = 0; k < pts.size(); ++k) {
    if (inlier[k]) continue;
    const auto f = static_cast<size_t>(pts[k].flight);
    out.push_back({pts[k].flight, pts[k].t_video, flights[f].truth.base, pts[k].px, res[k].norm()});
  }
  std::sort(out.begin(), out.end(), [](const OutlierRecord& a, const OutlierRecord& b) {
    return a.residual_px > b.residual_px;
  });
  if (out.size() > static_cast<size_t>(keep)) out.resize(static_cast<size_t>(keep));
  return out;
}

std::map<std::string, double> DltSigma(const Eigen::Matrix<double, 11, 11>& cov) {
  static const char* kNames[11] = {"c11", "c12", "c13", "c14", "c21", "c22",
                                   "c23", "c24", "c31", "c32", "c33"};
  std::map<std::string, double> s;
  for (int i = 0; i < 11; ++i) s[kNames[i]] = std::sqrt(std::max(0.0, cov(i, i)));
  return s;
}

std::string NowUtc() {
  const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                      std::chrono::system_clock::now().time_since_epoch())
                      .count();
  return FormatUtc(static_cast<TimeNs>(ns), TimeBase::kUnixEpoch);
}

struct Flags {
  std::vector<char> inlier;
  std::vector<int> use;
  double sigma_robust_px = 0.0;
  double threshold_px = 0.0;
};

Flags FlagOutliers(const std::vector<Eigen::Vector2d>& res, double k) {
  Flags f;
  std::vector<int> all(res.size());
  std::iota(all.begin(), all.end(), 0);
  f.sigma_robust_px = internal::RobustSigmaPx(res, all);
  f.threshold_px = k * f.sigma_robust_px;
  f.inlier.assign(res.size(), 0);
  for (size_t i = 0; i < res.size(); ++i) {
    if (res[i].norm() <= f.threshold_px) {
      f.inlier[i] = 1;
      f.use.push_back(static_cast<int>(i));
    }
  }
  return f;
}

void FillCalibration(const CalibrationInput& in, const CalibrationReport& rep,
                     const std::string& method, CalibrationResult& result) {
  camera::CameraCalibration cal;
  cal.name = in.camera;
  cal.image = in.image;
  cal.frame_origin = in.frame_origin;
  cal.preferred = rep.preferred;
  cal.pinhole = rep.pinhole;
  if (rep.dlt) cal.dlt = camera::Dlt(*rep.dlt).matrix();
  cal.sigma = rep.pinhole_sigma;
  for (const auto& [k, v] : rep.dlt_sigma) cal.sigma[k] = v;
  // The full covariance of the model triangulation uses (and the clock).
  if (rep.preferred == camera::ModelKind::kPinhole || rep.dlt_covariance.empty()) {
    cal.covariance = rep.pinhole_covariance;
  } else {
    cal.covariance = rep.dlt_covariance;
    if (const int k = rep.pinhole_covariance.Index("clock_offset_s"); k >= 0) {
      const auto n = static_cast<Eigen::Index>(cal.covariance.parameters.size());
      cal.covariance.parameters.push_back("clock_offset_s");
      cal.covariance.matrix.conservativeResize(n + 1, n + 1);
      cal.covariance.matrix.row(n).setZero();
      cal.covariance.matrix.col(n).setZero();
      cal.covariance.matrix(n, n) = rep.pinhole_covariance.matrix(k, k);
    }
  }
  const ResidualStats& st =
      rep.preferred == camera::ModelKind::kDlt ? rep.dlt_residuals : rep.pinhole_residuals;
  cal.fit.n_points = rep.n_used;
  cal.fit.n_outliers = rep.n_outliers;
  cal.fit.rms_px = st.rms_px;
  cal.fit.median_px = st.median_px;
  cal.fit.max_px = st.max_px;
  cal.fit.clock_offset_s = rep.clock_offset_s;
  cal.fit.clock_offset_sigma_s = rep.clock_offset_sigma_s;
  cal.fit.diagnosis = rep.diagnosis.text + " — " + rep.action;
  cal.provenance.created_utc = in.created_utc.empty() ? NowUtc() : in.created_utc;
  cal.provenance.tool = std::string("deptrack ") + DEPTRACK_VERSION + " calibrate";
  cal.provenance.method = method;
  cal.provenance.inputs = in.inputs;
  result.calibration = std::move(cal);
}

// Fills the DLT part of the report from a 3×4 matrix and its fit.
void ReportDlt(const Eigen::Matrix<double, 3, 4>& p, CalibrationReport& rep) {
  const camera::Dlt dlt(p);
  rep.dlt = dlt.matrix();
  const auto dec = dlt.Decompose();
  rep.dlt_skew_px = dec.skew();
  rep.dlt_aspect = dec.aspect();
  rep.dlt_center_enu_m = dec.center_enu_m;
}

// The dissertation's method: plain least squares DLT, outliers flagged and
// excluded, no priors, no refinement.
CalibrationResult& RunDissertation(const CalibrationInput& in, const CalibrationOptions& opt,
                                   const std::vector<ControlPoint>& pts,
                                   CalibrationResult& result) {
  CalibrationReport& rep = result.report;
  const Diagnosis& dg = rep.diagnosis;
  rep.method = "dlt-least-squares(dissertation, c34 = 1)";
  if (dg.verdict != Verdict::kWellConditioned) {
    rep.action = "refused: the dissertation's least squares has no priors to fall back on";
    return Refuse(result, ToString(dg.verdict) + " — " + rep.action);
  }
  rep.action = "DLT fitted by plain least squares";
  std::vector<Eigen::Vector3d> x3;
  std::vector<Eigen::Vector2d> x2;
  for (const auto& p : pts) {
    x3.push_back(p.p_enu_m);
    x2.push_back(p.px);
  }
  std::vector<int> use(pts.size());
  std::iota(use.begin(), use.end(), 0);
  Eigen::Matrix<double, 3, 4> p = LinearDltDissertation(x3, x2);
  Flags flags;
  for (int round = 0; round < opt.outlier_rounds; ++round) {
    Flags f = FlagOutliers(internal::DltResiduals(p, x3, x2), opt.outlier_k);
    const bool same = round > 0 && f.use == flags.use;
    flags = std::move(f);
    if (same || static_cast<int>(flags.use.size()) < opt.min_points) break;
    std::vector<Eigen::Vector3d> s3;
    std::vector<Eigen::Vector2d> s2;
    for (int i : flags.use) {
      s3.push_back(x3[static_cast<size_t>(i)]);
      s2.push_back(x2[static_cast<size_t>(i)]);
    }
    p = LinearDltDissertation(s3, s2);
  }
  const auto res = internal::DltResiduals(p, x3, x2);
  rep.n_used = static_cast<int>(flags.use.size());
  rep.n_outliers = static_cast<int>(pts.size()) - rep.n_used;
  rep.outlier_threshold_px = flags.threshold_px;
  rep.worst_outliers = WorstOutliers(in.flights, pts, res, flags.inlier, opt.report_worst);
  if (rep.n_used < opt.min_points) {
    return Refuse(result, fmt::format("only {} points left after removing {} outliers, {} needed",
                                      rep.n_used, rep.n_outliers, opt.min_points));
  }
  rep.dlt_residuals = ComputeResidualStats(Norms(res, flags.use));
  rep.pixel_sigma_px = opt.pixel_sigma_px > 0
                           ? opt.pixel_sigma_px
                           : std::max(1e-3, internal::RobustSigmaPx(res, flags.use));
  rep.preferred = camera::ModelKind::kDlt;
  rep.preference_reason = "the dissertation's method fits only the DLT";
  try {
    ReportDlt(p, rep);
  } catch (const std::exception& e) {
    return Refuse(result,
                  std::string("the fitted DLT cannot be normalised with c34 = 1: ") + e.what());
  }
  if (rep.dlt_residuals.rms_px > opt.max_rms_px) {
    return Refuse(result, fmt::format("the fit is absurd: residual RMS {:.2f} px > {:g} px",
                                      rep.dlt_residuals.rms_px, opt.max_rms_px));
  }
  // First-order σ of the least-squares DLT (no refinement: max_iterations 0).
  const auto fit = internal::FitDlt(x3, x2, flags.use, camera::Dlt(p).Parameters(),
                                    rep.pixel_sigma_px, RobustLoss::kNone, 1.0, 0, true);
  if (!fit.covariance_ok)
    return Refuse(result, ToString(dg.verdict) + " — refused: " + fit.message);
  const double dof = std::max(1.0, 2.0 * rep.n_used - 11.0);
  const double s2 = std::pow(rep.dlt_residuals.rms_px / rep.pixel_sigma_px, 2) * rep.n_used / dof;
  rep.dlt_sigma = DltSigma(fit.covariance * s2);
  rep.status = Status::kOk;
  FillCalibration(in, rep, rep.method, result);
  return result;
}

}  // namespace

CalibrationResult Calibrate(const CalibrationInput& in, const CalibrationOptions& opt) {
  if (const std::string msg = opt.Validate(); !msg.empty()) {
    throw ConfigError("calibration options: " + msg);
  }
  CalibrationResult result;
  CalibrationReport& rep = result.report;
  rep.camera = in.camera;
  for (const auto& f : in.flights) rep.flight_names.push_back(f.name);
  const geo::LocalFrame frame(in.frame_origin);
  const TimeNs max_gap = FromSeconds(opt.truth_max_gap_s);
  const bool est_clock = opt.estimate_clock_offset;
  const double range = est_clock ? opt.clock_search_s : 0.0;
  rep.clock_offset_s = opt.clock_offset_s;

  std::vector<ControlPoint> pts =
      BuildControlPoints(in.flights, frame, opt.clock_offset_s, max_gap, range, &rep.points);
  rep.notes = rep.points.notes;
  std::vector<int> per_flight(in.flights.size(), 0);
  for (const auto& p : pts) ++per_flight[static_cast<size_t>(p.flight)];
  for (size_t f = 0; f < in.flights.size(); ++f) {
    if (per_flight[f] == 0) {
      rep.notes.push_back(in.flights[f].name + ": no detection has truth at its stamp" +
                          (est_clock ? fmt::format(" ± {:g} s", range) : std::string()) +
                          " (check the time bases and the clock offset)");
    }
  }

  const EffectivePriors pri = Effective(in.priors, opt);
  std::vector<Eigen::Vector3d> x3;
  std::vector<Eigen::Vector2d> x2;
  for (const auto& p : pts) {
    x3.push_back(p.p_enu_m);
    x2.push_back(p.px);
  }
  rep.diagnosis = DiagnoseControlPoints(x3, x2, pri.position_enu_m, opt);
  const Diagnosis& dg = rep.diagnosis;
  if (dg.verdict == Verdict::kTooFewPoints) {
    rep.action = "refused";
    return Refuse(result, fmt::format("{} ({} detections, {} without truth)", dg.text,
                                      rep.points.detections, rep.points.without_truth));
  }
  if (opt.method == "dissertation") return RunDissertation(in, opt, pts, result);

  // 1. Can the data, with the priors there are, determine the physical model?
  const bool have_pos = pri.position_enu_m.has_value();
  const bool have_focal = pri.focal_px.has_value();
  switch (dg.verdict) {
    case Verdict::kNearlyCollinear:
      if (!(have_pos && have_focal)) {
        rep.action =
            "refused: points on one line determine neither the DLT nor the camera without the "
            "surveyed position and the nominal focal length (add flights with turns, or use the "
            "position and hardware priors)";
        return Refuse(result, ToString(dg.verdict) + " — " + rep.action);
      }
      rep.action = "DLT undetermined, physical model with priors used (no DLT written)";
      break;
    case Verdict::kDltUndetermined:
      // A wrong clock offset also blurs the DLT: decided after the scan.
      if (est_clock) break;
      [[fallthrough]];
    case Verdict::kNearlyCoplanar:
      if (!have_pos && !have_focal) {
        rep.action =
            "refused: the DLT is undetermined and there is no survey or hardware prior to hold "
            "the physical model (add flights that leave the plane, or use the priors)";
        return Refuse(result, ToString(dg.verdict) + " — " + rep.action);
      }
      rep.action = "DLT undetermined, physical model with priors used (no DLT written)";
      break;
    default:
      rep.action = opt.refine_dlt ? "physical model and full DLT fitted" : "physical model fitted";
      break;
  }

  // Truth curves for the clock residual, in the truth's time base.
  std::vector<TruthCurve> curves;
  for (const auto& f : in.flights) {
    curves.emplace_back(f.truth, frame, f.truth.samples.empty() ? 0 : f.truth.samples.front().t,
                        max_gap);
  }
  FitData data{&pts, &curves, {}};
  for (const auto& p : pts) {
    data.stamp_rel_s.push_back(curves[static_cast<size_t>(p.flight)].ToRelativeS(p.t_video));
  }

  PinholeFitConfig cfg;
  cfg.sigma_px = opt.pixel_sigma_px > 0 ? opt.pixel_sigma_px : 1.0;
  cfg.loss = opt.robust;
  cfg.robust_scale_px = opt.robust_scale_px;
  cfg.priors = pri;
  cfg.estimate_distortion = opt.estimate_distortion && pri.distortion_sigma.has_value();
  cfg.max_iterations = opt.max_iterations;
  const double lo = opt.clock_offset_s - range, hi = opt.clock_offset_s + range;

  // 2. Coarse scan of the clock offset on a subsample, each step a short fit.
  double offset = opt.clock_offset_s;
  if (est_clock) {
    const std::vector<int> sub = Evenly(pts.size(), static_cast<size_t>(opt.clock_scan_points));
    std::vector<ControlPoint> sub_pts;
    for (int i : sub) sub_pts.push_back(pts[static_cast<size_t>(i)]);
    FitData sub_data{&sub_pts, &curves, {}};
    for (int i : sub) sub_data.stamp_rel_s.push_back(data.stamp_rel_s[static_cast<size_t>(i)]);
    std::vector<int> all_sub(sub_pts.size());
    std::iota(all_sub.begin(), all_sub.end(), 0);
    PinholeFitConfig scfg = cfg;
    scfg.max_iterations = 25;
    double best_cost = std::numeric_limits<double>::infinity();
    const int steps = static_cast<int>(std::floor(2 * range / opt.clock_scan_step_s + 1e-9));
    for (int s = 0; s <= steps; ++s) {
      const double d = lo + s * opt.clock_scan_step_s;
      const auto p3 = internal::TruthAtOffset(sub_data, d);
      std::vector<Eigen::Vector2d> p2;
      for (const auto& p : sub_pts) p2.push_back(p.px);
      for (size_t k = 0; k < sub_pts.size(); ++k) sub_pts[k].p_enu_m = p3[k];
      // Any DLT that decomposes may start a scan step (the PCA verdict is
      // not degenerate here, or there are priors).
      const auto starts = StartingCameras(p3, p2, pri, true, in.image, d);
      if (starts.empty()) continue;
      const PinholeFitOutput fit =
          internal::FitPinhole(sub_data, all_sub, starts.front().state, scfg);
      if (fit.usable && fit.cost < best_cost) {
        best_cost = fit.cost;
        offset = d;
      }
    }
    rep.clock_scan_best_s = offset;
    const auto p3 = internal::TruthAtOffset(data, offset);
    for (size_t k = 0; k < pts.size(); ++k) pts[k].p_enu_m = x3[k] = p3[k];
    cfg.estimate_offset = true;
    cfg.offset_lo_s = lo;
    cfg.offset_hi_s = hi;
    // The diagnosis again with the truth aligned to the video.
    rep.diagnosis = DiagnoseControlPoints(x3, x2, pri.position_enu_m, opt);
    if (dg.verdict == Verdict::kDltUndetermined) {
      if (!have_pos && !have_focal) {
        rep.action =
            "refused: the DLT is undetermined and there is no survey or hardware prior to hold "
            "the physical model";
        return Refuse(result, ToString(dg.verdict) + " — " + rep.action);
      }
      rep.action = "DLT undetermined, physical model with priors used (no DLT written)";
    } else if (dg.verdict == Verdict::kWellConditioned) {
      rep.action = opt.refine_dlt ? "physical model and full DLT fitted" : "physical model fitted";
    }
  }

  // 3. Starting cameras; the one whose robust fit ends lowest wins.
  const auto starts = StartingCameras(x3, x2, pri, dg.dlt_determined, in.image, offset);
  if (starts.empty()) {
    return Refuse(result, ToString(dg.verdict) +
                              " — refused: no starting camera (the DLT is undetermined and "
                              "there is no surveyed position with a nominal focal length)");
  }
  std::vector<int> all(pts.size());
  std::iota(all.begin(), all.end(), 0);
  PinholeFitOutput best;
  best.cost = std::numeric_limits<double>::infinity();
  std::vector<std::string> failures;
  for (const auto& s : starts) {
    PinholeFitOutput fit = internal::FitPinhole(data, all, s.state, cfg);
    if (!fit.usable) failures.push_back(s.name + ": " + fit.message);
    if (fit.usable && fit.cost < best.cost) best = fit;
  }
  if (!best.usable) return Refuse(result, FitFailure(failures));

  // 4. Outliers: flag |r| > k σ_MAD, refit without them, until stable.
  PinholeState state = best.state;
  Flags flags;
  for (int round = 0; round < opt.outlier_rounds; ++round) {
    Flags f = FlagOutliers(internal::PinholeResiduals(data, state, est_clock), opt.outlier_k);
    const bool same = round > 0 && f.use == flags.use;
    flags = std::move(f);
    if (opt.pixel_sigma_px <= 0) cfg.sigma_px = std::max(1e-3, flags.sigma_robust_px);
    if (same || static_cast<int>(flags.use.size()) < opt.min_points) break;
    const PinholeFitOutput fit = internal::FitPinhole(data, flags.use, state, cfg);
    if (!fit.usable) {
      return Refuse(result,
                    FitFailure({fmt::format("outlier round {}: {}", round + 1, fit.message)}));
    }
    state = fit.state;
  }
  rep.n_used = static_cast<int>(flags.use.size());
  rep.n_outliers = static_cast<int>(pts.size()) - rep.n_used;
  rep.outlier_threshold_px = flags.threshold_px;
  rep.pixel_sigma_px = cfg.sigma_px;
  if (rep.n_used < opt.min_points) {
    return Refuse(result, fmt::format("only {} points left after removing {} outliers, {} needed",
                                      rep.n_used, rep.n_outliers, opt.min_points));
  }

  // 5. Final fit with the covariance.
  cfg.compute_covariance = true;
  const PinholeFitOutput fin = internal::FitPinhole(data, flags.use, state, cfg);
  if (!fin.usable) return Refuse(result, FitFailure({"the final fit: " + fin.message}));
  state = fin.state;
  const auto res = internal::PinholeResiduals(data, state, est_clock);
  rep.worst_outliers = WorstOutliers(in.flights, pts, res, flags.inlier, opt.report_worst);
  rep.pinhole_residuals = ComputeResidualStats(Norms(res, flags.use));
  rep.pinhole = state.ToParams();
  rep.clock_offset_s = state.offset_s;
  rep.clock_estimated = est_clock;
  // 5b. A camera far outside its priors is not a calibration of that camera.
  if (const std::string why = PriorDeviation(*rep.pinhole, pri, in.camera); !why.empty()) {
    rep.action = "refused: the fit contradicts the priors";
    return Refuse(result, why);
  }
  if (!fin.covariance_ok) {
    return Refuse(result, ToString(dg.verdict) + " — refused: " + fin.message +
                              (pri.any() ? ", even with the priors" : ", and there are no priors"));
  }
  const int n_params = 6 + (cfg.estimate_distortion ? 5 : 3) + (est_clock ? 1 : 0);
  double chi2 = 0.0;
  for (int i : flags.use) chi2 += res[static_cast<size_t>(i)].squaredNorm();
  chi2 /= cfg.sigma_px * cfg.sigma_px;
  const double s2 = chi2 / std::max(1.0, 2.0 * rep.n_used - n_params);
  const Eigen::Matrix<double, 12, 12> cov = fin.covariance * s2;
  // The covariance in the file's parameters: [aa, centre, intrinsics,
  // offset] → [east north up, yaw pitch roll, focal cx cy (k1 k2) (clock)].
  {
    std::vector<std::string> names = {"east_m",   "north_m",  "up_m",  "yaw_deg", "pitch_deg",
                                      "roll_deg", "focal_px", "cx_px", "cy_px"};
    std::vector<int> from = {3, 4, 5, -1, -1, -1, 6, 7, 8};
    if (cfg.estimate_distortion) {
      names.insert(names.end(), {"k1", "k2"});
      from.insert(from.end(), {9, 10});
    }
    if (est_clock) {
      names.push_back("clock_offset_s");
      from.push_back(11);
    }
    const auto n = static_cast<Eigen::Index>(names.size());
    Eigen::MatrixXd j = Eigen::MatrixXd::Zero(n, 12);
    const Eigen::Matrix3d jatt = AttitudeJacobianDeg(state.aa);
    for (Eigen::Index i = 0; i < n; ++i) {
      if (from[static_cast<size_t>(i)] >= 0) j(i, from[static_cast<size_t>(i)]) = 1.0;
    }
    j.block<3, 3>(3, 0) = jatt;
    Eigen::MatrixXd named = j * cov * j.transpose();
    named = 0.5 * (named + named.transpose()).eval();
    rep.pinhole_covariance.parameters = names;
    rep.pinhole_covariance.matrix = named;
    auto& sg = rep.pinhole_sigma;
    for (Eigen::Index i = 0; i < n; ++i) {
      const double s = std::sqrt(std::max(0.0, named(i, i)));
      if (names[static_cast<size_t>(i)] == "clock_offset_s") {
        rep.clock_offset_sigma_s = s;
      } else {
        sg[names[static_cast<size_t>(i)]] = s;
      }
    }
  }
  if (!cfg.estimate_distortion) {
    rep.notes.push_back("k1 = k2 = 0 held fixed (no hardware prior to hold them)");
  }
  if (rep.pinhole_residuals.rms_px > opt.max_rms_px) {
    return Refuse(result, fmt::format("the fit is absurd: residual RMS {:.2f} px > {:g} px",
                                      rep.pinhole_residuals.rms_px, opt.max_rms_px));
  }
  if (est_clock && (std::abs(state.offset_s - lo) < 1e-6 || std::abs(state.offset_s - hi) < 1e-6)) {
    rep.notes.push_back(fmt::format(
        "the clock offset {:.3f} s sits at the edge of the search range: widen clock_search_s",
        state.offset_s));
  }

  // The diagnosis again on the inliers at the final clock offset (pixel
  // outliers inflate σ12 of the DLT design; the 3-D spread does not change).
  const auto p3_final = est_clock ? internal::TruthAtOffset(data, state.offset_s) : x3;
  {
    std::vector<Eigen::Vector3d> in3;
    std::vector<Eigen::Vector2d> in2;
    for (int i : flags.use) {
      in3.push_back(p3_final[static_cast<size_t>(i)]);
      in2.push_back(x2[static_cast<size_t>(i)]);
    }
    const Verdict before = rep.diagnosis.verdict;
    rep.diagnosis = DiagnoseControlPoints(in3, in2, pri.position_enu_m, opt);
    if (rep.diagnosis.verdict != before) {
      rep.notes.push_back("before outlier removal and clock alignment the verdict was \"" +
                          ToString(before) + "\"");
    }
  }
  std::string method =
      "dlt-hartley+pinhole-ceres(" + ToString(opt.robust) +
      (opt.robust == RobustLoss::kNone ? std::string()
                                       : fmt::format(" {:g}px", opt.robust_scale_px)) +
      "; priors: " + DescribePriors(pri) + (est_clock ? "; clock estimated" : "") + ")";

  // 6. The full DLT, only when the data determine it.
  rep.preferred = camera::ModelKind::kPinhole;
  rep.preference_reason = "the physical model is preferred (the DLT was not fitted)";
  if (rep.diagnosis.verdict == Verdict::kWellConditioned && opt.refine_dlt) {
    std::vector<Eigen::Vector3d> in3;
    std::vector<Eigen::Vector2d> in2;
    for (int i : flags.use) {
      in3.push_back(p3_final[static_cast<size_t>(i)]);
      in2.push_back(x2[static_cast<size_t>(i)]);
    }
    try {
      const camera::Dlt lin(LinearDltHartley(in3, in2).matrix);
      std::vector<int> use_all(in3.size());
      std::iota(use_all.begin(), use_all.end(), 0);
      const auto dfit = internal::FitDlt(in3, in2, use_all, lin.Parameters(), cfg.sigma_px,
                                         opt.robust, opt.robust_scale_px, opt.max_iterations, true);
      if (!dfit.usable || !dfit.covariance_ok) {
        rep.notes.push_back("DLT refinement not kept: " + dfit.message);
      } else {
        const camera::Dlt dlt = camera::Dlt::FromParameters(dfit.c);
        ReportDlt(dlt.matrix(), rep);
        const auto dres = internal::DltResiduals(dlt.matrix(), in3, in2);
        std::vector<double> dn;
        for (const auto& r : dres) dn.push_back(r.norm());
        rep.dlt_residuals = ComputeResidualStats(dn);
        const double dchi2 = std::pow(rep.dlt_residuals.rms_px / cfg.sigma_px, 2) * rep.n_used;
        const Eigen::Matrix<double, 11, 11> dcov =
            dfit.covariance * (dchi2 / std::max(1.0, 2.0 * rep.n_used - 11.0));
        rep.dlt_sigma = DltSigma(dcov);
        rep.dlt_covariance.parameters = {"c11", "c12", "c13", "c14", "c21", "c22",
                                         "c23", "c24", "c31", "c32", "c33"};
        rep.dlt_covariance.matrix = 0.5 * (dcov + dcov.transpose());
        method += "+dlt-ceres";
        const double limit = (1.0 - opt.dlt_preference_margin) * rep.pinhole_residuals.rms_px;
        if (rep.dlt_residuals.rms_px < limit) {
          rep.preferred = camera::ModelKind::kDlt;
          rep.preference_reason = fmt::format(
              "DLT preferred: its RMS {:.3f} px is below (1 - {:g}) × the pinhole's {:.3f} px, so "
              "the physical model misses something (skew {:.2f} px, aspect {:.5f})",
              rep.dlt_residuals.rms_px, opt.dlt_preference_margin, rep.pinhole_residuals.rms_px,
              rep.dlt_skew_px, rep.dlt_aspect);
        } else {
          rep.preference_reason = fmt::format(
              "pinhole preferred: the DLT's RMS {:.3f} px is not below (1 - {:g}) × the "
              "pinhole's {:.3f} px",
              rep.dlt_residuals.rms_px, opt.dlt_preference_margin, rep.pinhole_residuals.rms_px);
        }
      }
    } catch (const std::exception& e) {
      rep.notes.push_back(std::string("no DLT: ") + e.what());
    }
  }
  if (!rep.dlt && rep.diagnosis.verdict == Verdict::kWellConditioned && opt.refine_dlt) {
    rep.action = "physical model fitted (the DLT refinement failed, see the notes)";
  } else if (!rep.dlt && rep.diagnosis.verdict != Verdict::kWellConditioned) {
    rep.action = "DLT undetermined, physical model with priors used (no DLT written)";
  }
  rep.method = method;
  rep.status = Status::kOk;
  FillCalibration(in, rep, method, result);
  return result;
}

}  // namespace deptrack::calib

#include "deptrack/triangulate/job.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <memory>

#include "deptrack/core/error.hpp"

namespace deptrack::triangulate {

std::string JobOptions::Validate() const {
  if (!(pixel_sigma_px > 0)) return "pixel_sigma_px must be positive";
  if (!(max_origin_mismatch_m >= 0)) return "max_origin_mismatch_m must not be negative";
  if (std::string m = pairing.Validate(); !m.empty()) return "pairing: " + m;
  if (std::string m = triangulation.Validate(); !m.empty()) return "triangulation: " + m;
  if (std::string m = centroid_offset.Validate(); !m.empty()) return "centroid_offset: " + m;
  return {};
}

double OriginMismatchM(const camera::CameraCalibration& cal, const site::Site& site) {
  return (geo::EcefFromLla(cal.frame_origin) - geo::EcefFromLla(site.Frame().origin())).norm();
}

namespace {
bool Usable(const PointRow& r) {
  return r.estimate && r.estimate->has_covariance &&
         (r.estimate->status == Status::kOk || r.estimate->status == Status::kSmallAngle);
}
}  // namespace

double MeasuredSizeM(const std::vector<PointRow>& rows, const std::vector<io::Track2d>& tracks,
                     const std::vector<const camera::Camera*>& cameras) {
  SizeEstimate size;
  for (std::size_t c = 0; c < tracks.size() && c < cameras.size(); ++c) {
    std::vector<const io::Observation2d*> boxed;
    for (const io::Observation2d& o : tracks[c].obs) {
      // Only the departure's (not another object's at the same stamp).
      if (o.state == io::DetectionState::kDetected && !o.bbox.empty() && o.fused != 0)
        boxed.push_back(&o);
    }
    std::sort(boxed.begin(), boxed.end(),
              [](const io::Observation2d* a, const io::Observation2d* b) { return a->t < b->t; });
    for (const PointRow& row : rows) {
      if (!Usable(row)) continue;
      const auto at =
          std::lower_bound(boxed.begin(), boxed.end(), row.t,
                           [](const io::Observation2d* o, TimeNs t) { return o->t < t; });
      if (at == boxed.end() || (*at)->t != row.t) continue;
      size.Add(SizeEstimate::ExtentM(*cameras[c], row.estimate->p_enu_m,
                                     std::max((*at)->bbox.width, (*at)->bbox.height)));
    }
  }
  return size.SizeM();
}

void AddSystematicCovariance(const SystematicModel& model, double pixel_sigma_px,
                             double measured_size_m, std::vector<PointRow>& rows) {
  // The velocity at each point from its usable neighbours within ±1 s (for
  // the clock offsets' term and the direction of the centroid offset).
  const TimeNs window = FromSeconds(1.0);
  std::vector<size_t> usable;
  for (size_t i = 0; i < rows.size(); ++i)
    if (Usable(rows[i])) usable.push_back(i);
  for (size_t k = 0; k < usable.size(); ++k) {
    PointRow& row = rows[usable[k]];
    const size_t a = usable[k > 0 ? k - 1 : k];
    const size_t b = usable[k + 1 < usable.size() ? k + 1 : k];
    Eigen::Vector3d v = Eigen::Vector3d::Zero();
    if (a != b && rows[b].t - rows[a].t <= 2 * window) {
      v = (rows[b].estimate->p_enu_m - rows[a].estimate->p_enu_m) /
          ToSeconds(rows[b].t - rows[a].t);
    }
    std::vector<SystematicModel::ViewWeight> views;
    for (std::string name : row.cameras) {
      if (!name.empty() && name.back() == '~') name.pop_back();
      const int c = model.Index(name);
      if (c >= 0) views.push_back({c, pixel_sigma_px});
    }
    row.estimate->covariance_enu_m2 +=
        model.Covariance(row.estimate->p_enu_m, v, views, measured_size_m);
  }
}

JobResult RunJob(const std::vector<camera::CameraCalibration>& calibrations,
                 const std::vector<io::Track2d>& tracks, const site::Site& site,
                 const JobOptions& options) {
  if (const std::string m = options.Validate(); !m.empty()) {
    throw ConfigError("triangulate options: " + m);
  }
  JobResult result;
  std::vector<std::unique_ptr<camera::Camera>> owned;
  std::vector<const camera::Camera*> cameras;
  std::vector<bool> used(calibrations.size(), false);
  std::vector<io::Track2d> corrected = tracks;
  for (io::Track2d& t : corrected) {
    size_t k = 0;
    while (k < calibrations.size() && calibrations[k].name != t.camera) ++k;
    if (k == calibrations.size()) {
      std::string names;
      for (const auto& c : calibrations) names += (names.empty() ? "" : ", ") + c.name;
      throw ConfigError(fmt::format("track of camera '{}' has no calibration (calibrations: {})",
                                    t.camera, names.empty() ? "none" : names));
    }
    const camera::CameraCalibration& cal = calibrations[k];
    const double mismatch = OriginMismatchM(cal, site);
    if (mismatch > options.max_origin_mismatch_m) {
      throw ConfigError(fmt::format(
          "calibration '{}' is in an ENU frame about ({:.9f}, {:.9f}, {:.3f} m) but {} uses "
          "({:.9f}, {:.9f}, {:.3f} m): origins {:.3f} m apart (limit {:.3f} m); recalibrate in the "
          "site's frame",
          cal.name, cal.frame_origin.lat_deg, cal.frame_origin.lon_deg,
          cal.frame_origin.h_ellipsoid_m, site.source, site.Frame().origin().lat_deg,
          site.Frame().origin().lon_deg, site.Frame().origin().h_ellipsoid_m, mismatch,
          options.max_origin_mismatch_m));
    }
    used[k] = true;
    if (options.apply_clock_offsets && cal.fit.clock_offset_s != 0.0) {
      const TimeNs offset = FromSecondsOrThrow(cal.fit.clock_offset_s,
                                               "camera '" + cal.name + "': [fit] clock_offset_s");
      for (io::Observation2d& o : t.obs) o.t += offset;
      result.warnings.push_back(
          fmt::format("camera '{}': stamps shifted by its clock offset {:+.4f} s", cal.name,
                      cal.fit.clock_offset_s));
    }
    owned.push_back(cal.MakeCamera());
    cameras.push_back(owned.back().get());
  }
  for (size_t k = 0; k < calibrations.size(); ++k) {
    if (!used[k]) {
      result.warnings.push_back(
          fmt::format("calibration '{}' has no track; not used", calibrations[k].name));
    }
  }
  result.paired = PairByTime(corrected, options.pairing);
  result.rows = TriangulateInstants(result.paired, cameras, options.method, options.pixel_sigma_px,
                                    options.triangulation);
  if (options.systematic_uncertainty) {
    std::vector<camera::CameraCalibration> used_cals;
    for (size_t k = 0; k < calibrations.size(); ++k)
      if (used[k]) used_cals.push_back(calibrations[k]);
    result.measured_size_m = MeasuredSizeM(result.rows, corrected, cameras);
    AddSystematicCovariance(SystematicModel(used_cals, options.centroid_offset),
                            options.pixel_sigma_px, result.measured_size_m, result.rows);
  }
  result.summary = Summarise(result.rows);
  return result;
}

std::string FormatSummary(const PointsSummary& s, int rejected_input_lines) {
  return fmt::format(
      "rows {}: 3-D points {} (of which small intersection angle {}), monocular {}, inconsistent "
      "{}, failed {}\n"
      "median σ E/N/U {:.3f} / {:.3f} / {:.3f} m, median reprojection residual {:.3f} px\n"
      "rejected input lines {}\n",
      s.rows, s.points, s.small_angle, s.monocular, s.inconsistent, s.failed, s.median_sigma_e_m,
      s.median_sigma_n_m, s.median_sigma_u_m, s.median_reproj_rms_px, rejected_input_lines);
}

}  // namespace deptrack::triangulate

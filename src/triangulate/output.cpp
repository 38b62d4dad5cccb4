#include "deptrack/triangulate/output.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cassert>
#include <fstream>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"

namespace deptrack::triangulate {
namespace {

bool HasPoint(const PointRow& r) {
  return r.estimate && r.estimate->status != Status::kBehindCamera &&
         r.estimate->status != Status::kDegenerate;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double hi = v[mid];
  if (v.size() % 2 == 1) return hi;
  const double lo = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lo + hi);
}

std::string Join(const std::vector<std::string>& names) {
  std::string s;
  for (const std::string& n : names) s += (s.empty() ? "" : "+") + n;
  return s;
}

}  // namespace

std::string PointRow::status() const {
  return estimate ? std::string(ToString(estimate->status)) : std::string("monocular");
}

std::vector<PointRow> TriangulateInstants(const PairedTracks& paired,
                                          const std::vector<const camera::Camera*>& cameras,
                                          Method method, double pixel_sigma_px,
                                          const Options& opts) {
  assert(cameras.size() == paired.cameras.size());
  assert(pixel_sigma_px > 0.0);
  std::vector<PointRow> rows;
  rows.reserve(paired.instants.size());
  std::vector<View> views;
  for (const Instant& inst : paired.instants) {
    PointRow row;
    row.t = inst.t;
    row.method = method;
    views.clear();
    for (size_t k = 0; k < inst.samples.size(); ++k) {
      const CameraSample& s = inst.samples[k];
      if (!s.present()) continue;
      row.cameras.push_back(paired.cameras[k] + (s.kind == SampleKind::kInterpolated ? "~" : ""));
      const double sigma = s.sigma_px > 0 ? s.sigma_px : pixel_sigma_px;
      views.push_back({cameras[k], s.px, sigma * s.sigma_scale, paired.cameras[k]});
    }
    if (views.size() >= 2) row.estimate = Triangulate(views, method, opts);
    rows.push_back(std::move(row));
  }
  return rows;
}

std::string PointsCsvHeader() {
  return "utc,e_m,n_m,u_m,lat_deg,lon_deg,h_ellipsoid_m,along_m,cross_m,height_above_runway_m,"
         "sigma_e_m,sigma_n_m,sigma_u_m,cameras,method,intersection_angle_deg,reproj_rms_px,"
         "status";
}

std::string PointsCsv(const std::vector<PointRow>& rows, TimeBase base,
                      const geo::LocalFrame& frame, const geo::RunwayFrame& runway) {
  std::string out = PointsCsvHeader() + "\n";
  for (const PointRow& r : rows) {
    const std::string utc = FormatUtc(r.t, base);
    const std::string cams = Join(r.cameras);
    if (!HasPoint(r)) {
      // 13 empty numeric fields: e..sigma_u; angle and rms also empty.
      out += fmt::format("{},,,,,,,,,,,,,{},{},,,{}\n", utc, cams,
                         r.estimate ? ToString(r.method) : "", r.status());
      continue;
    }
    const Estimate& e = *r.estimate;
    const Eigen::Vector3d& p = e.p_enu_m;
    const geo::Lla lla = frame.LlaFromEnu(p);
    const geo::RunwayCoords rc = runway.FromEnu(p);
    const Eigen::Vector3d sig = e.SigmaEnuM();
    const auto sigma = [&](int i) {
      return e.has_covariance ? fmt::format("{:.3f}", sig(i)) : std::string();
    };
    out += fmt::format(
        "{},{:.3f},{:.3f},{:.3f},{:.9f},{:.9f},{:.3f},{:.3f},{:.3f},{:.3f},{},{},{},{},{},{:.5f},"
        "{:.4f},{}\n",
        utc, p.x(), p.y(), p.z(), lla.lat_deg, lla.lon_deg, lla.h_ellipsoid_m, rc.along_m,
        rc.cross_m, rc.height_m, sigma(0), sigma(1), sigma(2), cams, ToString(r.method),
        e.intersection_angle_deg, e.reproj_rms_px, r.status());
  }
  return out;
}

void WritePointsCsv(const std::string& path, const std::vector<PointRow>& rows, TimeBase base,
                    const geo::LocalFrame& frame, const geo::RunwayFrame& runway) {
  files::WriteFileAtomically(path, PointsCsv(rows, base, frame, runway));
}

PointsSummary Summarise(const std::vector<PointRow>& rows) {
  PointsSummary s;
  s.rows = static_cast<int>(rows.size());
  std::vector<double> se, sn, su, rms;
  for (const PointRow& r : rows) {
    if (!r.estimate) {
      ++s.monocular;
      continue;
    }
    const Status st = r.estimate->status;
    if (st == Status::kInconsistent) {
      ++s.inconsistent;
      continue;
    }
    if (st != Status::kOk && st != Status::kSmallAngle) {
      ++s.failed;
      continue;
    }
    ++s.points;
    if (st == Status::kSmallAngle) ++s.small_angle;
    rms.push_back(r.estimate->reproj_rms_px);
    if (r.estimate->has_covariance) {
      const Eigen::Vector3d sig = r.estimate->SigmaEnuM();
      se.push_back(sig(0));
      sn.push_back(sig(1));
      su.push_back(sig(2));
    }
  }
  s.median_sigma_e_m = Median(se);
  s.median_sigma_n_m = Median(sn);
  s.median_sigma_u_m = Median(su);
  s.median_reproj_rms_px = Median(rms);
  return s;
}

}  // namespace deptrack::triangulate

#include "deptrack/fusion/output.hpp"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <system_error>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"

namespace deptrack::fusion {

std::string FusedCsvHeader() {
  return "utc,e_m,n_m,u_m,lat_deg,lon_deg,h_ellipsoid_m,along_m,cross_m,height_above_runway_m,"
         "sigma_e_m,sigma_n_m,sigma_u_m,ve_mps,vn_mps,vu_mps,segment,cameras,status,size_m,"
         "cov_en_m2,cov_eu_m2,cov_nu_m2,sigma_ve_mps,sigma_vn_mps,sigma_vu_mps";
}

std::vector<bool> StereoSupported(const std::vector<FusedState>& states, double window_s) {
  // Camera names of each state ("master+remote" → {master, remote}).
  std::vector<std::vector<std::string>> names(states.size());
  for (size_t i = 0; i < states.size(); ++i) {
    std::string_view c = states[i].cameras;
    while (!c.empty()) {
      const size_t plus = c.find('+');
      names[i].emplace_back(c.substr(0, plus));
      c = plus == std::string_view::npos ? std::string_view() : c.substr(plus + 1);
    }
  }
  const TimeNs window = FromSeconds(window_s);
  std::vector<bool> out(states.size(), false);
  // [lo, hi) is the states within ±window of state i; both only advance.
  size_t lo = 0, hi = 0;
  for (size_t i = 0; i < states.size(); ++i) {
    while (states[i].t - states[lo].t > window) ++lo;
    while (hi < states.size() && states[hi].t - states[i].t <= window) ++hi;
    const std::string* first = nullptr;
    for (size_t j = lo; j < hi && !out[i]; ++j) {
      if (states[j].segment != states[i].segment) continue;
      for (const auto& n : names[j]) {
        if (!first) first = &n;
        if (n != *first) out[i] = true;
      }
    }
  }
  return out;
}

std::string FusedCsv(const std::vector<FusedState>& states, const geo::LocalFrame& frame,
                     const geo::RunwayFrame& runway, TimeBase base, std::string_view kind) {
  if (kind != "filtered" && kind != "smoothed")
    throw InputError(
        fmt::format("fused CSV: kind must be 'filtered' or 'smoothed' (is '{}')", kind));
  std::string out = FusedCsvHeader() + "\n";
  const std::vector<bool> stereo = StereoSupported(states, kStereoWindowS);
  const std::string mono = std::string(kind) + "_mono";
  for (size_t k = 0; k < states.size(); ++k) {
    const FusedState& s = states[k];
    const Eigen::Vector3d& p = s.p_enu_m;
    const geo::Lla lla = frame.LlaFromEnu(p);
    const geo::RunwayCoords rc = runway.FromEnu(p);
    // A covariance diagonal can only be negative by rounding; clamp to 0.
    const auto sigma = [&](int i) { return std::sqrt(std::max(0.0, s.p_cov_m2(i, i))); };
    const auto sigma_v = [&](int i) { return std::sqrt(std::max(0.0, s.v_cov(i, i))); };
    // Same precision as the points CSV: millimetres, 1e-9 degrees.
    out += fmt::format(
        "{},{:.3f},{:.3f},{:.3f},{:.9f},{:.9f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},"
        "{:.3f},{:.3f},{:.3f},{},{},{},{},{:.6g},{:.6g},{:.6g},{:.4f},{:.4f},{:.4f}\n",
        FormatUtc(s.t, base), p.x(), p.y(), p.z(), lla.lat_deg, lla.lon_deg, lla.h_ellipsoid_m,
        rc.along_m, rc.cross_m, rc.height_m, sigma(0), sigma(1), sigma(2), s.v_enu_mps.x(),
        s.v_enu_mps.y(), s.v_enu_mps.z(), s.segment, s.cameras,
        stereo[k] ? std::string(kind) : mono,
        s.size_m > 0 ? fmt::format("{:.1f}", s.size_m) : std::string(), s.p_cov_m2(0, 1),
        s.p_cov_m2(0, 2), s.p_cov_m2(1, 2), sigma_v(0), sigma_v(1), sigma_v(2));
  }
  return out;
}

void WriteFusedCsv(const std::string& path, const std::vector<FusedState>& states,
                   const geo::LocalFrame& frame, const geo::RunwayFrame& runway, TimeBase base,
                   std::string_view kind) {
  files::WriteFileAtomically(path, FusedCsv(states, frame, runway, base, kind));
}

}  // namespace deptrack::fusion

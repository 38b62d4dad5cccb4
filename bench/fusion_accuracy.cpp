// Fusion accuracy on the simulated KOKC 17R departure (sim::MakeScenario with
// default options: a 737-like departure with a left turn, 15 Hz cameras 17 ms
// out of phase, 0.5 px centroid noise, 1 % gross 40 px outliers, camera clocks
// 0.25 s behind GPS). The filter gets the TRUE cameras, and the stamps
// corrected by the clock offset. Per range bin (horizontal distance from the
// midpoint of the two cameras): horizontal and vertical SD and RMS of the
// error of raw per-frame optimal triangulation (pairs by time, the other
// camera interpolated), of the filtered and of the smoothed track, beside the
// Cramér-Rao σ of a single stereo frame; for the constant-velocity and
// constant-acceleration models, then a sweep of the process noise.
//
// Horizontal SD is sqrt(var dE + var dN), horizontal RMS sqrt(mean(dE²+dN²));
// vertical from dU. CRB: sqrt(mean over the bin of the bound's variances).
//
// Usage: fusion_accuracy [--site FILE] [--seed S]
#include <fmt/core.h>

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "deptrack/fusion/filter.hpp"
#include "deptrack/sim/scenario.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/triangulate/output.hpp"
#include "deptrack/triangulate/pairing.hpp"
#include "deptrack/triangulate/triangulate.hpp"

namespace {

namespace fu = deptrack::fusion;
namespace tri = deptrack::triangulate;
using deptrack::TimeNs;

constexpr double kEdges[] = {500, 1000, 2000, 3000, 5000};
constexpr int kBins = 4;

struct Acc {
  std::vector<Eigen::Vector3d> err;
  double crb_h2 = 0, crb_v2 = 0;
  int n_crb = 0;
  double nees = 0;
  int n_nees = 0;
};

struct Row {
  int n = 0;
  double h_sd = 0, h_rms = 0, v_sd = 0, v_rms = 0;
};

Row Summarise(const Acc& a) {
  Row r;
  r.n = static_cast<int>(a.err.size());
  if (r.n < 2) return r;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero(), ms = Eigen::Vector3d::Zero();
  for (const auto& e : a.err) {
    mean += e / r.n;
    ms += e.cwiseAbs2() / r.n;
  }
  Eigen::Vector3d var = Eigen::Vector3d::Zero();
  for (const auto& e : a.err) var += (e - mean).cwiseAbs2() / (r.n - 1);
  r.h_sd = std::sqrt(var(0) + var(1));
  r.h_rms = std::sqrt(ms(0) + ms(1));
  r.v_sd = std::sqrt(var(2));
  r.v_rms = std::sqrt(ms(2));
  return r;
}

struct Setup {
  deptrack::site::Site site;
  deptrack::sim::Scenario sc;
  std::vector<std::unique_ptr<deptrack::camera::Camera>> owned;
  std::vector<const deptrack::camera::Camera*> cams;
  std::vector<std::string> names;
  std::vector<fu::PixelMeasurement> meas;
  std::vector<deptrack::io::Track2d> tracks;  // stamps corrected to GPS
  std::vector<std::vector<TimeNs>> times;     // per camera, sorted
  Eigen::Vector2d boxes_en = Eigen::Vector2d::Zero();
  double sigma_px = 0.5;
};

// Every camera has a measurement within 0.2 s of t (else t is in a stretch
// seen by one camera, where depth comes from the motion model alone).
bool StereoCovered(const Setup& s, TimeNs t) {
  for (const auto& times : s.times) {
    const auto it = std::lower_bound(times.begin(), times.end(), t - deptrack::FromSeconds(0.2));
    if (it == times.end() || *it > t + deptrack::FromSeconds(0.2)) return false;
  }
  return true;
}

int Bin(const Setup& s, const Eigen::Vector3d& p) {
  const double r = (p.head<2>() - s.boxes_en).norm();
  for (int b = 0; b < kBins; ++b)
    if (r >= kEdges[b] && r < kEdges[b + 1]) return b;
  return -1;
}

void AddState(const Setup& s, Acc* acc, const fu::FusedState& st) {
  const Eigen::Vector3d truth =
      deptrack::sim::InterpolateState(s.sc.departure.states, st.t).p_enu_m;
  const int b = Bin(s, truth);
  if (b < 0) return;
  const Eigen::Vector3d e = st.p_enu_m - truth;
  acc[b].err.push_back(e);
  acc[b].nees += e.dot(st.p_cov_m2.inverse() * e);
  ++acc[b].n_nees;
}

void PrintTable(const char* title, const Acc* raw, const Acc* filt, const Acc* smooth) {
  fmt::print("## {}\n\n", title);
  fmt::print(
      "| range km | n raw | CRB h | raw h SD | raw h RMS | filt h SD | filt h RMS | smooth h SD | "
      "smooth h RMS | CRB v | raw v SD | raw v RMS | filt v SD | filt v RMS | smooth v SD | "
      "smooth v RMS | NEES filt | NEES smooth |\n");
  std::string sep = "|---|";
  for (int k = 0; k < 17; ++k) sep += "---:|";
  fmt::print("{}\n", sep);
  for (int b = 0; b < kBins; ++b) {
    const Row r = Summarise(raw[b]), f = Summarise(filt[b]), s = Summarise(smooth[b]);
    const double crb_h = raw[b].n_crb ? std::sqrt(raw[b].crb_h2 / raw[b].n_crb) : 0;
    const double crb_v = raw[b].n_crb ? std::sqrt(raw[b].crb_v2 / raw[b].n_crb) : 0;
    fmt::print(
        "| {:.1f}–{:.0f} | {} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | "
        "{:.3f} | {:.3f} | {:.3f} | {:.3f} | {:.3f} | {:.3f} | {:.3f} | {:.2f} | {:.2f} |\n",
        kEdges[b] / 1000, kEdges[b + 1] / 1000, r.n, crb_h, r.h_sd, r.h_rms, f.h_sd, f.h_rms,
        s.h_sd, s.h_rms, crb_v, r.v_sd, r.v_rms, f.v_sd, f.v_rms, s.v_sd, s.v_rms,
        filt[b].n_nees ? filt[b].nees / filt[b].n_nees : 0.0,
        smooth[b].n_nees ? smooth[b].nees / smooth[b].n_nees : 0.0);
  }
  fmt::print("\n");
}

struct Run {
  Acc filt[kBins], smooth[kBins];            // states where both cameras see the aircraft
  Acc mono_filt[kBins], mono_smooth[kBins];  // states in a one-camera stretch
  fu::FilterStats stats;
};

Run Fuse(const Setup& s, const fu::FilterOptions& o) {
  Run run;
  const fu::FusionResult r = fu::FuseOffline(s.cams, s.names, s.meas, o);
  run.stats = r.stats;
  for (size_t k = 0; k < r.filtered.size(); ++k) {
    const bool stereo = StereoCovered(s, r.filtered[k].t);
    AddState(s, stereo ? run.filt : run.mono_filt, r.filtered[k]);
    AddState(s, stereo ? run.smooth : run.mono_smooth, r.smoothed[k]);
  }
  return run;
}

}  // namespace

int main(int argc, char** argv) {
  std::string site_path = std::string(DEPTRACK_SOURCE_DIR) + "/config/kokc_17r.toml";
  deptrack::sim::ScenarioOptions so;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--site") {
      site_path = v;
    } else if (k == "--seed") {
      so.seed = std::strtoull(v.c_str(), nullptr, 10);
    } else {
      fmt::print(stderr, "unknown option {}\n", k);
      return 64;
    }
  }
  Setup s;
  s.site = deptrack::site::LoadSite(site_path);
  s.sc = deptrack::sim::MakeScenario(s.site, so);
  s.sigma_px = so.pixel_sigma_px;
  for (const auto& cal : s.sc.true_cameras) {
    s.owned.push_back(cal.MakeCamera());
    s.cams.push_back(s.owned.back().get());
    s.names.push_back(cal.name);
    s.boxes_en +=
        s.owned.back()->Center().head<2>() / static_cast<double>(s.sc.true_cameras.size());
  }
  const TimeNs offset = deptrack::FromSeconds(so.clock_offset_s);
  for (size_t c = 0; c < s.sc.departure.tracks.size(); ++c) {
    deptrack::io::Track2d t = s.sc.departure.tracks[c];
    for (auto& ob : t.obs) {
      ob.t += offset;
      if (ob.state == deptrack::io::DetectionState::kNone) continue;
      s.meas.push_back({ob.t, static_cast<int>(c), ob.px, s.sigma_px, ob.frame});
    }
    s.times.emplace_back();
    for (const auto& ob : t.obs) s.times.back().push_back(ob.t);
    s.tracks.push_back(std::move(t));
  }

  // Raw per-frame optimal triangulation (only points the triangulator calls ok).
  Acc raw[kBins];
  const auto paired = tri::PairByTime(s.tracks);
  const auto rows = tri::TriangulateInstants(paired, s.cams, tri::Method::kOptimal, s.sigma_px);
  int raw_flagged = 0;
  for (const auto& row : rows) {
    if (!row.estimate) continue;
    if (!row.estimate->ok()) {
      ++raw_flagged;
      continue;
    }
    const Eigen::Vector3d truth =
        deptrack::sim::InterpolateState(s.sc.departure.states, row.t).p_enu_m;
    const int b = Bin(s, truth);
    if (b < 0) continue;
    raw[b].err.push_back(row.estimate->p_enu_m - truth);
    if (const auto crb = tri::CramerRaoCovariance(s.cams, truth, s.sigma_px)) {
      raw[b].crb_h2 += (*crb)(0, 0) + (*crb)(1, 1);
      raw[b].crb_v2 += (*crb)(2, 2);
      ++raw[b].n_crb;
    }
  }

  fmt::print("# Fusion accuracy, simulated KOKC 17R departure ({})\n\n", s.site.name);
  fmt::print(
      "- scenario seed {}, {} measurements ({} + {}), {:.0f} Hz, pixel σ {} px, outliers {:.0f} "
      "%, clock offset {} s corrected; true cameras\n- raw: {} stereo instants, {} flagged by "
      "the triangulator (not ok) and left out\n- errors in metres; NEES = mean of eᵀP⁻¹e over "
      "position (3 expected)\n\n",
      so.seed, s.meas.size(), s.sc.departure.tracks[0].obs.size(),
      s.sc.departure.tracks.size() > 1 ? s.sc.departure.tracks[1].obs.size() : 0, so.frame_rate_hz,
      so.pixel_sigma_px, 100 * so.outlier_fraction, so.clock_offset_s, rows.size(), raw_flagged);

  fu::FilterOptions cv;
  cv.model = fu::MotionModel::kConstantVelocity;
  fu::FilterOptions ca = cv;
  ca.model = fu::MotionModel::kConstantAcceleration;
  for (const auto& [name, o] :
       {std::pair{"constant velocity", cv}, std::pair{"constant acceleration", ca}}) {
    const Run run = Fuse(s, o);
    const std::string title = fmt::format(
        "{} (accel_psd {} m²/s³, jerk_psd {} m²/s⁵): {} accepted, {} gated, {} "
        "resets, {} segments",
        name, o.accel_psd, o.jerk_psd, run.stats.accepted, run.stats.gated, run.stats.resets,
        run.stats.segments);
    PrintTable(title.c_str(), raw, run.filt, run.smooth);
    fmt::print("One-camera stretches of the same run (no raw triangulation there):\n\n");
    fmt::print(
        "| range km | n | filt h SD | filt h RMS | smooth h SD | smooth h RMS | filt v RMS | "
        "smooth v RMS | NEES filt |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for (int b = 0; b < kBins; ++b) {
      const Row f = Summarise(run.mono_filt[b]), m = Summarise(run.mono_smooth[b]);
      if (f.n == 0) continue;
      fmt::print(
          "| {:.1f}–{:.0f} | {} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.3f} | {:.3f} | {:.2f} |\n",
          kEdges[b] / 1000, kEdges[b + 1] / 1000, f.n, f.h_sd, f.h_rms, m.h_sd, m.h_rms, f.v_rms,
          m.v_rms, run.mono_filt[b].nees / run.mono_filt[b].n_nees);
    }
    fmt::print("\n");
  }

  fmt::print(
      "## Process-noise sweep (both cameras covered): smoothed h SD / v SD (m) and filtered NEES "
      "per bin\n\n");
  fmt::print("| model | psd | 0.5–1 km | 1–2 km | 2–3 km | 3–5 km | gated |\n");
  fmt::print("|---|---:|---|---|---|---|---:|\n");
  for (const auto model :
       {fu::MotionModel::kConstantVelocity, fu::MotionModel::kConstantAcceleration}) {
    for (const double psd : {0.03, 0.1, 0.3, 1.0, 3.0, 10.0}) {
      fu::FilterOptions o;
      o.model = model;
      o.accel_psd = psd;
      o.jerk_psd = psd;
      const Run run = Fuse(s, o);
      std::string cells;
      for (int b = 0; b < kBins; ++b) {
        const Row r = Summarise(run.smooth[b]);
        cells += fmt::format(" {:.2f} / {:.3f} / {:.1f} |", r.h_sd, r.v_sd,
                             run.filt[b].n_nees ? run.filt[b].nees / run.filt[b].n_nees : 0.0);
      }
      fmt::print("| {} | {} |{} {} |\n", fu::ToString(model), psd, cells, run.stats.gated);
    }
  }
  return 0;
}

// `deptrack evaluate`: a 3-D track (points, filtered or smoothed CSV)
// against a GPS truth track; with the 2-D tracks and a simulated video's
// per-frame truth, also the trackers' continuity and false tracks.
#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include <limits>

#include "app/checks.hpp"
#include "app/command.hpp"
#include "deptrack/analysis/evaluate.hpp"
#include "deptrack/analysis/tracking.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/video/stamps.hpp"

namespace deptrack::app {
namespace {

struct Options {
  std::string points, truth, site;
  std::vector<std::string> tracks;  // name=path
  std::vector<std::string> frames;  // name=path of a stamps sidecar with truth columns
  double max_range_m = std::numeric_limits<double>::infinity();
  bool include_monocular = false;
  analysis::TrackingOptions tracking;
};

// The per-frame truth of one camera's video; each frame's range is the
// distance from the camera's lens (as installed) to the GPS truth at the
// frame's stamp (camera clock: a clock offset of a fraction of a second
// moves a range by tens of metres, nothing at the scale of the bands).
analysis::CameraTruth FrameTruth(const std::string& camera, const std::string& path,
                                 const site::Site& site, const io::TruthTrack& gps) {
  Eigen::Vector3d lens = Eigen::Vector3d::Zero();
  bool installed = false;
  for (const auto& g : site::ComputeInstallationGeometry(site).cameras) {
    if (g.name == camera) {
      lens = g.position_enu_m;
      installed = true;
    }
  }
  const auto frame = site.Frame();
  auto r = video::ReadFrameStamps(path);
  for (const auto& d : r.rejected) spdlog::warn("{}", d.str());
  analysis::CameraTruth t;
  t.camera = camera;
  for (const auto& s : r.value) {
    if (!s.truth)
      throw InputError(path +
                       ": has no truth columns (visible,u_true_px,v_true_px,area_true_px)"
                       "; only a simulated video's sidecar has them");
    double range_m = -1.0;
    if (installed) {
      if (const auto p = io::InterpolateTruthEnu(gps, frame, s.utc)) range_m = (*p - lens).norm();
    }
    t.frames.push_back({s.frame,
                        s.utc,
                        s.truth->visible,
                        {s.truth->u_px, s.truth->v_px},
                        s.truth->area_px,
                        s.truth->whole,
                        range_m});
  }
  return t;
}

int Run(const Options& o) {
  const auto site = site::LoadSite(o.site);
  const auto points = analysis::ReadPointsCsv(o.points, o.include_monocular);
  const auto truth = io::ReadTruthCsv(
      o.truth, site.geoid_separation_given ? std::optional(site.geoid_separation_m) : std::nullopt);
  for (const auto& d : points.rejected) spdlog::warn("{}", d.str());
  for (const auto& d : truth.rejected) spdlog::warn("{}", d.str());
  const auto ev = analysis::Evaluate(points.value, truth.value, site.Frame(), site.Runway(),
                                     {0, 1000, 2000, 3000, 5000, 8000, 20000}, o.max_range_m);
  fmt::print("{}: {} rows, {} with a 3-D point evaluated", o.points, points.value.rows,
             points.value.points.size());
  if (points.value.monocular_rows > 0)
    fmt::print(" ({} supported by one camera only{})", points.value.monocular_rows,
               o.include_monocular ? ", included" : ", left out: --include-monocular");
  fmt::print("\n");
  fmt::print("{}", analysis::FormatEvaluation(ev));

  if (!o.tracks.empty() || !o.frames.empty()) {
    std::vector<io::Track2d> tracks;
    std::vector<analysis::CameraTruth> frame_truth;
    for (const auto& spec : o.tracks) {
      const auto [name, path] = SplitNamePath(spec, "--track2d");
      auto r = io::ReadTrack2dCsv(path, name);
      for (const auto& d : r.rejected) spdlog::warn("{}", d.str());
      tracks.push_back(std::move(r.value));
    }
    for (const auto& spec : o.frames) {
      const auto [name, path] = SplitNamePath(spec, "--frames");
      frame_truth.push_back(FrameTruth(name, path, site, truth.value));
    }
    const auto te = analysis::EvaluateTracking(tracks, frame_truth, o.tracking);
    fmt::print(
        "\n2-D tracking against the per-frame truth (aircraft >= {:.0f} px and wholly in view "
        "in every camera):\n{}",
        o.tracking.min_area_px, analysis::FormatTracking(te));
  }
  if (ev.n_points == 0) {
    spdlog::error(
        "{}: no 3-D point could be compared with the truth in {} (no common time, or "
        "every point beyond --max-range)",
        o.points, o.truth);
    return kExitDataErr;
  }
  return kExitOk;
}

const bool kRegistered = RegisterCommand(
    "evaluate", "Compare a 3-D track (and 2-D tracks) with the truth", [](CLI::App& sub) {
      auto o = std::make_shared<Options>();
      sub.add_option("--points", o->points,
                     "points CSV of `deptrack triangulate`, or filtered/smoothed CSV of replay")
          ->required()
          ->check(CLI::ExistingFile);
      sub.add_option("--truth", o->truth, "GPS truth CSV")->required()->check(CLI::ExistingFile);
      sub.add_option("--site", o->site, "site file (frame origin, runway)")
          ->required()
          ->check(CLI::ExistingFile);
      sub.add_option("--max-range", o->max_range_m,
                     "leave out points whose true horizontal range from the origin exceeds "
                     "this, metres")
          ->check(checks::Real({0, 1e6, true, false}, "m"));
      sub.add_flag("--include-monocular", o->include_monocular,
                   "also evaluate fused states only one camera supported (range from the "
                   "motion model)");
      sub.add_option("--track2d", o->tracks, "NAME=PATH of a camera's 2-D track (replay output)");
      sub.add_option("--frames", o->frames,
                     "NAME=PATH of a simulated video's stamps sidecar (per-frame truth)");
      sub.add_option("--min-area", o->tracking.min_area_px,
                     "continuity counts frames where the aircraft covers at least this many "
                     "pixels in every camera")
          ->capture_default_str()
          ->check(checks::Real(0, 16384.0 * 16384.0, "px"));
      sub.add_option("--match-px", o->tracking.match_px,
                     "a detection this close to the true position is correct, pixels")
          ->capture_default_str()
          ->check(checks::Real({0, 16384, true, false}, "px"));
      return [o] { return Run(*o); };
    });

}  // namespace
}  // namespace deptrack::app

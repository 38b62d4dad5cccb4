// `deptrack triangulate`: calibrated cameras + 2-D tracks → 3-D point CSV.
#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include <memory>

#include "app/checks.hpp"
#include "app/command.hpp"
#include "deptrack/calib/site_consistency.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/io/dissertation_csv.hpp"
#include "deptrack/triangulate/job.hpp"

namespace deptrack::app {
namespace {

struct Options {
  std::vector<std::string> calibs;
  std::vector<std::string> tracks;  // name=path
  std::string dissertation_csv;
  std::string combined_csv, columns;
  double row_rate = 0.0;
  std::string site = std::string(DEPTRACK_SOURCE_DIR) + "/config/kokc_17r.toml";
  std::string method = "optimal";
  double pixel_sigma_px = 0.5;
  double max_gap_s = 0.1;
  std::string out;
  bool ignore_clock_offset = false;
};

int Run(const Options& o) {
  std::vector<files::NamedPath> inputs;
  AddPaths(inputs, "--calib", o.calibs);
  AddPaths(inputs, "--track", o.tracks, true);
  AddPaths(inputs, "--dissertation-csv", {o.dissertation_csv});
  AddPaths(inputs, "--combined", {o.combined_csv});
  AddPaths(inputs, "--site", {o.site});
  files::RefuseOutputsOverInputs(inputs, {{"--out", o.out}});
  files::EnsureWritableDirectory(files::ParentDirectory(o.out), "--out");
  std::vector<camera::CameraCalibration> cals;
  for (const std::string& path : o.calibs) cals.push_back(camera::LoadCalibration(path));
  std::vector<io::Track2d> tracks;
  std::vector<Diagnostic> rejected;
  for (const std::string& spec : o.tracks) {
    const auto [name, path] = SplitNamePath(spec, "--track");
    auto r = io::ReadTrack2dCsv(path, name);
    tracks.push_back(std::move(r.value));
    rejected.insert(rejected.end(), r.rejected.begin(), r.rejected.end());
  }
  std::vector<std::string> warnings;
  if (!o.dissertation_csv.empty()) {
    io::DissertationLayout layout;
    layout.row_rate = o.row_rate;
    auto r = io::ReadDissertationCsv(o.dissertation_csv, layout);
    tracks.push_back(std::move(r.value.master));
    tracks.push_back(std::move(r.value.remote));
    rejected.insert(rejected.end(), r.rejected.begin(), r.rejected.end());
    warnings.insert(warnings.end(), r.warnings.begin(), r.warnings.end());
  }
  if (!o.combined_csv.empty()) {
    // The truth columns are not used here (evaluate compares against truth).
    io::CombinedOptions co;
    co.row_rate = o.row_rate;
    if (!o.columns.empty()) co.columns = io::SplitColumnNames(o.columns);
    auto r = io::ReadCombinedCsv(o.combined_csv, co);
    for (auto* t : {&r.value.tracks.master, &r.value.tracks.remote})
      if (!t->obs.empty()) tracks.push_back(std::move(*t));
    rejected.insert(rejected.end(), r.rejected.begin(), r.rejected.end());
    warnings.insert(warnings.end(), r.warnings.begin(), r.warnings.end());
  }
  if (tracks.empty())
    throw InputError("give --track NAME=PATH (twice), --dissertation-csv or --combined");
  for (const Diagnostic& d : rejected) spdlog::warn("rejected {}", d.str());
  for (const std::string& w : warnings) spdlog::warn("{}", w);

  triangulate::JobOptions jo;
  jo.method = triangulate::ParseMethod(o.method, "--method");
  jo.pixel_sigma_px = o.pixel_sigma_px;
  jo.pairing.max_gap = FromSeconds(o.max_gap_s);
  jo.apply_clock_offsets = !o.ignore_clock_offset;
  const site::Site site = site::LoadSite(o.site);
  for (size_t i = 0; i < cals.size(); ++i)
    calib::CheckCalibrationAgainstSite(cals[i], o.calibs[i], site);
  const triangulate::JobResult res = triangulate::RunJob(cals, tracks, site, jo);
  for (const std::string& w : res.warnings) spdlog::warn("{}", w);
  triangulate::WritePointsCsv(o.out, res.rows, res.paired.base, site.Frame(), site.Runway());
  fmt::print("{}wrote {}\n",
             triangulate::FormatSummary(res.summary, static_cast<int>(rejected.size())), o.out);
  return kExitOk;
}

const bool kRegistered = RegisterCommand(
    "triangulate", "3-D points from calibrated cameras' 2-D tracks (CSV out)", [](CLI::App& sub) {
      auto o = std::make_shared<Options>();
      sub.add_option("--calib", o->calibs, "Calibration file (TOML), once per camera")->required();
      sub.add_option("--track", o->tracks, "NAME=PATH of a camera's 2-D track CSV");
      sub.add_option("--dissertation-csv", o->dissertation_csv,
                     "Both cameras' tracks in the dissertation's Appendix C layout");
      sub.add_option("--combined", o->combined_csv,
                     "Both cameras' tracks from a calibration-flight CSV with GPS truth columns "
                     "(Appendix C1 layout; the truth is ignored)");
      sub.add_option("--row-rate", o->row_rate,
                     "Rows per second under one repeated time stamp in --dissertation-csv or "
                     "--combined (e.g. 5); spreads them at 1/rate s (0 = report repeats)")
          ->check(checks::Real(0, io::kMaxRowRate, "rows/s"));
      sub.add_option("--columns", o->columns,
                     "Column names of the --combined file in file order (see calibrate --columns)")
          ->check(checks::CombinedColumns());
      sub.add_option("--site", o->site, "Site file (runway frame; ENU origin must match)")
          ->capture_default_str();
      sub.add_option("--method", o->method, "optimal, linear or midpoint")->capture_default_str();
      sub.add_option("--pixel-sigma", o->pixel_sigma_px, "Centroid noise σ, pixels")
          ->capture_default_str()
          ->check(checks::Real({0, 100, true, false}, "px"));
      sub.add_option("--max-gap", o->max_gap_s, "Longest interpolation bracket, seconds")
          ->capture_default_str()
          ->check(checks::Real(0, 60, "s"));
      sub.add_option("--out", o->out, "Output point CSV")->required();
      sub.add_flag("--ignore-clock-offset", o->ignore_clock_offset,
                   "Do not shift the stamps by the calibrations' clock offsets");
      return [o] { return Run(*o); };
    });

}  // namespace
}  // namespace deptrack::app

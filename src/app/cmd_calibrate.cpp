// `deptrack calibrate`: fit one camera from GPS-truth flights and the site
// file's survey and hardware priors; print the report; write the
// calibration file. Exit 65 when the data cannot determine the camera.
#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "app/checks.hpp"
#include "app/command.hpp"
#include "deptrack/calib/calibrate.hpp"
#include "deptrack/calib/inputs.hpp"
#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/io/dissertation_csv.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::app {
namespace {

struct CalibrateArgs {
  std::string site_path, camera, out, robust = "huber";
  std::vector<std::string> truth, track, dissertation, combined;
  double row_rate = 0.0;
  std::string columns;
  std::optional<double> geoid_separation_m;
  bool no_position_prior = false, no_hardware_prior = false, print_options = false;
  calib::CalibrationOptions options;
};

// The k-th --truth belongs to the k-th camera file (--track or
// --dissertation-csv) in command-line order.
std::vector<calib::FlightFiles> PairFiles(const CalibrateArgs& a, const CLI::App& sub) {
  std::vector<calib::FlightFiles> files;
  size_t n_track = 0, n_diss = 0;
  for (const CLI::Option* opt : sub.parse_order()) {
    if (opt->get_name() == "--track" && n_track < a.track.size()) {
      files.push_back({"", a.track[n_track++], false});
    } else if (opt->get_name() == "--dissertation-csv" && n_diss < a.dissertation.size()) {
      files.push_back({"", a.dissertation[n_diss++], true});
    }
  }
  if (files.empty() && a.combined.empty())
    throw InputError("calibrate: give at least one --track, --dissertation-csv or --combined");
  if (files.size() != a.truth.size()) {
    throw InputError(
        fmt::format("calibrate: {} camera file(s) but {} --truth file(s); give one "
                    "--truth per flight, in the same order",
                    files.size(), a.truth.size()));
  }
  for (size_t i = 0; i < files.size(); ++i) files[i].truth_csv = a.truth[i];
  return files;
}

int RunCalibrate(CalibrateArgs a, const CLI::App& sub) {
  const auto robust = calib::ParseRobustLoss(a.robust);
  if (!robust)
    throw ConfigError("--robust must be huber, cauchy or none, not \"" + a.robust + "\"");
  a.options.robust = *robust;
  a.options.use_position_prior = !a.no_position_prior;
  a.options.use_hardware_prior = !a.no_hardware_prior;
  if (const std::string problem = a.options.Validate(); !problem.empty()) {
    throw ConfigError("calibrate: " + problem);
  }
  if (a.print_options) fmt::print("# effective calibration options\n{}\n", a.options.Describe());
  if (!a.out.empty()) {
    std::vector<files::NamedPath> inputs;
    AddPaths(inputs, "--site", {a.site_path});
    AddPaths(inputs, "--truth", a.truth);
    AddPaths(inputs, "--track", a.track);
    AddPaths(inputs, "--dissertation-csv", a.dissertation);
    AddPaths(inputs, "--combined", a.combined);
    files::RefuseOutputsOverInputs(inputs, {{"--out", a.out}});
    files::EnsureWritableDirectory(files::ParentDirectory(a.out), "--out");
  }

  const site::Site site = site::LoadSite(a.site_path);
  std::optional<double> geoid = a.geoid_separation_m;
  if (!geoid && site.geoid_separation_given) geoid = site.geoid_separation_m;
  const auto files = PairFiles(a, sub);
  calib::FlightReadOptions read;
  read.row_rate = a.row_rate;
  if (!a.columns.empty()) read.columns = io::SplitColumnNames(a.columns);
  std::vector<Diagnostic> rejected;
  std::vector<std::string> warnings, summaries;
  auto flights = calib::LoadFlights(files, a.camera, geoid, read, &rejected, &warnings);
  for (const std::string& path : a.combined) {
    summaries.emplace_back();
    flights.push_back(calib::LoadCombinedFlight(path, a.camera, geoid, read, &rejected, &warnings,
                                                &summaries.back()));
  }
  for (const auto& d : rejected) fmt::print(stderr, "{} (line skipped)\n", d.str());
  for (const auto& w : warnings) spdlog::warn("{}", w);
  for (const auto& s : summaries) spdlog::info("{}", s);

  calib::CalibrationInput input =
      calib::MakeCalibrationInput(site, a.camera, std::move(flights), files, a.options);
  input.inputs.insert(input.inputs.end(), a.combined.begin(), a.combined.end());
  const calib::CalibrationResult result = calib::Calibrate(input, a.options);
  fmt::print("{}", calib::FormatReport(result.report));
  if (!result.ok()) {
    spdlog::error("camera {} was not calibrated: {}", a.camera,
                  result.report.refusal.empty() ? "see the report above" : result.report.refusal);
    return kExitDataErr;
  }
  if (!a.out.empty()) {
    camera::SaveCalibration(a.out, *result.calibration);
    fmt::print("wrote {}\n", a.out);
  }
  return kExitOk;
}

const bool kRegistered = RegisterCommand(
    "calibrate", "Fit a camera from GPS-truth flights; report residuals, σ and degeneracy",
    [](CLI::App& sub) {
      auto a = std::make_shared<CalibrateArgs>();
      auto& o = a->options;
      sub.add_option("--site", a->site_path, "Site file (TOML), e.g. config/kokc_17r.toml")
          ->required();
      sub.add_option("--camera", a->camera, "Camera of the site file, e.g. master")->required();
      sub.add_option("--truth", a->truth, "GPS truth CSV of a flight (one per flight, in order)");
      sub.add_option("--track", a->track, "2-D track CSV of a flight (pairs with a --truth)");
      sub.add_option("--dissertation-csv", a->dissertation,
                     "Dissertation two-camera CSV of a flight (pairs with a --truth)");
      sub.add_option(
          "--combined", a->combined,
          "Calibration-flight CSV with both cameras' pixels and the GPS truth in each row "
          "(Appendix C1 layout; needs no --truth)");
      sub.add_option(
             "--row-rate", a->row_rate,
             "Rows per second under one repeated time stamp in --combined and "
             "--dissertation-csv files (e.g. 5); spreads them at 1/rate s (0 = report repeats)")
          ->check(checks::Real(0, io::kMaxRowRate, "rows/s"));
      sub.add_option("--columns", a->columns,
                     "Column names of --combined files in file order, comma-separated (overrides a "
                     "header; default: the header, or " +
                         std::string(io::kDefaultCombinedColumns) + ")")
          ->check(checks::CombinedColumns());
      sub.add_option("--geoid-separation", a->geoid_separation_m,
                     "Geoid separation N, metres, for MSL truth heights (default: the site's)")
          ->check(checks::Real(-site::limits::kMaxGeoidSeparationM,
                               site::limits::kMaxGeoidSeparationM, "m"));
      sub.add_option("--method", o.method, "ceres | dissertation")->capture_default_str();
      sub.add_flag("--estimate-clock-offset", o.estimate_clock_offset,
                   "Estimate the video-to-GPS clock offset");
      sub.add_option("--clock-offset", o.clock_offset_s,
                     "Clock offset, s (video + offset = GPS); the search centre when estimated")
          ->capture_default_str()
          ->check(checks::Real(-86400, 86400, "s"));
      sub.add_option("--clock-search", o.clock_search_s, "Clock search range ±, s")
          ->capture_default_str()
          ->check(checks::Real({0, 60, true, false}, "s"));
      sub.add_flag("--no-position-prior", a->no_position_prior, "Do not use the surveyed position");
      sub.add_flag("--no-hardware-prior", a->no_hardware_prior,
                   "Do not use the nominal focal length, image centre and k = 0");
      sub.add_option("--position-sigma", o.position_sigma_m, "σ of the surveyed position, m")
          ->capture_default_str()
          ->check(checks::Real({0, 1000, true, false}, "m"));
      sub.add_option("--focal-sigma-frac", o.focal_sigma_frac, "σ of the focal length / nominal")
          ->capture_default_str()
          ->check(checks::Real({0, 1, true, false}));
      sub.add_option("--pp-sigma", o.principal_point_sigma_px, "σ of the principal point, px")
          ->capture_default_str()
          ->check(checks::Real({0, 10000, true, false}, "px"));
      sub.add_option("--robust", a->robust, "Robust loss: huber | cauchy | none")
          ->capture_default_str();
      sub.add_option("--robust-scale", o.robust_scale_px, "Robust loss scale, px")
          ->capture_default_str()
          ->check(checks::Real({0, 1000, true, false}, "px"));
      sub.add_option("--outlier-k", o.outlier_k, "Outlier threshold, in robust σ")
          ->capture_default_str()
          ->check(checks::Real(1, 100));
      sub.add_option("--pixel-sigma", o.pixel_sigma_px, "Pixel noise σ, px (0 = estimate)")
          ->capture_default_str()
          ->check(checks::Real(0, 100, "px"));
      sub.add_option("--out", a->out, "Calibration file to write (TOML)");
      sub.add_flag("--print-options", a->print_options, "Print the effective options");
      const CLI::App* self = &sub;
      return [a, self] { return RunCalibrate(*a, *self); };
    });

}  // namespace
}  // namespace deptrack::app

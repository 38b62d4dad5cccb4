// `deptrack replay`: recorded videos of the site's cameras → the tracking
// pipeline → 2-D tracks, raw triangulation, filtered and smoothed 3-D
// tracks and a summary.
#include <fmt/core.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>

#include "app/checks.hpp"
#include "app/command.hpp"
#include "core/toml_reader.hpp"
#include "deptrack/calib/site_consistency.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/pipeline/replay.hpp"
#include "deptrack/service/config.hpp"
#include "deptrack/video/stamps.hpp"

namespace deptrack::app {
namespace {

struct Options {
  std::vector<std::string> calibs;
  std::vector<std::string> videos;  // name=path
  std::string site = std::string(DEPTRACK_SOURCE_DIR) + "/config/kokc_17r.toml";
  std::string config;
  std::string tracker_config;
  std::string plane = "green";
  std::string out = "out/replay";
  double pixel_sigma_px = 0.5;
  int queue_capacity = 16;
  bool realtime = false;
  bool progress = false;
  bool no_progress = false;
  bool ignore_clock_offset = false;
  bool configured_start_region = false;
  std::string aircraft_type = "unknown";
  bool no_systematic_sigma = false;
  CLI::App* app = nullptr;  // which options were given
  bool Given(const std::string& name) const { return app->get_option(name)->count() > 0; }
};

void PrintProgress(const pipeline::Progress& p) {
  std::string line = "\r";
  for (size_t i = 0; i < p.frames_read.size(); ++i) {
    const double total = static_cast<double>(std::max<std::int64_t>(p.expected_frames[i], 1));
    const double frac = std::min(1.0, static_cast<double>(p.frames_read[i]) / total);
    const int filled = static_cast<int>(frac * 20);
    line += fmt::format("[{}{}] {:>3.0f}%  ", std::string(filled, '#'),
                        std::string(20 - filled, '.'), 100 * frac);
  }
  line += fmt::format("{} states", p.states);
  std::fputs(line.c_str(), stderr);
  if (p.done) std::fputs("\n", stderr);
  std::fflush(stderr);
}

// The options given on the command line, over --config's tables: one
// reading of the computation, whether it comes from a file or from here.
toml::table Overrides(const Options& o) {
  toml::table pipeline, triangulation, sigma;
  if (o.Given("--plane")) pipeline.insert("plane", o.plane);
  if (o.Given("--configured-start-region")) pipeline.insert("runway_start_region", false);
  if (o.Given("--pixel-sigma")) pipeline.insert("pixel_sigma_px", o.pixel_sigma_px);
  if (o.Given("--queue-capacity")) pipeline.insert("frame_queue_capacity", o.queue_capacity);
  if (o.Given("--ignore-clock-offset")) triangulation.insert("apply_clock_offsets", false);
  if (o.Given("--aircraft-type")) sigma.insert("aircraft_type", o.aircraft_type);
  if (o.Given("--no-systematic-sigma")) sigma.insert("systematic", false);
  toml::table t{{"pipeline", pipeline}, {"triangulation", triangulation}, {"sigma", sigma}};
  if (!o.tracker_config.empty()) {
    const toml::table file =
        ParseTomlConfig(files::ReadTextFile(o.tracker_config, "tracker options file",
                                            files::kMaxConfigBytes, files::Kind::kConfig),
                        o.tracker_config);
    const toml::table* tracker = file.get_as<toml::table>("tracker");
    if (tracker == nullptr) throw ConfigError(o.tracker_config + ": no [tracker] table");
    t.insert("tracker", *tracker);
  }
  return t;
}

int Run(const Options& o) {
  pipeline::ReplayOptions ro;
  std::vector<files::NamedPath> inputs;
  AddPaths(inputs, "--calib", o.calibs);
  AddPaths(inputs, "--site", {o.site});
  AddPaths(inputs, "--config", {o.config});
  AddPaths(inputs, "--tracker-config", {o.tracker_config});
  for (const std::string& spec : o.videos) {
    auto [name, path] = SplitNamePath(spec, "--video");
    inputs.push_back({"--video", path});
    inputs.push_back({"--video sidecar", video::StampsPathFor(path)});
    ro.videos.push_back({std::move(name), std::move(path), ""});
  }
  // Before any work: the outputs must not replace an input, and the folder
  // must be writable (not discovered after the whole recording).
  std::vector<files::NamedPath> outputs;
  for (const std::string& f : pipeline::ReplayOutputFiles(o.out, ro))
    outputs.push_back({"--out", f});
  files::RefuseOutputsOverInputs(inputs, outputs);
  files::EnsureWritableDirectory(o.out, "--out");
  std::vector<camera::CameraCalibration> cals;
  for (const std::string& path : o.calibs) cals.push_back(camera::LoadCalibration(path));
  const site::Site site = site::LoadSite(o.site);
  for (size_t i = 0; i < cals.size(); ++i)
    calib::CheckCalibrationAgainstSite(cals[i], o.calibs[i], site);
  // A service configuration's own tables are passed over.
  ro.computation = pipeline::LoadComputation(o.config, Overrides(o), service::ServiceTables());
  ro.realtime = o.realtime;
  ro.out_dir = o.out;
  ro.calibration_files = o.calibs;
  const bool show = o.progress || (!o.no_progress && isatty(STDERR_FILENO));
  const auto r = pipeline::RunReplay(
      cals, site, ro,
      show ? std::function<void(const pipeline::Progress&)>(PrintProgress) : nullptr);
  for (const std::string& w : r.raw.warnings) spdlog::warn("{}", w);
  fmt::print("{}", r.summary);
  for (const auto& f : r.files) fmt::print("wrote {}\n", f);
  for (const auto& f : r.departure_folders) fmt::print("wrote departure {}\n", f);
  if (!r.pipeline.ok()) {
    for (const auto& c : r.pipeline.cameras)
      if (!c.error.empty()) spdlog::error("{}: {}", c.name, c.error);
    if (!r.pipeline.fusion_error.empty()) spdlog::error("fusion: {}", r.pipeline.fusion_error);
    if (r.pipeline.sink_errors > 0)
      spdlog::error("{} departure(s) could not be recorded: {}", r.pipeline.sink_errors,
                    r.pipeline.first_sink_error);
    return kExitDataErr;  // what was tracked before the error is written
  }
  return kExitOk;
}

const bool kRegistered = RegisterCommand(
    "replay", "Track a departure in recorded videos (2-D tracks, raw, filtered, smoothed 3-D)",
    [](CLI::App& sub) {
      auto o = std::make_shared<Options>();
      o->app = &sub;
      sub.add_option("--calib", o->calibs, "Calibration file (TOML), once per camera")->required();
      sub.add_option("--video", o->videos,
                     "NAME=PATH of a camera's video (stamps in PATH.stamps.csv), once per camera")
          ->required();
      sub.add_option("--site", o->site, "Site file")->capture_default_str();
      sub.add_option("--config", o->config,
                     "The computation's tables ([pipeline], [tracker], [association], [fusion], "
                     "[triangulation], [departure], [sigma]) from a departure folder's "
                     "configuration.toml or a service configuration; the options below replace "
                     "its keys where given");
      sub.add_option("--tracker-config", o->tracker_config,
                     "TOML file with a [tracker] table (config/tracker.toml)");
      sub.add_option("--plane", o->plane, "Image plane the tracker uses: green, red, blue, gray")
          ->capture_default_str()
          ->check(CLI::IsMember({"green", "red", "blue", "gray"}));
      sub.add_option("--pixel-sigma", o->pixel_sigma_px, "Centroid noise σ, pixels")
          ->capture_default_str()
          ->check(checks::Real({0, 100, true, false}, "px"));
      sub.add_option("--queue-capacity", o->queue_capacity, "Frames queued per camera")
          ->capture_default_str()
          ->check(checks::Integer(1, 4096, "frames"));
      sub.add_option("--out", o->out, "Output directory")->capture_default_str();
      sub.add_flag("--realtime", o->realtime, "Pace the videos to their stamps");
      sub.add_flag("--progress", o->progress, "Show a progress bar (default: on a terminal)");
      sub.add_flag("--no-progress", o->no_progress, "Never show a progress bar");
      sub.add_flag("--configured-start-region", o->configured_start_region,
                   "Start tracks in the tracker config's start region, not on the image of the "
                   "runway corridor");
      sub.add_option("--aircraft-type", o->aircraft_type,
                     "Aircraft type (unknown, seneca, 737, 747): bounds the offset of the "
                     "silhouette centroid from the aircraft's reference point in the σ")
          ->capture_default_str();
      sub.add_flag("--no-systematic-sigma", o->no_systematic_sigma,
                   "σ from the pixel noise only (no calibration, clock or centroid-offset terms)");
      sub.add_flag("--ignore-clock-offset", o->ignore_clock_offset,
                   "Do not shift the stamps by the calibrations' clock offsets");
      return [o] { return Run(*o); };
    });

}  // namespace
}  // namespace deptrack::app

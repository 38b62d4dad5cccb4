// `deptrack simulate`: writes a simulated data set (true cameras, GPS-truth
// calibration flights, a validation departure and every camera's 2-D track)
// for a site, so everything downstream can be run and measured without data.
#include <fmt/core.h>

#include "app/checks.hpp"
#include "app/command.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/sim/matrix.hpp"
#include "deptrack/sim/scenario.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::app {
namespace {

struct Options {
  std::string site = std::string(DEPTRACK_SOURCE_DIR) + "/config/kokc_17r.toml";
  std::string out = "out/sim";
  sim::ScenarioOptions scenario;
  bool video = false;
  sim::DepartureVideoOptions video_options;
  std::string matrix;  // a scenario matrix entry
  bool list_matrix = false;
};

int Run(Options o) {
  if (o.list_matrix) {
    fmt::print("{}", sim::DescribeMatrix());
    return kExitOk;
  }
  files::EnsureWritableDirectory(o.out, "--out");
  site::Site site;
  if (!o.matrix.empty()) {
    const auto& entry = sim::MatrixEntryByName(o.matrix);
    const auto seed = o.scenario.seed;
    o.scenario = entry.scenario;
    o.scenario.seed = seed;
    const auto max_seconds = o.video_options.max_seconds;
    o.video_options = entry.video;
    o.video_options.max_seconds = max_seconds;
    if (entry.installation) {
      // The generated site is written beside the data, and read back through
      // the loader like any site file.
      o.site = o.out + "/site.toml";
      const auto toml =
          sim::InstallationSiteToml(entry.name, *entry.installation, *entry.scenario.custom);
      files::WriteFileAtomically(o.site, toml);
      site = site::SiteFromToml(toml, o.site);
    } else {
      site = site::LoadSite(o.site);
    }
    fmt::print("scenario matrix entry {}: {}\n  site: {}\n", entry.name, entry.description, o.site);
  } else {
    site = site::LoadSite(o.site);
  }
  const auto scenario = sim::MakeScenario(site, o.scenario);
  const auto files = sim::WriteScenario(o.out, scenario, site);
  fmt::print("simulated {} calibration flights and a departure for {} ({} cameras)\n",
             scenario.calibration_flights.size(), site.name, site.cameras.size());
  auto describe = [](const sim::SimulatedFlight& f) {
    std::string s = fmt::format("  {:<10} {:>5} truth samples", f.name, f.truth.samples.size());
    for (const auto& t : f.tracks) s += fmt::format(", {} {} detections", t.camera, t.obs.size());
    return s;
  };
  for (const auto& f : scenario.calibration_flights) fmt::print("{}\n", describe(f));
  fmt::print("{}\n", describe(scenario.departure));
  fmt::print("wrote {} files to {}/\n", files.size(), o.out);
  if (o.video) {
    fmt::print("rendering the {} departure ({}) for every camera, codec {}...\n",
               o.scenario.custom ? "custom" : o.scenario.departure,
               scenario.departure_aircraft.name, o.video_options.codec);
    const auto videos =
        sim::WriteDepartureVideos(o.out, scenario, site, o.scenario, o.video_options);
    for (const auto& v : videos.videos) {
      size_t visible = 0, second = 0;
      for (const auto& t : v.truth) {
        visible += t.visible ? 1 : 0;
        second += t.second_visible ? 1 : 0;
      }
      fmt::print(
          "  {}: {} frames ({} with the aircraft in view), {:.2f} ms/frame rendering, "
          "{:.2f} ms/frame with encoding\n",
          v.video_path, v.frames.size(), visible, v.render_ms_per_frame, v.total_ms_per_frame);
      if (second > 0) fmt::print("    a second aircraft is in view in {} frames\n", second);
    }
    fmt::print("  truth at the video rate: {}\n", videos.truth_path);
  }
  return kExitOk;
}

const bool kRegistered = RegisterCommand(
    "simulate", "Write a simulated calibration + departure data set for a site", [](CLI::App& sub) {
      auto o = std::make_shared<Options>();
      auto* site_opt = sub.add_option("--site", o->site, "site file")
                           ->capture_default_str()
                           ->check(CLI::ExistingFile);
      sub.add_option("--matrix", o->matrix,
                     "an entry of the scenario matrix (see --list-matrix): its installation "
                     "(written to <out>/site.toml), departure, frame rate, look and video "
                     "options; --seed and --video-seconds still apply")
          ->check(CLI::IsMember([] {
            std::vector<std::string> names;
            for (const auto& e : sim::ScenarioMatrix()) names.push_back(e.name);
            return names;
          }()))
          ->excludes(site_opt);
      sub.add_flag("--list-matrix", o->list_matrix, "print the scenario matrix and exit");
      sub.add_option("--out", o->out, "output directory")->capture_default_str();
      sub.add_option("--seed", o->scenario.seed, "random seed")
          ->capture_default_str()
          ->check(checks::Integer(0, static_cast<long long>(sim::kMaxSeed)));
      sub.add_option("--pixel-sigma", o->scenario.pixel_sigma_px, "centroid noise, pixels")
          ->capture_default_str()
          ->check(checks::Real(0, 100, "px"));
      sub.add_option("--clock-offset", o->scenario.clock_offset_s,
                     "camera clock behind GPS, seconds")
          ->capture_default_str()
          ->check(checks::Real(-sim::kMaxClockOffsetS, sim::kMaxClockOffsetS, "s"));
      sub.add_option("--frame-rate", o->scenario.frame_rate_hz, "camera frame rate, Hz")
          ->capture_default_str()
          ->check(checks::Real(sim::kMinRateHz, sim::kMaxRateHz, "Hz"));
      sub.add_option("--outliers", o->scenario.outlier_fraction,
                     "fraction of detections with a gross error")
          ->capture_default_str()
          ->check(checks::Real({0, 0.5, false, true}));
      sub.add_option("--departure", o->scenario.departure,
                     "validation departure: default (737), seneca, turn (747 turning), hard "
                     "(737 with clouds, illumination step, birds, shake, a second aircraft, "
                     "a pole)")
          ->capture_default_str()
          ->check(CLI::IsMember(sim::KnownDepartures()));
      sub.add_flag("--video", o->video,
                   "also render each camera's departure video: <out>/departure_<camera>.avi "
                   "(.mp4 for h264) with its .stamps.csv sidecar, and "
                   "<out>/departure_truth_video.csv");
      sub.add_option("--codec", o->video_options.codec, "video codec: mjpg (.avi) or h264 (.mp4)")
          ->capture_default_str()
          ->check(CLI::IsMember({"mjpg", "h264"}));
      sub.add_option("--video-seconds", o->video_options.max_seconds,
                     "render at most this many seconds from brake release (0 = until the "
                     "aircraft is 8 km away)")
          ->capture_default_str()
          ->check(checks::Real(0, sim::kMaxVideoSeconds, "s"));
      return [o] { return Run(*o); };
    });

}  // namespace
}  // namespace deptrack::app

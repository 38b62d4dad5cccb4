// Reading calibration flights from files and assembling the input of one
// camera from a site file.
#include "deptrack/calib/inputs.hpp"

#include <fmt/format.h>

#include <algorithm>

#include "deptrack/calib/calibrate.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/io/dissertation_csv.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::calib {
namespace {

void RequireDissertationCamera(const std::string& path, const std::string& camera) {
  if (camera != "master" && camera != "remote") {
    throw InputError(path +
                     ": the dissertation layout holds cameras \"master\" and "
                     "\"remote\", not \"" +
                     camera + "\"");
  }
}

}  // namespace

std::vector<Flight> LoadFlights(const std::vector<FlightFiles>& files, const std::string& camera,
                                std::optional<double> geoid_separation_m,
                                std::vector<Diagnostic>* rejected) {
  return LoadFlights(files, camera, geoid_separation_m, {}, rejected, nullptr);
}

Flight LoadCombinedFlight(const std::string& path, const std::string& camera,
                          std::optional<double> geoid_separation_m,
                          const FlightReadOptions& options, std::vector<Diagnostic>* rejected,
                          std::vector<std::string>* warnings, std::string* summary) {
  RequireDissertationCamera(path, camera);
  io::CombinedOptions co;
  co.columns = options.columns;
  co.row_rate = options.row_rate;
  co.geoid_separation_m = geoid_separation_m;
  auto r = io::ReadCombinedCsv(path, co);
  if (rejected) rejected->insert(rejected->end(), r.rejected.begin(), r.rejected.end());
  if (warnings) warnings->insert(warnings->end(), r.warnings.begin(), r.warnings.end());
  Flight fl;
  fl.name = path;
  fl.track =
      camera == "master" ? std::move(r.value.tracks.master) : std::move(r.value.tracks.remote);
  if (fl.track.obs.empty() && !r.value.truth.samples.empty()) {
    throw InputError(fmt::format("{}: the file has no {} pixel columns ({}_x, {}_y, {}_area)", path,
                                 camera, camera, camera, camera));
  }
  fl.truth = std::move(r.value.truth);
  if (summary) {
    const auto detections = std::count_if(
        fl.track.obs.begin(), fl.track.obs.end(),
        [](const io::Observation2d& o) { return o.state != io::DetectionState::kNone; });
    *summary = fmt::format("{}: {} data rows, {} used ({} rejected), {} {} detections", path,
                           r.value.data_rows, fl.truth.samples.size(), r.rejected.size(),
                           detections, camera);
  }
  return fl;
}

std::vector<Flight> LoadFlights(const std::vector<FlightFiles>& files, const std::string& camera,
                                std::optional<double> geoid_separation_m,
                                const FlightReadOptions& options, std::vector<Diagnostic>* rejected,
                                std::vector<std::string>* warnings) {
  std::vector<Flight> flights;
  const auto keep = [&](const std::vector<Diagnostic>& d) {
    if (rejected) rejected->insert(rejected->end(), d.begin(), d.end());
  };
  for (const auto& f : files) {
    Flight fl;
    fl.name = f.track_csv;
    auto truth = io::ReadTruthCsv(f.truth_csv, geoid_separation_m);
    keep(truth.rejected);
    fl.truth = std::move(truth.value);
    if (f.dissertation_layout) {
      RequireDissertationCamera(f.track_csv, camera);
      io::DissertationLayout layout;
      layout.row_rate = options.row_rate;
      auto tracks = io::ReadDissertationCsv(f.track_csv, layout);
      keep(tracks.rejected);
      if (warnings)
        warnings->insert(warnings->end(), tracks.warnings.begin(), tracks.warnings.end());
      fl.track =
          camera == "master" ? std::move(tracks.value.master) : std::move(tracks.value.remote);
    } else {
      auto track = io::ReadTrack2dCsv(f.track_csv, camera);
      keep(track.rejected);
      fl.track = std::move(track.value);
    }
    flights.push_back(std::move(fl));
  }
  return flights;
}

CalibrationInput MakeCalibrationInput(const site::Site& site, const std::string& camera,
                                      std::vector<Flight> flights,
                                      const std::vector<FlightFiles>& files,
                                      const CalibrationOptions& options) {
  const site::CameraInstall& install = site.Camera(camera);
  CalibrationInput in;
  in.camera = camera;
  in.image = {install.image_width, install.image_height};
  in.frame_origin = site.Frame().origin();
  in.priors = PriorsFromSite(site, camera, options);
  in.flights = std::move(flights);
  if (!site.source.empty()) in.inputs.push_back(site.source);
  for (const auto& f : files) {
    in.inputs.push_back(f.truth_csv);
    in.inputs.push_back(f.track_csv);
  }
  return in;
}

}  // namespace deptrack::calib

#pragma once
// Ready-made simulated data sets: "true" cameras that differ from the
// nominal installation by realistic errors, GPS-truth calibration flights
// with turns, and a validation departure, all seen by every camera of a
// site. What `deptrack simulate` writes and the demo and benchmarks use.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/sim/aircraft.hpp"
#include "deptrack/sim/flight.hpp"
#include "deptrack/sim/render.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::sim {

// Valid ranges of the scenario (README "Valid ranges"), checked by
// Validate() before anything is simulated: a frame rate of 1e6 Hz would
// otherwise run for hours, and one beyond 1e9 Hz round to a zero step and
// never end.
inline constexpr std::uint64_t kMaxSeed = 4294967295;  // 2^32 - 1
inline constexpr double kMinRateHz = 0.1;              // frame and GPS rates
inline constexpr double kMaxRateHz = 1000.0;
inline constexpr double kMaxClockOffsetS = 86400.0;  // |clock_offset_s|, a day
inline constexpr double kMaxVideoSeconds = 3600.0;   // DepartureVideoOptions::max_seconds
inline constexpr TimeNs kMaxStartNs = 4102444800LL * kNsPerSecond;  // t0 before 2100-01-01

// A validation departure of any type and shape (the scenario matrix, see
// sim/matrix.hpp); ScenarioOptions::custom replaces the named departures.
struct DepartureSpec {
  std::string aircraft = "737";   // a KnownAircraftNames() type; sets the roll and speeds
  double climb_gradient = 0.07;   // 0.01 .. 0.3
  double turn_deg = 0.0;          // heading change, positive right, |.| <= 180
  double turn_height_m = 1e9;     // height where the turn starts
  double lateral_offset_m = 0.0;  // cross-track offset of the path, right +
  bool distractors = false;       // the hard cases of departure "hard" (clouds, birds, ...)
  RenderOptions look;             // colours, shading, noise of both cameras' videos
  std::string Validate() const;   // empty when valid, else names the field
};

// The departure `spec` describes, flown without the random jitter (the
// nominal path an installation is aimed at).
std::vector<StateEnu> NominalDeparture(const geo::RunwayFrame& runway, const DepartureSpec& spec);

struct ScenarioOptions {
  std::uint64_t seed = 42;                // 0 .. kMaxSeed
  TimeNs t0 = FromSeconds(1374838153.0);  // 2013-07-26T11:29:13Z, first flight's brake release
  double pixel_sigma_px = 0.5;            // centroid noise, pixels
  double frame_rate_hz = 15.0;            // camera frame rate, Hz
  double truth_rate_hz = 5.0;             // GPS logging rate (the dissertation's 5 Hz)
  double clock_offset_s = 0.25;           // camera clocks behind GPS (stamp + offset = GPS)
  double outlier_fraction = 0.01;         // gross centroid errors per detection
  // How far each true camera is from its nominal installation (one sigma).
  double yaw_error_deg = 0.15;
  double pitch_error_deg = 0.10;
  double roll_error_deg = 0.30;
  double focal_error_frac = 0.01;
  double principal_point_error_px = 4.0;
  double span_m = 12.0;      // wing span of the calibration aircraft (a Seneca), metres
  double jet_span_m = 35.0;  // wing span of the departing jet (a 737), metres
  // Which validation departure (see KnownDepartures()):
  //  "default" the 737 departure the data set always had (7 % climb, a 15°
  //            left turn at 400 ft), unchanged;
  //  "seneca"  a light twin: short roll, slow, 5 % climb, straight out;
  //  "turn"    a 747: long roll, 5.5 % climb, a 35° right turn from 80 m
  //            height, which the cameras see (they see only ~0.15°–3.45°
  //            above the horizontal, i.e. < ~240 m height at 4 km);
  //  "hard"    a 737 straight out with every hard case of the video on:
  //            drifting clouds, an illumination step, birds, camera shake,
  //            a second aircraft landing on a parallel runway 350 m to the
  //            left, and a pole in front of each camera across the path.
  std::string departure = "default";
  // When set, the departure is this one instead of `departure`, and the
  // calibration flights climb at gradients scaled to it (so that they cross
  // the same part of the image as the departure does).
  std::optional<DepartureSpec> custom;
  // Empty when valid, else a message naming the field.
  std::string Validate() const;
};

struct SimulatedFlight {
  std::string name;                 // "calib1", ..., "departure"
  std::vector<StateEnu> states;     // exact trajectory
  io::TruthTrack truth;             // what the GPS logged
  std::vector<io::Track2d> tracks;  // one per camera, site order
};

std::vector<std::string> KnownDepartures();  // "default", "seneca", "turn", "hard"

struct Scenario {
  std::vector<camera::CameraCalibration> true_cameras;  // site order
  std::vector<SimulatedFlight> calibration_flights;     // three, with turns
  SimulatedFlight departure;                            // held out for validation
  AircraftType departure_aircraft;                      // its type, for rendering
  // How each camera's departure video is rendered (site order); the hard
  // cases are on for departure "hard" only.
  std::vector<RenderOptions> departure_render;
};

// Cameras are the site's; the true camera of each is its nominal pinhole
// (aimed as installed) with seeded errors of the sizes above.
Scenario MakeScenario(const site::Site& site, const ScenarioOptions& opts);

// Writes <dir>/true_<camera>.toml, <dir>/<flight>_truth.csv and
// <dir>/<flight>_<camera>.csv for every flight; returns the paths written.
std::vector<std::string> WriteScenario(const std::string& dir, const Scenario& scenario,
                                       const site::Site& site);

struct DepartureVideoOptions {
  std::string codec = "mjpg";  // "mjpg" (.avi) or "h264" (.mp4)
  int jpeg_quality = 90;
  double max_seconds = 0.0;     // > 0: at most this long (short test clips)
  double max_range_m = 8000.0;  // stop once the aircraft is this far from the cameras
  // Empty when valid, else a message naming the field.
  std::string Validate() const;
};

struct DepartureVideos {
  std::vector<std::string> written;   // videos, sidecars, the video-rate truth
  std::vector<RenderedVideo> videos;  // site order
  std::string truth_path;
};

// Renders every camera's view of the departure from brake release until the
// aircraft is max_range_m from the cameras' midpoint: <dir>/departure_<camera>
// .avi (or .mp4) with its .stamps.csv sidecar, each camera at its own frame
// phase (as the 2-D tracks), with the scenario's frame rate and clock offset;
// and <dir>/departure_truth_video.csv: utc,lat_deg,lon_deg,h_ellipsoid_m,
// e_m,n_m,u_m at the first camera's frame times (true GPS time).
DepartureVideos WriteDepartureVideos(const std::string& dir, const Scenario& scenario,
                                     const site::Site& site, const ScenarioOptions& opts,
                                     const DepartureVideoOptions& video);

}  // namespace deptrack::sim

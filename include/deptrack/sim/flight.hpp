#pragma once
// Synthetic departures and what a camera sees of them: the test bed for
// calibration, triangulation and (later) tracking. A departure is a take-off
// roll, rotation and lift-off, a climb at a set gradient, and an optional
// turn after a set height, with small random accelerations (white-noise
// driven, as the NASA report's kinematic model). Pure functions of their
// options and seed.

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/geo/geodesy.hpp"
#include "deptrack/io/tracks.hpp"

namespace deptrack::sim {

// Exact aircraft state, ENU metres and metres per second.
struct StateEnu {
  TimeNs t = 0;
  Eigen::Vector3d p_enu_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_enu_mps = Eigen::Vector3d::Zero();
};

struct DepartureOptions {
  TimeNs t0 = 0;                    // UTC of brake release
  double rate_hz = 50.0;            // output sample rate, Hz
  double duration_s = 150.0;        // total simulated time, s
  double start_along_m = 0.0;       // brake release, metres from the runway start
  double roll_accel_mps2 = 2.2;     // take-off roll acceleration, m/s²
  double rotate_speed_mps = 40.0;   // Vr, m/s (≈78 kt, a light twin)
  double climb_speed_mps = 45.0;    // airspeed in the climb, m/s
  double climb_gradient = 0.08;     // height gain per metre flown (8 % ≈ 486 ft/NM)
  double flare_time_s = 4.0;        // rotation: time to reach the climb gradient, s
  double turn_height_m = 1e9;       // height above the runway where the turn starts, m
  double turn_deg = 0.0;            // heading change, positive right, degrees
  double turn_rate_deg_s = 3.0;     // rate-one turn, deg/s
  double lateral_offset_m = 0.0;    // cross-track offset of the whole path, m (right +)
  double jitter_accel_mps2 = 0.15;  // σ of the white-noise acceleration per axis, m/s²
  double jitter_tau_s = 5.0;        // correlation time of that acceleration, s
  std::uint64_t seed = 1;
  // Empty when valid, else a message naming the field: rate 0.1..1000 Hz,
  // duration (0, 3600] s, speeds, accelerations and angles physical, all
  // finite (README "Valid ranges").
  std::string Validate() const;
};

// The trajectory in the ENU frame of the runway's LocalFrame. Throws
// ConfigError when the options do not Validate(). The roll
// follows the runway surface (falling linearly from the start to the DER);
// after lift-off, heights are above the lift-off point, in the runway frame
// (so along the local vertical, with the earth's curvature).
std::vector<StateEnu> SimulateDeparture(const geo::RunwayFrame& runway,
                                        const DepartureOptions& opts);

// State at time t by linear interpolation; t is clamped to the track.
StateEnu InterpolateState(const std::vector<StateEnu>& track, TimeNs t);

// The truth a GPS receiver would log: samples at rate_hz (0.1 .. 1000 Hz,
// else ConfigError), positions in LLA.
io::TruthTrack ToTruthTrack(const std::vector<StateEnu>& track, const geo::LocalFrame& frame,
                            double rate_hz, TimeBase base);

struct ObservationOptions {
  double rate_hz = 30.0;        // camera frame rate, Hz
  TimeNs phase = 0;             // first frame at track.front().t + phase
  double pixel_sigma_px = 0.5;  // σ of the centroid noise, pixels
  double span_m = 12.0;         // aircraft wing span (Seneca ≈ 12 m), metres
  double min_area_px = 4.0;     // smaller blobs are not detected
  // The camera clock runs `clock_offset_s` behind GPS: a frame whose true
  // time is t carries the stamp t - clock_offset (so stamp + offset = GPS).
  double clock_offset_s = 0.0;
  double outlier_fraction = 0.0;  // fraction of detections replaced by gross errors
  double outlier_px = 40.0;       // size of those errors, pixels
  std::uint64_t seed = 2;
  // Empty when valid, else a message naming the field: rate 0.1..1000 Hz,
  // |clock_offset_s| <= 1 day, sizes and fractions in range, all finite.
  std::string Validate() const;
};

// The centroid track one camera would report: frames where the aircraft is in
// front of the camera, inside the image and at least min_area_px big.
// Throws ConfigError when the options do not Validate().
io::Track2d ObserveTrack(const camera::Camera& camera, const camera::ImageSize& image,
                         const std::vector<StateEnu>& track, const ObservationOptions& opts,
                         const std::string& camera_name);

}  // namespace deptrack::sim

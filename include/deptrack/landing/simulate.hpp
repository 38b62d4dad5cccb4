#pragma once
// The landing simulation of the report's §3.6: an approach along the
// three-degree glide path flown by the kinematic model of eqs. (3.46)–(3.57)
// (linear and angular accelerations driven by white noise), and per frame
// the image of the airport lights by Table 3.3 (project, quantise to the
// pixel grid, one lit pixel per occupied pixel), with optional pixel noise
// and lights not detected; plus the other sensors the algorithms assume:
// attitude, an altimeter and GPS (biased, 1 Hz).
//
// Pure functions of their options and seed; thread-compatible.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/landing/model.hpp"

namespace deptrack::landing {

struct ApproachOptions {
  double start_along_ft = -6633.0;  // x_b at t = 0 (report §3.6)
  double start_cross_ft = 0.0;
  double start_height_ft = 400.0;
  double speed_fps = 220.0;  // along-track
  double sink_fps = 11.5;
  double yaw_deg = 0.0;  // the heading relative to the runway (Algorithm VII's run: -10)
  double pitch_deg = -3.0;
  double roll_deg = 0.0;
  double frame_rate_hz = 10.0;
  // White-noise power spectral densities driving the accelerations
  // (ft²/s³) and the angular accelerations (deg²/s³), eqs. 3.49–3.51, 3.55–3.57.
  double accel_psd = 0.01;
  double angular_accel_psd = 1e-4;
  // The approach ends at the last frame above this height (ft).
  double end_height_ft = 0.5;
};

struct SensorOptions {
  double pixel_sigma_px =
      0.0;               // Gaussian noise on each light's image position, before quantisation
  bool quantise = true;  // Table 3.3 step 5
  double missing_fraction = 0.0;  // each light independently not detected with this probability
  double altimeter_sigma_ft = 1.0;
  double gps_rate_hz = 1.0;
  double gps_sigma_ft = 9.84;      // 3 m (report §6.2.1)
  double gps_bias_max_ft = 328.1;  // bias uniform in ±100 m per axis, drawn once per approach
};

// The true state at a frame.
struct TrueState {
  Eigen::Vector3d pos = Eigen::Vector3d::Zero();  // runway frame, ft
  Eigen::Vector3d vel = Eigen::Vector3d::Zero();  // ft/s
  double psi = 0, theta = 0, phi = 0;             // rad
  double p = 0, q = 0, r = 0;                     // body rates, rad/s
  double height_ft() const { return -pos.z(); }
};

// What the aircraft's sensors give at one frame: the image's lights, as
// centroids in pixels, and the other instruments.
struct Frame {
  double t_s = 0.0;
  std::vector<Eigen::Vector2d> lights;
  double psi = 0, theta = 0, phi = 0;  // measured attitude, rad
  double altitude_ft = 0.0;            // altimeter: height above the runway plane
  std::optional<Eigen::Vector3d> gps;  // runway-frame position from GPS, ft
  std::optional<TrueState> truth;      // in simulation
  int lights_expected = 0;             // in simulation: image lights before any went undetected
};

struct Approach {
  std::vector<Frame> frames;
  Eigen::Vector3d gps_bias = Eigen::Vector3d::Zero();
};

// Checks the options and names the first bad key ("approach.speed_fps ...").
void ValidateApproachOptions(const ApproachOptions& a, const SensorOptions& s);

Approach SimulateApproach(const ApproachOptions& a, const SensorOptions& s,
                          const std::vector<Light>& lights, const CameraIntrinsics& cam,
                          std::uint64_t seed);

// The image of the lights at `pose` by Table 3.3, with sensor effects: one
// entry per lit pixel (its centre), in the order the lights were given.
std::vector<Eigen::Vector2d> SynthesiseImage(const std::vector<Light>& lights, const Pose& pose,
                                             const CameraIntrinsics& cam, const SensorOptions& s,
                                             std::uint64_t seed, int* lit_before_missing = nullptr);

}  // namespace deptrack::landing

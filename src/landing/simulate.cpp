// The landing simulation: kinematic approach, image synthesis, sensors.
#include "deptrack/landing/simulate.hpp"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <numbers>
#include <random>
#include <unordered_map>

#include "core/numeric.hpp"
#include "deptrack/core/error.hpp"

namespace deptrack::landing {

namespace {

void Require(bool ok, const char* key, const std::string& what) {
  if (!ok) throw ConfigError(fmt::format("{}: {}", key, what));
}

}  // namespace

void ValidateApproachOptions(const ApproachOptions& a, const SensorOptions& s) {
  Require(std::isfinite(a.start_along_ft), "approach.start_along_ft", "must be finite");
  Require(std::isfinite(a.start_cross_ft), "approach.start_cross_ft", "must be finite");
  Require(a.start_height_ft > 0 && a.start_height_ft < 20000, "approach.start_height_ft",
          "must be in (0, 20000) ft");
  Require(a.speed_fps > 0 && a.speed_fps < 1000, "approach.speed_fps", "must be in (0, 1000) ft/s");
  Require(a.sink_fps > 0 && a.sink_fps < 100, "approach.sink_fps",
          "must be in (0, 100) ft/s (the approach must descend)");
  Require(std::abs(a.yaw_deg) < 45, "approach.yaw_deg", "must be within ±45°");
  Require(std::abs(a.pitch_deg) < 30, "approach.pitch_deg", "must be within ±30°");
  Require(std::abs(a.roll_deg) < 30, "approach.roll_deg", "must be within ±30°");
  Require(a.frame_rate_hz >= 1 && a.frame_rate_hz <= 100, "approach.frame_rate_hz",
          "must be in [1, 100] Hz");
  Require(a.accel_psd >= 0 && a.accel_psd < 100, "approach.accel_psd", "must be in [0, 100)");
  Require(a.angular_accel_psd >= 0 && a.angular_accel_psd < 10, "approach.angular_accel_psd",
          "must be in [0, 10)");
  Require(a.end_height_ft >= 0 && a.end_height_ft < a.start_height_ft, "approach.end_height_ft",
          "must be in [0, start_height_ft)");
  Require(s.pixel_sigma_px >= 0 && s.pixel_sigma_px < 50, "sensors.pixel_sigma_px",
          "must be in [0, 50) px");
  Require(s.missing_fraction >= 0 && s.missing_fraction < 1, "sensors.missing_fraction",
          "must be in [0, 1)");
  Require(s.altimeter_sigma_ft >= 0 && s.altimeter_sigma_ft < 1000, "sensors.altimeter_sigma_ft",
          "must be in [0, 1000) ft");
  Require(s.gps_rate_hz >= 0 && s.gps_rate_hz <= 100, "sensors.gps_rate_hz",
          "must be in [0, 100] Hz");
  Require(s.gps_sigma_ft > 0 && s.gps_sigma_ft < 1000, "sensors.gps_sigma_ft",
          "must be in (0, 1000) ft");
  Require(s.gps_bias_max_ft >= 0 && s.gps_bias_max_ft < 10000, "sensors.gps_bias_max_ft",
          "must be in [0, 10000) ft");
}

std::vector<Eigen::Vector2d> SynthesiseImage(const std::vector<Light>& lights, const Pose& pose,
                                             const CameraIntrinsics& cam, const SensorOptions& s,
                                             std::uint64_t seed, int* lit_before_missing) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::vector<Eigen::Vector2d> lit;
  std::vector<int> count;
  std::unordered_map<long long, size_t> at_pixel;
  for (const Light& l : lights) {
    std::optional<Eigen::Vector2d> uv = Project(pose, cam, l.p);
    if (!uv) continue;
    if (s.pixel_sigma_px > 0) *uv += s.pixel_sigma_px * Eigen::Vector2d(gauss(rng), gauss(rng));
    if (!OnSensor(cam, *uv)) continue;
    const double iu = std::floor(uv->x() + 0.5), iv = std::floor(uv->y() + 0.5);
    const long long key = static_cast<long long>(iv) * cam.width + static_cast<long long>(iu);
    const auto [it, fresh] = at_pixel.try_emplace(key, lit.size());
    const Eigen::Vector2d at = s.quantise ? Eigen::Vector2d(iu, iv) : *uv;
    if (fresh) {
      lit.push_back(at);
      count.push_back(1);
    } else if (!s.quantise) {
      const size_t i = it->second;
      lit[i] += (at - lit[i]) / static_cast<double>(++count[i]);
    }
  }
  if (lit_before_missing != nullptr) *lit_before_missing = static_cast<int>(lit.size());
  if (s.missing_fraction > 0) {
    std::vector<Eigen::Vector2d> kept;
    kept.reserve(lit.size());
    for (const Eigen::Vector2d& p : lit) {
      if (uni(rng) >= s.missing_fraction) kept.push_back(p);
    }
    lit = std::move(kept);
  }
  return lit;
}

Approach SimulateApproach(const ApproachOptions& a, const SensorOptions& s,
                          const std::vector<Light>& lights, const CameraIntrinsics& cam,
                          std::uint64_t seed) {
  ValidateApproachOptions(a, s);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  Approach out;
  out.gps_bias = s.gps_bias_max_ft * Eigen::Vector3d(uni(rng), uni(rng), uni(rng));

  TrueState x;
  x.pos = Eigen::Vector3d(a.start_along_ft, a.start_cross_ft, -a.start_height_ft);
  x.vel = Eigen::Vector3d(a.speed_fps, 0.0, a.sink_fps);
  x.psi = a.yaw_deg * kRadPerDeg;
  x.theta = a.pitch_deg * kRadPerDeg;
  x.phi = a.roll_deg * kRadPerDeg;

  // Integration step: an integer fraction of the frame interval.
  const double frame_dt = 1.0 / a.frame_rate_hz;
  const int substeps = std::max(1, static_cast<int>(std::ceil(frame_dt / 0.01)));
  const double dt = frame_dt / substeps;
  // Exact discretisation of white acceleration noise over dt, per axis.
  Eigen::Matrix2d qa;
  qa << dt * dt * dt / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt;
  const Eigen::Matrix2d la = Eigen::LLT<Eigen::Matrix2d>(qa).matrixL();
  const double sa = std::sqrt(a.accel_psd);
  const double sw = std::sqrt(a.angular_accel_psd * dt) * kRadPerDeg;

  int last_gps_slot = -1;
  for (int k = 0;; ++k) {
    if (x.height_ft() <= a.end_height_ft || k > 100000) break;
    Frame f;
    f.t_s = k * frame_dt;
    f.truth = x;
    f.psi = x.psi;
    f.theta = x.theta;
    f.phi = x.phi;
    f.altitude_ft = x.height_ft() + s.altimeter_sigma_ft * gauss(rng);
    if (s.gps_rate_hz > 0) {
      const int slot = static_cast<int>(std::floor(f.t_s * s.gps_rate_hz + 1e-9));
      if (slot != last_gps_slot) {
        last_gps_slot = slot;
        f.gps = x.pos + out.gps_bias +
                s.gps_sigma_ft * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
      }
    }
    Pose pose;
    pose.x = x.pos;
    pose.psi = x.psi;
    pose.theta = x.theta;
    pose.phi = x.phi;
    f.lights = SynthesiseImage(lights, pose, cam, s, rng(), &f.lights_expected);
    out.frames.push_back(std::move(f));
    // Fly to the next frame.
    for (int i = 0; i < substeps; ++i) {
      for (int axis = 0; axis < 3; ++axis) {
        const Eigen::Vector2d w = sa * la * Eigen::Vector2d(gauss(rng), gauss(rng));
        x.pos(axis) += x.vel(axis) * dt + w(0);
        x.vel(axis) += w(1);
      }
      // eqs. 3.52–3.54 (Euler), the rates random walks (3.55–3.57).
      const double sphi = std::sin(x.phi), cphi = std::cos(x.phi);
      const double ct = std::cos(x.theta), tt = std::tan(x.theta);
      x.psi += (x.q * sphi + x.r * cphi) / ct * dt;
      x.theta += (x.q * cphi - x.r * sphi) * dt;
      x.phi += (x.p + x.q * sphi * tt + x.r * cphi * tt) * dt;
      x.r += sw * gauss(rng);
      x.q += sw * gauss(rng);
      x.p += sw * gauss(rng);
    }
  }
  return out;
}

}  // namespace deptrack::landing

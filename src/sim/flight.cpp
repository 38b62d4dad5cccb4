#include "deptrack/sim/flight.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <string_view>

#include "core/numeric.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/sim/scenario.hpp"

namespace deptrack::sim {
namespace {

// Integrated Ornstein–Uhlenbeck perturbation per axis: a white-noise driven
// acceleration with correlation time tau, and a velocity that relaxes with
// the same time constant, so the position error stays bounded (an aircraft
// being flown, not a random walk).
struct Perturbation {
  Eigen::Vector3d a = Eigen::Vector3d::Zero();
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();

  void Step(double dt, double sigma, double tau, std::mt19937_64& rng) {
    std::normal_distribution<double> n01(0.0, 1.0);
    const double phi = std::exp(-dt / tau);
    const double drive = sigma * std::sqrt(1.0 - phi * phi);
    for (int i = 0; i < 3; ++i) a[i] = phi * a[i] + drive * n01(rng);
    v += (a - v / tau) * dt;
    p += v * dt;
  }
};

bool In(double v, double lo, double hi) { return v >= lo && v <= hi; }  // false for NaN

std::string RateProblem(std::string_view field, double rate_hz) {
  if (In(rate_hz, kMinRateHz, kMaxRateHz)) return "";
  return fmt::format("{} = {} must be in [{}, {}] Hz", field, rate_hz, kMinRateHz, kMaxRateHz);
}

}  // namespace

std::string DepartureOptions::Validate() const {
  if (auto m = RateProblem("rate_hz", rate_hz); !m.empty()) return m;
  if (!(duration_s > 0 && duration_s <= 3600)) return "duration_s must be in (0, 3600] s";
  if (!In(start_along_m, -10000, 10000)) return "start_along_m must be within ±10000 m";
  if (!(roll_accel_mps2 > 0 && roll_accel_mps2 <= 20)) return "roll_accel_mps2 must be in (0, 20]";
  if (!(rotate_speed_mps > 0 && rotate_speed_mps <= 200))
    return "rotate_speed_mps must be in (0, 200] m/s";
  if (!(climb_speed_mps > 0 && climb_speed_mps <= 400))
    return "climb_speed_mps must be in (0, 400] m/s";
  if (!In(climb_gradient, 0, 1)) return "climb_gradient must be in [0, 1]";
  if (!(flare_time_s > 0 && flare_time_s <= 60)) return "flare_time_s must be in (0, 60] s";
  if (!std::isfinite(turn_height_m)) return "turn_height_m must be finite";
  if (!In(turn_deg, -360, 360)) return "turn_deg must be in [-360, 360] degrees";
  if (!(turn_rate_deg_s > 0 && turn_rate_deg_s <= 30))
    return "turn_rate_deg_s must be in (0, 30] deg/s";
  if (!In(lateral_offset_m, -10000, 10000)) return "lateral_offset_m must be within ±10000 m";
  if (!In(jitter_accel_mps2, 0, 10)) return "jitter_accel_mps2 must be in [0, 10] m/s²";
  if (!(jitter_tau_s > 0 && jitter_tau_s <= 1000)) return "jitter_tau_s must be in (0, 1000] s";
  return "";
}

std::string ObservationOptions::Validate() const {
  if (auto m = RateProblem("rate_hz", rate_hz); !m.empty()) return m;
  if (!In(ToSeconds(phase), -1, 1)) return "phase must be within ±1 s";
  if (!In(pixel_sigma_px, 0, 100)) return "pixel_sigma_px must be in [0, 100] pixels";
  if (!(span_m > 0 && span_m <= 100)) return "span_m must be in (0, 100] metres";
  if (!In(min_area_px, 0, 1e9)) return "min_area_px must be in [0, 1e9] pixels";
  if (!In(clock_offset_s, -86400, 86400)) return "clock_offset_s must be within ±86400 s (a day)";
  if (!In(outlier_fraction, 0, 1)) return "outlier_fraction must be in [0, 1]";
  if (!In(outlier_px, 0, 10000)) return "outlier_px must be in [0, 10000] pixels";
  return "";
}

std::vector<StateEnu> SimulateDeparture(const geo::RunwayFrame& runway, const DepartureOptions& o) {
  if (const auto m = o.Validate(); !m.empty()) throw ConfigError("departure: " + m);
  const Eigen::Vector3d along = runway.along_unit_enu();
  const Eigen::Vector3d right = runway.right_unit_enu();
  const Eigen::Vector3d up(0.0, 0.0, 1.0);
  // The runway surface falls linearly from the start to the DER; the
  // aircraft rolls on it, and climbs from the height where it lifted off.
  const double length = runway.length_m();
  auto ground_height = [&](double x) {
    return runway.start_height_m() * (1.0 - std::clamp(x / length, 0.0, 1.0));
  };
  double liftoff_height = 0.0;

  std::mt19937_64 rng(o.seed);
  Perturbation pert;
  const double dt = 0.005;  // integration step, s
  const double out_dt = 1.0 / o.rate_hz;
  const double gamma_climb = std::atan(o.climb_gradient);
  const double turn_sign = o.turn_deg >= 0 ? 1.0 : -1.0;
  const double turn_total = std::abs(o.turn_deg) * kRadPerDeg;

  double x = o.start_along_m, y = 0.0, z = 0.0;  // runway-aligned, metres
  double speed = 0.0, gamma = 0.0, psi = 0.0, turned = 0.0;
  double t_lift = -1.0;
  std::vector<StateEnu> out;
  out.reserve(static_cast<size_t>(o.duration_s * o.rate_hz) + 2);
  double next_out = 0.0;
  for (double t = 0.0; t <= o.duration_s + 1e-9; t += dt) {
    if (t + 1e-9 >= next_out) {
      // Jitter is faded in over the first 10 m of height: on the ground the
      // aircraft follows the runway.
      const double fade = std::clamp(z / 10.0, 0.0, 1.0);
      const Eigen::Vector3d v_nom(speed * std::cos(gamma) * std::cos(psi),
                                  speed * std::cos(gamma) * std::sin(psi), speed * std::sin(gamma));
      const Eigen::Vector3d p_loc = Eigen::Vector3d(x, y + o.lateral_offset_m, z) + fade * pert.p;
      const Eigen::Vector3d v_loc = v_nom + fade * pert.v;
      const double base = t_lift < 0.0 ? ground_height(x) : liftoff_height;
      StateEnu s;
      s.t = o.t0 + FromSeconds(t);
      s.p_enu_m = runway.EnuFromRunway({p_loc.x() - length, p_loc.y(), base + p_loc.z()});
      s.v_enu_mps = v_loc.x() * along + v_loc.y() * right + v_loc.z() * up;
      out.push_back(s);
      next_out += out_dt;
    }
    // Phase logic: roll, rotation, climb, turn.
    if (t_lift < 0.0) {
      speed += o.roll_accel_mps2 * dt;
      if (speed >= o.rotate_speed_mps) {
        t_lift = t;
        liftoff_height = ground_height(x);
      }
    } else {
      const double since = t - t_lift;
      gamma = gamma_climb * std::clamp(since / o.flare_time_s, 0.0, 1.0);
      if (speed < o.climb_speed_mps) speed = std::min(o.climb_speed_mps, speed + 1.0 * dt);
      if (z >= o.turn_height_m && turned < turn_total) {
        const double dpsi = std::min(o.turn_rate_deg_s * kRadPerDeg * dt, turn_total - turned);
        psi += turn_sign * dpsi;
        turned += dpsi;
      }
      pert.Step(dt, o.jitter_accel_mps2, o.jitter_tau_s, rng);
    }
    x += speed * std::cos(gamma) * std::cos(psi) * dt;
    y += speed * std::cos(gamma) * std::sin(psi) * dt;
    z += speed * std::sin(gamma) * dt;
  }
  return out;
}

StateEnu InterpolateState(const std::vector<StateEnu>& track, TimeNs t) {
  if (track.empty()) return {};
  if (t <= track.front().t) return track.front();
  if (t >= track.back().t) return track.back();
  const auto it = std::lower_bound(track.begin(), track.end(), t,
                                   [](const StateEnu& s, TimeNs x) { return s.t < x; });
  const auto& b = *it;
  const auto& a = *(it - 1);
  const double w = static_cast<double>(t - a.t) / static_cast<double>(b.t - a.t);
  StateEnu s;
  s.t = t;
  s.p_enu_m = a.p_enu_m + w * (b.p_enu_m - a.p_enu_m);
  s.v_enu_mps = a.v_enu_mps + w * (b.v_enu_mps - a.v_enu_mps);
  return s;
}

io::TruthTrack ToTruthTrack(const std::vector<StateEnu>& track, const geo::LocalFrame& frame,
                            double rate_hz, TimeBase base) {
  if (const auto m = RateProblem("GPS rate_hz", rate_hz); !m.empty()) throw ConfigError(m);
  io::TruthTrack truth;
  truth.base = base;
  if (track.empty()) return truth;
  const TimeNs step = FromSeconds(1.0 / rate_hz);
  for (TimeNs t = track.front().t; t <= track.back().t; t += step) {
    truth.samples.push_back({t, frame.LlaFromEnu(InterpolateState(track, t).p_enu_m)});
  }
  return truth;
}

io::Track2d ObserveTrack(const camera::Camera& camera, const camera::ImageSize& image,
                         const std::vector<StateEnu>& track, const ObservationOptions& o,
                         const std::string& camera_name) {
  if (const auto m = o.Validate(); !m.empty()) throw ConfigError("observation: " + m);
  io::Track2d out;
  out.camera = camera_name;
  if (track.empty()) return out;
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0.0, o.pixel_sigma_px);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const TimeNs step = FromSeconds(1.0 / o.rate_hz);
  const TimeNs offset = FromSeconds(o.clock_offset_s);
  std::int64_t frame = 0;
  for (TimeNs t = track.front().t + o.phase; t <= track.back().t; t += step, ++frame) {
    const StateEnu s = InterpolateState(track, t);
    const auto px = camera.Project(s.p_enu_m);
    if (!px || !image.Contains(*px)) continue;
    // Apparent span: the image distance of a wing-span-long segment across
    // the line of sight, horizontal.
    const Eigen::Vector3d los = (s.p_enu_m - camera.Center()).normalized();
    Eigen::Vector3d across = los.cross(Eigen::Vector3d::UnitZ());
    if (across.norm() < 1e-9) across = Eigen::Vector3d::UnitX();
    const auto tip = camera.Project(s.p_enu_m + o.span_m * across.normalized());
    if (!tip) continue;
    const double width_px = (*tip - *px).norm();
    // Seen from behind, the blob is about a quarter as tall as it is wide.
    const double area = 0.25 * width_px * width_px;
    if (area < o.min_area_px) continue;
    io::Observation2d obs;
    obs.t = t - offset;
    obs.frame = frame;
    obs.area_px = std::round(area);
    obs.px = *px + Eigen::Vector2d(noise(rng), noise(rng));
    if (o.outlier_fraction > 0.0 && unit(rng) < o.outlier_fraction) {
      const double angle = 2.0 * std::numbers::pi * unit(rng);
      obs.px += o.outlier_px * Eigen::Vector2d(std::cos(angle), std::sin(angle));
    }
    out.obs.push_back(obs);
  }
  return out;
}

}  // namespace deptrack::sim

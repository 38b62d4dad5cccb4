// The airport lighting model, the camera projection and the image shape
// features of the landing-aid module (see the header).
#include "deptrack/landing/model.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "deptrack/core/error.hpp"

namespace deptrack::landing {

const char* LightKindName(LightKind k) {
  switch (k) {
    case LightKind::kApproachBar:
      return "approach-bar";
    case LightKind::kCrossBar:
      return "cross-bar";
    case LightKind::kTerminatingBar:
      return "terminating-bar";
    case LightKind::kWingBar:
      return "wing-bar";
    case LightKind::kThresholdBar:
      return "threshold-bar";
    case LightKind::kEdge:
      return "edge";
    case LightKind::kCentreline:
      return "centreline";
    case LightKind::kTouchdownZone:
      return "touchdown-zone";
    case LightKind::kExtra:
      return "extra";
  }
  return "?";
}

namespace {

// `n` lights centred on y = 0, `spacing` apart, at along-track x.
void Bar(std::vector<Light>& out, double x, double z, int n, double spacing, LightKind kind) {
  for (int i = 0; i < n; ++i) {
    out.push_back({Eigen::Vector3d(x, (i - 0.5 * (n - 1)) * spacing, z), kind});
  }
}

}  // namespace

std::vector<Light> BuildLayout(const LightingOptions& o) {
  std::vector<Light> out;
  const double eps = 1e-9;
  // Runway edge lights, both sides, from the threshold to the far end.
  if (o.edge_spacing_ft > 0) {
    for (double x = 0.0; x <= o.runway_length_ft + eps; x += o.edge_spacing_ft) {
      out.push_back({Eigen::Vector3d(x, -o.edge_lights_half_width_ft, 0.0), LightKind::kEdge});
      out.push_back({Eigen::Vector3d(x, o.edge_lights_half_width_ft, 0.0), LightKind::kEdge});
    }
  }
  if (o.centreline_spacing_ft > 0) {
    for (double x = o.centreline_first_ft; x <= o.runway_length_ft + eps;
         x += o.centreline_spacing_ft) {
      out.push_back({Eigen::Vector3d(x, 0.0, 0.0), LightKind::kCentreline});
    }
  }
  if (o.touchdown_zone && o.tdz_row_spacing_ft > 0) {
    for (double x = o.tdz_first_ft; x <= std::min(o.tdz_last_ft, o.runway_length_ft) + eps;
         x += o.tdz_row_spacing_ft) {
      for (int s : {-1, 1}) {
        for (int i = 0; i < o.tdz_lights_per_side; ++i) {
          const double y = s * (o.tdz_inner_offset_ft + i * o.tdz_light_spacing_ft);
          out.push_back({Eigen::Vector3d(x, y, 0.0), LightKind::kTouchdownZone});
        }
      }
    }
  }
  // Threshold bar: from one edge light's extension to the other's.
  const double tb_x = -o.threshold_bar_setback_ft;
  if (o.threshold_bar_spacing_ft > 0) {
    const double half = o.edge_lights_half_width_ft + o.threshold_bar_extension_ft;
    const int n = static_cast<int>(std::floor(2.0 * half / o.threshold_bar_spacing_ft + eps)) + 1;
    Bar(out, tb_x, 0.0, n, o.threshold_bar_spacing_ft, LightKind::kThresholdBar);
  }
  // Approach lighting, configuration A: centreline bars every 100 ft from
  // the threshold out to its length, the cross bar at 1000 ft, the wing and
  // terminating bars near the threshold bar.
  const double za = -o.approach_light_height_ft;
  if (o.approach_bar_lights > 0 && o.approach_bar_spacing_ft > 0 && o.approach_length_ft > 0) {
    const double bar_half = 0.5 * (o.approach_bar_lights - 1) * o.approach_bar_light_spacing_ft;
    for (double d = o.approach_bar_spacing_ft; d <= o.approach_length_ft + eps;
         d += o.approach_bar_spacing_ft) {
      Bar(out, -d, za, o.approach_bar_lights, o.approach_bar_light_spacing_ft,
          LightKind::kApproachBar);
      if (std::abs(d - o.crossbar_distance_ft) < 0.5 * o.approach_bar_spacing_ft) {
        for (int s : {-1, 1}) {
          for (int i = 1; i <= o.crossbar_lights_per_side; ++i) {
            out.push_back(
                {Eigen::Vector3d(-d, s * (bar_half + i * o.crossbar_light_spacing_ft), za),
                 LightKind::kCrossBar});
          }
        }
      }
    }
    if (o.wing_bar_distance_ft > 0) {
      Bar(out, tb_x - o.wing_bar_distance_ft, za, o.approach_bar_lights,
          o.approach_bar_light_spacing_ft, LightKind::kWingBar);
    }
    if (o.terminating_bar_distance_ft > 0) {
      const double x = tb_x - o.terminating_bar_distance_ft;
      Bar(out, x, za, o.approach_bar_lights, o.approach_bar_light_spacing_ft,
          LightKind::kTerminatingBar);
      for (int s : {-1, 1}) {
        for (int i = 0; i < o.terminating_side_lights; ++i) {
          const double y = s * (o.terminating_side_offset_ft + i * o.crossbar_light_spacing_ft);
          out.push_back({Eigen::Vector3d(x, y, za), LightKind::kTerminatingBar});
        }
      }
    }
  }
  for (const Light& l : o.extra) out.push_back(l);
  return out;
}

void ValidateLayout(const std::vector<Light>& lights, const std::string& source) {
  if (lights.size() < 8) {
    throw InputError(fmt::format(
        "{}: the lighting layout has {} light(s); the algorithms need at least 8 (an approach "
        "light system or runway edge and centreline lights)",
        source, lights.size()));
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Light& l : lights) {
    if (!l.p.allFinite()) {
      throw InputError(
          fmt::format("{}: a {} light has a non-finite coordinate", source, LightKindName(l.kind)));
    }
    mean += l.p;
  }
  mean /= static_cast<double>(lights.size());
  Eigen::Matrix2d c = Eigen::Matrix2d::Zero();
  for (const Light& l : lights) {
    const Eigen::Vector2d d = (l.p - mean).head<2>();
    c += d * d.transpose();
  }
  c /= static_cast<double>(lights.size());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(c);
  // Less than a foot of spread across the narrower direction: one line.
  if (!(es.eigenvalues()(0) >= 1.0)) {
    throw InputError(fmt::format(
        "{}: the lighting layout is degenerate: its {} lights lie on one line (spread {:.2f} ft "
        "across it); position from the lights needs both width and depth",
        source, lights.size(), std::sqrt(std::max(0.0, es.eigenvalues()(0)))));
  }
}

namespace {

Eigen::Matrix3d R1(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d m;
  m << 1, 0, 0, 0, c, s, 0, -s, c;
  return m;
}
Eigen::Matrix3d R2(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d m;
  m << c, 0, -s, 0, 1, 0, s, 0, c;
  return m;
}
Eigen::Matrix3d R3(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d m;
  m << c, s, 0, -s, c, 0, 0, 0, 1;
  return m;
}
Eigen::Matrix3d DR1(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d m;
  m << 0, 0, 0, 0, -s, c, 0, -c, -s;
  return m;
}
Eigen::Matrix3d DR2(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d m;
  m << -s, 0, -c, 0, 0, 0, c, 0, -s;
  return m;
}
Eigen::Matrix3d DR3(double a) {
  const double c = std::cos(a), s = std::sin(a);
  Eigen::Matrix3d m;
  m << -s, c, 0, -c, -s, 0, 0, 0, 0;
  return m;
}

constexpr double kMinDepthFt = 1.0;

}  // namespace

Eigen::Matrix3d CameraFromRunway(double psi, double theta, double phi) {
  return R1(phi) * R2(theta) * R3(psi);
}

void CameraFromRunwayDerivatives(double psi, double theta, double phi, Eigen::Matrix3d& d_psi,
                                 Eigen::Matrix3d& d_theta, Eigen::Matrix3d& d_phi) {
  d_psi = R1(phi) * R2(theta) * DR3(psi);
  d_theta = R1(phi) * DR2(theta) * R3(psi);
  d_phi = DR1(phi) * R2(theta) * R3(psi);
}

std::optional<Eigen::Vector2d> Project(const Pose& pose, const CameraIntrinsics& cam,
                                       const Eigen::Vector3d& p) {
  const Eigen::Vector3d c = CameraFromRunway(pose.psi, pose.theta, pose.phi) * (p - pose.x);
  if (!(c.x() >= kMinDepthFt)) return std::nullopt;
  return Eigen::Vector2d(cam.uc + cam.focal_px * c.y() / c.x(),
                         cam.vc + cam.focal_px * c.z() / c.x());
}

namespace {

// Projection with Jacobian, the rotation and its derivatives given.
std::optional<Eigen::Vector2d> ProjectJ(const Eigen::Matrix3d& r, const Eigen::Matrix3d& dr_psi,
                                        const Eigen::Matrix3d& dr_theta,
                                        const Eigen::Matrix3d& dr_phi, const Pose& pose,
                                        const CameraIntrinsics& cam, const Eigen::Vector3d& p,
                                        Eigen::Matrix<double, 2, 6>& jac) {
  const Eigen::Vector3d d = p - pose.x;
  const Eigen::Vector3d c = r * d;
  if (!(c.x() >= kMinDepthFt)) return std::nullopt;
  // ∂X_c/∂state: −R for the position (eqs. 6.29–6.37), ∂R/∂angle·(p − x_b)
  // for the angles (eqs. 6.38–6.46).
  Eigen::Matrix<double, 3, 6> dc;
  dc.leftCols<3>() = -r;
  dc.col(3) = dr_psi * d;
  dc.col(4) = dr_theta * d;
  dc.col(5) = dr_phi * d;
  const double f = cam.focal_px, x2 = c.x() * c.x();
  // eqs. 6.17–6.28: ∂u = f (x ∂y − y ∂x)/x², ∂v = f (x ∂z − z ∂x)/x².
  jac.row(0) = f * (c.x() * dc.row(1) - c.y() * dc.row(0)) / x2;
  jac.row(1) = f * (c.x() * dc.row(2) - c.z() * dc.row(0)) / x2;
  return Eigen::Vector2d(cam.uc + f * c.y() / c.x(), cam.vc + f * c.z() / c.x());
}

}  // namespace

std::optional<Eigen::Vector2d> ProjectWithJacobian(const Pose& pose, const CameraIntrinsics& cam,
                                                   const Eigen::Vector3d& p,
                                                   Eigen::Matrix<double, 2, 6>& jac) {
  Eigen::Matrix3d a, b, c;
  CameraFromRunwayDerivatives(pose.psi, pose.theta, pose.phi, a, b, c);
  return ProjectJ(CameraFromRunway(pose.psi, pose.theta, pose.phi), a, b, c, pose, cam, p, jac);
}

bool OnSensor(const CameraIntrinsics& cam, const Eigen::Vector2d& uv) {
  const double iu = std::floor(uv.x() + 0.5), iv = std::floor(uv.y() + 0.5);
  return iu >= 0 && iv >= 0 && iu < cam.width && iv < cam.height;
}

bool InsideWindow(const CameraIntrinsics& cam, const Eigen::Vector2d& uv, double margin_px) {
  return uv.x() >= margin_px - 0.5 && uv.y() >= margin_px - 0.5 &&
         uv.x() < cam.width - 0.5 - margin_px && uv.y() < cam.height - 0.5 - margin_px;
}

LightSelection SelectLights(const std::vector<Light>& lights, const Pose& pose,
                            const CameraIntrinsics& cam, const std::vector<Eigen::Vector2d>& image,
                            double margin_px, double gate_px) {
  LightSelection out;
  // Every light predicted near or on the sensor, kept or not.
  std::vector<Eigen::Vector2d> near_uv;
  std::vector<bool> near_kept;
  for (const Light& l : lights) {
    const std::optional<Eigen::Vector2d> uv = Project(pose, cam, l.p);
    if (!uv) continue;
    const bool kept = InsideWindow(cam, *uv, margin_px);
    if (kept) out.model.push_back(l);
    if (InsideWindow(cam, *uv, margin_px - gate_px) &&
        !InsideWindow(cam, *uv, margin_px + gate_px)) {
      near_uv.push_back(*uv);
      near_kept.push_back(kept);
    }
  }
  for (size_t k = 0; k < image.size(); ++k) {
    const Eigen::Vector2d& q = image[k];
    if (InsideWindow(cam, q, margin_px + gate_px)) {
      out.image.push_back(q);
      out.image_index.push_back(k);
      continue;
    }
    if (!InsideWindow(cam, q, margin_px - gate_px)) continue;
    size_t best = near_uv.size();
    double best_d2 = gate_px * gate_px;
    for (size_t i = 0; i < near_uv.size(); ++i) {
      const double d2 = (near_uv[i] - q).squaredNorm();
      if (d2 <= best_d2) {
        best_d2 = d2;
        best = i;
      }
    }
    if (best < near_uv.size() ? near_kept[best] : InsideWindow(cam, q, margin_px)) {
      out.image.push_back(q);
      out.image_index.push_back(k);
    }
  }
  return out;
}

namespace {

// One key per pixel, on or off the sensor.
long long PixelKey(const Eigen::Vector2d& uv) {
  const double lim = 1e6;
  const long long iu = static_cast<long long>(std::clamp(std::floor(uv.x() + 0.5), -lim, lim));
  const long long iv = static_cast<long long>(std::clamp(std::floor(uv.y() + 0.5), -lim, lim));
  return (iv + 2000000) * 4000000 + (iu + 2000000);
}

}  // namespace

PredictedImage PredictImage(const std::vector<Light>& lights, const Pose& pose,
                            const CameraIntrinsics& cam, double margin_px) {
  const Eigen::Matrix3d r = CameraFromRunway(pose.psi, pose.theta, pose.phi);
  Eigen::Matrix3d a, b, c;
  CameraFromRunwayDerivatives(pose.psi, pose.theta, pose.phi, a, b, c);
  PredictedImage out;
  std::unordered_map<long long, size_t> at_pixel;
  Eigen::Matrix<double, 2, 6> jac;
  for (const Light& l : lights) {
    const std::optional<Eigen::Vector2d> uv = ProjectJ(r, a, b, c, pose, cam, l.p, jac);
    if (!uv || !InsideWindow(cam, *uv, margin_px)) continue;
    const long long key = PixelKey(*uv);
    const auto [it, fresh] = at_pixel.try_emplace(key, out.uv.size());
    if (fresh) {
      out.uv.push_back(*uv);
      out.jac.push_back(jac);
      out.model_lights.push_back(1);
      out.world.push_back(l.p);
    } else {
      // Running mean of the lights merged into this pixel.
      const size_t i = it->second;
      const double n = ++out.model_lights[i];
      out.uv[i] += (*uv - out.uv[i]) / n;
      out.jac[i] += (jac - out.jac[i]) / n;
      out.world[i] += (l.p - out.world[i]) / n;
    }
  }
  return out;
}

namespace {

// The spread directions of h4, h5, h6 (τ = 0°, 45°, 90°): (sin τ, cos τ).
constexpr double kHalfRoot2 = 0.70710678118654752440;
constexpr double kSinTau[3] = {0.0, kHalfRoot2, 1.0};
constexpr double kCosTau[3] = {1.0, kHalfRoot2, 0.0};
// Image positions this close share their rounding to the pixel grid (px).
constexpr double kSameRowPx = 0.05;

}  // namespace

Features ImageFeatures(const std::vector<Eigen::Vector2d>& uv) {
  const double m = static_cast<double>(uv.size());
  Features z = Features::Zero();
  if (uv.empty()) return z;
  for (const Eigen::Vector2d& p : uv) {
    z(0) += p.x();
    z(1) += p.y();
    z(2) += p.norm();
  }
  z.head<3>() /= m;
  for (int j = 0; j < 3; ++j) {
    double s = 0.0;
    for (const Eigen::Vector2d& p : uv) {
      const double d = (p.x() - z(0)) * kSinTau[j] + (p.y() - z(1)) * kCosTau[j];
      s += d * d;
    }
    z(3 + j) = std::sqrt(s / m);
  }
  return z;
}

std::optional<Eigen::MatrixXd> FeatureJacobian(const std::vector<Eigen::Vector2d>& uv,
                                               const std::vector<Eigen::MatrixXd>& jac) {
  const size_t n = uv.size();
  if (n < 2 || jac.size() != n) return std::nullopt;
  const Eigen::Index k = jac[0].cols();
  const Features h = ImageFeatures(uv);
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(6, k);
  // eqs. 6.47–6.64.
  for (size_t p = 0; p < n; ++p) {
    out.row(0) += jac[p].row(0);
    out.row(1) += jac[p].row(1);
    const double r = uv[p].norm();
    if (r > 0) out.row(2) += (uv[p].x() * jac[p].row(0) + uv[p].y() * jac[p].row(1)) / r;
  }
  out.topRows<3>() /= static_cast<double>(n);
  // eqs. 6.65–6.70: Σ d_p ∂d_p / (N h_j), ∂d_p the centred derivative.
  for (int j = 0; j < 3; ++j) {
    if (!(h(3 + j) > 1e-9)) return std::nullopt;
    Eigen::RowVectorXd acc = Eigen::RowVectorXd::Zero(k);
    for (size_t p = 0; p < n; ++p) {
      const double d = (uv[p].x() - h(0)) * kSinTau[j] + (uv[p].y() - h(1)) * kCosTau[j];
      acc += d * ((jac[p].row(0) - out.row(0)) * kSinTau[j] +
                  (jac[p].row(1) - out.row(1)) * kCosTau[j]);
    }
    out.row(3 + j) = acc / (static_cast<double>(n) * h(3 + j));
  }
  return out;
}

std::vector<int> ClusterIds(const std::vector<double>& values, double tol) {
  std::vector<size_t> order(values.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return values[a] < values[b]; });
  std::vector<int> id(values.size(), 0);
  int next = -1;
  for (size_t k = 0; k < order.size(); ++k) {
    if (k == 0 || !(values[order[k]] - values[order[k - 1]] < tol)) ++next;
    id[order[k]] = next;
  }
  return id;
}

double LightWeight(double px_per_frame, double max_frames) {
  if (!(px_per_frame > 0)) return max_frames;
  return std::clamp(1.0 / px_per_frame, 1.0, max_frames);
}

Eigen::Matrix<double, 6, 6> FeatureCovariance(const std::vector<Eigen::Vector2d>& uv,
                                              double rounding_var, double noise_var,
                                              double expected, const std::vector<double>& weight) {
  Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
  const size_t n = uv.size();
  if (n < 2) return cov;
  const double m = static_cast<double>(n);
  const Features h = ImageFeatures(uv);
  // Pixel noise: ∂h/∂(u_p, v_p) of every light (the centring terms cancel),
  // summed over the lights of a row (for v) or a column (for u) first.
  std::vector<double> us(n), vs(n);
  for (size_t p = 0; p < n; ++p) {
    us[p] = uv[p].x();
    vs[p] = uv[p].y();
  }
  const std::vector<int> col = ClusterIds(us, kSameRowPx), row = ClusterIds(vs, kSameRowPx);
  std::vector<Features> gu(n, Features::Zero()), gv(n, Features::Zero());
  for (size_t p = 0; p < n; ++p) {
    Eigen::Matrix<double, 6, 2> g = Eigen::Matrix<double, 6, 2>::Zero();
    g(0, 0) = 1.0 / m;
    g(1, 1) = 1.0 / m;
    const double r = uv[p].norm();
    if (r > 0) g.row(2) << uv[p].x() / (m * r), uv[p].y() / (m * r);
    for (int j = 0; j < 3; ++j) {
      if (!(h(3 + j) > 1e-9)) continue;
      const double d = (uv[p].x() - h(0)) * kSinTau[j] + (uv[p].y() - h(1)) * kCosTau[j];
      g.row(3 + j) << d * kSinTau[j] / (m * h(3 + j)), d * kCosTau[j] / (m * h(3 + j));
    }
    const double k = std::sqrt(p < weight.size() ? weight[p] : 1.0);
    gu[static_cast<size_t>(col[p])] += k * g.col(0);
    gv[static_cast<size_t>(row[p])] += k * g.col(1);
    cov += k * k * noise_var * g * g.transpose();
  }
  for (size_t c = 0; c < n; ++c) {
    cov += rounding_var * (gu[c] * gu[c].transpose() + gv[c] * gv[c].transpose());
  }
  // Lights not seen: leave-one-out features from running sums.
  const double fpc = expected > m ? 1.0 - m / expected : 0.0;
  if (fpc > 0 && n >= 3) {
    double su = 0, sv = 0, sr = 0, sw[3] = {0, 0, 0}, sw2[3] = {0, 0, 0};
    std::vector<double> w(3 * n);
    for (size_t p = 0; p < n; ++p) {
      su += uv[p].x();
      sv += uv[p].y();
      sr += uv[p].norm();
      for (int j = 0; j < 3; ++j) {
        const double wj = uv[p].x() * kSinTau[j] + uv[p].y() * kCosTau[j];
        w[3 * p + j] = wj;
        sw[j] += wj;
        sw2[j] += wj * wj;
      }
    }
    std::vector<Features> loo(n);
    Features mean = Features::Zero();
    const double m1 = m - 1.0;
    for (size_t p = 0; p < n; ++p) {
      Features t;
      t(0) = (su - uv[p].x()) / m1;
      t(1) = (sv - uv[p].y()) / m1;
      t(2) = (sr - uv[p].norm()) / m1;
      for (int j = 0; j < 3; ++j) {
        const double a = (sw[j] - w[3 * p + j]) / m1;
        const double b = (sw2[j] - w[3 * p + j] * w[3 * p + j]) / m1;
        t(3 + j) = std::sqrt(std::max(0.0, b - a * a));
      }
      loo[p] = t;
      mean += t;
    }
    mean /= m;
    Eigen::Matrix<double, 6, 6> jk = Eigen::Matrix<double, 6, 6>::Zero();
    for (const Features& t : loo) jk += (t - mean) * (t - mean).transpose();
    cov += fpc * (m1 / m) * jk;
  }
  return cov;
}

}  // namespace deptrack::landing

// The seven landing-aid algorithms and their Kalman filters (see the header).
#include "deptrack/landing/estimators.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <numeric>

#include "core/numeric.hpp"
#include "deptrack/fusion/filter.hpp"

namespace deptrack::landing {

namespace kf = fusion::kalman;

namespace {}  // namespace

const char* AlgorithmName(Algorithm a) {
  switch (a) {
    case Algorithm::kI:
      return "I";
    case Algorithm::kII:
      return "II";
    case Algorithm::kIII:
      return "III";
    case Algorithm::kIV:
      return "IV";
    case Algorithm::kV:
      return "V";
    case Algorithm::kVI:
      return "VI";
    case Algorithm::kVII:
      return "VII";
  }
  return "?";
}

bool EstimatesHeight(Algorithm a) { return a != Algorithm::kI && a != Algorithm::kIII; }

// ---------------------------------------------------------------------------
// Algorithms I–IV: one image's position fix.

namespace {

// One image light on the runway plane (z = 0) relative to the aircraft, per
// unit height: x_p − x_b = h·x̃, y_p − y_b = h·ỹ (eqs. 4.13–4.16, written
// with the ray d = T_{c/i}ᵀ (1, U, V) instead of s1…s6: the same numbers),
// and their derivatives by the light's (u, v).
struct GroundRatio {
  int index = 0;  // into the image lights
  double x = 0, y = 0;
  Eigen::Vector2d dx_duv = Eigen::Vector2d::Zero(), dy_duv = Eigen::Vector2d::Zero();
};

std::vector<GroundRatio> GroundRatios(const FixInput& in) {
  const Eigen::Matrix3d r = CameraFromRunway(in.psi, in.theta, in.phi);
  const double f = in.cam.focal_px;
  const Eigen::Vector3d du = r.row(1).transpose() / f, dv = r.row(2).transpose() / f;
  std::vector<GroundRatio> out;
  out.reserve(in.image.size());
  for (size_t p = 0; p < in.image.size(); ++p) {
    const double uu = (in.image[p].x() - in.cam.uc) / f, vv = (in.image[p].y() - in.cam.vc) / f;
    const Eigen::Vector3d d = r.transpose() * Eigen::Vector3d(1.0, uu, vv);
    // Only rays that meet the ground well ahead (below the horizon).
    if (!(d.z() > 1e-4)) continue;
    GroundRatio g;
    g.index = static_cast<int>(p);
    g.x = d.x() / d.z();
    g.y = d.y() / d.z();
    const double z2 = d.z() * d.z();
    g.dx_duv << (du.x() * d.z() - d.x() * du.z()) / z2, (dv.x() * d.z() - d.x() * dv.z()) / z2;
    g.dy_duv << (du.y() * d.z() - d.y() * du.z()) / z2, (dv.y() * d.z() - d.y() * dv.z()) / z2;
    out.push_back(g);
  }
  return out;
}

// An image statistic (a min, a max or a mean of ratios) with its gradient by
// the image lights' (u, v) and any variance beyond the pixel noise.
struct Stat {
  double value = 0.0;
  std::vector<std::pair<int, Eigen::Vector2d>> grad;
  double extra_var = 0.0;
};

Stat Extreme(const std::vector<GroundRatio>& g, bool use_y, bool want_max) {
  size_t best = 0;
  for (size_t i = 1; i < g.size(); ++i) {
    const double a = use_y ? g[i].y : g[i].x, b = use_y ? g[best].y : g[best].x;
    if (want_max ? a > b : a < b) best = i;
  }
  Stat s;
  s.value = use_y ? g[best].y : g[best].x;
  s.grad.push_back({g[best].index, use_y ? g[best].dy_duv : g[best].dx_duv});
  return s;
}

// The lights whose scaled index 100·i/n (i = 1…n, ordered by value) lies in
// [lo, hi] (Tables 5.1 and 5.3).
std::vector<size_t> ScaledIndexRange(size_t n, double lo, double hi) {
  std::vector<size_t> out;
  for (size_t i = 1; i <= n; ++i) {
    const double k = 100.0 * static_cast<double>(i) / static_cast<double>(n);
    if (k >= lo - 1e-9 && k <= hi + 1e-9) out.push_back(i - 1);
  }
  return out;
}

// Mean of the ordered ratios in a scaled-index range; `fpc` the fraction of
// the expected lights not seen (their sampling variance).
Stat OrderedMean(std::vector<GroundRatio> g, bool use_y, double lo, double hi, double fpc) {
  std::sort(g.begin(), g.end(), [&](const GroundRatio& a, const GroundRatio& b) {
    return use_y ? a.y < b.y : a.x < b.x;
  });
  const std::vector<size_t> sel = ScaledIndexRange(g.size(), lo, hi);
  Stat s;
  if (sel.empty()) return s;
  const double m = static_cast<double>(sel.size());
  double sum = 0, sum2 = 0;
  for (size_t i : sel) {
    const double v = use_y ? g[i].y : g[i].x;
    sum += v;
    sum2 += v * v;
    s.grad.push_back({g[i].index, (use_y ? g[i].dy_duv : g[i].dx_duv) / m});
  }
  s.value = sum / m;
  if (fpc > 0 && sel.size() > 1) {
    const double var = std::max(0.0, (sum2 - sum * sum / m) / (m - 1.0));
    s.extra_var = fpc * var / m;
  }
  return s;
}

double ModelOrderedMean(std::vector<double> v, double lo, double hi) {
  std::sort(v.begin(), v.end());
  const std::vector<size_t> sel = ScaledIndexRange(v.size(), lo, hi);
  double sum = 0;
  for (size_t i : sel) sum += v[i];
  return sel.empty() ? 0.0 : sum / static_cast<double>(sel.size());
}

// Newton-Raphson on the envelope cost J of eq. (4.24) over (x_b, y_b, h),
// with the analytic gradient and Hessian of eqs. (4.39)–(4.50). `s` holds
// the image extremes (x̃min, x̃max, ỹmin, ỹmax), `m` the model's (x_imin,
// x_imax, y_imin, y_imax). nullopt when the Hessian is singular or h ≤ 0.
std::optional<Eigen::Vector3d> EnvelopeNewton(const Eigen::Vector4d& s, const Eigen::Vector4d& m,
                                              double w1, double w2, Eigen::Vector3d x) {
  const double nw = std::sqrt(w1 * w1 + w2 * w2), r2 = std::sqrt(2.0);
  // With h > 0 the projected minimum is at the minimum ratio:
  // x_pmin = x_b + h·x̃min and ∂x_pmin/∂h = x̃min (eqs. 4.27–4.38).
  const auto cost = [&](const Eigen::Vector3d& q) {
    const double e1 = m(0) - (q(0) + q(2) * s(0)), e2 = m(1) - (q(0) + q(2) * s(1));
    const double e3 = m(2) - (q(1) + q(2) * s(2)), e4 = m(3) - (q(1) + q(2) * s(3));
    return (w1 * e1 * e1 + w2 * e2 * e2) / nw + (e3 * e3 + e4 * e4) / r2;
  };
  double j_prev = cost(x);
  for (int it = 0; it < 50; ++it) {
    const double e1 = m(0) - (x(0) + x(2) * s(0)), e2 = m(1) - (x(0) + x(2) * s(1));
    const double e3 = m(2) - (x(1) + x(2) * s(2)), e4 = m(3) - (x(1) + x(2) * s(3));
    Eigen::Vector3d g;
    g(0) = -2.0 / nw * (w1 * e1 + w2 * e2);
    g(1) = -r2 * (e3 + e4);
    g(2) = -2.0 * ((w1 * e1 * s(0) + w2 * e2 * s(1)) / nw + (e3 * s(2) + e4 * s(3)) / r2);
    Eigen::Matrix3d h;
    h(0, 0) = 2.0 * (w1 + w2) / nw;
    h(0, 1) = h(1, 0) = 0.0;
    h(0, 2) = h(2, 0) = 2.0 / nw * (w1 * s(0) + w2 * s(1));
    h(1, 1) = 2.0 * r2;
    h(1, 2) = h(2, 1) = r2 * (s(2) + s(3));
    h(2, 2) = 2.0 * ((w1 * s(0) * s(0) + w2 * s(1) * s(1)) / nw + (s(2) * s(2) + s(3) * s(3)) / r2);
    const Eigen::FullPivLU<Eigen::Matrix3d> lu(h);
    if (!lu.isInvertible()) return std::nullopt;
    x -= lu.solve(g);
    const double j = cost(x);
    if (std::abs(j - j_prev) <= 1e-12 * std::max(1.0, j_prev)) break;  // Table 4.4 step 10
    j_prev = j;
  }
  if (!x.allFinite() || !(x(2) > 0)) return std::nullopt;
  return x;
}

}  // namespace

std::optional<PositionFix> PositionFixFor(Algorithm a, const FixInput& in, std::string* why) {
  const auto fail = [&](std::string msg) -> std::optional<PositionFix> {
    if (why != nullptr) *why = std::move(msg);
    return std::nullopt;
  };
  if (in.model.size() < 4) {
    return fail(
        fmt::format("{} model light(s) in view at the predicted position", in.model.size()));
  }
  const std::vector<GroundRatio> g = GroundRatios(in);
  if (g.size() < 4) {
    return fail(fmt::format("{} image light(s) below the horizon (need 4)", g.size()));
  }
  std::vector<double> mx, my;
  for (const Eigen::Vector3d& p : in.model) {
    mx.push_back(p.x());
    my.push_back(p.y());
  }
  const double fpc = in.model.size() > g.size() ? 1.0 - static_cast<double>(g.size()) /
                                                            static_cast<double>(in.model.size())
                                                : 0.0;
  std::vector<Stat> stats;
  // G maps the statistics (and the altitude for I and III) to the fix.
  std::function<std::optional<Eigen::Vector3d>(const Eigen::VectorXd&, double)> solve;
  const bool uses_altitude = !EstimatesHeight(a);
  if (uses_altitude && !(in.altitude_ft > 0)) {
    return fail(fmt::format("the altimeter reads {:.1f} ft (needs > 0)", in.altitude_ft));
  }
  switch (a) {
    case Algorithm::kI:
    case Algorithm::kII: {
      stats = {Extreme(g, false, false), Extreme(g, false, true), Extreme(g, true, false),
               Extreme(g, true, true)};
      const Eigen::Vector4d mm(
          *std::min_element(mx.begin(), mx.end()), *std::max_element(mx.begin(), mx.end()),
          *std::min_element(my.begin(), my.end()), *std::max_element(my.begin(), my.end()));
      const double w1 = in.w1, w2 = in.w2;
      if (a == Algorithm::kI) {
        // eqs. 4.22–4.23.
        solve = [mm, w1, w2](const Eigen::VectorXd& s, double h) -> std::optional<Eigen::Vector3d> {
          const double x = (w1 * (mm(0) - h * s(0)) + w2 * (mm(1) - h * s(1))) / (w1 + w2);
          const double y = 0.5 * ((mm(2) - h * s(2)) + (mm(3) - h * s(3)));
          return Eigen::Vector3d(x, y, -h);
        };
      } else {
        const Eigen::Vector3d start(in.guess.x(), in.guess.y(), std::max(1.0, -in.guess.z()));
        solve = [mm, w1, w2, start](const Eigen::VectorXd& s,
                                    double) -> std::optional<Eigen::Vector3d> {
          const std::optional<Eigen::Vector3d> q =
              EnvelopeNewton(Eigen::Vector4d(s(0), s(1), s(2), s(3)), mm, w1, w2, start);
          if (!q) return std::nullopt;
          return Eigen::Vector3d(q->x(), q->y(), -q->z());
        };
      }
      break;
    }
    case Algorithm::kIII: {
      // eqs. 5.8–5.9: the nearest 40 % for along-track, all for cross-track.
      stats = {OrderedMean(g, false, 0, 40, fpc), OrderedMean(g, true, 0, 100, fpc)};
      const double b1 = ModelOrderedMean(mx, 0, 40), b2 = ModelOrderedMean(my, 0, 100);
      solve = [b1, b2](const Eigen::VectorXd& s, double h) -> std::optional<Eigen::Vector3d> {
        return Eigen::Vector3d(b1 - h * s(0), b2 - h * s(1), -h);
      };
      break;
    }
    case Algorithm::kIV: {
      // eqs. 5.12–5.18: the least-squares solution of four structures.
      stats = {OrderedMean(g, false, 0, 40, fpc), OrderedMean(g, true, 0, 100, fpc),
               OrderedMean(g, true, 0, 15, fpc), OrderedMean(g, true, 85, 100, fpc)};
      const Eigen::Vector4d b(ModelOrderedMean(mx, 0, 40), ModelOrderedMean(my, 0, 100),
                              ModelOrderedMean(my, 0, 15), ModelOrderedMean(my, 85, 100));
      solve = [b](const Eigen::VectorXd& s, double) -> std::optional<Eigen::Vector3d> {
        Eigen::Matrix<double, 4, 3> A;
        A << 1, 0, s(0), 0, 1, s(1), 0, 1, s(2), 0, 1, s(3);
        const Eigen::Matrix3d ata = A.transpose() * A;
        const Eigen::FullPivLU<Eigen::Matrix3d> lu(ata);
        if (!lu.isInvertible() || std::abs(s(2) - s(3)) < 1e-9) return std::nullopt;
        const Eigen::Vector3d q = lu.solve(A.transpose() * b);
        if (!(q(2) > 0)) return std::nullopt;
        return Eigen::Vector3d(q(0), q(1), -q(2));
      };
      break;
    }
    default:
      return fail("not a position-fix algorithm");
  }
  Eigen::VectorXd s(static_cast<Eigen::Index>(stats.size()));
  for (size_t i = 0; i < stats.size(); ++i) {
    if (stats[i].grad.empty()) return fail("too few image lights for the ordered structures");
    s(static_cast<Eigen::Index>(i)) = stats[i].value;
  }
  const double h = uses_altitude ? in.altitude_ft : 0.0;
  const std::optional<Eigen::Vector3d> x = solve(s, h);
  if (!x || !x->allFinite()) return fail("the image's lights give no solution (degenerate spread)");
  // Covariance: central differences of G by each statistic (and the
  // altitude), with the statistics' covariance from the pixel noise.
  const Eigen::Index k = s.size();
  Eigen::MatrixXd js(3, k);
  for (Eigen::Index i = 0; i < k; ++i) {
    const double step = 1e-6 * std::max(1.0, std::abs(s(i)));
    Eigen::VectorXd sp = s, sm = s;
    sp(i) += step;
    sm(i) -= step;
    const std::optional<Eigen::Vector3d> xp = solve(sp, h), xm = solve(sm, h);
    if (!xp || !xm) return fail("the fix is at a singular configuration");
    js.col(i) = (*xp - *xm) / (2.0 * step);
  }
  // Statistics' covariance: Σ over image lights of their gradients.
  Eigen::MatrixXd grads = Eigen::MatrixXd::Zero(k, 2 * static_cast<Eigen::Index>(in.image.size()));
  Eigen::MatrixXd cs = Eigen::MatrixXd::Zero(k, k);
  for (Eigen::Index i = 0; i < k; ++i) {
    for (const auto& [p, gr] : stats[static_cast<size_t>(i)].grad) {
      const size_t pu = static_cast<size_t>(p);
      const double wt = pu < in.light_weight.size() ? in.light_weight[pu] : 1.0;
      grads.block(i, 2 * p, 1, 2) += std::sqrt(wt) * gr.transpose();
    }
    cs(i, i) += stats[static_cast<size_t>(i)].extra_var;
  }
  // Lights in one image row (column) share their rounding: their v (u)
  // columns add before squaring (as in FeatureCovariance).
  {
    std::vector<double> us, vs;
    for (const Eigen::Vector2d& q : in.image) {
      us.push_back(q.x());
      vs.push_back(q.y());
    }
    const std::vector<int> col = ClusterIds(us, 0.05), row = ClusterIds(vs, 0.05);
    const Eigen::Index m = static_cast<Eigen::Index>(in.image.size());
    Eigen::MatrixXd grouped = Eigen::MatrixXd::Zero(k, 2 * m);
    for (Eigen::Index p = 0; p < m; ++p) {
      grouped.col(2 * col[static_cast<size_t>(p)]) += grads.col(2 * p);
      grouped.col(2 * row[static_cast<size_t>(p)] + 1) += grads.col(2 * p + 1);
    }
    cs +=
        in.rounding_var * grouped * grouped.transpose() + in.noise_var * grads * grads.transpose();
  }
  PositionFix fix;
  fix.pos = *x;
  fix.cov = js * cs * js.transpose();
  if (uses_altitude) {
    const double step = 1e-6 * std::max(1.0, h);
    const std::optional<Eigen::Vector3d> xp = solve(s, h + step), xm = solve(s, h - step);
    if (xp && xm) {
      const Eigen::Vector3d jh = (*xp - *xm) / (2.0 * step);
      fix.cov += in.altitude_var * jh * jh.transpose();
    }
  }
  fix.cov = 0.5 * (fix.cov + fix.cov.transpose());
  // A floor: no fix is better than a hundredth of a foot.
  fix.cov += 1e-4 * Eigen::Matrix3d::Identity();
  return fix;
}

// ---------------------------------------------------------------------------
// The filters.

namespace {

// Lights this close to the sensor's edge are not compared (px).
constexpr double kEdgeMarginPx = 2.0;
// The widest association gate near the edges (px): beyond it the
// prediction is too uncertain to tell one light from the next.
constexpr double kMaxGatePx = 20.0;
// The prediction's image uncertainty (px, 1σ) below which its linearised
// innovation χ² is trusted to reject an inconsistent image.
constexpr double kLinearPx = 3.0;
// A margin that keeps every projected light (the selection is made).
constexpr double kNoWindow = -1e12;

double RoundingVar(const EstimatorOptions& o) { return o.quantised ? 1.0 / 12.0 : 0.0; }
double NoiseVar(const EstimatorOptions& o) { return o.pixel_sigma_px * o.pixel_sigma_px + 1e-6; }

// The filter's own check of its measurement noise: the running mean of
// the innovations' χ² per degree of freedom (about 1 when the modelled
// noise is the real one). Where it is above 1 — errors the model does not
// know, such as a rounding error shared by many lights or held for many
// frames — the measurement covariance is scaled by it, so the σ follow
// what the innovations show (covariance matching).
class Consistency {
 public:
  double Scale() const { return std::max(1.0, mean_); }
  void Add(double d2, int dof, double scale) {
    if (!std::isfinite(d2) || dof <= 0) return;
    // Per degree of freedom at the unscaled noise; one frame counts at most 100.
    const double v = std::min(100.0, d2 * scale / dof);
    mean_ += kWeight * (v - mean_);
  }

 private:
  static constexpr double kWeight = 0.05;  // about the last 20 frames
  double mean_ = 1.0;
};

class FilterBase : public Estimator {
 protected:
  FilterBase(const std::vector<Light>& layout, const CameraIntrinsics& cam,
             const EstimatorOptions& o)
      : layout_(layout), cam_(cam), o_(o) {}

  // Translational prediction block (constant velocity, white acceleration).
  void PredictTranslation(double dt, Eigen::MatrixXd& f, Eigen::MatrixXd& q) const {
    f.topLeftCorner(6, 6) = kf::Transition(fusion::MotionModel::kConstantVelocity, dt);
    q.topLeftCorner(6, 6) =
        kf::ProcessNoise(fusion::MotionModel::kConstantVelocity, dt, o_.accel_psd);
  }

  Estimate Fill(const Frame& f) const {
    Estimate e;
    e.t_s = f.t_s;
    e.pos = x_.head<3>();
    e.vel = x_.segment<3>(3);
    e.pos_cov = p_.topLeftCorner<3, 3>();
    e.vel_cov = p_.block<3, 3>(3, 3);
    e.image_lights = static_cast<int>(f.lights.size());
    return e;
  }

  // Advances the state to the frame's time; false on the first frame.
  bool Advance(const Frame& f) {
    if (!t_) {
      t_ = f.t_s;
      return false;
    }
    const double dt = f.t_s - *t_;
    t_ = f.t_s;
    if (!(dt > 0)) return true;
    frame_dt_ = dt;
    const Eigen::Index n = x_.size();
    Eigen::MatrixXd fm = Eigen::MatrixXd::Identity(n, n), q = Eigen::MatrixXd::Zero(n, n);
    PredictTranslation(dt, fm, q);
    PredictExtra(dt, f, fm, q);
    x_ = fm * x_;
    p_ = fm * p_ * fm.transpose() + q;
    p_ = 0.5 * (p_ + p_.transpose()).eval();
    return true;
  }
  virtual void PredictExtra(double, const Frame&, Eigen::MatrixXd&, Eigen::MatrixXd&) const {}

  // The prediction's image uncertainty (the largest 1σ of a light, px,
  // through each light's Jacobian by the first `cols` states) sets the gate
  // within which an image light near the view's edge follows the nearest
  // predicted one: 3σ, at least a pixel, at most kMaxGatePx. It also
  // decides whether the χ² gate applies (Gate).
  template <typename Jacobians>
  double AssociationGate(const Jacobians& jac, int cols) {
    double worst = 0.0;
    const Eigen::MatrixXd p = p_.topLeftCorner(cols, cols);
    for (const auto& j : jac) {
      const Eigen::MatrixXd jj = j.leftCols(cols);
      const Eigen::MatrixXd s = jj * p * jj.transpose();
      worst = std::max(worst, std::max(s(0, 0), s(1, 1)));
    }
    spread_px_ = std::sqrt(worst);
    return std::min(1.0 + 3.0 * spread_px_, kMaxGatePx);
  }
  // The 99.9 % χ² gate for `dof` measurements; 0 (none) while the
  // prediction is beyond kLinearPx (the linearised χ² says little there:
  // the start, from 1000 ft off) and after a second of refused images in a
  // row (then the prediction is what is wrong).
  double Gate(int dof) const {
    static constexpr double kChi2[] = {0,     10.83, 13.82, 16.27, 18.47,
                                       20.52, 22.46, 24.32, 26.12, 27.88};
    if (refused_run_ >= kAcceptAfterRefused || spread_px_ > kLinearPx || dof < 1 || dof > 9)
      return 0.0;
    return kChi2[dof];
  }
  // Whether the update at χ² `d2` was refused by `gate`; counts the run.
  bool Refused(double d2, double gate) {
    const bool refused = gate > 0 && d2 > gate;
    refused_run_ = refused ? refused_run_ + 1 : 0;
    return refused;
  }

  const std::vector<Light>& layout_;
  CameraIntrinsics cam_;
  EstimatorOptions o_;
  Eigen::VectorXd x_;
  Eigen::MatrixXd p_;
  std::optional<double> t_;
  double frame_dt_ = 0.0;  // the last interval between frames
  Consistency consistency_;
  double spread_px_ = 0.0;  // see AssociationGate
  int refused_run_ = 0;
  static constexpr int kAcceptAfterRefused = 10;
};

Eigen::MatrixXd InitialCovariance(const EstimatorOptions& o, Eigen::Index n) {
  Eigen::MatrixXd p = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < 3; ++i) {
    p(i, i) = o.initial_position_sigma_ft(i) * o.initial_position_sigma_ft(i);
    p(3 + i, 3 + i) = o.initial_velocity_sigma_fps * o.initial_velocity_sigma_fps;
  }
  return p;
}

// Algorithms I–IV: a position fix per image into the six-state filter of
// Appendix B (measurement H = [I 0], R the fix's covariance).
class FixFilter final : public FilterBase {
 public:
  FixFilter(Algorithm a, const std::vector<Light>& layout, const CameraIntrinsics& cam,
            const EstimatorOptions& o, const InitialGuess& init)
      : FilterBase(layout, cam, o), a_(a) {
    x_ = Eigen::VectorXd::Zero(6);
    x_.head<3>() = init.pos;
    x_.segment<3>(3) = init.vel;
    p_ = InitialCovariance(o, 6);
  }

  Estimate Step(const Frame& f) override {
    Advance(f);
    Pose pred;
    pred.x = x_.head<3>();
    if (!EstimatesHeight(a_)) pred.x.z() = -f.altitude_ft;
    pred.psi = f.psi;
    pred.theta = f.theta;
    pred.phi = f.phi;
    FixInput in;
    in.image = f.lights;
    in.psi = f.psi;
    in.theta = f.theta;
    in.phi = f.phi;
    in.cam = cam_;
    in.altitude_ft = f.altitude_ft;
    in.altitude_var = o_.altimeter_sigma_ft * o_.altimeter_sigma_ft + 1e-4;
    in.rounding_var = RoundingVar(o_);
    in.noise_var = NoiseVar(o_);
    in.w1 = o_.w1;
    in.w2 = o_.w2;
    // Each image light's motion between frames, from where its ray meets
    // the runway plane and the predicted velocity.
    std::vector<double> weight_of_light(f.lights.size(), 1.0);
    {
      const Eigen::Matrix3d r = CameraFromRunway(f.psi, f.theta, f.phi);
      const double h = std::max(1.0, -pred.x.z());
      const Eigen::Vector3d v = x_.segment<3>(3);
      const double dt = frame_dt_ > 0 ? frame_dt_ : 0.1;
      Eigen::Matrix<double, 2, 6> jac;
      for (size_t i = 0; i < f.lights.size(); ++i) {
        const Eigen::Vector3d d =
            r.transpose() * Eigen::Vector3d(1.0, (f.lights[i].x() - cam_.uc) / cam_.focal_px,
                                            (f.lights[i].y() - cam_.vc) / cam_.focal_px);
        if (!(d.z() > 1e-4)) continue;
        const Eigen::Vector3d ground = pred.x + (h / d.z()) * d;
        if (ProjectWithJacobian(pred, cam_, ground, jac)) {
          weight_of_light[i] = LightWeight((jac.leftCols<3>() * v).norm() * dt);
        }
      }
    }
    // The fix with the model adapted at a predicted position (the lights
    // in view there, report §5.1), lights that would share a pixel merged
    // as they are in the image (else the far end of the runway, dozens of
    // lights in a few pixels, weighs differently in the two).
    const double assoc_gate = AssociationGate(PredictImage(layout_, pred, cam_).jac, 3);
    const auto fix_at = [&](const Eigen::Vector3d& at, std::string* why) {
      Pose p = pred;
      p.x = at;
      const LightSelection sel =
          SelectLights(layout_, p, cam_, f.lights, kEdgeMarginPx, assoc_gate);
      const PredictedImage pi = PredictImage(sel.model, p, cam_, kNoWindow);
      in.model = pi.world;
      in.image = sel.image;
      std::vector<size_t> index = sel.image_index;  // into f.lights
      if (a_ == Algorithm::kIV) {
        // The ordered structures cut the lights at fractions of their
        // number, so the two sets must hold the same lights, merged alike:
        // keep the pairs of predicted and image lights that are each
        // other's nearest within the gate (when most lights pair).
        const auto nearest = [](const std::vector<Eigen::Vector2d>& set, const Eigen::Vector2d& q) {
          size_t best = 0;
          double d2 = std::numeric_limits<double>::infinity();
          for (size_t i = 0; i < set.size(); ++i) {
            const double d = (set[i] - q).squaredNorm();
            if (d < d2) {
              d2 = d;
              best = i;
            }
          }
          return std::pair<size_t, double>(best, d2);
        };
        std::vector<Eigen::Vector3d> model;
        std::vector<Eigen::Vector2d> image;
        std::vector<size_t> paired;
        for (size_t i = 0; i < pi.uv.size() && !sel.image.empty(); ++i) {
          const auto [j, d2] = nearest(sel.image, pi.uv[i]);
          if (d2 > assoc_gate * assoc_gate || nearest(pi.uv, sel.image[j]).first != i) continue;
          model.push_back(pi.world[i]);
          image.push_back(sel.image[j]);
          paired.push_back(sel.image_index[j]);
        }
        if (2 * model.size() >= std::min(pi.uv.size(), sel.image.size())) {
          in.model = std::move(model);
          in.image = std::move(image);
          index = std::move(paired);
        }
      }
      in.light_weight.clear();
      for (size_t i : index) in.light_weight.push_back(weight_of_light[i]);
      in.guess = at;
      return PositionFixFor(a_, in, why);
    };
    std::string why;
    const std::optional<PositionFix> fix = fix_at(pred.x, &why);
    const int model_lights = static_cast<int>(in.model.size());
    Estimate e;
    if (fix) {
      // The fix depends on the prediction through the adapted model: where
      // the view clips the lighting (the approach lights leaving the bottom
      // of the image), the nearest light in view moves with the predicted
      // position and the fix only echoes it. Linearised, fix ≈ x + B (x̂ − x):
      // the measurement of x is (I − B) x, with B from central differences
      // over the prediction's σ (where its error lies).
      Eigen::Matrix3d b = Eigen::Matrix3d::Zero();
      const Eigen::Vector3d min_step(5.0, 1.0, 1.0), max_step(1000.0, 200.0, 100.0);
      for (int i = 0; i < 3; ++i) {
        if (i == 2 && !EstimatesHeight(a_)) continue;  // the altimeter places the model
        const double step =
            std::clamp(std::sqrt(std::max(0.0, p_(i, i))), min_step(i), max_step(i));
        Eigen::Vector3d up = pred.x, down = pred.x;
        up(i) += step;
        down(i) -= step;
        const std::optional<PositionFix> fu = fix_at(up, nullptr), fd = fix_at(down, nullptr);
        if (fu && fd) b.col(i) = (fu->pos - fd->pos) / (2.0 * step);
      }
      const Eigen::Matrix3d hm = Eigen::Matrix3d::Identity() - b;
      const Eigen::Vector3d offset = b * pred.x;
      const kf::MeasurementModel model =
          [hm, offset](const Eigen::VectorXd& x) -> std::optional<kf::Linearisation> {
        kf::Linearisation l;
        l.h = hm * x.head<3>() + offset;
        l.jac = Eigen::MatrixXd::Zero(3, x.size());
        l.jac.leftCols<3>() = hm;
        return l;
      };
      // A fix inconsistent with the prediction (beyond the 99.9 % χ² gate,
      // where the prediction is within a few pixels) is an outlier — a
      // light taken for another at the edge of the view — and is not used,
      // unless a second of them in a row says the prediction is wrong.
      const double scale = consistency_.Scale();
      const double gate = Gate(3);
      const double d2 = kf::IteratedUpdate(x_, p_, fix->pos, model, scale * fix->cov, gate, 1);
      consistency_.Add(d2, 3, scale);
      e = Fill(f);
      if (!std::isfinite(d2)) {
        e.note = "the fix's covariance is not positive definite";
      } else if (Refused(d2, gate)) {
        e.note = fmt::format("fix {:.0f} ft from the prediction (χ² {:.0f}): not used",
                             (fix->pos - pred.x).norm(), d2);
      } else {
        e.image_used = true;
      }
    } else {
      e = Fill(f);
      e.note = why;
    }
    e.model_lights = model_lights;
    return e;
  }

 private:
  Algorithm a_;
};

// Algorithms V–VII: the six image features as the measurement.
class FeatureFilter final : public FilterBase {
 public:
  FeatureFilter(Algorithm a, const std::vector<Light>& layout, const CameraIntrinsics& cam,
                const EstimatorOptions& o, const InitialGuess& init)
      : FilterBase(layout, cam, o), a_(a) {
    const Eigen::Index n = a == Algorithm::kV ? 6 : (a == Algorithm::kVI ? 9 : 10);
    x_ = Eigen::VectorXd::Zero(n);
    x_.head<3>() = init.pos;
    x_.segment<3>(3) = init.vel;
    p_ = InitialCovariance(o, n);
    if (a == Algorithm::kVI) {
      p_.block<3, 3>(6, 6) =
          o.gps_bias_sigma_ft * o.gps_bias_sigma_ft * Eigen::Matrix3d::Identity();
    }
    if (a == Algorithm::kVII) {
      x_(6) = init.psi;
      x_(7) = init.theta;
      p_(6, 6) = std::pow(o.initial_yaw_sigma_deg * kRadPerDeg, 2);
      p_(7, 7) = std::pow(o.initial_pitch_sigma_deg * kRadPerDeg, 2);
      p_(8, 8) = p_(9, 9) = std::pow(o.initial_rate_sigma_dps * kRadPerDeg, 2);
    }
  }

  Estimate Step(const Frame& f) override {
    const bool first_frame = !Advance(f);
    const bool bootstrapped = first_frame && a_ != Algorithm::kVII && Bootstrap(f);
    if (first_frame && !bootstrapped && a_ == Algorithm::kVI && f.gps) {
      // Start from the first GPS fix: its error is the bias plus noise, so
      // the position and bias errors are correlated (x̂ − x = b + n, b̂ − b = −b).
      x_.head<3>() = *f.gps;
      const double b2 = o_.gps_bias_sigma_ft * o_.gps_bias_sigma_ft;
      const double n2 = o_.gps_sigma_ft * o_.gps_sigma_ft;
      p_.topLeftCorner<3, 3>() = (b2 + n2) * Eigen::Matrix3d::Identity();
      p_.block<3, 3>(0, 6) = -b2 * Eigen::Matrix3d::Identity();
      p_.block<3, 3>(6, 0) = -b2 * Eigen::Matrix3d::Identity();
      gps_started_ = true;
    }
    phi_ = f.phi;
    Estimate e;
    std::string note;
    bool used = false;
    int model_lights = 0;
    const bool with_gps = a_ == Algorithm::kVI && f.gps && !(gps_started_ && first_);
    first_ = false;
    bool with_image = f.lights.size() >= 3;
    if (!with_image) {
      note = fmt::format("{} image light(s): the image cannot update", f.lights.size());
    }
    if (with_image || with_gps) {
      const Eigen::Index n = x_.size();
      const auto pose_of = [&](const Eigen::VectorXd& x) {
        Pose p;
        p.x = x.head<3>();
        p.psi = a_ == Algorithm::kVII ? x(6) : f.psi;
        p.theta = a_ == Algorithm::kVII ? x(7) : f.theta;
        p.phi = f.phi;
        return p;
      };
      const Algorithm alg = a_;
      // Each image light's ∂(u, v)/∂state.
      const auto state_jacobians = [n, alg](const PredictedImage& img) {
        std::vector<Eigen::MatrixXd> jac(img.uv.size());
        for (size_t i = 0; i < img.uv.size(); ++i) {
          jac[i] = Eigen::MatrixXd::Zero(2, n);
          jac[i].leftCols<3>() = img.jac[i].leftCols<3>();
          if (alg == Algorithm::kVII) jac[i].middleCols<2>(6) = img.jac[i].middleCols<2>(3);
        }
        return jac;
      };
      // The lights compared: the prediction decides which (SelectLights),
      // associating image lights near the edge of the view within 3σ of
      // the prediction's image position (at most kMaxGatePx).
      const double gate = AssociationGate(state_jacobians(PredictImage(layout_, pose_of(x_), cam_)),
                                          static_cast<int>(n));
      const LightSelection sel =
          SelectLights(layout_, pose_of(x_), cam_, f.lights, kEdgeMarginPx, gate);
      const std::vector<Eigen::Vector2d>& seen = sel.image;
      if (with_image && seen.size() < 3) {
        with_image = false;
        note = fmt::format("{} image light(s) inside the view's window", seen.size());
      }
      // The predicted image at the prior fixes how many lights are expected.
      const PredictedImage prior = PredictImage(sel.model, pose_of(x_), cam_, kNoWindow);
      model_lights = static_cast<int>(prior.uv.size());
      const int rows = (with_image ? 6 : 0) + (with_gps ? 3 : 0);
      if (rows == 0) {
        Estimate idle = Fill(f);
        idle.note = note;
        idle.model_lights = model_lights;
        return idle;
      }
      Eigen::VectorXd z(rows);
      Eigen::MatrixXd r = Eigen::MatrixXd::Zero(rows, rows);
      if (with_image) {
        z.head<6>() = ImageFeatures(seen);
        const double expected = std::max<double>(seen.size(), prior.uv.size());
        // Pixel noise at the predicted lights, each weighted by how long its
        // error stays (LightWeight); the sampling of lights not detected
        // from the seen ones.
        std::vector<double> weight(prior.uv.size(), 1.0);
        const double dt = frame_dt_ > 0 ? frame_dt_ : 0.1;
        for (size_t i = 0; i < prior.uv.size(); ++i) {
          Eigen::Vector2d motion = prior.jac[i].leftCols<3>() * x_.segment<3>(3);
          if (a_ == Algorithm::kVII) motion += prior.jac[i].middleCols<2>(3) * x_.segment<2>(8);
          weight[i] = LightWeight(motion.norm() * dt);
        }
        r.topLeftCorner<6, 6>() =
            FeatureCovariance(prior.uv, RoundingVar(o_), NoiseVar(o_), 0.0, weight) +
            FeatureCovariance(seen, 0.0, 0.0, expected) +
            1e-6 * Eigen::Matrix<double, 6, 6>::Identity();
      }
      if (with_gps) {
        z.tail<3>() = *f.gps;
        r.bottomRightCorner<3, 3>() =
            o_.gps_sigma_ft * o_.gps_sigma_ft * Eigen::Matrix3d::Identity();
      }
      const kf::MeasurementModel model =
          [&, n, rows](const Eigen::VectorXd& x) -> std::optional<kf::Linearisation> {
        kf::Linearisation l;
        l.h = Eigen::VectorXd::Zero(rows);
        l.jac = Eigen::MatrixXd::Zero(rows, n);
        if (with_image) {
          const PredictedImage img = PredictImage(sel.model, pose_of(x), cam_, kNoWindow);
          if (img.uv.size() < 3) return std::nullopt;
          const std::optional<Eigen::MatrixXd> fj = FeatureJacobian(img.uv, state_jacobians(img));
          if (!fj) return std::nullopt;
          l.h.head<6>() = ImageFeatures(img.uv);
          l.jac.topRows<6>() = *fj;
        }
        if (with_gps) {
          // eqs. 6.80–6.82: position plus bias.
          l.h.tail<3>() = x.head<3>() + x.segment<3>(6);
          l.jac.bottomRows<3>().leftCols<3>().setIdentity();
          l.jac.bottomRows<3>().middleCols<3>(6).setIdentity();
        }
        return l;
      };
      const int iterations = o_.iterated ? o_.iterations : 1;
      const Eigen::VectorXd x_before = x_;
      const Eigen::MatrixXd p_before = p_;
      // As for the fixes: an image inconsistent with the prediction (a bar
      // of lights taken for another, lights merged differently) is not used.
      const double chi2_gate = Gate(rows);
      const double scale = consistency_.Scale();
      const double d2 =
          kf::IteratedUpdate(x_, p_, z, model, scale * r, chi2_gate, iterations, 1e-3);
      consistency_.Add(d2, rows, scale);
      if (std::isfinite(d2) && Refused(d2, chi2_gate)) {
        note = fmt::format("image inconsistent with the prediction (χ² {:.0f}): not used", d2);
      } else if (std::isfinite(d2) && x_.allFinite() && p_.allFinite()) {
        used = with_image;
      } else {
        x_ = x_before;
        p_ = p_before;
        if (note.empty()) note = "the predicted image has too few lights or a zero spread";
      }
    }
    e = Fill(f);
    e.image_used = used;
    e.note = note;
    e.model_lights = model_lights;
    if (a_ == Algorithm::kVI) e.gps_bias = x_.segment<3>(6);
    if (a_ == Algorithm::kVII) {
      e.attitude = x_.segment<4>(6);
      e.attitude_sigma = p_.diagonal().segment<4>(6).cwiseMax(0.0).cwiseSqrt();
    }
    return e;
  }

 private:
  void PredictExtra(double dt, const Frame&, Eigen::MatrixXd& f,
                    Eigen::MatrixXd& q) const override {
    if (a_ == Algorithm::kVI) {
      // The bias is constant (eqs. 6.83–6.85): identity, no noise.
      return;
    }
    if (a_ != Algorithm::kVII) return;
    // eq. (6.90), at the current pitch and the measured roll.
    const double sec = 1.0 / std::cos(x_(7));
    f(6, 8) = std::cos(phi_) * sec * dt;
    f(6, 9) = std::sin(phi_) * sec * dt;
    f(7, 8) = -std::sin(phi_) * dt;
    f(7, 9) = std::cos(phi_) * dt;
    // White angular acceleration on the rates, integrated into the angles.
    const double qa = o_.angular_accel_psd * kRadPerDeg * kRadPerDeg;
    const double t2 = dt * dt, t3 = t2 * dt;
    for (int i = 0; i < 2; ++i) {
      q(6 + i, 6 + i) = qa * t3 / 3.0;
      q(6 + i, 8 + i) = q(8 + i, 6 + i) = qa * t2 / 2.0;
      q(8 + i, 8 + i) = qa * dt;
    }
  }

  // The report's §7.2: Algorithm IV, which needs no starting point beyond
  // the lights in view and the attitude, starts V and VI (its position and
  // covariance; VI's GPS bias keeps its prior, and without a fix VI starts
  // from GPS). VII has no attitude to give it and starts from its prior.
  bool Bootstrap(const Frame& f) {
    Pose guess;
    guess.x = x_.head<3>();
    guess.psi = f.psi;
    guess.theta = f.theta;
    guess.phi = f.phi;
    FixInput in;
    const LightSelection sel = SelectLights(layout_, guess, cam_, f.lights, kEdgeMarginPx, 0.0);
    in.model = PredictImage(sel.model, guess, cam_, kNoWindow).world;
    in.image = sel.image;
    in.psi = guess.psi;
    in.theta = guess.theta;
    in.phi = guess.phi;
    in.cam = cam_;
    in.guess = guess.x;
    in.rounding_var = RoundingVar(o_);
    in.noise_var = NoiseVar(o_);
    const std::optional<PositionFix> fix = PositionFixFor(Algorithm::kIV, in, nullptr);
    if (!fix) return false;
    x_.head<3>() = fix->pos;
    p_.topLeftCorner<3, 3>() = fix->cov;
    return true;
  }

  Algorithm a_;
  double phi_ = 0.0;
  bool gps_started_ = false;
  bool first_ = true;
};

}  // namespace

std::unique_ptr<Estimator> MakeEstimator(Algorithm a, const std::vector<Light>& layout,
                                         const CameraIntrinsics& cam, const EstimatorOptions& o,
                                         const InitialGuess& init) {
  switch (a) {
    case Algorithm::kI:
    case Algorithm::kII:
    case Algorithm::kIII:
    case Algorithm::kIV:
      return std::make_unique<FixFilter>(a, layout, cam, o, init);
    default:
      return std::make_unique<FeatureFilter>(a, layout, cam, o, init);
  }
}

}  // namespace deptrack::landing

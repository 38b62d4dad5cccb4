// Ceres refinement of the pinhole and of the DLT, and their covariances.
#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "calib/internal.hpp"

namespace deptrack::calib::internal {
namespace {

ceres::LossFunction* MakeLoss(RobustLoss loss, double scale_px, double sigma_px) {
  // The residuals are whitened by σ, so the scale in pixels becomes scale/σ.
  const double a = scale_px / sigma_px;
  switch (loss) {
    case RobustLoss::kNone:
      return nullptr;
    case RobustLoss::kHuber:
      return new ceres::HuberLoss(a);
    case RobustLoss::kCauchy:
      return new ceres::CauchyLoss(a);
  }
  return nullptr;
}

// x ⊞ δ = x + diag(scale) δ on the free components; the others constant.
// Equilibrates the Jacobian columns (rotation in rad, centre in m, focal in
// px, ... differ by 10⁵ in sensitivity) so the rank test of the covariance
// measures information, not units.
class ScaledSubsetManifold final : public ceres::Manifold {
 public:
  ScaledSubsetManifold(std::vector<double> scale, const std::vector<int>& constant)
      : scale_(std::move(scale)) {
    for (int i = 0; i < static_cast<int>(scale_.size()); ++i) {
      if (std::find(constant.begin(), constant.end(), i) == constant.end()) free_.push_back(i);
    }
  }
  int AmbientSize() const override { return static_cast<int>(scale_.size()); }
  int TangentSize() const override { return static_cast<int>(free_.size()); }
  bool Plus(const double* x, const double* delta, double* x_plus) const override {
    std::copy(x, x + AmbientSize(), x_plus);
    for (size_t j = 0; j < free_.size(); ++j) x_plus[free_[j]] += Scale(j) * delta[j];
    return true;
  }
  bool PlusJacobian(const double* /*x*/, double* jacobian) const override {
    const int m = TangentSize();
    std::fill(jacobian, jacobian + AmbientSize() * m, 0.0);
    for (size_t j = 0; j < free_.size(); ++j)
      jacobian[free_[j] * m + static_cast<int>(j)] = Scale(j);
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    for (size_t j = 0; j < free_.size(); ++j) {
      y_minus_x[j] = (y[free_[j]] - x[free_[j]]) / Scale(j);
    }
    return true;
  }
  bool MinusJacobian(const double* /*x*/, double* jacobian) const override {
    const int n = AmbientSize();
    std::fill(jacobian, jacobian + TangentSize() * n, 0.0);
    for (size_t j = 0; j < free_.size(); ++j)
      jacobian[static_cast<int>(j) * n + free_[j]] = 1.0 / Scale(j);
    return true;
  }

 private:
  double Scale(size_t j) const { return scale_[static_cast<size_t>(free_[j])]; }
  std::vector<double> scale_;
  std::vector<int> free_;
};

ceres::Solver::Options SolverOptions(int max_iterations) {
  ceres::Solver::Options o;
  o.linear_solver_type = ceres::DENSE_QR;
  o.max_num_iterations = max_iterations;
  o.function_tolerance = 1e-10;
  o.parameter_tolerance = 1e-10;
  o.gradient_tolerance = 1e-12;
  o.num_threads = 1;
  o.logging_type = ceres::SILENT;
  o.minimizer_progress_to_stdout = false;
  return o;
}

// What a failed solve says: Ceres's termination type and message, the
// iterations and costs, and (when given) how many of the control points were
// behind the starting camera, the usual cause of a failed evaluation.
std::string DescribeFailure(const ceres::Solver::Summary& s, int n_residuals, int n_behind) {
  std::string m = fmt::format(
      "Ceres terminated with {} after {} iteration(s), cost {:.6g} -> {:.6g} over {} "
      "residual block(s): \"{}\"",
      ceres::TerminationTypeToString(s.termination_type), s.iterations.size(), s.initial_cost,
      s.final_cost, n_residuals, s.message);
  if (!std::isfinite(s.final_cost)) m += "; the final cost is not finite";
  if (n_behind > 0) {
    m += fmt::format(
        "; {} of the control points are behind the starting camera (the tracks do not belong "
        "to this camera's view, or the start is far from the truth)",
        n_behind);
  }
  return m;
}

bool Usable(const ceres::Solver::Summary& s) {
  return s.termination_type == ceres::CONVERGENCE || s.termination_type == ceres::NO_CONVERGENCE ||
         s.termination_type == ceres::USER_SUCCESS;
}

}  // namespace

camera::PinholeParams PinholeState::ToParams() const {
  camera::PinholeParams p;
  p.position_enu_m = Eigen::Vector3d(center[0], center[1], center[2]);
  p.attitude = camera::AttitudeFromCameraFromWorldAngleAxis(Eigen::Vector3d(aa[0], aa[1], aa[2]));
  p.focal_px = intrinsics[0];
  p.principal_point_px = Eigen::Vector2d(intrinsics[1], intrinsics[2]);
  p.k1 = intrinsics[3];
  p.k2 = intrinsics[4];
  return p;
}

PinholeState PinholeState::FromParams(const camera::PinholeParams& p, double offset_s) {
  PinholeState s;
  const Eigen::Vector3d aa = camera::CameraFromWorldAngleAxis(p.attitude);
  s.aa = {aa.x(), aa.y(), aa.z()};
  s.center = {p.position_enu_m.x(), p.position_enu_m.y(), p.position_enu_m.z()};
  s.intrinsics = {p.focal_px, p.principal_point_px.x(), p.principal_point_px.y(), p.k1, p.k2};
  s.offset_s = offset_s;
  return s;
}

PinholeFitOutput FitPinhole(const FitData& data, const std::vector<int>& use,
                            const PinholeState& init, const PinholeFitConfig& config) {
  PinholeFitOutput out;
  out.state = init;
  PinholeState& st = out.state;
  const auto& pts = *data.points;
  ceres::Problem problem;
  const double inv_sigma = 1.0 / config.sigma_px;
  for (int i : use) {
    const auto k = static_cast<size_t>(i);
    ceres::LossFunction* loss = MakeLoss(config.loss, config.robust_scale_px, config.sigma_px);
    if (config.estimate_offset) {
      const TruthCurve* curve = &(*data.curves)[static_cast<size_t>(pts[k].flight)];
      problem.AddResidualBlock(
          PinholeClockReprojectionError::Create(pts[k].px, curve, data.stamp_rel_s[k], inv_sigma),
          loss, st.aa.data(), st.center.data(), st.intrinsics.data(), &st.offset_s);
    } else {
      problem.AddResidualBlock(
          PinholeReprojectionError::Create(pts[k].px, pts[k].p_enu_m, inv_sigma), loss,
          st.aa.data(), st.center.data(), st.intrinsics.data());
    }
  }
  const EffectivePriors& pr = config.priors;
  if (pr.position_enu_m) {
    problem.AddResidualBlock(PositionPrior::Create(*pr.position_enu_m, pr.position_sigma_m),
                             nullptr, st.center.data());
  }
  std::array<double, 5> prior{0, 0, 0, 0, 0}, inv{0, 0, 0, 0, 0};
  if (pr.focal_px) {
    prior[0] = *pr.focal_px;
    inv[0] = 1.0 / pr.focal_sigma_px;
  }
  if (pr.principal_point_px) {
    prior[1] = pr.principal_point_px->x();
    prior[2] = pr.principal_point_px->y();
    inv[1] = inv[2] = 1.0 / pr.principal_point_sigma_px;
  }
  const bool distortion_free = config.estimate_distortion && pr.distortion_sigma.has_value();
  if (distortion_free) inv[3] = inv[4] = 1.0 / *pr.distortion_sigma;
  if (pr.focal_px || pr.principal_point_px || distortion_free) {
    problem.AddResidualBlock(IntrinsicsPrior::Create(prior, inv), nullptr, st.intrinsics.data());
  }
  if (!distortion_free) st.intrinsics[3] = st.intrinsics[4] = 0.0;
  // Tangent scales: each ≈ the change that moves an edge pixel by ~1 px.
  {
    const double f = std::max(1.0, std::abs(st.intrinsics[0]));
    std::vector<double> ranges;
    for (int i : use) {
      const auto& p = pts[static_cast<size_t>(i)].p_enu_m;
      ranges.push_back((p - Eigen::Vector3d(st.center[0], st.center[1], st.center[2])).norm());
    }
    std::nth_element(ranges.begin(),
                     ranges.begin() + static_cast<std::ptrdiff_t>(ranges.size() / 2), ranges.end());
    const double range = ranges.empty() ? 1000.0 : std::max(1.0, ranges[ranges.size() / 2]);
    const double r_edge_px = 400.0;   // a corner of a VGA image from its centre
    const double rn = r_edge_px / f;  // normalised radius at the edge
    problem.SetManifold(st.aa.data(), new ScaledSubsetManifold({1 / f, 1 / f, 1 / f}, {}));
    problem.SetManifold(st.center.data(),
                        new ScaledSubsetManifold({range / f, range / f, range / f}, {}));
    problem.SetManifold(
        st.intrinsics.data(),
        new ScaledSubsetManifold({1.0 / rn, 1.0, 1.0, 1.0 / (r_edge_px * rn * rn),
                                  1.0 / (r_edge_px * rn * rn * rn * rn)},
                                 distortion_free ? std::vector<int>{} : std::vector<int>{3, 4}));
  }
  if (config.estimate_offset) {
    problem.SetParameterLowerBound(&st.offset_s, 0, config.offset_lo_s);
    problem.SetParameterUpperBound(&st.offset_s, 0, config.offset_hi_s);
    st.offset_s = std::clamp(st.offset_s, config.offset_lo_s, config.offset_hi_s);
  }

  // Points behind the starting camera cannot be evaluated (the residual
  // says so and Ceres fails): counted for the failure message.
  int n_behind = 0;
  for (int i : use) {
    double uv[2];
    const auto& p = pts[static_cast<size_t>(i)].p_enu_m;
    if (!camera::ProjectPinholeT(st.aa.data(), st.center.data(), st.intrinsics.data(), p.data(),
                                 uv)) {
      ++n_behind;
    }
  }

  ceres::Solver::Summary summary;
  ceres::Solve(SolverOptions(config.max_iterations), &problem, &summary);
  out.cost = summary.final_cost;
  out.usable = Usable(summary) && std::isfinite(summary.final_cost);
  if (!out.usable) {
    out.message = DescribeFailure(summary, problem.NumResidualBlocks(), n_behind);
    return out;
  }
  if (!config.compute_covariance) return out;

  ceres::Covariance::Options copt;
  copt.algorithm_type = ceres::DENSE_SVD;
  copt.null_space_rank = 0;  // report rank deficiency instead of hiding it
  ceres::Covariance cov(copt);
  std::vector<const double*> blocks = {st.aa.data(), st.center.data(), st.intrinsics.data()};
  if (config.estimate_offset) blocks.push_back(&st.offset_s);
  if (!cov.Compute(blocks, &problem)) {
    out.message =
        "the covariance is rank-deficient (some parameter combination is not "
        "determined by the data and the priors)";
    return out;
  }
  const int n = config.estimate_offset ? 12 : 11;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> c(n, n);
  cov.GetCovarianceMatrix(blocks, c.data());
  out.covariance.topLeftCorner(n, n) = c;
  out.covariance_ok = out.covariance.allFinite();
  if (!out.covariance_ok) out.message = "the covariance is not finite";
  return out;
}

std::vector<Eigen::Vector2d> PinholeResiduals(const FitData& data, const PinholeState& state,
                                              bool use_offset) {
  const auto& pts = *data.points;
  std::vector<Eigen::Vector2d> r(pts.size());
  for (size_t k = 0; k < pts.size(); ++k) {
    double res[2];
    bool ok;
    if (use_offset) {
      const PinholeClockReprojectionError f(
          pts[k].px, &(*data.curves)[static_cast<size_t>(pts[k].flight)], data.stamp_rel_s[k], 1.0);
      ok = f(state.aa.data(), state.center.data(), state.intrinsics.data(), &state.offset_s, res);
    } else {
      const PinholeReprojectionError f(pts[k].px, pts[k].p_enu_m, 1.0);
      ok = f(state.aa.data(), state.center.data(), state.intrinsics.data(), res);
    }
    r[k] = ok ? Eigen::Vector2d(res[0], res[1]) : Eigen::Vector2d(1e6, 1e6);
  }
  return r;
}

std::vector<Eigen::Vector3d> TruthAtOffset(const FitData& data, double offset_s) {
  const auto& pts = *data.points;
  std::vector<Eigen::Vector3d> p(pts.size());
  for (size_t k = 0; k < pts.size(); ++k) {
    double q[3];
    (*data.curves)[static_cast<size_t>(pts[k].flight)].Position(data.stamp_rel_s[k] + offset_s, q);
    p[k] = Eigen::Vector3d(q[0], q[1], q[2]);
  }
  return p;
}

DltFitOutput FitDlt(const std::vector<Eigen::Vector3d>& p_enu_m,
                    const std::vector<Eigen::Vector2d>& px, const std::vector<int>& use,
                    const Eigen::Matrix<double, 11, 1>& init, double sigma_px, RobustLoss loss,
                    double robust_scale_px, int max_iterations, bool compute_covariance) {
  DltFitOutput out;
  // Per-parameter scales from the Jacobian column norms at the start (Jacobi
  // equilibration), so the optimised block is O(1) in every direction.
  std::array<double, 11> norm2{};
  for (int i : use) {
    const Eigen::Vector4d xh = p_enu_m[static_cast<size_t>(i)].homogeneous();
    const double w = init.segment<3>(8).dot(xh.head<3>()) + 1.0;
    if (!(std::abs(w) > 1e-12)) continue;
    const double u = init.segment<4>(0).dot(xh) / w, v = init.segment<4>(4).dot(xh) / w;
    for (int j = 0; j < 4; ++j) {
      norm2[static_cast<size_t>(j)] += std::pow(xh(j) / w, 2);
      norm2[static_cast<size_t>(4 + j)] += std::pow(xh(j) / w, 2);
    }
    for (int j = 0; j < 3; ++j) {
      norm2[static_cast<size_t>(8 + j)] += (u * u + v * v) * std::pow(xh(j) / w, 2);
    }
  }
  std::array<double, 11> scale{};
  for (size_t j = 0; j < 11; ++j) scale[j] = norm2[j] > 0 ? 1.0 / std::sqrt(norm2[j]) : 1.0;
  std::array<double, 11> x{};
  for (int i = 0; i < 11; ++i) x[static_cast<size_t>(i)] = init(i) / scale[static_cast<size_t>(i)];

  ceres::Problem problem;
  for (int i : use) {
    const auto k = static_cast<size_t>(i);
    problem.AddResidualBlock(DltReprojectionError::Create(px[k], p_enu_m[k], 1.0 / sigma_px, scale),
                             MakeLoss(loss, robust_scale_px, sigma_px), x.data());
  }
  if (max_iterations > 0) {
    ceres::Solver::Summary summary;
    ceres::Solve(SolverOptions(max_iterations), &problem, &summary);
    out.usable = Usable(summary) && std::isfinite(summary.final_cost);
    if (!out.usable) out.message = DescribeFailure(summary, problem.NumResidualBlocks(), 0);
  } else {
    out.usable = true;
  }
  for (int i = 0; i < 11; ++i) out.c(i) = x[static_cast<size_t>(i)] * scale[static_cast<size_t>(i)];
  if (!out.usable || !compute_covariance) return out;

  ceres::Covariance::Options copt;
  copt.algorithm_type = ceres::DENSE_SVD;
  copt.null_space_rank = 0;
  ceres::Covariance cov(copt);
  const std::vector<std::pair<const double*, const double*>> pairs = {{x.data(), x.data()}};
  if (!cov.Compute(pairs, &problem)) {
    out.message = "the DLT covariance is rank-deficient";
    return out;
  }
  Eigen::Matrix<double, 11, 11, Eigen::RowMajor> cx;
  cov.GetCovarianceBlock(x.data(), x.data(), cx.data());
  Eigen::Matrix<double, 11, 1> s;
  for (int i = 0; i < 11; ++i) s(i) = scale[static_cast<size_t>(i)];
  out.covariance = s.asDiagonal() * Eigen::Matrix<double, 11, 11>(cx) * s.asDiagonal();
  out.covariance_ok = out.covariance.allFinite();
  return out;
}

std::vector<Eigen::Vector2d> DltResiduals(const Eigen::Matrix<double, 3, 4>& p,
                                          const std::vector<Eigen::Vector3d>& p_enu_m,
                                          const std::vector<Eigen::Vector2d>& px) {
  std::vector<Eigen::Vector2d> r(px.size());
  for (size_t k = 0; k < px.size(); ++k) {
    const Eigen::Vector3d h = p * p_enu_m[k].homogeneous();
    r[k] = std::abs(h.z()) > 1e-12 ? Eigen::Vector2d(h.hnormalized() - px[k])
                                   : Eigen::Vector2d(1e6, 1e6);
  }
  return r;
}

double RobustSigmaPx(const std::vector<Eigen::Vector2d>& residuals, const std::vector<int>& use) {
  std::vector<double> c;
  c.reserve(2 * use.size());
  for (int i : use) {
    c.push_back(residuals[static_cast<size_t>(i)].x());
    c.push_back(residuals[static_cast<size_t>(i)].y());
  }
  if (c.empty()) return 0.0;
  const auto median = [](std::vector<double> v) {
    const size_t mid = v.size() / 2;
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
    return v[mid];
  };
  const double m = median(c);
  for (double& x : c) x = std::abs(x - m);
  return 1.4826 * median(c);
}

}  // namespace deptrack::calib::internal

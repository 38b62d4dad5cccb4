// Pure Kalman filter pieces: motion models, the iterated Joseph-form update
// Rauch-Tung-Striebel smoother.
#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <cassert>
#include <limits>
#include <optional>

#include "deptrack/fusion/filter.hpp"

namespace deptrack::fusion::kalman {

int StateSize(MotionModel m) { return m == MotionModel::kConstantVelocity ? 6 : 9; }

Eigen::MatrixXd Transition(MotionModel m, double dt_s) {
  const int n = StateSize(m);
  Eigen::MatrixXd f = Eigen::MatrixXd::Identity(n, n);
  const Eigen::Matrix3d i3 = Eigen::Matrix3d::Identity();
  f.block<3, 3>(0, 3) = dt_s * i3;
  if (m == MotionModel::kConstantAcceleration) {
    f.block<3, 3>(0, 6) = 0.5 * dt_s * dt_s * i3;
    f.block<3, 3>(3, 6) = dt_s * i3;
  }
  return f;
}

Eigen::MatrixXd ProcessNoise(MotionModel m, double dt_s, double psd) {
  // Integral over the step of F(τ) G q Gᵀ F(τ)ᵀ for white noise driving the
  // highest derivative; per axis, the axes are independent.
  const double t = dt_s, t2 = t * t, t3 = t2 * t;
  const int k = m == MotionModel::kConstantVelocity ? 2 : 3;
  Eigen::Matrix3d axis = Eigen::Matrix3d::Zero();
  if (k == 2) {
    axis(0, 0) = t3 / 3.0;
    axis(0, 1) = axis(1, 0) = t2 / 2.0;
    axis(1, 1) = t;
  } else {
    const double t4 = t3 * t, t5 = t4 * t;
    axis << t5 / 20.0, t4 / 8.0, t3 / 6.0,  //
        t4 / 8.0, t3 / 3.0, t2 / 2.0,       //
        t3 / 6.0, t2 / 2.0, t;
  }
  const int n = 3 * k;
  Eigen::MatrixXd q = Eigen::MatrixXd::Zero(n, n);
  for (int a = 0; a < k; ++a) {
    for (int b = 0; b < k; ++b) {
      q.block<3, 3>(3 * a, 3 * b) = psd * axis(a, b) * Eigen::Matrix3d::Identity();
    }
  }
  return q;
}

double IteratedUpdate(Eigen::VectorXd& x, Eigen::MatrixXd& p, const Eigen::VectorXd& z,
                      const MeasurementModel& model, const Eigen::MatrixXd& r, double gate,
                      int max_iterations, double tolerance) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const Eigen::VectorXd x0 = x;
  std::optional<Linearisation> lin = model(x0);
  if (!lin) return kInf;
  const Eigen::LLT<Eigen::MatrixXd> llt_r(r);
  const Eigen::LDLT<Eigen::MatrixXd> ldlt_p(p);
  if (llt_r.info() != Eigen::Success || ldlt_p.info() != Eigen::Success) return kInf;
  // The Gauss-Newton objective: measurement misfit plus distance from the prior.
  const auto cost = [&](const Eigen::VectorXd& xi, const Eigen::VectorXd& h) {
    const Eigen::VectorXd nu = z - h;
    const Eigen::VectorXd dx = xi - x0;
    return nu.dot(llt_r.solve(nu)) + dx.dot(ldlt_p.solve(dx));
  };
  double d2 = kInf;
  Eigen::VectorXd xi = x0;  // the current iterate, linearised by lin
  double cost_i = kInf;
  Eigen::MatrixXd k;
  Eigen::MatrixXd jac;
  for (int it = 0; it < std::max(max_iterations, 1); ++it) {
    const Eigen::MatrixXd pht = p * lin->jac.transpose();
    const Eigen::LLT<Eigen::MatrixXd> llt(lin->jac * pht + r);
    if (llt.info() != Eigen::Success) {
      if (it == 0) return kInf;
      break;
    }
    if (it == 0) {
      const Eigen::VectorXd nu = z - lin->h;
      d2 = nu.dot(llt.solve(nu));
      if (gate > 0.0 && !(d2 <= gate)) return d2;
      cost_i = cost(x0, lin->h);
    }
    const Eigen::MatrixXd ki = llt.solve(pht.transpose()).transpose();  // P Hᵀ S⁻¹
    const Eigen::VectorXd xn = x0 + ki * (z - lin->h - lin->jac * (x0 - xi));
    const double step = (xn - xi).norm();
    std::optional<Linearisation> next = model(xn);
    // The first step is the extended Kalman filter's and is always taken.
    // A later one is kept only when it stays in the model's domain and
    // lowers the objective (Gauss-Newton can overshoot).
    const double cost_n = next ? cost(xn, next->h) : kInf;
    if (it > 0 && !(cost_n < cost_i)) break;
    xi = xn;
    cost_i = cost_n;
    k = ki;
    jac = lin->jac;
    if (!next || step < tolerance) break;
    lin = std::move(next);
  }
  x = xi;
  // Joseph form at the linearisation that gave the final estimate.
  const Eigen::MatrixXd ikh = Eigen::MatrixXd::Identity(x.size(), x.size()) - k * jac;
  p = ikh * p * ikh.transpose() + k * r * k.transpose();
  p = 0.5 * (p + p.transpose()).eval();
  return d2;
}

Smoothed RtsSmooth(const std::vector<Step>& steps) {
  Smoothed out;
  out.x.resize(steps.size());
  out.p.resize(steps.size());
  for (size_t j = steps.size(); j-- > 0;) {
    const Step& s = steps[j];
    const bool last_of_segment = j + 1 == steps.size() || steps[j + 1].first;
    if (last_of_segment) {
      out.x[j] = s.x_filt;
      out.p[j] = s.p_filt;
      continue;
    }
    const Step& next = steps[j + 1];
    // C = P_f Fᵀ P_p⁻¹, computed as (P_p⁻¹ F P_f)ᵀ with P_p symmetric.
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(next.p_pred);
    const Eigen::MatrixXd c = ldlt.solve(next.transition * s.p_filt).transpose();
    out.x[j] = s.x_filt + c * (out.x[j + 1] - next.x_pred);
    Eigen::MatrixXd p = s.p_filt + c * (out.p[j + 1] - next.p_pred) * c.transpose();
    out.p[j] = 0.5 * (p + p.transpose());
  }
  return out;
}

}  // namespace deptrack::fusion::kalman

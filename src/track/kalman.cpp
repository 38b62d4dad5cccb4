// Constant-velocity Kalman filter per image axis and the adaptive frame gap:
// the small pure pieces of the tracker's motion model.

#include <algorithm>
#include <cmath>

#include "deptrack/track/tracker.hpp"

namespace deptrack::track {
namespace {

// One axis: state (position, velocity), covariance P.
void PredictAxis(Eigen::Vector2d& x, Eigen::Matrix2d& p, double dt_s, double q) {
  Eigen::Matrix2d f;
  f << 1.0, dt_s, 0.0, 1.0;
  Eigen::Matrix2d qm;
  // Continuous white acceleration integrated over dt: exact for any dt, so
  // predicting in several steps gives the same result as in one.
  qm << q * dt_s * dt_s * dt_s / 3.0, q * dt_s * dt_s / 2.0, q * dt_s * dt_s / 2.0, q * dt_s;
  x = f * x;
  p = f * p * f.transpose() + qm;
}

void UpdateAxis(Eigen::Vector2d& x, Eigen::Matrix2d& p, double z, double r2) {
  const double s = p(0, 0) + r2;
  const Eigen::Vector2d k = p.col(0) / s;
  const double nu = z - x[0];
  x += k * nu;
  // Joseph form keeps P symmetric and positive over long tracks.
  Eigen::Matrix2d i_kh = Eigen::Matrix2d::Identity();
  i_kh(0, 0) -= k[0];
  i_kh(1, 0) -= k[1];
  p = i_kh * p * i_kh.transpose() + r2 * k * k.transpose();
}

}  // namespace

PixelKalman::PixelKalman(TimeNs t, const Eigen::Vector2d& px, double position_sigma_px,
                         double velocity_sigma_px_s)
    : t_(t), x_(px.x(), 0.0), y_(px.y(), 0.0) {
  px_cov_.setZero();
  px_cov_(0, 0) = position_sigma_px * position_sigma_px;
  px_cov_(1, 1) = velocity_sigma_px_s * velocity_sigma_px_s;
  py_cov_ = px_cov_;
}

PixelKalman PixelKalman::Predicted(TimeNs t, double accel_noise_px_s2) const {
  PixelKalman out = *this;
  const double dt_s = std::max(0.0, ToSeconds(t - t_));
  const double q = accel_noise_px_s2 * accel_noise_px_s2;
  PredictAxis(out.x_, out.px_cov_, dt_s, q);
  PredictAxis(out.y_, out.py_cov_, dt_s, q);
  out.t_ = std::max(t, t_);
  return out;
}

double PixelKalman::Mahalanobis2(const Eigen::Vector2d& z_px, double r_px) const {
  const double r2 = r_px * r_px;
  const double dx = z_px.x() - x_[0];
  const double dy = z_px.y() - y_[0];
  return dx * dx / (px_cov_(0, 0) + r2) + dy * dy / (py_cov_(0, 0) + r2);
}

void PixelKalman::Update(const Eigen::Vector2d& z_px, double r_px) {
  const double r2 = r_px * r_px;
  UpdateAxis(x_, px_cov_, z_px.x(), r2);
  UpdateAxis(y_, py_cov_, z_px.y(), r2);
}

Eigen::Vector2d PixelKalman::position_sigma_px() const {
  return {std::sqrt(px_cov_(0, 0)), std::sqrt(py_cov_(0, 0))};
}

Eigen::Vector2d PixelKalman::velocity_sigma_px_s() const {
  return {std::sqrt(px_cov_(1, 1)), std::sqrt(py_cov_(1, 1))};
}

void CentroidNoise::Add(TimeNs t, const Eigen::Vector2d& px, double max_gap_s) {
  if (have_ > 0 && (t <= t_[have_ - 1] || ToSeconds(t - t_[have_ - 1]) > max_gap_s)) have_ = 0;
  if (have_ < 2) {
    t_[have_] = t;
    p_[have_] = px;
    ++have_;
    return;
  }
  // Second divided difference (p2 − p1)/h2 − (p1 − p0)/h1 = c0 p0 + c1 p1 +
  // c2 p2: for a constant velocity it is noise alone, of variance
  // σ² (c0² + c1² + c2²).
  const double h1 = ToSeconds(t_[1] - t_[0]), h2 = ToSeconds(t - t_[1]);
  const double c0 = 1.0 / h1, c2 = 1.0 / h2, c1 = -(c0 + c2);
  const Eigen::Vector2d d = c0 * p_[0] + c1 * p_[1] + c2 * px;
  const double factor = c0 * c0 + c1 * c1 + c2 * c2;
  for (int axis = 0; axis < 2; ++axis) {
    double e2 = d[axis] * d[axis] / factor;
    if (samples_ >= kMinSamples) e2 = std::min(e2, 9.0 * var_);
    ++samples_;
    // The plain mean first, then a running mean over ~100 samples.
    const double w = 1.0 / std::min(samples_, 100);
    var_ += w * (e2 - var_);
  }
  t_[0] = t_[1];
  p_[0] = p_[1];
  t_[1] = t;
  p_[1] = px;
}

double CentroidNoise::sigma_px() const {
  return samples_ >= kMinSamples ? std::sqrt(std::max(0.0, var_)) : 0.0;
}

void LongRunNoise::Add(TimeNs t, const Eigen::Vector2d& px, double max_gap_s) {
  if (n_ + blocks_ > 0 && (t <= t_last_ || ToSeconds(t - t_last_) > max_gap_s)) {
    n_ = 0;
    t_sum_ = 0.0;
    p_sum_.setZero();
    blocks_ = 0;
  }
  if (n_ + blocks_ == 0) t_ref_ = t;
  t_last_ = t;
  t_sum_ += ToSeconds(t - t_ref_);
  p_sum_ += px;
  if (++n_ < kBlock) return;
  // A block is complete: its mean joins the last three.
  if (blocks_ == 4) {
    for (int i = 0; i < 3; ++i) {
      bt_[i] = bt_[i + 1];
      bp_[i] = bp_[i + 1];
    }
    blocks_ = 3;
  }
  bt_[blocks_] = t_sum_ / n_;
  bp_[blocks_] = p_sum_ / n_;
  ++blocks_;
  n_ = 0;
  t_sum_ = 0.0;
  p_sum_.setZero();
  if (blocks_ < 4) return;
  // Third divided difference Σ cᵢ p̄ᵢ, cᵢ = 1 / Πⱼ≠ᵢ (tᵢ − tⱼ).
  Eigen::Vector2d d(0, 0);
  double factor = 0.0;
  for (int i = 0; i < 4; ++i) {
    double prod = 1.0;
    for (int j = 0; j < 4; ++j) {
      if (j != i) prod *= bt_[i] - bt_[j];
    }
    if (!(std::abs(prod) > 0.0)) return;
    const double c = 1.0 / prod;
    d += c * bp_[i];
    factor += c * c;
  }
  for (int axis = 0; axis < 2; ++axis) {
    double e2 = kBlock * d[axis] * d[axis] / factor;
    if (samples_ >= kMinSamples) e2 = std::min(e2, 9.0 * var_);
    ++samples_;
    const double w = 1.0 / std::min(samples_, 100);
    var_ += w * (e2 - var_);
  }
}

double LongRunNoise::sigma_px() const {
  return samples_ >= kMinSamples ? std::sqrt(std::max(0.0, var_)) : 0.0;
}

int AdaptFrameGap(int k, double motion_px_per_frame, const TrackerOptions& opts) {
  if (!opts.adaptive_gap) return opts.frame_gap;
  const double separation_px = motion_px_per_frame * k;
  // One step per frame keeps the midpoint stamps of successive frames
  // increasing and lets the filter follow the change.
  if (separation_px < opts.gap_min_separation_px && k < opts.frame_gap_max) return k + 1;
  if (separation_px > opts.gap_max_separation_px && k > 1) {
    // Do not step down into a gap that would immediately ask to grow again.
    if (motion_px_per_frame * (k - 1) >= opts.gap_min_separation_px) return k - 1;
  }
  return std::clamp(k, 1, opts.frame_gap_max);
}

}  // namespace deptrack::track

#include "deptrack/triangulate/systematic.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "deptrack/core/error.hpp"

namespace deptrack::triangulate {

std::string CentroidOffset::Validate() const {
  if (!(along_fraction >= 0 && along_fraction <= 1)) return "along_fraction must be in [0, 1]";
  if (!(across_fraction >= 0 && across_fraction <= 1)) return "across_fraction must be in [0, 1]";
  if (!(size_m >= 0 && size_m <= 1000)) return "size_m must be in [0, 1000] m";
  return {};
}

double CentroidOffset::SizeFor(double measured_size_m) const {
  if (size_m > 0) return size_m;
  return measured_size_m > 0 ? measured_size_m : kLargestAircraftSizeM;
}

CentroidOffset UnknownTypeCentroidOffset() { return {0.09, 0.035, 0.0}; }
CentroidOffset KnownTypeCentroidOffset(double size_m) { return {0.09, 0.035, size_m}; }

double SizeEstimate::ExtentM(const camera::Camera& camera, const Eigen::Vector3d& p,
                             double extent_px) {
  if (!(extent_px > 0) || !camera.Project(p)) return 0.0;
  // Pixels per metre across the line of sight: the projection Jacobian's
  // two singular values, averaged in square.
  const Eigen::Matrix<double, 2, 3> j = camera.ProjectionJacobian(p);
  const double px_per_m = std::sqrt(0.5 * (j * j.transpose()).trace());
  return px_per_m > 0 && std::isfinite(px_per_m) ? extent_px / px_per_m : 0.0;
}

void SizeEstimate::Add(double extent_m) {
  if (!(extent_m > 0) || !std::isfinite(extent_m)) return;
  ++bins_[static_cast<std::size_t>(std::min(kBins - 1.0, std::floor(extent_m / kBinM)))];
  ++n_;
}

double SizeEstimate::SizeM() const {
  if (n_ < kMinSamples) return 0.0;
  constexpr double kPercentile = 0.9;
  constexpr double kExtentOverSize = 0.9;
  const double rank = kPercentile * n_;
  int below = 0;
  for (int b = 0; b < kBins; ++b) {
    below += bins_[static_cast<std::size_t>(b)];
    if (below >= rank) return (b + 1) * kBinM / kExtentOverSize;
  }
  return kBins * kBinM / kExtentOverSize;
}

struct SystematicModel::Entry {
  std::string name;
  camera::CameraCalibration cal;
  std::unique_ptr<camera::Camera> camera;
  std::vector<double> theta;  // the model's 11 parameters
  Eigen::MatrixXd cov;        // 12 × 12: the 11, then the clock offset
  bool full = false;
  // Perturbed cameras for central differences (nullptr where σ = 0).
  std::vector<std::unique_ptr<camera::Camera>> plus, minus;
  std::vector<double> step;
};

SystematicModel::SystematicModel(const std::vector<camera::CameraCalibration>& calibrations,
                                 const CentroidOffset& offset)
    : offset_(offset) {
  if (const std::string m = offset.Validate(); !m.empty())
    throw ConfigError("centroid offset: " + m);
  for (const camera::CameraCalibration& cal : calibrations) {
    auto e = std::make_unique<Entry>();
    e->name = cal.name;
    e->cal = cal;
    e->camera = cal.MakeCamera();
    e->theta = cal.ModelParameterValues();
    e->cov = cal.ModelCovarianceWithClock(&e->full);
    const size_t n = e->theta.size();
    e->plus.resize(n);
    e->minus.resize(n);
    e->step.assign(n, 0.0);
    for (size_t k = 0; k < n; ++k) {
      const double s = std::sqrt(
          std::max(0.0, e->cov(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(k))));
      if (!(s > 0)) continue;
      // A hundredth of σ: deep in the linear range, far above rounding.
      const double h = 0.01 * s;
      std::vector<double> tp = e->theta, tm = e->theta;
      tp[k] += h;
      tm[k] -= h;
      e->plus[k] = cal.MakeCameraWith(tp);
      e->minus[k] = cal.MakeCameraWith(tm);
      e->step[k] = h;
    }
    cams_.push_back(std::move(e));
  }
}

SystematicModel::~SystematicModel() = default;
SystematicModel::SystematicModel(SystematicModel&&) noexcept = default;
SystematicModel& SystematicModel::operator=(SystematicModel&&) noexcept = default;

int SystematicModel::Index(std::string_view name) const {
  for (size_t i = 0; i < cams_.size(); ++i)
    if (cams_[i]->name == name) return static_cast<int>(i);
  return -1;
}
int SystematicModel::size() const { return static_cast<int>(cams_.size()); }
const std::string& SystematicModel::name(int camera) const {
  return cams_.at(static_cast<size_t>(camera))->name;
}
bool SystematicModel::FullCovariance(int camera) const {
  return cams_.at(static_cast<size_t>(camera))->full;
}
const Eigen::MatrixXd& SystematicModel::ParameterCovariance(int camera) const {
  return cams_.at(static_cast<size_t>(camera))->cov;
}

Eigen::Matrix<double, 2, Eigen::Dynamic> SystematicModel::ParameterJacobian(
    int camera, const Eigen::Vector3d& p, const Eigen::Vector3d& v) const {
  const Entry& e = *cams_.at(static_cast<size_t>(camera));
  const size_t n = e.theta.size();
  Eigen::Matrix<double, 2, Eigen::Dynamic> j =
      Eigen::Matrix<double, 2, Eigen::Dynamic>::Zero(2, static_cast<Eigen::Index>(n + 1));
  for (size_t k = 0; k < n; ++k) {
    if (!e.plus[k]) continue;
    const auto up = e.plus[k]->Project(p);
    const auto um = e.minus[k]->Project(p);
    if (!up || !um) continue;
    j.col(static_cast<Eigen::Index>(k)) = (*up - *um) / (2.0 * e.step[k]);
  }
  // Clock offset (video stamp + offset = GPS): a frame stamped t was taken
  // at t − δτ, where the aircraft was at p − v δτ.
  j.col(static_cast<Eigen::Index>(n)) = -e.camera->ProjectionJacobian(p) * v;
  return j;
}

Eigen::Matrix3d SystematicModel::CalibrationCovariance(const Eigen::Vector3d& p,
                                                       const Eigen::Vector3d& v,
                                                       const std::vector<ViewWeight>& views) const {
  std::vector<const ViewWeight*> use;
  std::vector<Eigen::Matrix<double, 2, 3>> h;
  for (const ViewWeight& w : views) {
    if (w.camera < 0 || w.camera >= size() || !(w.sigma_px > 0)) continue;
    const Entry& e = *cams_[static_cast<size_t>(w.camera)];
    if (!e.camera->Project(p)) continue;
    use.push_back(&w);
    h.push_back(e.camera->ProjectionJacobian(p));
  }
  Eigen::Matrix3d out = Eigen::Matrix3d::Zero();
  if (use.empty()) return out;
  // The map from view i's pixel perturbation to the point: G_i (3 × 2).
  std::vector<Eigen::Matrix<double, 3, 2>> g(use.size());
  if (use.size() == 1) {
    const Eigen::Matrix2d hh = h[0] * h[0].transpose();
    if (std::abs(hh.determinant()) < 1e-300) return out;
    g[0] = h[0].transpose() * hh.inverse();
  } else {
    Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
    for (size_t i = 0; i < use.size(); ++i)
      info += h[i].transpose() * h[i] / (use[i]->sigma_px * use[i]->sigma_px);
    const Eigen::FullPivLU<Eigen::Matrix3d> lu(info);
    if (!lu.isInvertible()) return out;
    const Eigen::Matrix3d m = lu.inverse();
    for (size_t i = 0; i < use.size(); ++i)
      g[i] = m * h[i].transpose() / (use[i]->sigma_px * use[i]->sigma_px);
  }
  for (size_t i = 0; i < use.size(); ++i) {
    const Eigen::Matrix<double, 2, Eigen::Dynamic> j = ParameterJacobian(use[i]->camera, p, v);
    const Eigen::Matrix<double, 3, Eigen::Dynamic> a = g[i] * j;  // sign irrelevant here
    out += a * cams_[static_cast<size_t>(use[i]->camera)]->cov * a.transpose();
  }
  return 0.5 * (out + out.transpose());
}

Eigen::Matrix3d SystematicModel::CentroidCovariance(const Eigen::Vector3d& direction,
                                                    double measured_size_m) const {
  const double size = offset_.SizeFor(measured_size_m);
  const double along = offset_.along_fraction * size, across = offset_.across_fraction * size;
  const double n = direction.norm();
  if (!(n > 1e-9)) {
    const double s = std::max(along, across);
    return s * s * Eigen::Matrix3d::Identity();
  }
  const Eigen::Vector3d d = direction / n;
  const Eigen::Matrix3d on = d * d.transpose();
  return along * along * on + across * across * (Eigen::Matrix3d::Identity() - on);
}

Eigen::Matrix3d SystematicModel::Covariance(const Eigen::Vector3d& p, const Eigen::Vector3d& v,
                                            const std::vector<ViewWeight>& views,
                                            double measured_size_m) const {
  return CalibrationCovariance(p, v, views) + CentroidCovariance(v, measured_size_m);
}

std::vector<SystematicModel::ViewWeight> SystematicModel::ViewsSeeing(
    const Eigen::Vector3d& p) const {
  std::vector<ViewWeight> out;
  for (size_t i = 0; i < cams_.size(); ++i) {
    const auto px = cams_[i]->camera->Project(p);
    if (px && cams_[i]->cal.image.Contains(*px)) out.push_back({static_cast<int>(i), 1.0});
  }
  return out;
}

}  // namespace deptrack::triangulate

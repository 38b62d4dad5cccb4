#pragma once
// Errors that every frame of a departure shares, as a "consider" covariance
// added to a point's (or a fused state's) covariance from the pixel noise:
//
//  - the calibration: each camera's fitted parameters θ (the preferred
//    model's 11 and the clock offset) are off by δθ ~ N(0, Σ_θ) from the
//    calibration file's [covariance] (or its [sigma] diagonal). δθ moves the
//    pixels of a point p by J_θ δθ (the clock offset by the image motion
//    H v δτ), and the weighted least-squares point by
//      δp = −(Hᵀ W H)⁻¹ Hᵀ W J_θ δθ,
//    H the stacked d(pixel)/dp of the cameras that see p, W the inverse pixel
//    noise. With one camera Hᵀ W H is singular: the minimum-norm solution
//    δp = −H⁺ J_θ δθ (across the line of sight only) is used, the depth
//    direction gets no calibration term (it is unbounded by that camera).
//    Cameras' calibrations are independent: Σ_p = Σ_i A_i Σ_θi A_iᵀ.
//  - the silhouette centroid is not the aircraft's reference point (the
//    point the trajectory follows: on the fuselage axis at half its length).
//    An unknown type's offset is bounded as a bias along the velocity
//    (σ_along) and across it (σ_across) and added to the covariance; it is
//    not corrected.
//
// Because these errors are common to the frames, they are added to the
// output covariance only, never to a filter's measurement noise (where the
// filter would average them down).
//
// Thread-compatible; const methods may be called from several threads.

#include <Eigen/Core>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "deptrack/camera/calibration_file.hpp"

namespace deptrack::triangulate {

// The offset of the tracked silhouette centroid from the aircraft's
// reference point, as a bias common to the departure, metres.
struct CentroidOffset {
  double along_sigma_m = 0.0;   // along the velocity (the body's forward axis)
  double across_sigma_m = 0.0;  // each direction across the velocity
  std::string Validate() const;
};
// The bound used when the type is not known: σ_along = 6 % and σ_across =
// 1.5 % of a 40 m airliner (2.4 m, 0.6 m). The 737-800 (39.5 m) measured
// an along-track offset of 1.96 m, the Seneca (8.7 m) 0.37 m.
CentroidOffset UnknownTypeCentroidOffset();

class SystematicModel {
 public:
  // One entry per calibration (by name). Throws InputError when a
  // calibration's preferred model cannot be built.
  SystematicModel(const std::vector<camera::CameraCalibration>& calibrations,
                  const CentroidOffset& offset);
  ~SystematicModel();
  SystematicModel(SystematicModel&&) noexcept;
  SystematicModel& operator=(SystematicModel&&) noexcept;

  // Index of a camera by name, -1 when unknown.
  int Index(std::string_view name) const;
  int size() const;
  const std::string& name(int camera) const;
  // Whether a camera's covariance came from a [covariance] table (else the
  // diagonal of [sigma]).
  bool FullCovariance(int camera) const;

  struct ViewWeight {
    int camera = 0;         // Index()
    double sigma_px = 1.0;  // pixel noise of that camera's measurements (relative weight)
  };
  // Calibration part of the consider covariance at p (ENU, m²) for a point
  // estimated from these views; velocity v (m/s) gives the clock-offset
  // term. Views behind their camera are skipped.
  Eigen::Matrix3d CalibrationCovariance(const Eigen::Vector3d& p_enu_m,
                                        const Eigen::Vector3d& v_enu_mps,
                                        const std::vector<ViewWeight>& views) const;
  // Centroid-offset part along/across `direction` (any length; zero: the
  // along σ is spread isotropically).
  Eigen::Matrix3d CentroidCovariance(const Eigen::Vector3d& direction_enu) const;
  // Both.
  Eigen::Matrix3d Covariance(const Eigen::Vector3d& p_enu_m, const Eigen::Vector3d& v_enu_mps,
                             const std::vector<ViewWeight>& views) const;
  // Views of every camera that sees p (in front, inside its image), equal
  // weights.
  std::vector<ViewWeight> ViewsSeeing(const Eigen::Vector3d& p_enu_m) const;

  // d(pixel)/dθ of one camera at p (2 × 12: the model's 11, then the clock
  // offset per second, for velocity v), and Σ_θ (12 × 12). For tests.
  Eigen::Matrix<double, 2, Eigen::Dynamic> ParameterJacobian(
      int camera, const Eigen::Vector3d& p_enu_m, const Eigen::Vector3d& v_enu_mps) const;
  const Eigen::MatrixXd& ParameterCovariance(int camera) const;

 private:
  struct Entry;
  std::vector<std::unique_ptr<Entry>> cams_;
  CentroidOffset offset_;
};

}  // namespace deptrack::triangulate

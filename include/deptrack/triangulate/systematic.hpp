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
//    Its offset is bounded as a bias along the velocity (σ_along) and
//    across it (σ_across), fractions of the aircraft's size, and added to
//    the covariance; it is not corrected here.
//
// Because these errors are common to the frames, they are added to the
// output covariance only, never to a filter's measurement noise (where the
// filter would average them down).
//
// Thread-compatible; const methods may be called from several threads.

#include <Eigen/Core>
#include <array>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/camera/camera.hpp"

namespace deptrack::triangulate {

// The offset of the tracked silhouette centroid from the aircraft's
// reference point, as a bias common to the departure. Its σ are fractions
// of the aircraft's size (the larger of its length and span). The body
// models (sim/aircraft.hpp) seen by stereo pairs from every azimuth (5°
// steps), at 0.3-30° elevation, 0.5-15° between the two views, 300 m to
// 3 km, put the triangulated centroid up to 23 % of the size from the
// reference point along the velocity (a 747 seen from behind: the two
// views' centroids sit on different parts, and the depth between them is
// along-track), up to 10 % across it and 4 % in height. On the scenario
// matrix, where the silhouette is segmented from rendered video, the
// along-track offset reached 25 % (mid-1080-747-turn). σ_along is 9 % (3σ =
// 27 %), σ_across 3.5 % (3σ = 10.5 %).
struct CentroidOffset {
  double along_fraction = 0.0;   // along the velocity (the body's forward axis)
  double across_fraction = 0.0;  // each direction across the velocity
  // The aircraft's size, m, when its type is known; 0: measured from the
  // silhouettes (SizeEstimate), and kLargestAircraftSizeM until it is.
  double size_m = 0.0;
  std::string Validate() const;
  // The size the σ are fractions of, given a measured one (0: none yet).
  double SizeFor(double measured_size_m) const;
};
// An A380's span: no aircraft in service is larger.
inline constexpr double kLargestAircraftSizeM = 80.0;
// σ_along 9 % and σ_across 3.5 % of the measured size (3.6 m and 1.4 m for
// a 737-800, 6.4 m and 2.5 m for a 747).
CentroidOffset UnknownTypeCentroidOffset();
// The same fractions of a known type's size (when no body model corrects
// the centroid).
CentroidOffset KnownTypeCentroidOffset(double size_m);

// The aircraft's size from its detections' boxes: each box's larger side
// at the range of the point it was measured at gives an extent in metres;
// the size is the 90th percentile of the extents over 0.9 (an airliner
// seen nose- or tail-on shows its span, about 0.9 of its length). Boxes
// that hold only a part (wings too faint to segment) fall below the
// percentile; a box grown by a merge or a ghost makes the bound larger,
// not smaller. Fixed memory (a histogram of 0.25 m bins to 256 m).
class SizeEstimate {
 public:
  // The extent, m, of a box whose larger side is extent_px pixels around a
  // point at p seen by `camera`; 0 when it cannot be told (behind the
  // camera, no box).
  static double ExtentM(const camera::Camera& camera, const Eigen::Vector3d& p_enu_m,
                        double extent_px);
  void Add(double extent_m);  // ignores values that are not > 0
  // 0 until kMinSamples extents were added.
  double SizeM() const;
  int samples() const { return n_; }
  static constexpr int kMinSamples = 10;

 private:
  static constexpr double kBinM = 0.25;
  static constexpr int kBins = 1024;
  std::array<int, kBins> bins_{};
  int n_ = 0;
};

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
  // along σ is spread isotropically), for the measured size (m; 0: none).
  Eigen::Matrix3d CentroidCovariance(const Eigen::Vector3d& direction_enu,
                                     double measured_size_m = 0.0) const;
  // Both.
  Eigen::Matrix3d Covariance(const Eigen::Vector3d& p_enu_m, const Eigen::Vector3d& v_enu_mps,
                             const std::vector<ViewWeight>& views,
                             double measured_size_m = 0.0) const;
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

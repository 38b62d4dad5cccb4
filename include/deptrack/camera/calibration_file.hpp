#pragma once
// The calibration file (TOML): one camera's fitted models, the image size,
// the fit's statistics and uncertainties, the ENU frame the models live in,
// and where the calibration came from. Format documented in README.md
// ("Calibration file").

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/geo/geodesy.hpp"

namespace deptrack::camera {

enum class ModelKind { kPinhole, kDlt };

struct FitStatistics {
  int n_points = 0;     // observations used in the final fit
  int n_outliers = 0;   // observations flagged as outliers (excluded)
  double rms_px = 0.0;  // reprojection residual over inliers
  double median_px = 0.0;
  double max_px = 0.0;
  double clock_offset_s = 0.0;        // video stamp + offset = GPS time
  double clock_offset_sigma_s = 0.0;  // 0 when not estimated
  std::string diagnosis;              // degeneracy verdict, in words
};

struct Provenance {
  std::string created_utc;          // ISO 8601
  std::string tool;                 // "deptrack 0.1.0 calibrate"
  std::string method;               // e.g. "dlt-linear+pinhole-ceres(huber 2px)"
  std::vector<std::string> inputs;  // file paths the fit used
};

// Full covariance of calibrated parameters, in the units of the named
// parameters (the [sigma] names, plus "clock_offset_s"). Written by
// `calibrate` for the preferred model's parameters (and the clock offset when
// estimated); absent (empty) in files written before it existed.
struct ParameterCovariance {
  std::vector<std::string> parameters;
  Eigen::MatrixXd matrix;  // parameters.size() squared, symmetric PSD
  bool empty() const { return parameters.empty(); }
  // Index of a parameter, or -1.
  int Index(std::string_view name) const;
};

// Names a [covariance] table may hold: the pinhole and DLT parameter names
// and "clock_offset_s".
bool IsCovarianceParameterName(std::string_view name);

struct CameraCalibration {
  std::string name;  // "master", "remote", ...
  ImageSize image;
  geo::Lla frame_origin;                      // origin of the ENU frame the models are in
  ModelKind preferred = ModelKind::kPinhole;  // which model triangulation uses
  std::optional<PinholeParams> pinhole;
  std::optional<Eigen::Matrix<double, 3, 4>> dlt;  // c34 == 1
  // One-sigma uncertainties by parameter name: "east_m", "north_m", "up_m",
  // "yaw_deg", "pitch_deg", "roll_deg", "focal_px", "cx_px", "cy_px", "k1",
  // "k2", "c11".."c33".
  std::map<std::string, double> sigma;
  // Full covariance ([covariance] table); empty in older files.
  ParameterCovariance covariance;
  FitStatistics fit;
  Provenance provenance;

  // The preferred model as a Camera. Throws InputError when it is absent.
  std::unique_ptr<Camera> MakeCamera() const;
  // The preferred model's parameters by name ("east_m".."k2" for the pinhole,
  // "c11".."c33" for the DLT), in that order.
  std::vector<std::string> ModelParameterNames() const;
  std::vector<double> ModelParameterValues() const;
  // The preferred model with its parameters set to `values` (same order as
  // ModelParameterNames()). Throws InputError when the model cannot be built.
  std::unique_ptr<Camera> MakeCameraWith(const std::vector<double>& values) const;
  // Covariance of the preferred model's parameters plus, last, the clock
  // offset: from [covariance] where it has them, otherwise (older files) the
  // diagonal of [sigma] and fit.clock_offset_sigma_s; a parameter with no σ
  // anywhere has variance 0. `from_full` (optional) says whether the full
  // covariance was found.
  Eigen::MatrixXd ModelCovarianceWithClock(bool* from_full = nullptr) const;
};

// Throw InputError naming the file and key on any missing, mistyped or
// unknown key.
CameraCalibration LoadCalibration(const std::string& path);
void SaveCalibration(const std::string& path, const CameraCalibration& cal);
std::string CalibrationToToml(const CameraCalibration& cal);
CameraCalibration CalibrationFromToml(const std::string& text, const std::string& source_name);

}  // namespace deptrack::camera

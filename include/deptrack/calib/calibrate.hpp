#pragma once
// Camera calibration from GPS-truth flights: control points (truth
// interpolated to each video stamp), a Hartley-normalised linear DLT start, a
// degeneracy diagnosis that runs BEFORE any fit is trusted, Ceres refinement
// of the physical pinhole (and, when the data determine it, of the full
// 11-parameter DLT) with a robust loss, survey and hardware priors and an
// optional clock offset, MAD-based outlier flagging, parameter uncertainties
// from ceres::Covariance, and a report.
//
// Frames and units: world points are ENU metres about the site origin; pixels
// follow camera.hpp (u right, v down, (0,0) = centre of the top-left pixel);
// times are integer ns UTC (core/time.hpp); the clock offset is seconds with
// video stamp + offset = GPS time.
//
// Everything here is a pure function of its arguments (thread-compatible
// values; the functions may run concurrently on different inputs).

#include <Eigen/Core>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/camera/camera.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/geo/geodesy.hpp"
#include "deptrack/io/tracks.hpp"

namespace deptrack::site {
struct Site;
}

namespace deptrack::calib {

// ---------------------------------------------------------------------------
// Options
// ---------------------------------------------------------------------------

enum class RobustLoss { kNone, kHuber, kCauchy };
// "none" | "huber" | "cauchy"; nullopt otherwise.
std::optional<RobustLoss> ParseRobustLoss(const std::string& text);
std::string ToString(RobustLoss loss);

// Every field with its default and unit. Thread-compatible value.
struct CalibrationOptions {
  // "ceres": Hartley DLT start, Ceres pinhole (+ DLT) refinement.
  // "dissertation": the dissertation's plain least squares A x = b with
  //   c34 = 1 (unnormalised, no refinement, no priors), for comparison.
  std::string method = "ceres";

  // Robust loss on the reprojection error and its scale, pixels.
  RobustLoss robust = RobustLoss::kHuber;
  double robust_scale_px = 2.0;
  // One-sigma pixel noise used to weight the reprojection error against the
  // priors, pixels; 0 = estimate it from the residuals (1.4826·MAD).
  double pixel_sigma_px = 0.0;

  // Outliers: |residual| > outlier_k · σ_robust (σ from the MAD of the
  // residual components) after a robust fit; refit without them, repeat up
  // to outlier_rounds times. Never dropped silently: counted and listed.
  double outlier_k = 5.0;
  int outlier_rounds = 3;
  int report_worst = 5;  // how many of the worst outliers the report lists

  // Priors (residuals weighted by 1/σ). The position prior is the surveyed
  // camera point plus the mount height; the hardware prior is the focal
  // length focal_length_mm / pixel_pitch_um, the principal point at the
  // image centre and k1 = k2 = 0.
  bool use_position_prior = true;
  double position_sigma_m = 0.5;  // metres, per ENU axis
  bool use_hardware_prior = true;
  double focal_sigma_frac = 0.05;          // σ_f / f_nominal
  double principal_point_sigma_px = 10.0;  // pixels, per axis
  double distortion_sigma = 0.1;           // σ of k1 and of k2 (dimensionless)
  // k1, k2 are estimated only with the hardware prior holding them; without
  // it, or with this false, they are fixed at 0.
  bool estimate_distortion = true;

  // Clock: video stamp + offset = GPS time, seconds.
  double clock_offset_s = 0.0;         // fixed value, or the centre of the search
  bool estimate_clock_offset = false;  // estimate it as a parameter
  double clock_search_s = 2.0;         // search range ± around clock_offset_s, s
  double clock_scan_step_s = 0.1;      // coarse 1-D scan step before refining, s
  int clock_scan_points = 400;         // control points used per scan step
  double truth_max_gap_s = 2.0;        // no interpolation across longer truth gaps, s

  // Degeneracy thresholds (ratios of the principal-component σ of the 3-D
  // points, and of the two smallest singular values of the normalised DLT
  // design matrix).
  double collinear_ratio = 0.02;  // σ2/σ1 below this: nearly collinear
  double coplanar_ratio = 0.02;   // σ3/σ2 below this: nearly coplanar
  double dlt_null_ratio = 0.15;   // σ12/σ11 above this: DLT not determined

  // Refusals.
  int min_points = 6;        // inliers needed after outlier removal
  double max_rms_px = 10.0;  // a fit worse than this is absurd, pixels

  // DLT refinement (only when the diagnosis is well-conditioned) and model
  // choice: the DLT is preferred only when its RMS is below
  // (1 - dlt_preference_margin) · the pinhole RMS.
  bool refine_dlt = true;
  double dlt_preference_margin = 0.10;

  int max_iterations = 100;  // Ceres iterations per solve

  // Empty when valid, else a message naming the field.
  std::string Validate() const;
  // The effective values, one "key = value" per line.
  std::string Describe() const;
};

// ---------------------------------------------------------------------------
// Inputs
// ---------------------------------------------------------------------------

// What is known about the camera besides the flights. Thread-compatible value.
struct CameraPriors {
  std::optional<Eigen::Vector3d> position_enu_m;  // optical centre, ENU metres
  double position_sigma_m = 0.5;                  // per axis, metres
  std::optional<double> focal_px;                 // nominal focal length, pixels
  double focal_sigma_px = 0.0;
  std::optional<Eigen::Vector2d> principal_point_px;
  double principal_point_sigma_px = 10.0;
  std::optional<double> distortion_sigma;  // σ of k1, k2 around 0
};

// Priors of camera `camera` from a site file: position = survey point +
// mount_height_m along the local vertical, in the ENU frame of site.Frame();
// focal = focal_length_mm / pixel_pitch_um; principal point = image centre
// ((w-1)/2, (h-1)/2). Fields disabled by the options stay empty. Throws
// InputError when the camera is not in the site.
CameraPriors PriorsFromSite(const site::Site& site, const std::string& camera,
                            const CalibrationOptions& options);

// One calibration flight: what the camera saw and the truth of the aircraft.
struct Flight {
  std::string name;  // for the report, e.g. the track file
  io::Track2d track;
  io::TruthTrack truth;
};

struct CalibrationInput {
  std::string camera;  // "master", ...
  camera::ImageSize image;
  geo::Lla frame_origin;  // origin of the ENU frame (the site origin)
  std::vector<Flight> flights;
  CameraPriors priors;
  std::vector<std::string> inputs;  // file paths, recorded in the provenance
  std::string created_utc;          // provenance time stamp ("" = now)
};

// The files of one flight: a GPS truth CSV and either deptrack's 2-D track
// CSV or the dissertation's two-camera CSV (Appendix C layout).
struct FlightFiles {
  std::string truth_csv;
  std::string track_csv;
  bool dissertation_layout = false;
};
// Reads every flight with the io readers. Rejected lines are appended to
// `rejected` (file:line: reason) and the rest is used. For the dissertation
// layout `camera` must be "master" or "remote". Throws InputError when a file
// cannot be used at all.
std::vector<Flight> LoadFlights(const std::vector<FlightFiles>& files, const std::string& camera,
                                std::optional<double> geoid_separation_m,
                                std::vector<Diagnostic>* rejected);
// The input for camera `camera` of a site: image size, ENU origin, priors
// (PriorsFromSite) and the flights; inputs lists the files.
CalibrationInput MakeCalibrationInput(const site::Site& site, const std::string& camera,
                                      std::vector<Flight> flights,
                                      const std::vector<FlightFiles>& files,
                                      const CalibrationOptions& options);

// ---------------------------------------------------------------------------
// Building blocks (pure functions, exposed for tests and benchmarks)
// ---------------------------------------------------------------------------

// A detection paired with the truth at its stamp + clock offset.
struct ControlPoint {
  int flight = 0;                    // index into CalibrationInput::flights
  TimeNs t_video = 0;                // the video stamp (in the truth's time base)
  Eigen::Vector2d px{0, 0};          // measured centroid, pixels
  Eigen::Vector3d p_enu_m{0, 0, 0};  // truth at t_video + offset, ENU metres
};

struct ControlPointStats {
  int detections = 0;              // kDetected observations offered
  int not_detected = 0;            // kCoasting / kNone observations skipped
  int without_truth = 0;           // detections outside the truth track or in a gap
  std::vector<std::string> notes;  // e.g. time-base alignment
};

// Control points of all flights with truth interpolated by
// io::InterpolateTruthEnu at stamp + offset_s. When `covered_range_s` > 0, a
// point is kept only if the truth covers every instant in
// [stamp + offset_s - range, stamp + offset_s + range] (so a clock search
// within that range never leaves the track). A time-of-day video track is
// placed on the truth's day (and vice versa), noted in stats.
std::vector<ControlPoint> BuildControlPoints(const std::vector<Flight>& flights,
                                             const geo::LocalFrame& frame, double offset_s,
                                             TimeNs max_gap, double covered_range_s,
                                             ControlPointStats* stats = nullptr);

// Hartley normalisation: isotropic scaling so the 2-D points have mean
// distance √2 and the 3-D points √3 from their centroids.
Eigen::Matrix3d HartleyNormalisation2d(const std::vector<Eigen::Vector2d>& px);
Eigen::Matrix4d HartleyNormalisation3d(const std::vector<Eigen::Vector3d>& p);

struct LinearDlt {
  Eigen::Matrix<double, 3, 4> matrix = Eigen::Matrix<double, 3, 4>::Zero();  // unnormalised
  // Singular values of the 2n × 12 normalised design matrix, descending.
  Eigen::Matrix<double, 12, 1> singular_values = Eigen::Matrix<double, 12, 1>::Zero();
};
// Homogeneous linear DLT by SVD of the Hartley-normalised design matrix.
// Needs >= 6 points (asserted).
LinearDlt LinearDltHartley(const std::vector<Eigen::Vector3d>& p_enu_m,
                           const std::vector<Eigen::Vector2d>& px);
// The dissertation's plain least squares A x = b with c34 = 1 in raw units.
Eigen::Matrix<double, 3, 4> LinearDltDissertation(const std::vector<Eigen::Vector3d>& p_enu_m,
                                                  const std::vector<Eigen::Vector2d>& px);

// camera_from_world rotation that best maps the world bearings of the points
// from `center_enu_m` onto the camera bearings of their pixels under the
// intrinsics (f, cx, cy) (Wahba's problem by SVD). Used to start the pinhole
// from the survey when the DLT is undetermined.
Eigen::Matrix3d CameraFromWorldFromBearings(const std::vector<Eigen::Vector3d>& p_enu_m,
                                            const std::vector<Eigen::Vector2d>& px,
                                            const Eigen::Vector3d& center_enu_m, double focal_px,
                                            const Eigen::Vector2d& principal_point_px);

enum class Verdict {
  kWellConditioned,
  kNearlyCollinear,
  kNearlyCoplanar,
  kDltUndetermined,  // not collinear/coplanar, yet the design matrix has no clear null vector
  kTooFewPoints,
};
std::string ToString(Verdict v);

// The degeneracy diagnosis of a set of control points, computed before any
// fit is trusted. Thread-compatible value.
struct Diagnosis {
  Verdict verdict = Verdict::kTooFewPoints;
  int n_points = 0;
  // Principal-component σ of the 3-D points, metres, descending.
  Eigen::Vector3d pca_sigma_m = Eigen::Vector3d::Zero();
  double collinearity = 0.0;  // σ2/σ1 (small: nearly a line)
  double coplanarity = 0.0;   // σ3/σ2 (small: nearly a plane)
  Eigen::Matrix<double, 12, 1> dlt_singular_values = Eigen::Matrix<double, 12, 1>::Zero();
  double dlt_null_ratio = 0.0;  // σ12/σ11 (near 1: no unique DLT)
  double dlt_gap = 0.0;         // σ11/σ1 (near 0: a second null direction)
  bool dlt_determined = false;
  // Seen from `center` (the prior, else the linear DLT's centre): the
  // principal σ of the ray directions, degrees, and the range interval.
  bool have_center = false;
  Eigen::Vector2d angular_sigma_deg = Eigen::Vector2d::Zero();
  double range_min_m = 0.0;
  double range_max_m = 0.0;
  std::string text;  // the verdict in words with the numbers
};
Diagnosis DiagnoseControlPoints(const std::vector<Eigen::Vector3d>& p_enu_m,
                                const std::vector<Eigen::Vector2d>& px,
                                const std::optional<Eigen::Vector3d>& center_enu_m,
                                const CalibrationOptions& options);

// Residual statistics of |measured - projected| over a set of points, pixels.
struct ResidualStats {
  int n = 0;
  double rms_px = 0.0;       // sqrt(mean |r|²): √2 σ for isotropic noise σ per axis
  double rms_axis_px = 0.0;  // sqrt(mean over u and v of r²): ≈ σ
  double median_px = 0.0;
  double max_px = 0.0;
};
ResidualStats ComputeResidualStats(const std::vector<double>& residual_px);

// ---------------------------------------------------------------------------
// Result and report
// ---------------------------------------------------------------------------

struct OutlierRecord {
  int flight = 0;
  TimeNs t_video = 0;  // video stamp in the truth's time base
  TimeBase base = TimeBase::kUnixEpoch;
  Eigen::Vector2d px{0, 0};
  double residual_px = 0.0;
};

enum class Status { kOk, kRefused };

// A fit that lands further than this many prior σ from one of its priors is
// refused, not reported as a calibration: from the surveyed position
// (Euclidean distance over the per-axis σ, CameraPriors::position_sigma_m),
// from the nominal focal length (over focal_sigma_px), from the image centre
// (principal point, over principal_point_sigma_px) or from k1 = k2 = 0 (over
// distortion_sigma). A Gaussian prior puts a 3-D position beyond 5σ with
// probability ~1e-5: such a fit is the wrong camera's tracks, a wrong survey
// point or wrong lens data, not noise. Only priors in use are checked.
inline constexpr double kMaxPriorDeviationSigma = 5.0;

// Everything the calibration of one camera found. Thread-compatible value.
struct CalibrationReport {
  std::string camera;
  std::string method;  // as in Provenance::method
  Status status = Status::kRefused;
  std::string refusal;  // why, when refused
  std::vector<std::string> notes;
  std::vector<std::string> flight_names;

  ControlPointStats points;
  Diagnosis diagnosis;
  std::string action;           // what was done about the diagnosis, in words
  double pixel_sigma_px = 0.0;  // the weighting σ used (given or estimated)

  int n_used = 0;      // inliers of the final fit
  int n_outliers = 0;  // flagged and excluded
  double outlier_threshold_px = 0.0;
  std::vector<OutlierRecord> worst_outliers;  // worst first

  // Physical pinhole fit.
  std::optional<camera::PinholeParams> pinhole;
  ResidualStats pinhole_residuals;
  std::map<std::string, double> pinhole_sigma;  // keys as calibration_file.hpp
  // Full DLT fit (only when well-conditioned), and its decomposition.
  std::optional<Eigen::Matrix<double, 3, 4>> dlt;
  ResidualStats dlt_residuals;
  std::map<std::string, double> dlt_sigma;  // "c11".."c33"
  // Full covariances in the units of the named parameters: the pinhole's
  // (with "clock_offset_s" when estimated) and the DLT's 11.
  camera::ParameterCovariance pinhole_covariance;
  camera::ParameterCovariance dlt_covariance;
  double dlt_skew_px = 0.0;
  double dlt_aspect = 1.0;
  Eigen::Vector3d dlt_center_enu_m = Eigen::Vector3d::Zero();

  camera::ModelKind preferred = camera::ModelKind::kPinhole;
  std::string preference_reason;

  double clock_offset_s = 0.0;
  double clock_offset_sigma_s = 0.0;  // 0 when not estimated
  bool clock_estimated = false;
  double clock_scan_best_s = 0.0;  // best of the coarse scan
};

struct CalibrationResult {
  CalibrationReport report;
  // Present only when report.status == kOk; write it with SaveCalibration.
  std::optional<camera::CameraCalibration> calibration;
  bool ok() const { return report.status == Status::kOk; }
};

// Calibrates one camera. Bad data (too few points, degenerate geometry
// without the priors it needs, a solver failure (the reason carries Ceres's
// termination type and message), rank-deficient covariance, absurd residual,
// a fit more than kMaxPriorDeviationSigma from a prior) gives a refused
// report with the reason, not an exception. Throws
// ConfigError when options.Validate() fails.
CalibrationResult Calibrate(const CalibrationInput& input, const CalibrationOptions& options);

// The report as text for a person: one block per camera.
std::string FormatReport(const CalibrationReport& report);

}  // namespace deptrack::calib

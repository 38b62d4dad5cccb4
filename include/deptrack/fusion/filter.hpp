#pragma once
// Stereo fusion: an extended Kalman filter in the local ENU frame (metres)
// fed directly by each camera's pixel centroids at that camera's own time
// stamps (the NASA report's §3.6 / chapter 6 "filter on image measurements"
// approach). The cameras need not be synchronised: every centroid is one
// 2-D measurement h(x) = camera->Project(p), so a frame seen by one camera
// only still updates the track along that camera's ray, and the depth comes
// from the motion model between the two cameras' frames.
//
//  - Motion models: constant velocity driven by white acceleration (PSD
//    accel_psd, m²/s³), or constant acceleration driven by white jerk (PSD
//    jerk_psd, m²/s⁵), per ENU axis.
//  - Initialisation: triangulate::Triangulate(kOptimal) of two cameras'
//    pixels at one instant (the other camera's pixel interpolated to that
//    instant between two of its samples), position covariance from the
//    triangulation, velocity from a broad prior.
//  - Innovation gate: a measurement whose squared Mahalanobis innovation
//    exceeds gate_chi2 (χ², 2 dof) is rejected (birds, blob merges, and the
//    errors along the epipolar line that triangulation cannot see).
//  - Resets: when every camera has had max_consecutive_gated consecutive
//    measurements gated, when no measurement at all was accepted in
//    max_consecutive_gated × (number of cameras) measurements, or when the
//    last accepted update is more than max_coast_s old, the track is ended
//    and a new segment is initialised from the following measurements.
//    Also when one camera has had max_consecutive_gated consecutive
//    measurements gated while another camera's are being accepted, and its
//    newest measurement and the other camera's latest triangulate to one
//    point: a track both cameras support is preferred to one that follows
//    one camera alone. That fresh start is a candidate, run beside the live
//    track, and replaces it (dropping the live track's states since the
//    candidate's start) only once every camera's measurements keep passing
//    its gate (restart_confirm_hits within restart_window_s): one camera's
//    biased or stray detections, paired with the other's, would otherwise
//    start a segment that neither camera supports afterwards.
//    Initialisations need the two pixels to be of one point (the
//    triangulation's normalised residual within its max_normalised_residual,
//    4).
//  - Offline Rauch-Tung-Striebel smoothing of each segment.
//
// StereoFilter is thread-compatible (one thread at a time); the cameras are
// not owned and must outlive it. The kalman:: functions are pure.

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/fusion/centroid.hpp"
#include "deptrack/triangulate/systematic.hpp"

namespace deptrack::fusion {

// One camera's centroid at that camera's time stamp.
struct PixelMeasurement {
  TimeNs t = 0;              // UTC stamp (already corrected to the common clock)
  int camera = 0;            // index into the filter's cameras
  Eigen::Vector2d px{0, 0};  // centroid, pixels (distorted, as measured)
  double sigma_px = 0.5;     // one-sigma isotropic centroid noise, pixels, > 0
  std::int64_t frame = -1;   // frame index, for reports (-1 = unknown)
  // Area of the detection (silhouette or difference blob), pixels; 0 when
  // unknown. The filter ignores it; the hypothesis selector tells a whole
  // aircraft from a part of it by it.
  double area_px = 0.0;
  // The larger side of the detection's box, pixels; 0 when unknown. The
  // filter measures the aircraft's size from it (the centroid-offset bound
  // of an unknown type is a fraction of that size).
  double extent_px = 0.0;
};

enum class MotionModel { kConstantVelocity, kConstantAcceleration };
std::string_view ToString(MotionModel m);  // "cv", "ca"

struct FilterOptions {
  MotionModel model = MotionModel::kConstantVelocity;
  // Constant velocity: power spectral density of the white acceleration per
  // ENU axis, m²/s³ (velocity random walk: σ_v grows by sqrt(q·dt)).
  double accel_psd = 1.0;
  // Constant acceleration: PSD of the white jerk per axis, m²/s⁵.
  double jerk_psd = 0.5;
  // Innovation gate on the squared Mahalanobis distance of a 2-D pixel
  // innovation (χ², 2 dof): 13.8 ≈ p 0.001 of rejecting a good measurement.
  double gate_chi2 = 13.8;
  // Each measurement update is relinearised up to this many times (an
  // iterated extended Kalman filter; 1 = the plain extended filter). See
  // kalman::IteratedUpdate.
  int update_iterations = 8;
  // Reset after this many consecutive gated measurements from every camera
  // (see the header comment).
  int max_consecutive_gated = 15;
  // Reset when a measurement comes more than this after the last accepted
  // update (the prediction is no longer worth keeping), seconds.
  double max_coast_s = 5.0;
  // Initialisation: the two cameras' samples triangulated together are at
  // most this far apart in time (after interpolation to a common instant the
  // bracketing samples may each be this far from it), seconds.
  double init_max_dt_s = 0.040;
  // One-sigma prior of each velocity component at initialisation, m/s.
  double init_velocity_sigma_mps = 100.0;
  // One-sigma prior of each acceleration component (constant acceleration
  // model) at initialisation, m/s².
  double init_accel_sigma_mps2 = 5.0;
  // Only triangulations whose largest ray angle is at least this are used
  // to initialise, degrees.
  double init_min_angle_deg = 0.1;
  // A restart while one camera is locked out (see the resets) is taken
  // only once the fresh start has accepted this many measurements of every
  // camera (its two starting samples included) within restart_window_s of
  // its start; otherwise it is dropped and the live track kept.
  int restart_confirm_hits = 5;
  double restart_window_s = 1.0;
  // Errors every frame shares (calibrations, clock offsets, centroid
  // offset; triangulate/systematic.hpp), added to the covariance of every
  // output state (filtered and smoothed) at its position and velocity, from
  // the cameras that see it there; never to the filter's own covariance (it
  // would average them down). Cameras are matched by name. Null: none.
  std::shared_ptr<const triangulate::SystematicModel> systematic;
  // A known aircraft type's centroid model: each predicted pixel is moved
  // by the offset of the silhouette centroid from the reference point seen
  // by that camera, so the states are the reference point (centroid.hpp).
  // Null (unknown type): the states are the tracked centroid, and the
  // systematic model should bound the offset.
  std::shared_ptr<const CentroidModel> centroid_model;
  // Empty when valid, else a message naming the field.
  std::string Validate() const;
};

struct FusedState {
  TimeNs t = 0;
  Eigen::Vector3d p_enu_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_enu_mps = Eigen::Vector3d::Zero();
  Eigen::Matrix3d p_cov_m2 = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d v_cov = Eigen::Matrix3d::Zero();  // (m/s)²
  int segment = 0;      // 0, 1, ...: a new segment starts at every (re)initialisation
  int n_updates = 0;    // measurements merged into this state
  std::string cameras;  // names of those measurements' cameras, '+'-joined ("master+remote")
  // The aircraft's size (the larger of length and span) measured from the
  // detections' boxes: so far (filtered) or over the segment (smoothed), m;
  // 0 while unmeasured (PixelMeasurement::extent_px).
  double size_m = 0.0;
};

enum class Outcome {
  kBuffered,     // no track yet: kept for initialisation
  kInitialised,  // completed a triangulation that started a new segment
  kAccepted,     // passed the gate and updated the track
  kGated,        // failed the gate (or was behind the camera): not used
  kReset,        // ended the track; the measurement is kept for re-initialisation
};
std::string_view ToString(Outcome o);

struct FilterStats {
  std::int64_t measurements = 0;      // Add() calls that did not throw
  std::int64_t accepted = 0;          // EKF updates (kAccepted)
  std::int64_t gated = 0;             // rejected by the gate or behind the camera
  std::int64_t resets = 0;            // tracks ended by a reset
  std::int64_t segments = 0;          // (re)initialisations
  std::int64_t initialised_with = 0;  // measurements consumed by initialisations
  // Resets because one camera kept being gated while another's measurements
  // were accepted, and a fresh triangulation of both, run as a candidate,
  // was confirmed by every camera; and candidates dropped unconfirmed.
  std::int64_t one_camera_restarts = 0;
  std::int64_t candidates_dropped = 0;
  // States dropped by Restart(discard_from) and by confirmed candidates
  // (the live track's since the candidate's start).
  std::int64_t discarded = 0;
};

// --- Pure Kalman building blocks (used by the filter, tested alone) ---------
namespace kalman {

// The state is (p, v) for kConstantVelocity and (p, v, a) for
// kConstantAcceleration, 3 components each, ENU.
int StateSize(MotionModel m);
// Transition over dt seconds and its process noise for PSD q (accel_psd or
// jerk_psd by model).
Eigen::MatrixXd Transition(MotionModel m, double dt_s);
Eigen::MatrixXd ProcessNoise(MotionModel m, double dt_s, double psd);

// One time step as kept for smoothing: the prediction into this step (from
// the previous step through `transition`) and the filtered result.
// first == true starts a segment (no prediction; x_pred = x_filt).
struct Step {
  TimeNs t = 0;
  bool first = true;
  Eigen::VectorXd x_pred, x_filt;
  Eigen::MatrixXd p_pred, p_filt;
  Eigen::MatrixXd transition;  // from the previous step to this one
};

struct Smoothed {
  std::vector<Eigen::VectorXd> x;
  std::vector<Eigen::MatrixXd> p;
};
// Rauch-Tung-Striebel backward pass over steps; each run from a `first`
// step to the next is smoothed on its own.
Smoothed RtsSmooth(const std::vector<Step>& steps);

// A measurement model evaluated at a state: the predicted measurement and
// its Jacobian, or nullopt where it is undefined (behind the camera).
struct Linearisation {
  Eigen::VectorXd h;
  Eigen::MatrixXd jac;
};
using MeasurementModel = std::function<std::optional<Linearisation>(const Eigen::VectorXd&)>;

// Extended Kalman update of (x, P) by measurement z with covariance R, in
// Joseph form, iterated (Gauss-Newton): the measurement is relinearised at
// each new estimate, up to max_iterations times or until the step is below
// tolerance (in state units). Where the prior is broad along a direction in
// which the model is strongly nonlinear — a range known only from one
// camera, then seen by the other — one linear step stops short of the
// intersection and claims a small covariance there; the iteration reaches
// it. The gate is the first linearisation's (the prior's innovation).
// Returns that squared Mahalanobis distance, or infinity where the model is
// undefined at the prior; x and P are unchanged when gated (gate > 0 and
// the distance beyond it). For a linear model the first step is already
// the exact Kalman update.
double IteratedUpdate(Eigen::VectorXd& x, Eigen::MatrixXd& p, const Eigen::VectorXd& z,
                      const MeasurementModel& model, const Eigen::MatrixXd& r, double gate = 0.0,
                      int max_iterations = 8, double tolerance = 1e-3);

}  // namespace kalman

class StereoFilter {
 public:
  // cameras[i] is named camera_names[i]; at least two cameras, none null.
  // Throws ConfigError on invalid options or cameras.
  StereoFilter(std::vector<const camera::Camera*> cameras, std::vector<std::string> camera_names,
               const FilterOptions& opts);

  // Measurements in non-decreasing t across cameras (the pipeline merges
  // them). Throws InputError for an earlier t than the previous one, an
  // unknown camera, a non-finite pixel or a σ that is not > 0.
  Outcome Add(const PixelMeasurement& m);

  // Ends the live track, if any, and forgets the samples kept for an
  // initialisation: what follows is of another target (the hypothesis
  // selector replaced its choice), so the next segment starts from it alone.
  // With discard_from, the live segment's states from that stamp on are
  // dropped as well (they followed a part of the aircraft, not its
  // reference point); returns how many were.
  std::size_t Restart(std::optional<TimeNs> discard_from = std::nullopt);

  // Latest filtered state of the live track; nullopt before the first
  // initialisation and after a reset until the next one.
  std::optional<FusedState> Current() const;
  const std::vector<FusedState>& Filtered() const;  // whole history
  std::vector<FusedState> Smoothed() const;         // RTS over the history, per segment
  const FilterStats& stats() const { return stats_; }
  const FilterOptions& options() const { return opts_; }

 private:
  // A fresh stereo start: the state triangulated from two cameras' pixels.
  struct Start {
    TimeNs t = 0;
    Eigen::VectorXd x;
    Eigen::MatrixXd p;
    int camera_a = 0, camera_b = 0;
    int consumed = 2;  // measurements used (3 when one was interpolated)
  };
  // One measurement proposed to a track whose last step is at t_last.
  struct Proposal {
    bool new_step = false;
    bool accepted = false;
    Eigen::VectorXd x_pred, x;
    Eigen::MatrixXd p_pred, p, f;
  };
  // A segment in the making: its first state from a fresh start and the
  // updates since, not yet part of the history.
  struct Run {
    Eigen::VectorXd x;
    Eigen::MatrixXd p;
    std::vector<kalman::Step> steps;
    std::vector<FusedState> filtered;
    triangulate::SizeEstimate size;
    TimeNs t0 = 0;
    int consumed = 0;  // measurements of the start
  };
  // A restart candidate: a run beside the live track until every camera
  // supports it (see the resets).
  struct Candidate {
    Run run;
    std::vector<int> accepted;  // per camera, the start's samples included
  };

  // m and another camera's latest sample, when they triangulate to one point.
  std::optional<Start> FreshStart(const PixelMeasurement& m) const;
  Run StartRun(const Start& start) const;
  // Appends a run to the history as the new live segment.
  void BeginSegment(Run run);
  bool TryInitialise(const PixelMeasurement& m);
  Proposal Propose(const Eigen::VectorXd& x, const Eigen::MatrixXd& p, TimeNs t_last,
                   const PixelMeasurement& m) const;
  // An accepted proposal as a step and state of a track.
  void Record(const Proposal& pr, const PixelMeasurement& m, std::vector<kalman::Step>& steps,
              std::vector<FusedState>& filtered, triangulate::SizeEstimate& size,
              int segment) const;
  bool LockedOut() const;
  // Starts a restart candidate when one camera is locked out.
  void ProposeRestart(const PixelMeasurement& m);
  // Feeds m to the candidate; true when it was promoted to the live track.
  bool StepCandidate(const PixelMeasurement& m);
  void EndTrack();
  // Drops the live segment's states from t on; how many.
  std::size_t DropLiveStatesFrom(TimeNs t);
  FusedState MakeState(const Eigen::VectorXd& x, const Eigen::MatrixXd& p, TimeNs t) const;
  FusedState MakeState(const Eigen::VectorXd& x, const Eigen::MatrixXd& p, TimeNs t, double size_m,
                       int segment) const;
  // opts_.systematic's covariance at a state for a measured size (zero
  // without a model).
  Eigen::Matrix3d SystematicCovariance(const Eigen::Vector3d& p, const Eigen::Vector3d& v,
                                       double size_m) const;

  std::vector<const camera::Camera*> cameras_;
  std::vector<std::string> names_;
  FilterOptions opts_;
  int n_ = 6;  // state size

  bool tracking_ = false;
  TimeNs last_t_ = 0;
  bool any_ = false;
  Eigen::VectorXd x_;  // filtered state of the last step
  Eigen::MatrixXd p_;
  std::vector<int> gated_streak_;         // per camera, consecutive gated measurements
  int gated_streak_all_ = 0;              // consecutive gated measurements, any camera
  std::vector<PixelMeasurement> buffer_;  // initialisation buffer / recent gated
  int segment_ = -1;

  // The aircraft's size measured over the live segment, and each segment's
  // final one (by segment number).
  triangulate::SizeEstimate size_;
  std::vector<double> segment_size_m_;

  std::vector<kalman::Step> steps_;
  std::vector<FusedState> filtered_;
  std::optional<Candidate> candidate_;
  FilterStats stats_;
};

// Sorts (stable, by t) and feeds all measurements; filtered and smoothed
// tracks. Throws as StereoFilter does.
struct FusionResult {
  std::vector<FusedState> filtered, smoothed;
  FilterStats stats;
};
FusionResult FuseOffline(const std::vector<const camera::Camera*>& cameras,
                         const std::vector<std::string>& names,
                         std::vector<PixelMeasurement> measurements, const FilterOptions& opts);

}  // namespace deptrack::fusion

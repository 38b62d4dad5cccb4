#pragma once
// Which of each camera's 2-D hypotheses (tracks of the departing aircraft,
// but also of birds, a landing aircraft, a shaking pole) is the departure,
// decided before the stereo filter so that only that hypothesis' pixels
// reach it.
//
//  - Pair evidence: every measurement of camera c's hypothesis h is
//    triangulated (kOptimal, the measurements' σ) with each live hypothesis
//    g of every other camera, at instants where one of the two has a sample
//    and the other's two samples around it are each within max_pair_dt_s
//    (its pixel interpolated linearly between them, as the filter does at
//    initialisation). Each instant is evaluated once, when the last of the
//    three samples arrives, whichever camera that is: cameras are not
//    synchronised, so usually it is the other camera's bracket that
//    completes later. The pair (c,h)-(c',g) records whether the two pixels
//    are of one point (status kOk: in front of both cameras, rays not near
//    parallel, normalised residual within max_normalised_residual) with
//    that point and its covariance.
//  - Departure fit: a pair qualifies when at least min_consistent of its
//    last `window` evaluations were consistent, and its consistent points
//    of the last history_s, spanning at least min_motion_span_s, fit a
//    constant 3-D velocity (least squares weighted by each point's
//    covariance, standard errors scaled up by the fit's own scatter) whose
//    speed is within [min_speed_mps, max_speed_mps] and whose vertical
//    speed is above -max_descent_mps, each by at least two standard errors.
//    A pair is not an aircraft either when its detections are too small
//    for one at the range of its points: the larger side of each view's box
//    at that range is an extent in metres, and the median over the
//    consistent points of the larger of the two views' extents must be at
//    least min_aircraft_size_m (checked when boxes are known). Two birds,
//    or a bird and the aircraft far behind it, that a chance crossing of
//    the epipolar line pairs give a point whose range makes their boxes a
//    metre or two across.
//    The fit must show it, not merely fail to refute it: a pair whose
//    velocity is still too uncertain to tell a landing (-3.7 m/s on a 3°
//    glide path) or a pole from a departure waits for more evidence,
//    because a wrong selection that stays consistent would hold until it
//    ends.
//  - Selection: with no camera selected, a qualifying pair is selected in
//    both its cameras. A camera without a selection (its hypothesis ended,
//    or the aircraft has just entered its view) adopts a hypothesis that
//    qualifies with another camera's selection. A selected hypothesis is
//    replaced when another hypothesis of its camera qualifies with the other
//    camera's selection while it has been inconsistent with that selection
//    over its last `window` evaluations (a wrong early choice). Among
//    several pairs qualifying on one measurement, the one with more
//    consistent evaluations wins.
//  - Whole over part: a tracker may follow a part of the aircraft on its
//    own (a sunlit fin the sky's brightness cuts from the body, a wing), and
//    that part's pair is stereo-consistent and moves like a departure, so it
//    can be selected first and would hold. A qualifying pair replaces the
//    selection in both its cameras when its 3-D motion is the selection's
//    (its position within max_part_distance_m, its velocity within three
//    standard errors and a tenth of the speed) and its detections are
//    larger: in each camera at least as large as the selection's, in one at
//    least min_whole_area_ratio times (mean areas over history_s). Two
//    aircraft do not fly that close together at one velocity; the parts of
//    one do.
//  - Ending: a hypothesis without a measurement for forget_s (against the
//    newest stamp offered) has ended; its history and pairs are dropped, and
//    a selection of it is cleared. Histories keep history_s, so memory is
//    bounded by the rates and the number of live hypotheses.
//
// Only the selected hypothesis' measurements pass; a selected camera's pass
// even when the other camera has no selection (the filter then updates
// along that camera's ray).
//
// HypothesisSelector is thread-compatible (one thread at a time); the
// cameras are not owned and must outlive it.

#include <Eigen/Core>
#include <compare>
#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/fusion/filter.hpp"

namespace deptrack::fusion {

struct AssociationOptions {
  // A pair is selected once at least min_consistent of its last `window`
  // evaluations were stereo-consistent.
  int min_consistent = 8;
  int window = 12;
  // The other hypothesis' two samples around an instant are each at most
  // this far from it, seconds: one frame interval at 15 Hz (66.7 ms), the
  // slowest rate in use, whatever the cameras' relative phase.
  double max_pair_dt_s = 0.070;
  // Two pixels are of one point when the triangulation's normalised
  // residual is within this (triangulate::Options; 4 ≈ p 1e-4).
  double max_normalised_residual = 4.0;
  // Faster 3-D motion is not a departing aircraft, m/s.
  double max_speed_mps = 150.0;
  // Slower 3-D motion is not an aircraft departing either (a pole, a parked
  // vehicle): the aircraft is in the cameras' view only once rolling, m/s.
  double min_speed_mps = 10.0;
  // A pair descending faster than this is landing, not departing, m/s.
  double max_descent_mps = 2.0;
  // The detections' boxes, at the range of the pair's points, span at least
  // this, m (0: not checked): the smallest light aircraft spans about 10 m,
  // its fuselage and fin alone (wings too faint to segment) about 3 m; a
  // bird at most 2 m.
  double min_aircraft_size_m = 3.0;
  // The departure fit needs consistent points over at least this span, s.
  double min_motion_span_s = 0.3;
  // A hypothesis without a measurement for this long has ended, s (at most
  // an hour).
  double forget_s = 2.0;
  // Two detections moving together in 3-D are of one aircraft when their
  // points are at most this far apart, m: an A380 spans 80 m, and parts'
  // centroids are closer than its extremities.
  double max_part_distance_m = 80.0;
  // ... and the whole's detections are this many times a part's area in at
  // least one camera (>= 1).
  double min_whole_area_ratio = 1.5;
  // Samples and pair evaluations older than this before the newest stamp
  // offered are dropped, s; at least min_motion_span_s and max_pair_dt_s,
  // at most an hour.
  double history_s = 2.0;
  // Empty when valid, else a message naming the field.
  std::string Validate() const;
};

struct AssociationStats {
  std::int64_t offered = 0;      // Offer() calls that did not throw
  std::int64_t passed = 0;       // ... that returned true
  std::int64_t held = 0;         // ... that returned false
  std::int64_t evaluations = 0;  // pair instants triangulated
  std::int64_t consistent = 0;   // ... that were of one point
  std::int64_t selections = 0;   // hypotheses that became a camera's selection
  std::int64_t switches = 0;     // ... replacing a live selection (a wrong early choice)
  std::int64_t wholes = 0;       // ... replacing a part of the aircraft by the whole
  std::int64_t ended = 0;        // selected hypotheses that ended
};

class HypothesisSelector {
 public:
  // cameras[i] is the camera of PixelMeasurement::camera == i; at least two,
  // none null. Throws ConfigError on invalid options or cameras.
  HypothesisSelector(std::vector<const camera::Camera*> cameras, const AssociationOptions& opts);

  // One detected measurement of camera m.camera's hypothesis `hypothesis`
  // (ids are per camera). Measurements come in (nearly) time order across
  // cameras, as the filter gets them, and in increasing time per
  // hypothesis. Returns true when it should be given to the filter now.
  // Throws InputError for an unknown camera, a non-finite pixel, a σ that is
  // not > 0, or a stamp not after the hypothesis' previous one.
  bool Offer(int hypothesis, const PixelMeasurement& m);

  // The camera's selected hypothesis; nullopt when it has none (or the
  // camera is unknown).
  std::optional<int> selected(int camera) const;
  // After a whole replaced a part (stats().wholes grew): the stamp from
  // which the part was selected (the earlier of its two cameras').
  TimeNs part_selected_since() const { return part_since_; }
  const AssociationStats& stats() const { return stats_; }
  const AssociationOptions& options() const { return opts_; }

 private:
  struct Key {
    int camera = 0;
    int id = 0;
    auto operator<=>(const Key&) const = default;
  };
  struct Sample {
    TimeNs t = 0;
    Eigen::Vector2d px{0, 0};
    double sigma_px = 0.5;
    double area_px = 0.0;
    double extent_px = 0.0;
  };
  struct Evaluation {
    TimeNs t = 0;
    bool consistent = false;
    Eigen::Vector3d p_enu_m = Eigen::Vector3d::Zero();
    // Inverse covariance of the point as the departure fit weighs it, 1/m²
    // (zero when not consistent).
    Eigen::Matrix3d information = Eigen::Matrix3d::Zero();
    // The larger of the two views' box extents at p_enu_m, m (0: unknown or
    // not consistent).
    double extent_m = 0.0;
  };
  using PairKey = std::pair<Key, Key>;         // lower camera index first
  using Evaluations = std::deque<Evaluation>;  // sorted by t
  static PairKey Ordered(const Key& a, const Key& b);

  // Ends the hypotheses not measured for forget_s and trims histories.
  void Forget();
  // Triangulates the instants the new sample of `a` completes with `b`;
  // false when there were none.
  bool EvaluateAgainst(const Key& a, const Key& b);
  void Record(const Key& a, const Key& b, TimeNs t, const Sample& sa, const Sample& sb);
  // Constant-velocity fit to a pair's consistent points: the state
  // (position at t_ref, velocity) and its covariance, scaled up by the fit's
  // own scatter; nullopt with too few points or too short a span.
  struct MotionFit {
    TimeNs t_ref = 0;
    Eigen::Matrix<double, 6, 1> x = Eigen::Matrix<double, 6, 1>::Zero();
    Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
  };
  std::optional<MotionFit> Fit(const Evaluations& e) const;
  bool Qualifies(const Evaluations& e) const;
  // Whether the consistent points' boxes are too small for an aircraft
  // (false when no box is known).
  bool TooSmall(const Evaluations& e) const;
  // True when `pair` (qualifying) is the whole of the aircraft whose part
  // is selected in its cameras (see the header comment).
  bool IsWholeOfSelection(const PairKey& pair) const;
  double MeanArea(const Key& k) const;
  // Consistent evaluations among the last `window`.
  int CountConsistent(const Evaluations& e) const;
  bool InconsistentOverWindow(const Key& a, const Key& b) const;
  // Makes k its camera's selection, stamped with the newest stamp.
  void SetSelection(const Key& k);
  // Applies the selection rules to a qualifying pair.
  void Select(const PairKey& pair);

  std::vector<const camera::Camera*> cameras_;
  AssociationOptions opts_;
  std::map<Key, std::deque<Sample>> hypotheses_;  // live ones, samples sorted by t
  std::map<PairKey, Evaluations> pairs_;
  std::vector<std::optional<int>> selected_;  // per camera
  std::vector<TimeNs> selected_at_;           // per camera: the stamp of its selection
  TimeNs part_since_ = 0;
  TimeNs newest_ = 0;
  bool any_ = false;
  AssociationStats stats_;
};

}  // namespace deptrack::fusion

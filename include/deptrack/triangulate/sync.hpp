#pragma once
// How far two cameras' stamps are out of step, from a departure they both
// tracked: the offset that, added to camera b's stamps, makes its pixels
// and camera a's meet in one point best. A moving aircraft seen at two
// instants that are not the same puts its two rays out of intersection
// wherever its image motion crosses the epipolar lines (a climb seen from
// cameras side by side), so the stereo residual, as a function of the
// offset, has its minimum where the two clocks agree — the way calibration
// finds a camera's clock offset against GPS, with the other camera in the
// place of the GPS.
//
// Each of camera a's samples is paired with camera b's pixel interpolated
// (linearly, between two samples at most max_gap apart) to a's instant on
// b's shifted clock, and the pair is triangulated (kOptimal); the cost is
// the χ² of the pairs' reprojection residuals (one degree of freedom
// each). It is scanned over ±range_s, coarsely then finely about the best,
// and the offset is the vertex of a parabola fitted to the fine scan. The
// σ is the Gauss-Newton one (Δχ² = 1): the pairs' χ² curvature with camera
// b's pixel moved along its image motion (a line through its samples near
// each instant), scaled by the reduced χ² at the minimum when that is over
// 1 (the pixels' σ then understate what the cameras do not agree on).

#include <Eigen/Core>
#include <string>
#include <vector>

#include "deptrack/camera/camera.hpp"
#include "deptrack/core/time.hpp"

namespace deptrack::triangulate {

struct SyncSample {
  TimeNs t = 0;  // on the common clock (stamp + the camera's clock offset)
  Eigen::Vector2d px{0, 0};
  double sigma_px = 0.5;
};

struct SyncOptions {
  double range_s = 0.5;     // offsets searched, ± seconds
  double step_s = 0.004;    // scan step, seconds
  double max_gap_s = 0.15;  // camera b's interpolation bracket at most, seconds
  int min_pairs = 30;       // fewer usable pairs: no estimate
  // Camera b's image motion, for the σ, from a line through its samples
  // within this of each instant, ± seconds.
  double velocity_window_s = 0.4;
  // An estimate is trusted when its σ is at most this, seconds, its
  // minimum is inside the range, and the cost rises to both sides.
  double max_sigma_s = 0.010;
  std::string Validate() const;  // empty when valid, else names the field
};

struct SyncEstimate {
  bool ok = false;        // an estimate was made (else `why`)
  bool trusted = false;   // ... and it can be applied (SyncOptions::max_sigma_s)
  std::string why;        // what is wrong with it, or empty
  double offset_s = 0.0;  // add to camera b's stamps to be in step with camera a's
  double sigma_s = 0.0;
  int pairs = 0;                       // at the offset found
  double chi2_per_pair = 0.0;          // at the offset found
  double chi2_per_pair_at_zero = 0.0;  // with the stamps as they are
};

// Samples need not be sorted. Throws ConfigError on invalid options.
SyncEstimate EstimateSyncOffset(const camera::Camera& a, const std::vector<SyncSample>& samples_a,
                                const camera::Camera& b, std::vector<SyncSample> samples_b,
                                const SyncOptions& options = {});

}  // namespace deptrack::triangulate

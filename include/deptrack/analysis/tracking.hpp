#pragma once
// How well the 2-D trackers followed the aircraft, against per-frame truth
// (a simulated video's sidecar knows where the aircraft was in every frame
// and how big it looked): continuity (the fraction of frames in which the
// aircraft was big enough in both images and was tracked correctly) and
// false tracks (tracks that followed something else: a bird, the second
// aircraft, noise). Pure functions.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "deptrack/core/time.hpp"
#include "deptrack/io/tracks.hpp"

namespace deptrack::analysis {

// Where the aircraft was in one frame of one camera (camera clock).
struct TruthFrame {
  std::int64_t frame = -1;
  TimeNs t = 0;
  bool visible = false;  // in front of the camera and inside the image
  Eigen::Vector2d px{0, 0};
  double area_px = 0.0;   // silhouette area, pixels
  bool whole = true;      // the whole silhouette is in the image and unhidden
  double range_m = -1.0;  // camera → aircraft, metres; < 0 = unknown (no range bands)
};

// The range bands continuity is reported in, metres: [0.3, 1), [1, 2),
// [2, 3), [3, 5) km.
inline constexpr double kRangeBandEdgesM[] = {300.0, 1000.0, 2000.0, 3000.0, 5000.0};
inline constexpr int kRangeBands = 4;

struct CameraTruth {
  std::string camera;
  std::vector<TruthFrame> frames;  // increasing t
};

struct TrackingOptions {
  double min_area_px = 4.0;  // the aircraft counts as trackable from this size
  // A detection within match_px of the true position (at its stamp) is
  // correct; farther than that it is a false detection.
  double match_px = 5.0;
  // Detections of one camera form one track while consecutive frames are at
  // most max_gap_frames apart; a track whose detections are mostly false is
  // a false track.
  int max_gap_frames = 10;
  std::string Validate() const;  // empty when valid
};

struct CameraTracking {
  std::string camera;
  // Aircraft ≥ min_area_px here and in every other camera, and whole in
  // view in all of them (one cut by the image edge or behind the occluder
  // has no unbiased centroid, and the tracker rightly coasts).
  int trackable_frames = 0;
  int partial_frames = 0;  // ≥ min_area_px everywhere but cut or hidden somewhere
  int tracked_frames = 0;  // of those, with a correct detection
  int detections = 0;
  int correct_detections = 0;
  int false_detections = 0;
  int tracks = 0;
  int false_tracks = 0;
  // Of those, the false ones whose detections the fusion took as the
  // departure's (Observation2d::fused): the harm a false track did.
  int false_fused_tracks = 0;
  // Per range band (kRangeBandEdgesM), of the trackable frames with a range.
  int band_trackable[kRangeBands] = {0, 0, 0, 0};
  int band_tracked[kRangeBands] = {0, 0, 0, 0};
  // Nearest and farthest range at which the aircraft was trackable (whole in
  // view at >= min_area_px in every camera) and at which it was tracked; -1
  // when there is none or no range is known.
  double first_trackable_m = -1, last_trackable_m = -1;
  double first_tracked_m = -1, last_tracked_m = -1;
  double band_continuity(int b) const {
    return band_trackable[b] ? static_cast<double>(band_tracked[b]) / band_trackable[b] : 0.0;
  }
  double continuity() const {
    return trackable_frames ? static_cast<double>(tracked_frames) / trackable_frames : 0.0;
  }
};

struct TrackingEvaluation {
  std::vector<CameraTracking> cameras;
  double continuity = 0.0;  // the worst camera's
  int false_tracks = 0;     // over all cameras
  int false_fused_tracks = 0;
};

// Tracks and truths are matched by camera name; a track without truth is an
// InputError naming it.
TrackingEvaluation EvaluateTracking(const std::vector<io::Track2d>& tracks,
                                    const std::vector<CameraTruth>& truth,
                                    const TrackingOptions& options = {});

std::string FormatTracking(const TrackingEvaluation& e);

}  // namespace deptrack::analysis

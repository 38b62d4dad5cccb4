#pragma once
// Pairing cameras' 2-D tracks by UTC stamp, so that cameras need not be
// frame-synchronised.
//
// The instants are the union of all cameras' detection stamps (by default):
// every detection of every camera appears in exactly one instant, at its own
// stamp, so nothing a camera saw is lost, and a frame seen by one camera only
// becomes a monocular instant instead of vanishing. At an instant each
// camera's pixel is
//   - measured, when that camera has a detection at exactly that stamp;
//   - interpolated linearly between its bracketing detections t0 < t < t1,
//     when both lie within max_gap of the instant (t - t0 ≤ max_gap and
//     t1 - t ≤ max_gap);
//   - absent otherwise.
// Unsynchronised cameras thus give one instant per detection of any camera,
// each with one measured and the others interpolated pixels; consecutive
// 3-D points then share detections and their errors are correlated.
// With PairingReference::kFirstTrack only the first track's stamps define
// instants (one per reference detection); the other cameras' detections are
// used only through interpolation, and those that never contribute to any
// instant are counted in PairedTracks::unused_detections.
//
// Detections with state kNone are ignored (they neither make an instant nor
// serve as interpolation brackets); kCoasting ones are used unless
// use_coasting is false. So are those the fusion did not take as the
// departure's (Observation2d::fused == 0: another object the camera
// followed).
//
// Pure function of its inputs; thread-compatible value types.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "deptrack/core/time.hpp"
#include "deptrack/io/tracks.hpp"

namespace deptrack::triangulate {

enum class SampleKind { kAbsent, kMeasured, kInterpolated };

struct CameraSample {
  SampleKind kind = SampleKind::kAbsent;
  Eigen::Vector2d px{0, 0};  // pixels (meaningless when absent)
  // σ of this pixel relative to one detection's σ: 1 when measured,
  // sqrt((1-a)² + a²) ≤ 1 for an interpolation at fraction a between two
  // independent detections.
  double sigma_scale = 1.0;
  // The tracker's measured one-sigma centroid noise of the detection(s),
  // pixels (the root-mean-square of the two for an interpolation); 0 when
  // not known (the job's pixel_sigma_px is used then).
  double sigma_px = 0.0;
  bool present() const { return kind != SampleKind::kAbsent; }
};

struct Instant {
  TimeNs t = 0;
  std::vector<CameraSample> samples;  // one per track, in input order
  int CountPresent() const;
};

enum class PairingReference { kUnionOfStamps, kFirstTrack };

struct PairingOptions {
  TimeNs max_gap = kNsPerSecond / 10;  // 0.1 s: furthest bracket used to interpolate
  PairingReference reference = PairingReference::kUnionOfStamps;
  bool use_coasting = true;  // use the tracker's coasted (predicted) centroids
  // Empty when valid, else a message naming the field.
  std::string Validate() const;
};

struct PairedTracks {
  TimeBase base = TimeBase::kUnixEpoch;
  std::vector<std::string> cameras;  // track camera names, input order
  std::vector<Instant> instants;     // sorted by t, stamps unique
  int ignored_none = 0;              // detections with state kNone (or coasting when disabled)
  int unused_detections = 0;         // kFirstTrack only: detections no instant used
};

// Throws InputError when the tracks do not share a TimeBase, when fewer than
// one track is given, or when the options are invalid. Tracks need not be
// sorted; a repeated stamp within one track keeps the first detection.
PairedTracks PairByTime(const std::vector<io::Track2d>& tracks, const PairingOptions& opts = {});

}  // namespace deptrack::triangulate

#pragma once
// The timestamp sidecar of a video file: `<video>.stamps.csv`, one row per
// frame, giving the UTC stamp (camera clock) of each frame's exposure. A
// video container's own timestamps are not trusted (constant-frame-rate
// muxers rewrite them); the sidecar is what the camera logged. Simulated
// videos add the truth of each frame.
//
//   frame,utc[,visible,u_true_px,v_true_px,area_true_px[,whole_in_view]]
//   0,2013-07-26T11:29:13.000000000Z,0,,,
//   1,2013-07-26T11:29:13.066666667Z,1,312.4180,436.0021,141.3
//
// Frames are 0-based, increasing (gaps allowed: dropped frames); stamps are
// strictly increasing. Format documented in README.md.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "deptrack/core/time.hpp"
#include "deptrack/io/tracks.hpp"

namespace deptrack::video {

// Truth of a simulated frame: the aircraft silhouette as recorded.
struct StampTruth {
  bool visible = false;
  double u_px = 0.0;  // silhouette centroid, pixels (when visible)
  double v_px = 0.0;
  double area_px = 0.0;  // visible silhouette area, pixels
  // All of the silhouette is in the image and unhidden (not cut by the
  // image edge or the occluder); optional column whole_in_view, default 1.
  bool whole = true;
};

struct FrameStamp {
  std::int64_t frame = 0;
  TimeNs utc = 0;
  std::optional<StampTruth> truth;  // simulated videos only
};

std::string StampsPathFor(const std::string& video_path);  // video_path + ".stamps.csv"

// Reads a sidecar. Throws InputError when the file is missing (saying a
// video needs one), has no usable header, or when frames or stamps do not
// increase (naming the line); rows that cannot be parsed are returned in
// `rejected`, each named file:line. `base_out`, when given, receives the
// time base of the stamps.
//
// Checks: frame an integer in [0, io::kMaxFrameIndex]; stamps in core/time's
// range; truth pixels within io::kMaxAbsPixel, area in [0, io::kMaxAreaPx];
// more than kMaxStampGap between consecutive rows (a clock jump, a 24 h
// wrap) refuses the sidecar naming the line. The count of stamps against
// the video's frames is checked where the video is opened (OpenVideoFile).
io::ReadResult<std::vector<FrameStamp>> ReadFrameStamps(const std::string& path,
                                                        TimeBase* base_out = nullptr);
// The same from text (UTF-8 byte-order mark skipped); `source_name` names
// the input in messages.
io::ReadResult<std::vector<FrameStamp>> ParseFrameStamps(const std::string& text,
                                                         const std::string& source_name,
                                                         TimeBase* base_out = nullptr);

// The largest step between consecutive stamps a sidecar may hold.
inline constexpr TimeNs kMaxStampGap = 60 * kNsPerSecond;

// Writes the sidecar; the truth columns are written when any stamp has truth.
void WriteFrameStamps(const std::string& path, const std::vector<FrameStamp>& stamps,
                      TimeBase base);

}  // namespace deptrack::video

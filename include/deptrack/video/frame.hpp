#pragma once
// One camera frame as it travels through the pipeline: the single image
// plane the tracker works on (green, or the configured plane, 8-bit) and its
// two stamps. Value type; cv::Mat shares its pixels, so a Frame is cheap to
// move between threads (the producer must not write to the pixels after
// handing the frame on).

#include <cstdint>
#include <opencv2/core/mat.hpp>

#include "deptrack/core/time.hpp"

namespace deptrack::video {

struct Frame {
  std::int64_t index = -1;   // frame number in its source, from 0
  TimeNs utc = 0;            // UTC stamp of the exposure (camera clock)
  std::int64_t mono_ns = 0;  // steady-clock time the frame was received, ns
  cv::Mat plane;             // CV_8UC1, the image plane the tracker uses
  // The whole picture as 8-bit BGR, only from a source asked to keep it
  // (a side camera's, whose frames are saved for identifying the aircraft);
  // else empty.
  cv::Mat color;
};

// Which plane of a colour (BGR) image the tracker uses. kGray is the
// luminance; the dissertation used the green plane.
enum class Plane { kBlue, kGreen, kRed, kGray };

}  // namespace deptrack::video

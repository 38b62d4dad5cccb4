#pragma once
// What a live source reads pictures through (internal to src/video/): one
// connection to one camera, opened by LiveSource and dropped by it when the
// connection is lost. LiveSource owns the fault handling (deadlines, stalls,
// frozen pictures, sizes, reconnecting); a link only delivers pictures and
// says why it cannot. Two links: libavformat for network cameras (rtsp://,
// http://, ...) and V4L2 for USB/CSI cameras (v4l2:///dev/videoN).

#include <cstdint>
#include <functional>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>

#include "deptrack/core/time.hpp"
#include "deptrack/video/live_source.hpp"

namespace deptrack::video::detail {

class PictureLink {
 public:
  virtual ~PictureLink() = default;
  // The next picture; false at the regular end of the stream. Throws
  // InputError naming the camera when the stream breaks, and when the
  // link's interrupt callback ends the wait (LiveSource's callback is true
  // after Interrupt() and once the current deadline has passed).
  // `frame` is the caller's count, for messages.
  virtual bool Read(std::int64_t frame) = 0;
  // The current picture's size.
  virtual int width() const = 0;
  virtual int height() const = 0;
  // The current picture's capture time on the camera's own clock, when the
  // stream gives one; nullopt otherwise.
  virtual std::optional<TimeNs> StreamUtc() const = 0;
  // The current picture's plane (LiveSourceOptions::plane) as CV_8UC1 and,
  // with `color`, the whole picture as 8-bit BGR; each in a buffer of its
  // own (the tracker keeps earlier frames). `frame` as for Read.
  virtual void TakePlane(cv::Mat& plane, std::int64_t frame, cv::Mat* color) = 0;
  // Broken pictures this connection dropped without ending (those a
  // decoder refuses end it instead).
  virtual std::int64_t skipped() const { return 0; }
};

// The link `options.url` asks for: V4L2 for v4l2:///dev/... and bare
// /dev/... paths, else libavformat. `interrupt` as for PictureLink::Read; it
// also ends the open. Throws InputError naming the camera (its URL without
// credentials) when it cannot be opened.
std::unique_ptr<PictureLink> OpenPictureLink(const LiveSourceOptions& options,
                                             std::function<bool()> interrupt);

// The device path of a V4L2 URL ("v4l2:///dev/video0" or "/dev/video0"),
// nullopt for any other URL. A v4l2: URL without an absolute path gives
// an empty path (which Validate() refuses).
std::optional<std::string> V4l2DevicePath(const std::string& url);

}  // namespace deptrack::video::detail

#pragma once
// Where frames come from. A FrameSource yields one camera's frames in order,
// each with its image plane and UTC stamp; the pipeline runs one source per
// camera on its own thread. Files now; live cameras (RTSP/MJPEG/V4L2) are
// further implementations of the same interface.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "deptrack/camera/camera.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/video/frame.hpp"

namespace deptrack::video {

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // The next frame, or nullopt at the regular end of the stream. Throws
  // InputError when the stream is broken (undecodable or truncated data, a
  // frame of another size, a frame without a stamp): frames already returned
  // stay valid.
  virtual std::optional<Frame> Next() = 0;
  virtual camera::ImageSize size() const = 0;
  // Frames the source expects to deliver, -1 when unknown (live).
  virtual std::int64_t expected_frames() const = 0;
  virtual TimeBase time_base() const = 0;
  virtual std::string description() const = 0;  // e.g. the file name
  // Called from another thread to make a Next() that is waiting for data
  // return soon (nullopt); Next() after it returns nullopt. A file source
  // never waits long and need not override it.
  virtual void Interrupt() {}
};

// "green" (the dissertation's choice), "red", "blue" or "gray".
Plane ParsePlane(std::string_view text, std::string_view what);
std::string_view ToString(Plane p);

// The chosen plane of a decoded image as CV_8UC1 (a grey image is
// returned as is, whatever the plane).
cv::Mat ExtractPlane(const cv::Mat& image, Plane plane);

struct VideoFileOptions {
  Plane plane = Plane::kGreen;
  std::string stamps_path;  // empty: the video's sidecar, <video>.stamps.csv
  // libavcodec decoding threads per file; 0 chooses (DecoderThreads).
  int decoder_threads = 0;
  // Also deliver each frame's whole picture as BGR (Frame::color).
  bool keep_color = false;
};

// The decoder threads a file source uses for `requested` (0: one on a
// machine with fewer than 8 cores, where replay's other decoders and
// trackers already fill the cores; else 2). At most 16.
int DecoderThreads(int requested);

// A recorded video file (anything FFmpeg decodes: MJPEG AVI, H.264 MP4, ...)
// with its per-frame UTC stamps from the sidecar, decoded by libavcodec
// straight to the tracker's plane: kGray is the decoded luma plane itself
// (brought to full range 0..255 when the video is limited-range), the colour
// planes are computed from the Y, Cb, Cr planes (BT.601, or BT.709 when the
// stream says so; each chroma sample used for the pixels it covers, as
// libswscale's unscaled converters do). Formats that are not 8-bit planar
// YUV go through libswscale (planar GBR). Each frame's plane is a CV_8UC1
// Mat of its own (the tracker keeps earlier frames).
//
// Throws InputError naming the file when the video is missing, cannot be
// decoded or has no frames, when the sidecar is missing or malformed, or
// when its number of stamps differs from the number of frames the container
// reports (more or fewer; the message names both files and both counts).
// Next() throws InputError naming the file and the frame when the data
// breaks while playing (a packet the decoder refuses, a read error, fewer
// frames than expected: "truncated or corrupt"), or a frame has another
// size than the first.
std::unique_ptr<FrameSource> OpenVideoFile(const std::string& path,
                                           const VideoFileOptions& options = {});

}  // namespace deptrack::video

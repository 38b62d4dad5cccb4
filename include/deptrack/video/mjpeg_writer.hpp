#pragma once
// Motion-JPEG video files (AVI) written frame by frame: each frame is
// encoded by libjpeg (cv::imencode, at a chosen quality) and muxed by
// FFmpeg's libavformat without re-encoding.
//
// Why not cv::VideoWriter: OpenCV 4.6's built-in MJPEG encoder (the only
// OpenCV writer that honours a JPEG quality) mis-writes the last bytes of
// some frames' entropy-coded data (fixed upstream in OpenCV 4.8.1), which
// FFmpeg reports as "[mjpeg] error count" / "error y=29 x=39" (the last
// 16x16 block) on replay; its FFmpeg writer ignores the quality.

#include <memory>
#include <opencv2/core.hpp>
#include <string>

namespace deptrack::video {

class MjpegAviWriter {
 public:
  // Opens `path` (an .avi file) for frames of `size` at `fps`; JPEG quality
  // 1..100. Throws InputError naming the path when it cannot be opened.
  MjpegAviWriter(const std::string& path, cv::Size size, double fps, int quality);
  ~MjpegAviWriter();
  MjpegAviWriter(const MjpegAviWriter&) = delete;
  MjpegAviWriter& operator=(const MjpegAviWriter&) = delete;

  // Appends a BGR (CV_8UC3) or gray (CV_8UC1) frame of the opened size.
  void Write(const cv::Mat& frame);
  // Writes the index and closes the file (also done by the destructor,
  // which cannot report a failure).
  void Close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace deptrack::video

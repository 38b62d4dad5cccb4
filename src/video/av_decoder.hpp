#pragma once
// libavformat + libavcodec decoding straight to the tracker's plane, shared
// by the file source and the live sources (internal to src/video/). One
// input (a file path or a URL); an optional interrupt callback ends any
// blocking call (open, read) as soon as it returns true, which is how a
// live source gives every read a deadline.

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "deptrack/core/time.hpp"
#include "deptrack/video/frame.hpp"

struct AVFormatContext;
struct AVCodecContext;
struct AVPacket;
struct AVFrame;
struct SwsContext;

namespace deptrack::video::detail {

class YuvPlaneConverter;

struct AvDecoderOptions {
  Plane plane = Plane::kGreen;
  int threads = 1;
  // libavformat options for the input (e.g. rtsp_transport=tcp).
  std::map<std::string, std::string> format_options;
  // Polled by libavformat during blocking calls: true aborts them.
  std::function<bool()> interrupt;
};

class AvDecoder {
 public:
  // Opens `url` and its best video stream's decoder. `name` is what
  // messages call it (a path, or a URL without its credentials). Throws
  // InputError "<name>: cannot be decoded: ... (<FFmpeg's reason>)".
  AvDecoder(const std::string& url, std::string name, const AvDecoderOptions& options);
  ~AvDecoder();
  AvDecoder(const AvDecoder&) = delete;
  AvDecoder& operator=(const AvDecoder&) = delete;

  // The next decoded picture; false at the regular end of the input. Data
  // the decoder refuses, and a read error, throw InputError naming `frame`
  // (the caller's count, for messages); so does an interrupted read.
  bool Decode(std::int64_t frame);
  // The current picture's plane in a buffer of its own (pooled), then the
  // picture is released. `frame` as for Decode. With `color`, the whole
  // picture as 8-bit BGR too (a buffer of its own, not pooled: it may be
  // kept for long), converted by libswscale.
  void TakePlane(cv::Mat& out, std::int64_t frame, cv::Mat* color = nullptr);
  int width() const;
  int height() const;
  // The current picture's capture time on the stream's own clock, when the
  // stream gives one (RTSP with RTCP sender reports: start_time_realtime
  // is the wall time of pts 0); nullopt otherwise.
  std::optional<TimeNs> StreamUtc() const;
  // The container's frame count (the stream's count, else duration × frame
  // rate), -1 when it has neither.
  std::int64_t ContainerFrameCount() const;

 private:
  [[noreturn]] void Fail(const std::string& what, int code) const;
  void Open(const std::string& url, const AvDecoderOptions& options);
  void Release();
  void TakeColor(cv::Mat& out, std::int64_t frame);
  cv::Mat PooledPlane(int rows, int cols);
  static int OnInterrupt(void* self);

  std::string name_;
  Plane plane_;
  std::function<bool()> interrupt_;
  std::vector<cv::Mat> pool_;
  AVFormatContext* format_ = nullptr;
  AVCodecContext* decoder_ = nullptr;
  AVPacket* packet_ = nullptr;
  AVFrame* frame_ = nullptr;
  AVFrame* converted_ = nullptr;
  SwsContext* sws_ = nullptr;
  SwsContext* color_sws_ = nullptr;  // to BGR24, for TakePlane's colour copy
  std::unique_ptr<YuvPlaneConverter> yuv_;
  int stream_ = -1;
  bool flushing_ = false;
};

std::string AvError(int code);

// Every URL's password in `text` replaced by "***" (user:pass@host →
// user:***@host).
std::string RedactCredentials(std::string_view text);

}  // namespace deptrack::video::detail

#pragma once
// A live camera as a FrameSource: an RTSP stream (H.264 or MJPEG), an HTTP
// MJPEG stream as Axis cameras serve it, or anything else libavformat opens
// from a URL, decoded straight to the tracker's plane (as the file source
// does); or a USB/CSI camera through V4L2 (libv4l2), v4l2:///dev/video0 or
// just /dev/video0, captured at the calibration's size in MJPEG or YUYV
// (v4l2_format). It survives the faults of a camera on a mast beside a
// runway:
//
//  - Nothing blocks for ever: every open and every read has a deadline,
//    enforced by libavformat's interrupt callback (for V4L2: the wait for a
//    buffer is polled in slices of 100 ms); Interrupt() ends a wait at
//    once (V4L2: within a slice). An unplugged V4L2 camera ends the
//    connection like a closed stream.
//  - A lost camera is found whether its stream closes, stalls (no frame for
//    stall_after_s) or freezes (byte-identical pictures, or stamps that do
//    not advance, for frozen_after_s); frames of another size than the
//    calibration's are refused and end the connection.
//  - Then it reconnects with backoff (backoff_initial_s, doubling up to
//    backoff_max_s; reset by a connection that delivers), for as long as
//    it runs: Next() returns nullopt only after Interrupt(). The other
//    cameras never wait for it (each source has its own thread).
//  - Each loss and recovery is logged and counted (health(), readable from
//    any thread).
//
// Frames carry a UTC stamp on the stream's own clock where it gives one
// (RTSP with RTCP sender reports: the capture time of each picture; V4L2
// drivers that stamp buffers on the monotonic clock: the capture time,
// brought to UTC by the current offset between the realtime and monotonic
// clocks), else the system clock when the picture was decoded, smoothed
// against the picture count by an ArrivalClock (arrival_clock.hpp: no
// bunches from a late reader, no network jitter) less the camera's
// configured latency_ms; a monotonic stamp; and a sequence number
// (Frame::index) that counts on across reconnects.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

#include "deptrack/camera/camera.hpp"
#include "deptrack/video/arrival_clock.hpp"
#include "deptrack/video/source.hpp"

namespace deptrack::video {

struct LiveSourceOptions;

namespace detail {
class PictureLink;
// Opens one connection (internal; see src/video/picture_link.hpp).
using PictureLinkFactory = std::function<std::unique_ptr<PictureLink>(
    const LiveSourceOptions& options, std::function<bool()> interrupt)>;
}  // namespace detail

struct LiveSourceOptions {
  std::string name;        // the camera, for messages
  std::string url;         // rtsp://, http://, ... (credentials are never logged), v4l2:///dev/...
  camera::ImageSize size;  // the calibration's image size
  Plane plane = Plane::kGreen;
  double open_timeout_s = 5.0;  // to connect and read the stream's parameters
  double stall_after_s = 3.0;   // no picture for this long: stalled
  double frozen_after_s = 3.0;  // identical pictures (or stuck stamps) for this long: frozen
  double backoff_initial_s = 0.5;
  double backoff_max_s = 4.0;
  std::string rtsp_transport = "tcp";  // "tcp" or "udp"
  bool keep_color = false;             // also deliver the BGR picture (Frame::color)
  // V4L2 only: "auto" (MJPEG where the camera offers it at the size, else
  // YUYV), "mjpeg" or "yuyv".
  std::string v4l2_format = "auto";
  // From a picture's exposure to its arrival here, ms: taken off the
  // arrival clock's stamps (a stream clock stamps the capture itself).
  double latency_ms = 0.0;
  std::string Validate() const;  // empty when valid, else names the field
};

enum class LinkState { kConnecting, kStreaming, kWaiting, kStopped };
std::string_view ToString(LinkState s);  // "connecting", "streaming", "waiting", "stopped"

struct LiveSourceHealth {
  LinkState state = LinkState::kConnecting;
  std::int64_t frames = 0;        // delivered
  std::int64_t connects = 0;      // connections that delivered a picture
  std::int64_t failed_opens = 0;  // attempts that did not
  std::int64_t losses = 0;        // connections lost after delivering (of which:)
  std::int64_t closed = 0;        //   the stream ended or broke
  std::int64_t stalls = 0;        //   no picture within stall_after_s
  std::int64_t frozen = 0;        //   identical pictures or stuck stamps
  std::int64_t refused = 0;       //   a picture of another size
  std::int64_t repeated =
      0;                     // pictures not delivered: identical to the last, or stamp not after it
  std::int64_t skipped = 0;  // broken pictures dropped (V4L2: error-flagged, undecodable JPEG)
  std::int64_t last_frame_mono_ns = 0;  // steady clock of the last delivery, 0 = none yet
  bool stream_clock = false;            // the last connection's stamps are the stream's own
  std::int64_t camera_skips = 0;        // arrival clock: pictures the camera did not send
  std::string last_error;               // why the last connection ended or failed
};

class LiveSource final : public FrameSource {
 public:
  // Throws ConfigError naming the field when the options are invalid. Does
  // not connect: the first Next() does, so a camera that is down does not
  // hold up the start of the others.
  explicit LiveSource(LiveSourceOptions options);
  // For tests only: every connection is opened by `open_link` (e.g. a V4L2
  // link on a fake device) instead of by the URL's scheme.
  LiveSource(LiveSourceOptions options, detail::PictureLinkFactory open_link);
  ~LiveSource() override;

  std::optional<Frame> Next() override;
  void Interrupt() override;
  camera::ImageSize size() const override { return options_.size; }
  std::int64_t expected_frames() const override { return -1; }
  TimeBase time_base() const override { return TimeBase::kUnixEpoch; }
  std::string description() const override;  // the URL, redacted
  LiveSourceHealth health() const;

 private:
  enum class Loss { kClosed, kStalled, kFrozen, kRefused };
  bool Connect();  // false: failed (recorded) or interrupted
  void Lose(Loss why, const std::string& message);
  bool WaitBackoff();  // false: interrupted
  bool Interrupted() const { return interrupted_.load(); }
  template <typename F>
  void Update(F&& f) {
    const std::lock_guard lock(health_mutex_);
    f(health_);
  }

  LiveSourceOptions options_;
  std::string redacted_;
  detail::PictureLinkFactory open_link_;
  std::unique_ptr<detail::PictureLink> link_;
  std::atomic<bool> interrupted_{false};
  std::atomic<std::int64_t> deadline_ns_{0};  // steady clock; the interrupt callback's
  std::mutex wait_mutex_;
  std::condition_variable wait_cv_;
  mutable std::mutex health_mutex_;
  LiveSourceHealth health_;
  int failures_in_a_row_ = 0;
  std::int64_t skipped_earlier_ = 0;  // by the connections before this one
  std::int64_t seq_ = 0;
  bool use_stream_clock_ = false;
  bool delivered_this_connection_ = false;
  TimeNs last_utc_ = 0;
  ArrivalClock arrival_clock_;
  cv::Mat last_plane_;
  std::chrono::steady_clock::time_point last_new_picture_;  // different from the one before
  std::chrono::steady_clock::time_point connected_at_;
};

// The URL with its password replaced by "***" (user:pass@host →
// user:***@host); what messages and the status show.
std::string RedactUrl(const std::string& url);

}  // namespace deptrack::video

#include "deptrack/video/live_source.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstring>

#include "core/numeric.hpp"
#include "deptrack/core/error.hpp"
#include "video/av_decoder.hpp"
#include "video/picture_link.hpp"
#include "video/v4l2_link.hpp"

namespace deptrack::video {
namespace {

using SteadyClock = std::chrono::steady_clock;

std::int64_t SteadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(SteadyClock::now().time_since_epoch())
      .count();
}

// Byte-identical pictures: what a frozen encoder or a camera that repeats
// its last picture sends. A live sensor's noise makes real pictures differ.
bool SamePicture(const cv::Mat& a, const cv::Mat& b) {
  if (a.empty() || b.empty() || a.size() != b.size() || a.type() != b.type()) return false;
  const std::size_t row = a.cols * a.elemSize();
  for (int y = 0; y < a.rows; ++y)
    if (std::memcmp(a.ptr(y), b.ptr(y), row) != 0) return false;
  return true;
}

}  // namespace

std::string_view ToString(LinkState s) {
  switch (s) {
    case LinkState::kConnecting:
      return "connecting";
    case LinkState::kStreaming:
      return "streaming";
    case LinkState::kWaiting:
      return "waiting";
    case LinkState::kStopped:
      return "stopped";
  }
  return "?";
}

std::string RedactUrl(const std::string& url) { return detail::RedactCredentials(url); }

std::string LiveSourceOptions::Validate() const {
  if (url.empty()) return "url is empty";
  if (size.width <= 0 || size.height <= 0) return "size: the calibration's image size is unknown";
  if (!PositiveFinite(open_timeout_s)) return "open_timeout_s must be > 0";
  if (!PositiveFinite(stall_after_s)) return "stall_after_s must be > 0";
  if (!PositiveFinite(frozen_after_s)) return "frozen_after_s must be > 0";
  if (!PositiveFinite(backoff_initial_s)) return "backoff_initial_s must be > 0";
  if (!PositiveFinite(backoff_max_s) || backoff_max_s < backoff_initial_s)
    return "backoff_max_s must be >= backoff_initial_s";
  if (rtsp_transport != "tcp" && rtsp_transport != "udp")
    return "rtsp_transport must be \"tcp\" or \"udp\"";
  if (const auto path = detail::V4l2DevicePath(url); path && path->empty())
    return "url: a V4L2 camera is v4l2:///dev/videoN (three slashes: an absolute path)";
  if (!detail::ParseV4l2Format(v4l2_format))
    return "v4l2_format must be \"auto\", \"mjpeg\" or \"yuyv\"";
  if (!(latency_ms >= 0 && latency_ms <= 5000)) return "latency_ms must be in [0, 5000] ms";
  return {};
}

LiveSource::LiveSource(LiveSourceOptions options)
    : LiveSource(std::move(options), detail::OpenPictureLink) {}

LiveSource::LiveSource(LiveSourceOptions options, detail::PictureLinkFactory open_link)
    : options_(std::move(options)),
      redacted_(RedactUrl(options_.url)),
      open_link_(std::move(open_link)) {
  if (const auto why = options_.Validate(); !why.empty())
    throw ConfigError(fmt::format("camera '{}': {}", options_.name, why));
}

LiveSource::~LiveSource() = default;

std::string LiveSource::description() const { return redacted_; }

LiveSourceHealth LiveSource::health() const {
  const std::lock_guard lock(health_mutex_);
  return health_;
}

void LiveSource::Interrupt() {
  {
    const std::lock_guard lock(wait_mutex_);
    interrupted_.store(true);
  }
  wait_cv_.notify_all();
}

bool LiveSource::Connect() {
  Update([](LiveSourceHealth& h) { h.state = LinkState::kConnecting; });
  deadline_ns_.store(SteadyNs() + static_cast<std::int64_t>(options_.open_timeout_s * 1e9));
  try {
    link_ =
        open_link_(options_, [this] { return Interrupted() || SteadyNs() > deadline_ns_.load(); });
  } catch (const InputError& e) {
    if (Interrupted()) return false;
    ++failures_in_a_row_;
    const std::string why = e.what();
    Update([&](LiveSourceHealth& h) {
      ++h.failed_opens;
      h.last_error = why;
      h.state = LinkState::kWaiting;
    });
    // Every attempt while it is down would flood the log over an outage:
    // the first, then every 10th.
    if (failures_in_a_row_ == 1 || failures_in_a_row_ % 10 == 0)
      spdlog::warn("camera '{}': cannot connect (attempt {}): {}", options_.name,
                   failures_in_a_row_, why);
    return false;
  }
  connected_at_ = SteadyClock::now();
  last_new_picture_ = connected_at_;
  delivered_this_connection_ = false;
  return true;
}

void LiveSource::Lose(Loss why, const std::string& message) {
  skipped_earlier_ += link_->skipped();
  const std::int64_t skipped = skipped_earlier_;
  link_.reset();
  if (!delivered_this_connection_) ++failures_in_a_row_;
  const bool delivered = delivered_this_connection_;
  delivered_this_connection_ = false;
  Update([&](LiveSourceHealth& h) {
    h.losses += delivered ? 1 : 0;
    switch (why) {
      case Loss::kClosed:
        ++h.closed;
        break;
      case Loss::kStalled:
        ++h.stalls;
        break;
      case Loss::kFrozen:
        ++h.frozen;
        break;
      case Loss::kRefused:
        ++h.refused;
        break;
    }
    h.last_error = message;
    h.skipped = skipped;
    h.state = LinkState::kWaiting;
  });
  spdlog::warn("camera '{}': lost: {}; reconnecting", options_.name, message);
}

bool LiveSource::WaitBackoff() {
  const double delay =
      std::min(options_.backoff_max_s,
               options_.backoff_initial_s * std::pow(2.0, std::min(failures_in_a_row_, 20)));
  std::unique_lock lock(wait_mutex_);
  wait_cv_.wait_for(lock, std::chrono::duration<double>(delay), [this] { return Interrupted(); });
  return !Interrupted();
}

std::optional<Frame> LiveSource::Next() {
  bool wait_first = false;  // after a loss or a failed attempt
  for (;;) {
    if (Interrupted()) {
      link_.reset();
      Update([](LiveSourceHealth& h) { h.state = LinkState::kStopped; });
      return std::nullopt;
    }
    if (!link_) {
      if (wait_first && !WaitBackoff()) continue;
      wait_first = true;
      if (!Connect()) continue;
      wait_first = false;
    }
    deadline_ns_.store(SteadyNs() + static_cast<std::int64_t>(options_.stall_after_s * 1e9));
    bool got = false;
    try {
      got = link_->Read(seq_);
    } catch (const InputError& e) {
      if (Interrupted()) continue;
      wait_first = true;
      if (SteadyNs() > deadline_ns_.load())
        Lose(Loss::kStalled,
             fmt::format("stalled: no picture for {:.1f} s", options_.stall_after_s));
      else
        Lose(Loss::kClosed, e.what());
      continue;
    }
    if (!got) {
      wait_first = true;
      Lose(Loss::kClosed, "the stream ended");
      continue;
    }
    if (link_->width() != options_.size.width || link_->height() != options_.size.height) {
      wait_first = true;
      Lose(Loss::kRefused,
           fmt::format("pictures are {}x{}, but the camera is calibrated for {}x{}", link_->width(),
                       link_->height(), options_.size.width, options_.size.height));
      continue;
    }
    std::optional<TimeNs> stream_utc;
    if (!delivered_this_connection_) {
      stream_utc = link_->StreamUtc();
      use_stream_clock_ = stream_utc.has_value();
      arrival_clock_.Reset();  // a new connection is on a grid of its own
    } else if (use_stream_clock_) {
      stream_utc = link_->StreamUtc();
    }
    Frame f;
    f.utc = stream_utc ? *stream_utc
                       : arrival_clock_.Stamp(NowUtc()) -
                             static_cast<TimeNs>(std::llround(options_.latency_ms * 1e6));
    f.mono_ns = SteadyNs();
    link_->TakePlane(f.plane, seq_, options_.keep_color ? &f.color : nullptr);
    const auto now = SteadyClock::now();
    const bool same = SamePicture(f.plane, last_plane_);
    const bool stuck = seq_ > 0 && f.utc <= last_utc_;
    if (same || stuck) {
      Update([](LiveSourceHealth& h) { ++h.repeated; });
      if (now - last_new_picture_ > std::chrono::duration<double>(options_.frozen_after_s)) {
        wait_first = true;
        Lose(Loss::kFrozen, fmt::format("frozen: {} for {:.1f} s",
                                        same ? "identical pictures" : "stamps not advancing",
                                        options_.frozen_after_s));
      }
      continue;
    }
    last_new_picture_ = now;
    last_plane_ = f.plane;
    last_utc_ = f.utc;
    f.index = seq_++;
    if (!delivered_this_connection_) {
      delivered_this_connection_ = true;
      const int failures = failures_in_a_row_;
      failures_in_a_row_ = 0;
      spdlog::info(
          "camera '{}': streaming from {} ({}x{}, {} clock){}", options_.name, redacted_,
          options_.size.width, options_.size.height,
          use_stream_clock_ ? "the stream's" : "the system",
          failures > 0 ? fmt::format(" after {} failed attempt(s)", failures) : std::string());
    }
    const bool clock = use_stream_clock_;
    const std::int64_t skipped = skipped_earlier_ + link_->skipped();
    Update([&](LiveSourceHealth& h) {
      h.skipped = skipped;
      if (h.state != LinkState::kStreaming) ++h.connects;
      h.state = LinkState::kStreaming;
      ++h.frames;
      h.last_frame_mono_ns = f.mono_ns;
      h.stream_clock = clock;
      h.camera_skips = arrival_clock_.skipped();
    });
    return f;
  }
}

}  // namespace deptrack::video

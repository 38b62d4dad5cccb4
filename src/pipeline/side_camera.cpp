#include "deptrack/pipeline/side_camera.hpp"

#include <fmt/format.h>
#include <pthread.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <opencv2/imgcodecs.hpp>

#include "deptrack/core/error.hpp"

namespace deptrack::pipeline {

std::string SideCameraOptions::Validate() const {
  if (name.empty()) return "name is empty";
  if (frames < 1 || frames > 1000) return "frames must be in [1, 1000]";
  if (frames_before < 0 || frames_before > frames) return "frames_before must be in [0, frames]";
  if (every < 1 || every > 100) return "every must be in [1, 100]";
  if (slack_frames < 0 || slack_frames > 1000) return "slack_frames must be in [0, 1000]";
  if (jpeg_quality < 1 || jpeg_quality > 100) return "jpeg_quality must be in [1, 100]";
  if (!std::isfinite(clock_offset_s)) return "clock_offset_s must be finite";
  return {};
}

SideFrameBuffer::SideFrameBuffer(const SideCameraOptions& options) : options_(options) {
  if (const auto why = options_.Validate(); !why.empty())
    throw ConfigError(fmt::format("side camera '{}': {}", options_.name, why));
}

namespace {
std::vector<unsigned char> Jpeg(const cv::Mat& picture, int quality) {
  std::vector<unsigned char> out;
  if (!cv::imencode(".jpg", picture, out, {cv::IMWRITE_JPEG_QUALITY, quality}))
    throw InputError("side camera: a frame could not be encoded as JPEG");
  return out;
}
}  // namespace

void SideFrameBuffer::Keep(const Raw& r) {
  // Encoded under the lock: a burst is tens of frames once per departure,
  // and the lock is only ever contended by the trigger and the take.
  burst_->frames.push_back({r.index, r.t, Jpeg(r.picture, options_.jpeg_quality)});
  since_kept_ = 0;
}

// After the start, the cadence of the frames before it goes on: every
// `every`-th frame after the last one kept (the first one when none was).
void SideFrameBuffer::KeepIfDue(const Raw& r) {
  ++since_kept_;
  if (burst_->frames.empty() || since_kept_ >= options_.every) Keep(r);
}

void SideFrameBuffer::Add(std::int64_t index, TimeNs stamp, const cv::Mat& picture) {
  const std::lock_guard lock(m_);
  const Raw r{index, stamp + FromSeconds(options_.clock_offset_s), picture};
  recent_.push_back(r);
  const std::size_t keep =
      static_cast<std::size_t>(options_.frames_before) * options_.every + options_.slack_frames + 1;
  while (recent_.size() > keep) recent_.pop_front();
  if (!burst_ || static_cast<int>(burst_->frames.size()) >= options_.frames) return;
  if (r.t <= burst_->trigger_t) return;  // before the start: what Trigger took is all
  KeepIfDue(r);
}

void SideFrameBuffer::Trigger(TimeNs t) {
  const std::lock_guard lock(m_);
  burst_ = SideBurst{options_.name, t, options_.frames, {}};
  since_kept_ = 0;
  // frames_before of the frames up to t, every `every`-th counted back from
  // the last one at or before t...
  std::vector<const Raw*> before;
  int step = 0;
  for (auto it = recent_.rbegin(); it != recent_.rend(); ++it) {
    if (it->t > t) continue;
    if (static_cast<int>(before.size()) >= options_.frames_before) break;
    if (step++ % options_.every == 0) before.push_back(&*it);
  }
  for (auto it = before.rbegin(); it != before.rend(); ++it) Keep(**it);
  // ... then those after t already here (the trigger comes late).
  for (const Raw& r : recent_) {
    if (r.t <= t) continue;
    if (static_cast<int>(burst_->frames.size()) >= options_.frames) break;
    KeepIfDue(r);
  }
}

std::optional<SideBurst> SideFrameBuffer::Take() {
  const std::lock_guard lock(m_);
  auto b = std::move(burst_);
  burst_.reset();
  return b;
}

bool SideFrameBuffer::complete() const {
  const std::lock_guard lock(m_);
  return burst_ && static_cast<int>(burst_->frames.size()) >= options_.frames;
}

std::size_t SideFrameBuffer::buffered() const {
  const std::lock_guard lock(m_);
  return recent_.size();
}

SideCamera::SideCamera(std::unique_ptr<video::FrameSource> source, const SideCameraOptions& options)
    : options_(options), source_(std::move(source)), buffer_(options) {
  if (!source_) throw ConfigError(fmt::format("side camera '{}': no source", options_.name));
}

SideCamera::~SideCamera() { Stop(); }

void SideCamera::Start() {
  thread_ = std::thread([this] {
    const std::string name = ("side:" + options_.name).substr(0, 15);
    pthread_setname_np(pthread_self(), name.c_str());
    Loop();
  });
}

void SideCamera::Stop() {
  if (!thread_.joinable()) return;
  source_->Interrupt();
  thread_.join();
}

void SideCamera::Loop() {
  try {
    while (auto f = source_->Next()) {
      buffer_.Add(f->index, f->utc, f->color.empty() ? f->plane : f->color);
      { const std::lock_guard lock(m_); }  // a waiter is either waiting or sees the frame
      added_.notify_all();
    }
  } catch (const std::exception& e) {
    spdlog::error("side camera '{}': {}", options_.name, e.what());
    const std::lock_guard lock(m_);
    error_ = e.what();
  }
  {
    const std::lock_guard lock(m_);
    ended_ = true;
  }
  added_.notify_all();
}

bool SideCamera::WaitComplete(std::chrono::milliseconds timeout) {
  std::unique_lock lock(m_);
  return added_.wait_for(lock, timeout, [this] { return ended_ || buffer_.complete(); }) &&
         buffer_.complete();
}

bool SideCamera::ended() const {
  const std::lock_guard lock(m_);
  return ended_;
}

std::string SideCamera::error() const {
  const std::lock_guard lock(m_);
  return error_;
}

}  // namespace deptrack::pipeline

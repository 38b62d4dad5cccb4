#pragma once
// The side camera: a third camera that looks across the runway, not for
// tracking but so that whoever reads a departure can see which aircraft it
// was (livery, type, registration). As the dissertation's box did (it
// "records 30 frames with the side camera" when an aircraft is detected),
// it saves a short burst of full-colour frames around the start of each
// departure into the departure's folder.
//
// SideFrameBuffer is the logic, without a thread: it keeps the last frames
// (raw pictures: encoding every frame would cost a core's tenth for nothing),
// and a trigger at time t takes `frames_before` of them up to t and the
// frames after it as they arrive, `every`-th frame each, until `frames` are
// held, each encoded as JPEG once it is taken. SideCamera runs it on a
// source's thread; the departure recorder triggers it when the fusion opens
// a departure (Sink::OnDepartureStart) and takes the burst when it writes
// the departure. The trigger comes late by the pipeline's latency (a frame's
// tracking and the merge of the cameras, ~0.1–0.3 s); the buffer keeps
// `slack_frames` more than the frames before t need, so those are still
// there.

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <opencv2/core/mat.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "deptrack/core/time.hpp"
#include "deptrack/video/source.hpp"

namespace deptrack::pipeline {

struct SideCameraOptions {
  std::string name = "side";
  int frames = 30;               // frames saved per departure
  int frames_before = 10;        // of them from before the departure's start
  int every = 1;                 // every n-th frame (2 at 30 fps: a burst of 2 s)
  int slack_frames = 30;         // kept beyond what frames_before needs (the trigger's delay)
  int jpeg_quality = 90;         // 1..100
  double clock_offset_s = 0.0;   // stamp + offset = the pipeline's (GPS) time
  std::string Validate() const;  // empty when valid, else names the field
};

struct SideFrame {
  std::int64_t index = 0;  // the source's frame number
  TimeNs t = 0;            // stamp + clock_offset_s
  std::vector<unsigned char> jpeg;
};

struct SideBurst {
  std::string camera;
  TimeNs trigger_t = 0;
  int wanted = 0;                 // options.frames
  std::vector<SideFrame> frames;  // time order
};

class SideFrameBuffer {
 public:
  // Throws ConfigError naming the field when the options are invalid.
  explicit SideFrameBuffer(const SideCameraOptions& options);
  // A frame (time order; `picture` BGR or grey, not written to afterwards).
  void Add(std::int64_t index, TimeNs stamp, const cv::Mat& picture);
  // Starts the burst of a departure that started at t (pipeline time); a
  // burst not taken yet is replaced (its departure was dropped).
  void Trigger(TimeNs t);
  // The burst so far (complete or not) and clears it; nullopt when none was
  // triggered.
  std::optional<SideBurst> Take();
  bool complete() const;  // the burst has all its frames
  std::size_t buffered() const;

 private:
  struct Raw {
    std::int64_t index;
    TimeNs t;
    cv::Mat picture;
  };
  void Keep(const Raw& r);  // encodes into the burst
  void KeepIfDue(const Raw& r);
  SideCameraOptions options_;
  mutable std::mutex m_;
  std::deque<Raw> recent_;
  std::optional<SideBurst> burst_;
  std::int64_t since_kept_ = 0;  // frames after the last kept one
};

// A side camera's source on its own thread, into a SideFrameBuffer.
class SideCamera {
 public:
  // The source should keep colour (keep_color); a grey one gives grey JPEGs.
  SideCamera(std::unique_ptr<video::FrameSource> source, const SideCameraOptions& options);
  ~SideCamera();  // stops and joins
  SideCamera(const SideCamera&) = delete;
  SideCamera& operator=(const SideCamera&) = delete;
  void Start();
  void Stop();  // interrupts the source and joins
  void Trigger(TimeNs t) { buffer_.Trigger(t); }
  std::optional<SideBurst> Take() { return buffer_.Take(); }
  // Waits up to `timeout` for the burst to be complete (its last frames may
  // come after the departure ended only when the departure was very short).
  bool WaitComplete(std::chrono::milliseconds timeout);
  const std::string& name() const { return options_.name; }
  std::string error() const;  // why the source ended early, or empty
  bool ended() const;         // its thread has ended (stopped, or the source failed)

 private:
  void Loop();
  SideCameraOptions options_;
  std::unique_ptr<video::FrameSource> source_;
  SideFrameBuffer buffer_;
  std::thread thread_;
  mutable std::mutex m_;
  std::condition_variable added_;
  std::string error_;
  bool ended_ = false;
};

}  // namespace deptrack::pipeline

// Per-frame cost of Tracker::Process at 640×480 and 1920×1080: steady-state
// tracking of a moving blob with the window, the same with full-frame
// search, and acquisition (searching the start region, nothing there).
// Rendering the frames is not timed.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "deptrack/track/tracker.hpp"

namespace {

using deptrack::kNsPerSecond;
using deptrack::TimeNs;
namespace track = deptrack::track;
namespace video = deptrack::video;

constexpr TimeNs kFramePeriodNs = kNsPerSecond / 30;

// Frames of a dark ellipse crossing a noisy bright background at 1.5 px per
// frame. A pool of buffers (more than the tracker keeps) is reused: only the
// patch where the ellipse was drawn is restored, so rendering is cheap and
// no buffer the tracker still holds is written to.
class Movie {
 public:
  Movie(cv::Size size, bool with_blob) : size_(size), with_blob_(with_blob) {
    cv::RNG rng(99);
    for (int i = 0; i < kPool; ++i) {
      cv::Mat m(size, CV_8UC1);
      rng.fill(m, cv::RNG::NORMAL, 170, 4);
      base_.push_back(m);
      pool_.push_back(m.clone());
      dirty_.push_back(cv::Rect());
    }
  }

  video::Frame Next() {
    const int slot = static_cast<int>(index_ % kPool);
    cv::Mat& buf = pool_[static_cast<std::size_t>(slot)];
    cv::Rect& dirty = dirty_[static_cast<std::size_t>(slot)];
    if (!dirty.empty()) base_[static_cast<std::size_t>(slot)](dirty).copyTo(buf(dirty));
    if (with_blob_) {
      const double x = x0_ + 1.5 * static_cast<double>(index_ - start_);
      const double y = size_.height * 0.6;
      cv::ellipse(buf, cv::Point(static_cast<int>(x * 256), static_cast<int>(y * 256)),
                  cv::Size(12 * 256, 4 * 256), 0, 0, 360, cv::Scalar(70), cv::FILLED, cv::LINE_AA,
                  8);
      dirty = cv::Rect(static_cast<int>(x) - 16, static_cast<int>(y) - 8, 32, 16) &
              cv::Rect(0, 0, size_.width, size_.height);
      inside_ = x < size_.width - 40;
    }
    video::Frame f;
    f.index = index_;
    f.utc = index_ * kFramePeriodNs;
    f.plane = buf;
    ++index_;
    return f;
  }
  bool inside() const { return inside_; }
  // The next frames show the blob from the left again (a new departure).
  void Restart() { start_ = index_; }

 private:
  static constexpr int kPool = 40;  // > frame_gap_max + 1
  cv::Size size_;
  bool with_blob_;
  std::vector<cv::Mat> base_, pool_;
  std::vector<cv::Rect> dirty_;
  std::int64_t index_ = 0, start_ = 0;
  double x0_ = 40.0;
  bool inside_ = true;
};

track::TrackerOptions Options(cv::Size size, bool full_frame) {
  track::TrackerOptions o;
  o.start_region = track::StartRegion::kRect;
  o.start_rect_x_px = 0;
  o.start_rect_y_px = size.height / 3;
  o.start_rect_width_px = size.width / 2;
  o.start_rect_height_px = size.height / 2;
  if (full_frame) o.search = track::SearchMode::kFullFrame;
  return o;
}

// Feeds frames (untimed) until the tracker has a confirmed track.
void Acquire(track::Tracker& tracker, Movie& movie) {
  for (int i = 0; i < 200 && !tracker.tracking(); ++i) tracker.Process(movie.Next());
}

void BM_Track(benchmark::State& state, cv::Size size, bool full_frame) {
  Movie movie(size, true);
  const auto options = Options(size, full_frame);
  auto tracker = std::make_unique<track::Tracker>(
      deptrack::camera::ImageSize{size.width, size.height}, options);
  Acquire(*tracker, movie);
  std::int64_t detected = 0, frames = 0;
  for (auto _ : state) {
    state.PauseTiming();
    if (!movie.inside() || !tracker->tracking()) {
      movie.Restart();
      tracker = std::make_unique<track::Tracker>(
          deptrack::camera::ImageSize{size.width, size.height}, options);
      Acquire(*tracker, movie);
    }
    const video::Frame f = movie.Next();
    state.ResumeTiming();
    const auto obs = tracker->Process(f);
    benchmark::DoNotOptimize(obs);
    ++frames;
    if (obs && obs->state == deptrack::io::DetectionState::kDetected) ++detected;
  }
  state.counters["detected_fraction"] =
      frames > 0 ? static_cast<double>(detected) / static_cast<double>(frames) : 0.0;
}

void BM_Acquire(benchmark::State& state, cv::Size size) {
  Movie movie(size, false);
  track::Tracker tracker({size.width, size.height}, Options(size, false));
  for (auto _ : state) {
    state.PauseTiming();
    const video::Frame f = movie.Next();
    state.ResumeTiming();
    benchmark::DoNotOptimize(tracker.Process(f));
  }
}

BENCHMARK_CAPTURE(BM_Track, window_640x480, cv::Size(640, 480), false)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Track, window_1920x1080, cv::Size(1920, 1080), false)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Track, full_frame_640x480, cv::Size(640, 480), true)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Track, full_frame_1920x1080, cv::Size(1920, 1080), true)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Acquire, start_region_640x480, cv::Size(640, 480))
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Acquire, start_region_1920x1080, cv::Size(1920, 1080))
    ->Unit(benchmark::kMicrosecond);

}  // namespace

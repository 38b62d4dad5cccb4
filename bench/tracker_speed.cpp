// Per-frame cost of Tracker::Process at 640×480 and 1920×1080: steady-state
// tracking of a moving blob with the window, the same with full-frame
// search, tracking a large slow target (a near aircraft, 150 / 350 px wide,
// creeping 0.2 px per frame: the silhouette path), and acquisition
// (searching the start region, nothing there; this includes the background
// model). Rendering the frames is not timed. The multi_ variants run the
// MultiTracker the pipeline runs (max_tracks trackers per camera, default
// 3): one follows the target while the next looks for another and the
// third keeps its background model.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "deptrack/track/tracker.hpp"

namespace {

using deptrack::kNsPerSecond;
using deptrack::TimeNs;
namespace track = deptrack::track;
namespace video = deptrack::video;

constexpr TimeNs kFramePeriodNs = kNsPerSecond / 30;

// Frames of a dark ellipse crossing a noisy bright background (24 × 8 px at
// 1.5 px per frame unless told otherwise; shown from the 10th frame after a
// restart, so the background model first sees the empty scene). A pool of buffers (more than the
// tracker keeps) is reused: only the patch where the ellipse was drawn is restored, so rendering is
// cheap and no buffer the tracker still holds is written to.
class Movie {
 public:
  Movie(cv::Size size, bool with_blob, double semi_major_px = 12, double semi_minor_px = 4,
        double speed_px = 1.5)
      : size_(size),
        with_blob_(with_blob),
        a_(semi_major_px),
        b_(semi_minor_px),
        speed_(speed_px),
        x0_(semi_major_px + 28) {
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
    dirty = cv::Rect();
    if (with_blob_ && index_ - start_ >= kHidden) {
      const double x = x0_ + speed_ * static_cast<double>(index_ - start_ - kHidden);
      const double y = size_.height * 0.6;
      cv::ellipse(buf, cv::Point(static_cast<int>(x * 256), static_cast<int>(y * 256)),
                  cv::Size(static_cast<int>(a_ * 256), static_cast<int>(b_ * 256)), 0, 0, 360,
                  cv::Scalar(70), cv::FILLED, cv::LINE_AA, 8);
      dirty = cv::Rect(static_cast<int>(x - a_) - 4, static_cast<int>(y - b_) - 4,
                       static_cast<int>(2 * a_) + 8, static_cast<int>(2 * b_) + 8) &
              cv::Rect(0, 0, size_.width, size_.height);
      inside_ = x + a_ < size_.width - 28;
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
  static constexpr int kHidden = 10;
  cv::Size size_;
  bool with_blob_;
  double a_, b_, speed_;
  std::vector<cv::Mat> base_, pool_;
  std::vector<cv::Rect> dirty_;
  std::int64_t index_ = 0, start_ = 0;
  double x0_;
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

void BM_Track(benchmark::State& state, cv::Size size, bool full_frame, double semi_major_px = 12,
              double semi_minor_px = 4, double speed_px = 1.5) {
  Movie movie(size, true, semi_major_px, semi_minor_px, speed_px);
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

void BM_MultiTrack(benchmark::State& state, cv::Size size, double semi_major_px = 12,
                   double semi_minor_px = 4, double speed_px = 1.5) {
  Movie movie(size, true, semi_major_px, semi_minor_px, speed_px);
  const auto options = Options(size, false);
  const deptrack::camera::ImageSize image{size.width, size.height};
  auto tracker = std::make_unique<track::MultiTracker>(image, options);
  const auto acquire = [&] {
    for (int i = 0; i < 200 && tracker->tracking() == 0; ++i) tracker->Process(movie.Next());
  };
  acquire();
  std::int64_t detected = 0, frames = 0;
  for (auto _ : state) {
    state.PauseTiming();
    if (!movie.inside() || tracker->tracking() == 0) {
      movie.Restart();
      tracker = std::make_unique<track::MultiTracker>(image, options);
      acquire();
    }
    const video::Frame f = movie.Next();
    state.ResumeTiming();
    const auto obs = tracker->Process(f);
    benchmark::DoNotOptimize(obs);
    ++frames;
    for (const auto& o : obs) detected += o.state == deptrack::io::DetectionState::kDetected;
  }
  state.counters["detected_fraction"] =
      frames > 0 ? static_cast<double>(detected) / static_cast<double>(frames) : 0.0;
  state.counters["max_tracks"] = options.max_tracks;
}

void BM_MultiAcquire(benchmark::State& state, cv::Size size) {
  Movie movie(size, false);
  track::MultiTracker tracker({size.width, size.height}, Options(size, false));
  for (auto _ : state) {
    state.PauseTiming();
    const video::Frame f = movie.Next();
    state.ResumeTiming();
    benchmark::DoNotOptimize(tracker.Process(f));
  }
}

void BM_Acquire(benchmark::State& state, cv::Size size, bool background = true) {
  Movie movie(size, false);
  auto options = Options(size, false);
  options.background = background;
  track::Tracker tracker({size.width, size.height}, options);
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
BENCHMARK_CAPTURE(BM_Track, large_slow_640x480, cv::Size(640, 480), false, 75.0, 15.0, 0.2)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Track, large_slow_1920x1080, cv::Size(1920, 1080), false, 175.0, 35.0, 0.2)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_MultiTrack, multi_window_640x480, cv::Size(640, 480))
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_MultiTrack, multi_window_1920x1080, cv::Size(1920, 1080))
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_MultiTrack, multi_large_slow_640x480, cv::Size(640, 480), 75.0, 15.0, 0.2)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_MultiTrack, multi_large_slow_1920x1080, cv::Size(1920, 1080), 175.0, 35.0, 0.2)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_MultiAcquire, multi_start_region_640x480, cv::Size(640, 480))
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_MultiAcquire, multi_start_region_1920x1080, cv::Size(1920, 1080))
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Acquire, start_region_640x480, cv::Size(640, 480))
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Acquire, start_region_1920x1080, cv::Size(1920, 1080))
    ->Unit(benchmark::kMicrosecond);
// The same without the background model: the difference path alone.
BENCHMARK_CAPTURE(BM_Acquire, no_background_640x480, cv::Size(640, 480), false)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Acquire, no_background_1920x1080, cv::Size(1920, 1080), false)
    ->Unit(benchmark::kMicrosecond);

}  // namespace

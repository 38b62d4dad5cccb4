// Memory over an accelerated day: the service's pipeline and departure
// recorder run through a day of departures at machine speed, and the
// process's memory is read after every departure. Nothing should grow with
// the number of departures: the fusion holds one departure at a time, the
// trackers forget ended tracks, the queues are bounded.
//
// The day: a rendered KOKC departure (both cameras, 15 fps, --seconds long)
// played --departures times by two looping sources, each loop --gap-s after
// the one before on the cameras' clocks. The stream time is the stamps' (a
// replay's clock), so a gap of empty sky costs nothing to run: a day of 200
// departures takes minutes. The frames are decoded once and handed out
// again (the tracker never writes to a frame's pixels), so what is measured
// is tracking, fusion and writing, not decoding. Each departure is written
// as a folder, as the service writes it.
//
// Prints per sampled departure: the resident set (VmRSS), the heap in use
// (mallinfo2: what the allocator holds for live blocks, which RSS hides when
// freed pages are not returned), the departure's states; then the growth of
// both from departure --warmup to the last, per 100 departures.
//
// Usage: day_memory [--departures N] [--seconds S] [--gap-s G] [--warmup W]
#include <fmt/core.h>
#include <malloc.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "deptrack/pipeline/departure_record.hpp"
#include "deptrack/pipeline/pipeline.hpp"
#include "deptrack/track/start_region.hpp"
#include "deptrack/video/source.hpp"
#include "support/clip.hpp"

namespace {

using namespace deptrack;

double RssMiB() {
  std::ifstream in("/proc/self/status");
  std::string key;
  while (in >> key) {
    if (key == "VmRSS:") {
      double kb = 0;
      in >> kb;
      return kb / 1024.0;
    }
    std::getline(in, key);
  }
  return -1;
}

double HeapMiB() { return static_cast<double>(mallinfo2().uordblks) / (1024.0 * 1024.0); }

// One camera's clip, decoded once, played `loops` times, each loop `period`
// later on the camera's clock.
class LoopedSource final : public video::FrameSource {
 public:
  LoopedSource(const std::string& path, int loops, TimeNs period) : loops_(loops), period_(period) {
    auto src = video::OpenVideoFile(path);
    size_ = src->size();
    base_ = src->time_base();
    while (auto f = src->Next()) frames_.push_back(std::move(*f));
  }
  std::optional<video::Frame> Next() override {
    const std::size_t n = frames_.size();
    if (next_ >= static_cast<std::int64_t>(n) * loops_) return std::nullopt;
    const auto loop = next_ / static_cast<std::int64_t>(n);
    video::Frame f = frames_[static_cast<std::size_t>(next_ % static_cast<std::int64_t>(n))];
    f.index = next_++;
    f.utc += loop * period_;
    return f;
  }
  camera::ImageSize size() const override { return size_; }
  std::int64_t expected_frames() const override {
    return static_cast<std::int64_t>(frames_.size()) * loops_;
  }
  TimeBase time_base() const override { return base_; }
  std::string description() const override { return "looped clip"; }

 private:
  std::vector<video::Frame> frames_;
  int loops_;
  TimeNs period_;
  std::int64_t next_ = 0;
  camera::ImageSize size_;
  TimeBase base_ = TimeBase::kUnixEpoch;
};

struct Sample {
  int departure;
  double rss, heap;
  std::size_t states;
};

// The recorder, and memory read after each departure it wrote.
class MeasuringSink final : public pipeline::Sink {
 public:
  explicit MeasuringSink(pipeline::DepartureRecorder& recorder) : recorder_(recorder) {}
  void OnObservation(int c, const io::Observation2d& o) override { recorder_.OnObservation(c, o); }
  void OnState(const fusion::FusedState& s) override { recorder_.OnState(s); }
  void OnDepartureStart(int n, TimeNs t) override { recorder_.OnDepartureStart(n, t); }
  void OnDeparture(const pipeline::DepartureSession& d) override {
    recorder_.OnDeparture(d);
    samples.push_back({d.number, RssMiB(), HeapMiB(), d.smoothed.size()});
  }
  std::vector<Sample> samples;

 private:
  pipeline::DepartureRecorder& recorder_;
};

}  // namespace

int main(int argc, char** argv) {
  int departures = 200, warmup = 20;
  double seconds = 10.0, gap_s = 400.0;  // 200 departures over ~22 h
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--departures") departures = std::atoi(argv[i + 1]);
    if (a == "--seconds") seconds = std::atof(argv[i + 1]);
    if (a == "--gap-s") gap_s = std::atof(argv[i + 1]);
    if (a == "--warmup") warmup = std::atoi(argv[i + 1]);
  }
  if (departures < 2 || warmup < 1 || warmup >= departures || seconds <= 0 || gap_s <= 30) {
    fmt::print(stderr,
               "usage: day_memory [--departures N>=2] [--seconds S>0] [--gap-s G>30] "
               "[--warmup 1<=W<N]\n");
    return 2;
  }
  const testing::DepartureClip clip(seconds, 0.0);
  const TimeNs period = FromSeconds(seconds + gap_s);
  std::vector<std::unique_ptr<camera::Camera>> models;
  std::vector<pipeline::CameraStream> streams;
  for (std::size_t i = 0; i < clip.cals.size(); ++i) {
    pipeline::CameraStream s;
    s.name = clip.cals[i].name;
    s.source = std::make_unique<LoopedSource>(clip.videos[i], departures, period);
    models.push_back(clip.cals[i].MakeCamera());
    s.camera = models.back().get();
    s.tracker = track::WithRunwayStartRegion({}, *s.camera, clip.cals[i].image, clip.site.Runway());
    streams.push_back(std::move(s));
  }
  pipeline::PipelineOptions po;
  po.keep_run_history = false;  // as the service runs it
  pipeline::DepartureRecordOptions ro;
  ro.root = (clip.dir.path() / "departures").string();
  ro.site = &clip.site;
  ro.calibrations = clip.cals;
  ro.configuration = "# day_memory\n";
  pipeline::DepartureRecorder recorder(ro);
  MeasuringSink sink(recorder);
  const double rss_start = RssMiB(), heap_start = HeapMiB();
  const auto t0 = std::chrono::steady_clock::now();
  const auto result = pipeline::RunPipeline(std::move(streams), po, &sink);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  fmt::print(
      "Accelerated day: {} departures of {:.0f} s, {:.0f} s apart ({:.1f} h of camera "
      "time) in {:.0f} s\n",
      departures, seconds, seconds + gap_s, departures * (seconds + gap_s) / 3600.0, wall);
  fmt::print("before the pipeline: RSS {:.1f} MiB, heap {:.1f} MiB (the decoded clips)\n\n",
             rss_start, heap_start);
  fmt::print("{:>9} {:>9} {:>10} {:>7}\n", "departure", "RSS MiB", "heap MiB", "states");
  for (const auto& s : sink.samples) {
    const bool show = s.departure <= 3 || s.departure % 20 == 0 ||
                      s.departure == static_cast<int>(sink.samples.size());
    if (show) fmt::print("{:>9} {:>9.1f} {:>10.2f} {:>7}\n", s.departure, s.rss, s.heap, s.states);
  }
  const int written = static_cast<int>(recorder.folders().size());
  fmt::print(
      "\ndepartures recorded: {} of {}; sink errors: {}; frames dropped: 0 (blocking "
      "queues)\n",
      written, departures, result.sink_errors);
  if (static_cast<int>(sink.samples.size()) > warmup) {
    const auto& a = sink.samples[static_cast<std::size_t>(warmup - 1)];
    const auto& b = sink.samples.back();
    const double per100 = 100.0 / (b.departure - a.departure);
    fmt::print(
        "growth from departure {} to {}: RSS {:+.2f} MiB ({:+.2f} per 100), heap {:+.3f} "
        "MiB ({:+.3f} per 100)\n",
        a.departure, b.departure, b.rss - a.rss, (b.rss - a.rss) * per100, b.heap - a.heap,
        (b.heap - a.heap) * per100);
  }
  return written == departures && result.ok() ? 0 : 1;
}

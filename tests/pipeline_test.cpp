// The threaded pipeline with in-memory sources that draw a departing
// aircraft (a dark disc of the size its span subtends) into two nominal
// KOKC cameras' frames: every frame is tracked, outputs arrive in time
// order, the 3-D track follows the truth, and a broken stream ends that
// camera cleanly without losing what was tracked.
#include "deptrack/pipeline/pipeline.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>
#include <stdexcept>
#include <thread>
#include <utility>

#include "deptrack/core/error.hpp"
#include "deptrack/pipeline/departure_record.hpp"
#include "deptrack/pipeline/journal.hpp"
#include "deptrack/plan/plan.hpp"
#include "deptrack/sim/flight.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/track/start_region.hpp"
#include "support/nominal.hpp"
#include "support/support.hpp"

namespace deptrack::pipeline {
namespace {

constexpr double kRateHz = 15.0;
constexpr double kSpanM = 35.0;

using World = testing::NominalDeparture;

const World& TheWorld() {
  static const World w;
  return w;
}

// Frames of one camera: bright noisy sky, the aircraft a dark disc.
class DrawnSource final : public video::FrameSource {
 public:
  // Which instant of the departure frame i shows (nullopt: empty sky);
  // by default the frame's own.
  using Shows = std::function<std::optional<TimeNs>(int frame, TimeNs utc)>;
  DrawnSource(const camera::Pinhole& cam, camera::ImageSize size, TimeNs phase, int frames,
              int fail_after = -1, Shows shows = {})
      : cam_(cam),
        size_(size),
        phase_(phase),
        frames_(frames),
        fail_after_(fail_after),
        shows_(std::move(shows)) {}
  std::optional<video::Frame> Next() override {
    if (next_ == fail_after_) throw InputError("drawn: the cable was cut");
    if (next_ >= frames_) return std::nullopt;
    const auto& w = TheWorld();
    video::Frame f;
    f.index = next_;
    f.utc = w.t_begin + phase_ + FromSeconds(next_ / kRateHz);
    f.plane = cv::Mat(size_.height, size_.width, CV_8UC1, cv::Scalar(200));
    cv::Mat noise(f.plane.size(), CV_8UC1);
    cv::randn(noise, 0, 2);
    f.plane += noise;
    const std::optional<TimeNs> shown = shows_ ? shows_(next_, f.utc) : f.utc;
    const auto s = sim::InterpolateState(w.states, shown.value_or(w.states.front().t));
    if (const auto px = shown ? cam_.Project(s.p_enu_m) : std::nullopt) {
      const double range = (s.p_enu_m - cam_.Center()).norm();
      // A disc a third of the span across: about the silhouette's area.
      const double r_px = kSpanM / 6 / range * cam_.params().focal_px;
      constexpr int kShift = 4;
      cv::circle(f.plane, {static_cast<int>(px->x() * 16 + 8), static_cast<int>(px->y() * 16 + 8)},
                 static_cast<int>(std::max(1.5, r_px) * 16), cv::Scalar(60), cv::FILLED,
                 cv::LINE_AA, kShift);
    }
    ++next_;
    return f;
  }
  camera::ImageSize size() const override { return size_; }
  std::int64_t expected_frames() const override { return frames_; }
  TimeBase time_base() const override { return TimeBase::kUnixEpoch; }
  std::string description() const override { return "drawn"; }

 private:
  const camera::Pinhole& cam_;
  camera::ImageSize size_;
  TimeNs phase_;
  int frames_;
  int fail_after_;
  Shows shows_;
  int next_ = 0;
};

// Records what the writer stage delivers, checking the time order as it goes.
class RecordingSink final : public Sink {
 public:
  explicit RecordingSink(std::vector<double> offsets_s) : offsets_s_(std::move(offsets_s)) {}
  void OnObservation(int camera, const io::Observation2d& obs) override {
    const TimeNs t = obs.t + FromSeconds(offsets_s_[camera]);
    if (t < last_) ++out_of_order;
    last_ = t;
    ++observations;
  }
  void OnState(const fusion::FusedState&) override { ++states; }
  void OnDepartureStart(int number, TimeNs t) override {
    starts.emplace_back(number, t);
    states_at_start.push_back(states);
  }
  void OnDeparture(const DepartureSession& d) override {
    departures.push_back(d);
    latest_at_departure.push_back(last_);
  }
  int observations = 0, states = 0, out_of_order = 0;
  std::vector<std::pair<int, TimeNs>> starts;  // OnDepartureStart's
  std::vector<int> states_at_start;            // states seen before each start
  std::vector<DepartureSession> departures;
  std::vector<TimeNs> latest_at_departure;  // latest observation seen before each

 private:
  std::vector<double> offsets_s_;
  TimeNs last_ = std::numeric_limits<TimeNs>::min();
};

// The first frame in which a camera's disc lies wholly inside the image
// (it rises into view from the bottom edge): a blob cut by the edge has a
// biased centroid, and the tracker rightly neither starts nor feeds a
// track with it.
int FirstWholeFrame(const camera::Pinhole& cam, TimeNs phase) {
  const auto& w = TheWorld();
  for (int i = 0; i < 10000; ++i) {
    const auto s = sim::InterpolateState(w.states, w.t_begin + phase + FromSeconds(i / kRateHz));
    const auto px = cam.Project(s.p_enu_m);
    if (!px) continue;
    const double r =
        std::max(1.5, kSpanM / 6 / (s.p_enu_m - cam.Center()).norm() * cam.params().focal_px);
    if (px->x() - r > 0 && px->y() - r > 0 && px->x() + r < w.image.width - 1 &&
        px->y() + r < w.image.height - 1)
      return i;
  }
  return 10000;
}

// Observations a tracker should give over `frames` frames: every frame from
// the first one wholly in view, less the frame gap and the M-of-N
// confirmation window, with 5 % to spare.
size_t ExpectedObservations(const camera::Pinhole& cam, TimeNs phase, int frames) {
  // A difference blob spans both frames differenced: frame_gap frames more.
  const track::TrackerOptions o;
  const int first = FirstWholeFrame(cam, phase) + o.frame_gap + o.confirm_window;
  return frames > first ? static_cast<size_t>(0.95 * (frames - first)) : 0;
}

std::vector<CameraStream> Streams(int frames, int master_fail_after = -1,
                                  const DrawnSource::Shows& shows = {}) {
  const auto& w = TheWorld();
  std::vector<CameraStream> s(2);
  s[0].name = "master";
  s[0].camera = &w.master;
  s[0].source =
      std::make_unique<DrawnSource>(w.master, w.image, 0, frames, master_fail_after, shows);
  s[0].tracker = track::WithRunwayStartRegion({}, w.master, w.image, w.site.Runway());
  // The remote camera's frames are exposed 23 ms later, and its clock runs
  // 0.1 s behind (stamp + 0.1 s = GPS): the pipeline must merge on GPS time.
  s[1].name = "remote";
  s[1].camera = &w.remote;
  s[1].clock_offset_s = 0.1;
  s[1].source =
      std::make_unique<DrawnSource>(w.remote, w.image, FromSeconds(0.023 - 0.1), frames, -1, shows);
  s[1].tracker = track::WithRunwayStartRegion({}, w.remote, w.image, w.site.Runway());
  return s;
}

TEST(Pipeline, TracksEveryFrameInTimeOrderAndFollowsTheTruth) {
  constexpr int kFrames = 150;  // 10 s
  RecordingSink sink({0.0, 0.1});
  PipelineOptions opts;
  opts.frame_queue_capacity = 4;  // small: the stages must really wait for each other
  const auto r = RunPipeline(Streams(kFrames), opts, &sink);
  ASSERT_TRUE(r.ok()) << r.cameras[0].error << r.cameras[1].error << r.fusion_error;
  for (const auto& c : r.cameras) {
    EXPECT_EQ(c.frames_read, kFrames) << c.name;
    EXPECT_EQ(c.tracker.frames, kFrames) << c.name;
    EXPECT_EQ(c.frame_queue.dropped, 0) << c.name;
    EXPECT_LE(c.frame_queue.high_water, 4u);
  }
  EXPECT_EQ(sink.out_of_order, 0);
  EXPECT_EQ(static_cast<size_t>(sink.observations),
            r.tracks[0].obs.size() + r.tracks[1].obs.size());
  const auto& w = TheWorld();
  const size_t master_expected = ExpectedObservations(w.master, 0, kFrames);
  const size_t remote_expected = ExpectedObservations(w.remote, FromSeconds(0.023 - 0.1), kFrames);
  EXPECT_GT(master_expected, kFrames / 2u);  // the test would prove little otherwise
  EXPECT_GE(r.tracks[0].obs.size(), master_expected);
  EXPECT_GE(r.tracks[1].obs.size(), remote_expected);
  ASSERT_GT(r.filtered.size(), (master_expected + remote_expected) * 9 / 10);
  EXPECT_EQ(r.smoothed.size(), r.filtered.size());
  EXPECT_EQ(static_cast<size_t>(sink.states), r.filtered.size());
  // The disc's centre is the projected position: the smoothed track must be
  // close to the truth (a few metres at 1-2 km for pixel-level centroids).
  double worst = 0;
  for (size_t i = r.smoothed.size() / 10; i < r.smoothed.size(); ++i) {
    const auto& s = r.smoothed[i];
    const auto truth = sim::InterpolateState(TheWorld().states, s.t);
    worst = std::max(worst, (s.p_enu_m - truth.p_enu_m).norm());
  }
  EXPECT_LT(worst, 30.0);
}

TEST(Pipeline, ABrokenStreamEndsItsCameraAndKeepsWhatWasTracked) {
  RecordingSink sink({0.0, 0.1});
  const auto r = RunPipeline(Streams(120, /*master_fail_after=*/40), {}, &sink);
  EXPECT_FALSE(r.ok());
  EXPECT_NE(r.cameras[0].error.find("the cable was cut"), std::string::npos);
  EXPECT_EQ(r.cameras[0].frames_read, 40);
  EXPECT_TRUE(r.cameras[1].error.empty());
  EXPECT_EQ(r.cameras[1].frames_read, 120);  // the other camera is not cut short
  const auto& w = TheWorld();
  EXPECT_GE(r.tracks[0].obs.size(), ExpectedObservations(w.master, 0, 40));
  EXPECT_GE(r.tracks[1].obs.size(), ExpectedObservations(w.remote, FromSeconds(0.023 - 0.1), 120));
  EXPECT_GT(r.tracks[0].obs.size(), 0u);
}

// Frames of another size than the camera's, now and then among the good
// ones: each is skipped and counted, the camera goes on, and its track
// goes on through them.
TEST(Pipeline, AFrameOfTheWrongSizeIsSkippedAndCountedAndTheCameraGoesOn) {
  const auto& w = TheWorld();
  auto streams = Streams(150);
  struct Spoiling final : video::FrameSource {
    std::unique_ptr<video::FrameSource> inner;
    std::optional<video::Frame> Next() override {
      auto f = inner->Next();
      if (f && f->index % 10 == 5) f->plane = cv::Mat(240, 320, CV_8UC1, cv::Scalar(200));
      return f;
    }
    camera::ImageSize size() const override { return inner->size(); }
    std::int64_t expected_frames() const override { return inner->expected_frames(); }
    TimeBase time_base() const override { return TimeBase::kUnixEpoch; }
    std::string description() const override { return "spoiling"; }
  };
  auto spoiling = std::make_unique<Spoiling>();
  spoiling->inner = std::make_unique<DrawnSource>(w.master, w.image, 0, 150);
  streams[0].source = std::move(spoiling);
  PipelineOptions opts;
  opts.frame_queue_capacity = 2;
  const auto r = RunPipeline(std::move(streams), opts, nullptr);
  EXPECT_TRUE(r.ok()) << r.cameras[0].error;
  EXPECT_EQ(r.cameras[0].frames_read, 150);
  EXPECT_EQ(r.cameras[0].bad_frames, 15);
  EXPECT_EQ(r.cameras[0].tracker.frames, 135);
  EXPECT_NE(r.cameras[0].last_fault.find("320x240"), std::string::npos) << r.cameras[0].last_fault;
  EXPECT_EQ(r.cameras[0].tracker_resets, 0);
  EXPECT_EQ(r.cameras[1].bad_frames, 0);
  EXPECT_GT(r.filtered.size(), 150u);  // the pair is still tracked
}

// Throws where it is told to, once each: the stage's fault.
struct Faults final : FaultInjection {
  std::set<std::int64_t> master_frames;  // throw before tracking these master frames
  std::set<int> fuse_calls;              // ... before these fusion calls (1, 2, ...)
  double sleep_at_frame_s = 0;           // sleep before master frame 60 (a stuck stage)
  int fused = 0;
  void BeforeTrack(int camera, std::int64_t frame) override {
    if (camera == 0 && frame == 60 && sleep_at_frame_s > 0)
      std::this_thread::sleep_for(std::chrono::duration<double>(sleep_at_frame_s));
    if (camera == 0 && master_frames.count(frame))
      throw std::runtime_error(fmt::format("injected tracker fault at frame {}", frame));
  }
  void BeforeFuse(int, TimeNs) override {
    if (fuse_calls.count(++fused)) throw std::runtime_error("injected fusion fault");
  }
};

// A tracker exception resets that camera's tracks, not the camera: the
// frames after it are tracked by a fresh tracker whose track ids go on
// after the old one's, the reset is counted, and the pair is fused again.
TEST(Pipeline, ATrackerExceptionResetsThatCamerasTracksAndTheCameraGoesOn) {
  auto faults = std::make_shared<Faults>();
  faults->master_frames = {50, 51};
  PipelineOptions opts;
  opts.faults = faults;
  RecordingSink sink({0.0, 0.1});
  const auto r = RunPipeline(Streams(150), opts, &sink);
  EXPECT_TRUE(r.ok()) << r.cameras[0].error;
  EXPECT_EQ(r.cameras[0].tracker_resets, 2);
  EXPECT_NE(r.cameras[0].last_fault.find("injected tracker fault at frame 51"), std::string::npos)
      << r.cameras[0].last_fault;
  EXPECT_EQ(r.cameras[0].frames_read, 150);
  EXPECT_EQ(r.cameras[0].tracker.frames, 148);  // all but the two that threw
  int before = -1, after = -1;  // the largest track id before frame 50, the smallest after 52
  std::int64_t detected_after = 0;
  for (const auto& o : r.tracks[0].obs) {
    if (o.state != io::DetectionState::kDetected) continue;
    if (o.frame < 50) before = std::max(before, o.track);
    if (o.frame > 52) {
      after = after < 0 ? o.track : std::min(after, o.track);
      ++detected_after;
    }
  }
  ASSERT_GE(before, 0);
  EXPECT_GT(after, before);  // never the old tracker's ids again
  EXPECT_GT(detected_after, 60);
  // The master's detections after the reset reach the filter.
  std::int64_t fused_after = 0;
  for (const auto& o : r.tracks[0].obs) fused_after += o.frame > 70 && o.fused == 1;
  EXPECT_GT(fused_after, 40);
}

// A fusion exception closes the departure in progress, written with what
// it had and marked, and the fusion goes on: the aircraft still in view is
// a second departure from a fresh filter.
TEST(Pipeline, AFusionExceptionClosesTheDepartureInProgressAndTheFusionGoesOn) {
  auto faults = std::make_shared<Faults>();
  faults->fuse_calls = {100};
  PipelineOptions opts;
  opts.faults = faults;
  RecordingSink sink({0.0, 0.1});
  const auto r = RunPipeline(Streams(150), opts, &sink);
  EXPECT_EQ(r.fusion_faults, 1);
  EXPECT_EQ(r.fusion_error, "injected fusion fault");
  EXPECT_FALSE(r.ok());  // said, not hidden
  ASSERT_EQ(sink.departures.size(), 2u);
  EXPECT_EQ(sink.departures[0].end, DepartureEnd::kFusionFault);
  EXPECT_EQ(sink.departures[0].fault, "injected fusion fault");
  EXPECT_GT(sink.departures[0].smoothed.size(), 10u);  // what it had is written, smoothed
  EXPECT_EQ(sink.departures[1].end, DepartureEnd::kStreamEnded);
  EXPECT_TRUE(sink.departures[1].fault.empty());
  EXPECT_GT(sink.departures[1].filtered.size(), 50u);
  EXPECT_GT(sink.departures[1].first_state_t, sink.departures[0].last_state_t);
}

// A stage busy on one frame for longer than stuck_after_s is stuck while
// it is, and not after: what the service's watchdog goes by.
TEST(Pipeline, AStageBusyOnOneItemTooLongIsStuckWhileItIs) {
  auto faults = std::make_shared<Faults>();
  faults->sleep_at_frame_s = 1.5;
  PipelineOptions opts;
  opts.faults = faults;
  opts.stuck_after_s = 0.3;
  Pipeline p(Streams(90), opts, nullptr);
  p.Start();
  int most = 0;
  bool done = false;
  while (!done) {
    const auto pr = p.progress();
    most = std::max(most, pr.stuck_stages);
    done = pr.stages_running == 0;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const auto r = p.Wait();
  EXPECT_EQ(most, 1);
  EXPECT_EQ(p.progress().stuck_stages, 0);
  EXPECT_EQ(r.cameras[0].frames_read, 90);
}

TEST(TrackOrder, LeavesOutADetectionNotAfterItsTracksPreviousOneAndForgetsEndedTracks) {
  // start-hd-hard's master: a blob of track 30 stamped at the middle of
  // frames 1590 and 1610, then the silhouette of frame 1610 at its own
  // stamp, equal; the selector refused the second and the fusion stopped.
  TrackOrder order(10 * kNsPerSecond);
  const TimeNs t0 = 1'374'838'153 * kNsPerSecond;
  EXPECT_TRUE(order.Accept(30, t0));
  EXPECT_FALSE(order.Accept(30, t0));              // the same stamp
  EXPECT_FALSE(order.Accept(30, t0 - 1'000'000));  // earlier
  EXPECT_TRUE(order.Accept(31, t0 - 1'000'000));   // another track may be earlier
  EXPECT_TRUE(order.Accept(30, t0 + 33'333'333));  // later again
  EXPECT_FALSE(order.Accept(30, t0 + 33'333'333));
  // Many tracks over a long run: the ended ones are forgotten.
  for (int id = 100; id < 1100; ++id) EXPECT_TRUE(order.Accept(id, t0 + id * kNsPerSecond));
  EXPECT_LE(order.tracks(), 80u);
}

// Two departures 25 s apart with empty sky between: two sessions, each
// from a filter and selector of its own (its segments from 0, none of the
// other's states), each following its truth. The first is handed over
// during the empty sky, by the cameras' watermarks, before the second
// aircraft is seen; the run's history holds both, segments numbered on.
TEST(Pipeline, TwoDeparturesAreTwoSessionsEachFromAFreshFilter) {
  const auto& w = TheWorld();
  constexpr int kShown = 150;             // 10 s of each departure
  constexpr int kGap = 225;               // 15 s of empty sky
  constexpr double kSecondAfterS = 25.0;  // (kShown + kGap) / 15 Hz
  const TimeNs second = FromSeconds(kSecondAfterS);
  const DrawnSource::Shows shows = [&](int i, TimeNs utc) -> std::optional<TimeNs> {
    if (i < kShown) return utc;
    if (i < kShown + kGap) return std::nullopt;
    return utc - second;
  };
  RecordingSink sink({0.0, 0.1});
  const auto r = RunPipeline(Streams(2 * kShown + kGap, -1, shows), {}, &sink);
  ASSERT_TRUE(r.ok()) << r.cameras[0].error << r.cameras[1].error << r.fusion_error;
  ASSERT_EQ(sink.departures.size(), 2u);
  EXPECT_EQ(r.departures, 2);
  const auto& a = sink.departures[0];
  const auto& b = sink.departures[1];
  EXPECT_EQ(a.number, 1);
  EXPECT_EQ(b.number, 2);
  EXPECT_EQ(a.end, DepartureEnd::kTracksEnded);
  EXPECT_EQ(b.end, DepartureEnd::kStreamEnded);  // the video ends while it is in view
  EXPECT_LT(a.last_state_t, w.t_begin + FromSeconds(kShown / kRateHz + 0.5));
  EXPECT_GE(b.first_state_t, w.t_begin + second);
  // Handed over before anything of the second aircraft reached the writer.
  EXPECT_LT(sink.latest_at_departure[0], w.t_begin + second);
  // Each was announced at its start, before any of its states: the side
  // camera's trigger.
  ASSERT_EQ(sink.starts.size(), 2u);
  EXPECT_EQ(sink.starts[0], std::pair(1, a.first_state_t));
  EXPECT_EQ(sink.starts[1].first, 2);
  EXPECT_EQ(sink.starts[1].second, b.first_state_t);
  EXPECT_EQ(sink.states_at_start[0], 0);
  EXPECT_GT(sink.states_at_start[1], 0);
  std::size_t states = 0;
  for (const auto* d : {&a, &b}) {
    const TimeNs shift = d == &b ? second : 0;
    ASSERT_GT(d->smoothed.size(), 100u) << d->number;
    EXPECT_EQ(d->smoothed.size(), d->filtered.size());
    EXPECT_EQ(d->filtered.front().segment, 0) << d->number;
    EXPECT_GE(d->filtered.front().t, d->first_state_t);
    EXPECT_LE(d->filtered.back().t, d->last_state_t);
    EXPECT_EQ(d->fusion_stats.segments, d->filtered.back().segment + 1);
    double worst = 0;
    for (std::size_t i = d->smoothed.size() / 10; i < d->smoothed.size(); ++i) {
      const auto& s = d->smoothed[i];
      worst = std::max(worst,
                       (s.p_enu_m - sim::InterpolateState(w.states, s.t - shift).p_enu_m).norm());
    }
    EXPECT_LT(worst, 30.0) << d->number;
    // Its 2-D tracks: the preroll and its own observations, none of the other's.
    ASSERT_EQ(d->tracks.size(), 2u);
    for (const auto& t : d->tracks) {
      ASSERT_FALSE(t.obs.empty());
      EXPECT_TRUE(std::is_sorted(t.obs.begin(), t.obs.end(),
                                 [](const auto& x, const auto& y) { return x.t < y.t; }));
      const TimeNs offset = FromSeconds(t.camera == "remote" ? 0.1 : 0.0);
      EXPECT_GE(t.obs.front().t + offset, d->first_state_t - FromSeconds(5.0)) << t.camera;
      EXPECT_LE(t.obs.back().t + offset, d->last_state_t + FromSeconds(10.0)) << t.camera;
    }
    states += d->filtered.size();
  }
  ASSERT_EQ(r.filtered.size(), states);
  ASSERT_EQ(r.smoothed.size(), states);
  EXPECT_EQ(r.filtered[a.filtered.size()].segment, a.filtered.back().segment + 1);
  EXPECT_EQ(r.fusion_stats.measurements, a.fusion_stats.measurements + b.fusion_stats.measurements);
}

// A departure longer than max_length_s is closed, marked kTooLong, and the
// tracking goes on into the next one.
TEST(Pipeline, ADepartureLongerThanItsLimitIsClosedAndMarked) {
  PipelineOptions opts;
  opts.departure.end_after_s = 2.0;
  opts.departure.max_length_s = 4.0;
  RecordingSink sink({0.0, 0.1});
  const auto r = RunPipeline(Streams(150), opts, &sink);
  ASSERT_TRUE(r.ok());
  ASSERT_GE(sink.departures.size(), 2u);
  const auto& first = sink.departures.front();
  EXPECT_EQ(first.end, DepartureEnd::kTooLong);
  EXPECT_LE(first.last_state_t - first.first_state_t, FromSeconds(4.0));
  EXPECT_GT(first.last_state_t - first.first_state_t, FromSeconds(3.5));
  for (std::size_t i = 1; i < sink.departures.size(); ++i)
    EXPECT_GT(sink.departures[i].first_state_t, sink.departures[i - 1].last_state_t);
}

// A sink that throws is counted and reported; the pipeline runs to the end
// of its input instead of terminating.
TEST(Pipeline, ASinkThatThrowsIsReportedAndThePipelineGoesOn) {
  struct Throwing final : Sink {
    void OnObservation(int, const io::Observation2d&) override {
      if (++calls % 50 == 0) throw std::runtime_error("disk full");
    }
    void OnState(const fusion::FusedState&) override {}
    void OnDeparture(const DepartureSession&) override { throw std::runtime_error("no room"); }
    int calls = 0;
  } sink;
  const auto r = RunPipeline(Streams(120), {}, &sink);
  EXPECT_FALSE(r.ok());
  for (const auto& c : r.cameras) EXPECT_EQ(c.frames_read, 120) << c.name;
  EXPECT_EQ(r.sink_errors, sink.calls / 50 + 1);
  EXPECT_EQ(r.first_sink_error, "disk full");
  EXPECT_EQ(r.departures, 1);
  EXPECT_FALSE(r.smoothed.empty());
}

// A live camera that delivers `frames` frames, then blocks in Next() until
// it is interrupted (a camera with nothing to send).
struct Blocking final : video::FrameSource {
  std::unique_ptr<video::FrameSource> inner;
  int frames = 0;
  std::mutex m;
  std::condition_variable cv;
  bool interrupted = false;
  std::optional<video::Frame> Next() override {
    if (frames-- > 0) return inner->Next();
    std::unique_lock lock(m);
    cv.wait(lock, [&] { return interrupted; });  // a camera with nothing to send
    return std::nullopt;
  }
  void Interrupt() override {
    const std::lock_guard lock(m);
    interrupted = true;
    cv.notify_all();
  }
  camera::ImageSize size() const override { return inner->size(); }
  std::int64_t expected_frames() const override { return -1; }
  TimeBase time_base() const override { return TimeBase::kUnixEpoch; }
  std::string description() const override { return "blocking"; }
};

// Both cameras deliver `frames` frames of the departure, then block.
std::vector<CameraStream> BlockingStreams(int frames) {
  auto streams = Streams(200);
  for (auto& s : streams) {
    auto b = std::make_unique<Blocking>();
    b->inner = std::move(s.source);
    b->frames = frames;
    s.source = std::move(b);
  }
  return streams;
}

// A live camera blocks in Next() until the pipeline is stopped: RequestStop
// interrupts it, the stages drain, and the departure in progress is handed
// over whole (kStreamEnded).
TEST(Pipeline, AStopInterruptsABlockedSourceAndHandsOverTheDepartureInProgress) {
  auto streams = BlockingStreams(90);
  RecordingSink sink({0.0, 0.1});
  Pipeline p(std::move(streams), {}, &sink);
  p.Start();
  while (true) {
    const auto pr = p.progress();
    if (pr.frames_read[0] >= 90 && pr.frames_read[1] >= 90) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  p.RequestStop();
  const auto r = p.Wait();
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(sink.departures.size(), 1u);
  EXPECT_EQ(sink.departures[0].end, DepartureEnd::kStreamEnded);
  EXPECT_GT(sink.departures[0].smoothed.size(), 50u);
}

// Live: both cameras go quiet in the middle of a departure and stay so
// (the cable cut, nothing closes). The departure is still closed and handed
// over, end_after_s after their silence began plus end_after_s of stream
// time, without a stop and with the sources still blocked.
TEST(Pipeline, LiveADepartureClosesWhenEveryCameraHasGoneQuiet) {
  auto streams = BlockingStreams(90);
  PipelineOptions opts;
  opts.live = true;
  // Long enough that a camera whose tracker a loaded machine holds back is
  // still waited for (a shorter wait would leave its detections unfused:
  // the test would measure the machine); the departure closes by the
  // cameras' silence, which needs no wait.
  opts.max_merge_wait = std::chrono::milliseconds(10000);
  opts.departure.end_after_s = 1.0;
  RecordingSink sink({0.0, 0.1});
  Pipeline p(std::move(streams), opts, &sink);
  p.Start();
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (p.progress().departures == 0 && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const int before_stop = p.progress().departures;
  p.RequestStop();
  const auto r = p.Wait();
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(before_stop, 1);
  ASSERT_EQ(sink.departures.size(), 1u);
  EXPECT_EQ(sink.departures[0].end, DepartureEnd::kTracksEnded);
  EXPECT_GT(sink.departures[0].smoothed.size(), 50u);
}

TEST(Pipeline, InvalidOptionsAndMissingPartsAreConfigErrors) {
  PipelineOptions bad;
  bad.frame_queue_capacity = 0;
  EXPECT_THROW(RunPipeline(Streams(5), bad, nullptr), ConfigError);
  auto streams = Streams(5);
  streams[1].camera = nullptr;
  EXPECT_THROW(RunPipeline(std::move(streams), {}, nullptr), ConfigError);
  EXPECT_THROW(RunPipeline({}, {}, nullptr), ConfigError);
  for (auto edit : std::vector<std::function<void(DepartureOptions&)>>{
           [](auto& d) { d.end_after_s = 0; }, [](auto& d) { d.max_length_s = 5; },
           [](auto& d) { d.preroll_s = -1; }, [](auto& d) { d.tick_s = 0; },
           [](auto& d) { d.end_after_s = std::nan(""); }}) {
    PipelineOptions o;
    edit(o.departure);
    EXPECT_NE(o.Validate().find("departure."), std::string::npos) << o.Validate();
    EXPECT_THROW(RunPipeline(Streams(5), o, nullptr), ConfigError);
  }
}

// ---------------------------------------------------------------------------
// The departure journal.

io::Observation2d Obs(TimeNs t, std::int64_t frame, double u) {
  io::Observation2d o;
  o.t = t;
  o.frame = frame;
  o.px = {u, 200.25};
  o.area_px = 40.5;
  o.bbox = {10, 20, 8, 6};
  o.sigma_px = 0.125;
  o.track = 3;
  o.fused = 1;
  return o;
}

fusion::FusedState StateAt(TimeNs t, double e) {
  fusion::FusedState s;
  s.t = t;
  s.p_enu_m = {e, 2000.5, 120.25};
  s.v_enu_mps = {1, 70, 4};
  s.p_cov_m2 = Eigen::Matrix3d::Identity() * 2.5;
  s.p_cov_m2(0, 1) = s.p_cov_m2(1, 0) = 0.5;
  s.v_cov = Eigen::Matrix3d::Identity() * 0.25;
  s.segment = 0;
  s.n_updates = 2;
  s.cameras = "master+remote";
  s.size_m = 38.5;
  return s;
}

// What a journal holds is what was put in, to the bit: the departure's
// start, its preroll and every observation and state after it; a line cut
// off by a power cut is not read, a damaged one ends the reading where it
// is and says where, and a finished journal is gone.
TEST(DepartureJournal, HoldsTheOpenDepartureAndReadsBackWhatWasWholeWhenCut) {
  testing::TempDir dir;
  const std::string path = (dir.path() / "j").string();
  const TimeNs t0 = 1'700'000'000 * kNsPerSecond;
  {
    DepartureJournal j(path, /*sync_every_s=*/0.0);
    std::vector<io::Track2d> preroll(2);
    preroll[0].camera = "master";
    preroll[1].camera = "remote";
    preroll[0].obs.push_back(Obs(t0 - kNsPerSecond, 1, 100.5));
    j.Start(4, t0, preroll);
    j.Observation(1, Obs(t0 + 10'000'000, 7, 300.75));
    j.State(StateAt(t0 + 20'000'000, 11.5));
    j.Observation(0, Obs(t0 + 30'000'000, 2, 101.5));
    j.State(StateAt(t0 + 40'000'000, 12.5));
  }  // a crash: no Finish
  std::string error;
  auto d = DepartureJournal::Recover(path, &error);
  ASSERT_TRUE(d.has_value());
  EXPECT_TRUE(error.empty()) << error;
  EXPECT_EQ(d->number, 4);
  EXPECT_EQ(d->end, DepartureEnd::kRecovered);
  ASSERT_EQ(d->tracks.size(), 2u);
  EXPECT_EQ(d->tracks[1].camera, "remote");
  ASSERT_EQ(d->tracks[0].obs.size(), 2u);
  const auto& o = d->tracks[0].obs[0];
  EXPECT_EQ(o.t, t0 - kNsPerSecond);
  EXPECT_EQ(o.px, Eigen::Vector2d(100.5, 200.25));
  EXPECT_EQ(o.bbox.width, 8);
  EXPECT_EQ(o.sigma_px, 0.125);
  EXPECT_EQ(o.track, 3);
  EXPECT_EQ(o.fused, 1);
  ASSERT_EQ(d->filtered.size(), 2u);
  EXPECT_EQ(d->filtered[1].p_enu_m, StateAt(0, 12.5).p_enu_m);
  EXPECT_EQ(d->filtered[1].p_cov_m2, StateAt(0, 12.5).p_cov_m2);
  EXPECT_EQ(d->filtered[1].cameras, "master+remote");
  EXPECT_EQ(d->first_state_t, t0 + 20'000'000);
  EXPECT_EQ(d->last_state_t, t0 + 40'000'000);

  // Cut in the middle of the last line: it is not read.
  const std::string text = testing::ReadFile(path);
  std::ofstream(path, std::ios::trunc) << text.substr(0, text.size() - 20);
  d = DepartureJournal::Recover(path, &error);
  ASSERT_TRUE(d.has_value());
  EXPECT_EQ(d->filtered.size(), 1u);
  EXPECT_TRUE(error.empty()) << error;
  // A damaged line: read up to it, and it is named.
  std::ofstream(path, std::ios::trunc) << text.substr(0, text.find('\n') + 1) << "{not json\n"
                                       << text.substr(text.find('\n') + 1);
  d = DepartureJournal::Recover(path, &error);
  ASSERT_TRUE(d.has_value());
  EXPECT_TRUE(d->filtered.empty());
  EXPECT_NE(error.find(path + ":2:"), std::string::npos) << error;
  DepartureJournal(path).Finish();
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_FALSE(DepartureJournal::Recover(path, &error).has_value());
}

// The recorder journals the departure it is told of; a new recorder on
// the same folder (the service restarted after a crash) writes it, marked
// recovered, with the observations from its preroll on and its states, no
// smoothed track, and removes the journal; a departure written ends its
// journal.
TEST(DepartureJournal, TheRecorderWritesTheDepartureACrashLeftOpen) {
  testing::TempDir dir;
  const auto& w = TheWorld();
  DepartureRecordOptions o;
  o.root = (dir.path() / "departures").string();
  o.site = &w.site;
  for (const char* name : {"master", "remote"}) {
    camera::CameraCalibration cal;
    cal.name = name;
    cal.image = w.image;
    cal.pinhole = (std::string(name) == "master" ? w.master : w.remote).params();
    cal.frame_origin = w.site.Frame().origin();
    o.calibrations.push_back(cal);
  }
  o.journal = true;
  o.preroll_s = 2.0;
  const TimeNs t0 = w.t_begin;
  {
    DepartureRecorder r(o);
    for (int i = 0; i < 100; ++i)
      r.OnObservation(i % 2, Obs(t0 - FromSeconds(5.0) + TimeNs{i} * 40'000'000, i, 100 + i));
    r.OnDepartureStart(1, t0);
    for (int i = 0; i < 30; ++i) {
      r.OnObservation(i % 2, Obs(t0 + TimeNs{i} * 33'000'000, 200 + i, 300 + i));
      r.OnState(StateAt(t0 + TimeNs{i} * 33'000'000, 10.0 + i));
    }
  }  // the crash
  ASSERT_TRUE(
      std::filesystem::exists(std::filesystem::path(o.root) / DepartureRecorder::kJournalName));
  DepartureRecorder again(o);
  ASSERT_FALSE(again.recovered().empty());
  EXPECT_FALSE(
      std::filesystem::exists(std::filesystem::path(o.root) / DepartureRecorder::kJournalName));
  const auto meta = nlohmann::json::parse(testing::ReadFile(again.recovered() + "/departure.json"));
  EXPECT_EQ(meta["end"], "recovered");
  EXPECT_EQ(meta["states"]["filtered"], 30);
  EXPECT_FALSE(std::filesystem::exists(again.recovered() + "/smoothed.csv"));
  // The preroll: 2 s before the first state (observations 40 ms apart, the
  // cameras alternating), then the 30 after.
  int preroll = 0, total = 0;
  for (const auto& cam : meta["cameras"]) total += cam["observations"].get<int>();
  for (int i = 0; i < 100; ++i) preroll += 5.0 - i * 0.04 <= 2.0 + 1e-9;
  EXPECT_EQ(total, preroll + 30);
  // A departure written ends its journal.
  again.OnDepartureStart(2, t0 + FromSeconds(60));
  again.OnState(StateAt(t0 + FromSeconds(60), 1.0));
  ASSERT_TRUE(
      std::filesystem::exists(std::filesystem::path(o.root) / DepartureRecorder::kJournalName));
  DepartureSession d;
  d.number = 2;
  d.first_state_t = d.last_state_t = t0 + FromSeconds(60);
  d.tracks.resize(2);
  d.tracks[0].camera = "master";
  d.tracks[1].camera = "remote";
  d.filtered = d.smoothed = {StateAt(t0 + FromSeconds(60), 1.0)};
  again.OnDeparture(d);
  EXPECT_FALSE(
      std::filesystem::exists(std::filesystem::path(o.root) / DepartureRecorder::kJournalName));
}

}  // namespace
}  // namespace deptrack::pipeline

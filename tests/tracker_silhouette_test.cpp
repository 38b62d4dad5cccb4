// Tests of the tracker's silhouette path (the background model, acquisition
// of a large slow target, following its silhouette) and of the measured
// centroid noise, on synthetic frames with exact truth: anti-aliased
// ellipses over a noisy background, and a 737 rendered at near range by the
// project's renderer.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "deptrack/camera/camera.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/io/tracks.hpp"
#include "deptrack/sim/aircraft.hpp"
#include "deptrack/sim/render.hpp"
#include "deptrack/track/tracker.hpp"
#include "support/support.hpp"

namespace deptrack::track {
namespace {

constexpr TimeNs kT0 = 1'374'838'153 * kNsPerSecond;
constexpr TimeNs kFramePeriodNs = kNsPerSecond / 30;

TimeNs FrameTime(std::int64_t i) { return kT0 + i * kFramePeriodNs; }

struct Ellipse {
  Eigen::Vector2d centre_px;
  double semi_major_px = 12.0;
  double semi_minor_px = 4.0;
  int gray = 70;
};

// A bright background with fresh-looking sensor noise (a bank of 17 noise
// images) and ellipses drawn anti-aliased at sub-pixel positions.
class Scene {
 public:
  explicit Scene(cv::Size size, int background = 170, double noise_sigma = 4.0) : size_(size) {
    cv::RNG rng(4321);
    for (int i = 0; i < 17; ++i) {
      cv::Mat m(size, CV_8UC1);
      rng.fill(m, cv::RNG::NORMAL, background, noise_sigma);
      bank_.push_back(m);
    }
  }
  video::Frame Render(std::int64_t index, const std::vector<Ellipse>& shapes,
                      double brightness_offset = 0.0) const {
    video::Frame f;
    f.index = index;
    f.utc = FrameTime(index);
    f.mono_ns = index * kFramePeriodNs;
    f.plane = bank_[static_cast<std::size_t>((index * 7) % 17)].clone();
    constexpr int kShift = 8;
    constexpr double kScale = 1 << kShift;
    for (const Ellipse& e : shapes) {
      cv::ellipse(f.plane,
                  cv::Point(static_cast<int>(std::lround(e.centre_px.x() * kScale)),
                            static_cast<int>(std::lround(e.centre_px.y() * kScale))),
                  cv::Size(static_cast<int>(std::lround(e.semi_major_px * kScale)),
                           static_cast<int>(std::lround(e.semi_minor_px * kScale))),
                  0.0, 0.0, 360.0, cv::Scalar(e.gray), cv::FILLED, cv::LINE_AA, kShift);
    }
    if (brightness_offset != 0.0) f.plane.convertTo(f.plane, CV_8UC1, 1.0, brightness_offset);
    return f;
  }
  camera::ImageSize image() const { return {size_.width, size_.height}; }

 private:
  cv::Size size_;
  std::vector<cv::Mat> bank_;
};

TrackerOptions Anywhere() {
  TrackerOptions o;
  o.start_region = StartRegion::kFullFrame;
  return o;
}

// The tracker as it was before the silhouette path: no background model,
// the silhouette measured only around a difference blob.
TrackerOptions DifferenceOnly() {
  TrackerOptions o = Anywhere();
  o.background = false;
  o.silhouette_follow = false;
  return o;
}

struct FeedRun {
  std::vector<io::Observation2d> obs;
  int detected_after = 0;  // kDetected observations from frame `from` on
};

// Feeds frames [0, n); `shapes(i)` is what frame i shows, `truth(t)` where
// the target is at time t. Counts detections from frame `from` on.
FeedRun Feed(
    Tracker& tracker, const Scene& scene, int n, int from,
    const std::function<std::vector<Ellipse>(int)>& shapes,
    const std::function<double(int)>& offset = [](int) { return 0.0; }) {
  FeedRun run;
  for (int i = 0; i < n; ++i) {
    const auto o = tracker.Process(scene.Render(i, shapes(i), offset(i)));
    if (!o) continue;
    run.obs.push_back(*o);
    if (o->state == io::DetectionState::kDetected && o->frame >= from) ++run.detected_after;
  }
  return run;
}

// A 300 × 50 px aircraft creeping 0.1 px per frame, shown from frame 10 on
// (the background model first sees the empty scene, as the service does
// between departures).
constexpr int kAppears = 10;
const Eigen::Vector2d kSlowStart{250.0, 240.0};
const Eigen::Vector2d kSlowVelocity{0.1, -0.02};  // px per frame
Eigen::Vector2d SlowAt(TimeNs t) {
  const double frames = static_cast<double>(t - kT0) / static_cast<double>(kFramePeriodNs);
  return kSlowStart + kSlowVelocity * frames;
}
std::vector<Ellipse> SlowTarget(int i) {
  if (i < kAppears) return {};
  return {Ellipse{SlowAt(FrameTime(i)), 150.0, 25.0, 70}};
}

TEST(SilhouettePath, AcquiresAndFollowsALargeSlowTarget) {
  const Scene scene({640, 480});
  constexpr int kFrames = 300;
  constexpr int kFrom = kAppears + 10;  // acquisition takes M = 4 of N = 6 frames, and a few more

  Tracker before(scene.image(), DifferenceOnly());
  const FeedRun old = Feed(before, scene, kFrames, kFrom, SlowTarget);

  Tracker tracker(scene.image(), Anywhere());
  const FeedRun run = Feed(tracker, scene, kFrames, kFrom, SlowTarget);
  const double fraction_before = old.detected_after / static_cast<double>(kFrames - kFrom);
  const double fraction = run.detected_after / static_cast<double>(kFrames - kFrom);
  std::printf("300x50 px target at 0.1 px/frame: detected %.3f of frames (difference only: %.3f)\n",
              fraction, fraction_before);

  EXPECT_EQ(tracker.stats().tracks_started, 1);
  EXPECT_EQ(tracker.stats().tracks_dropped, 0);
  EXPECT_TRUE(tracker.tracking());
  EXPECT_GT(tracker.stats().background_candidates, 0);
  EXPECT_GT(fraction, 0.97);
  EXPECT_GE(fraction, fraction_before);
  double worst = 0;
  for (const auto& o : run.obs) {
    // Every observation is stamped at its own frame's time.
    EXPECT_EQ(o.t, FrameTime(o.frame));
    if (o.state != io::DetectionState::kDetected) continue;
    worst = std::max(worst, (o.px - SlowAt(o.t)).norm());
    EXPECT_NEAR(o.area_px, M_PI * 150 * 25, 0.1 * M_PI * 150 * 25);
  }
  EXPECT_LT(worst, 0.3);
  // The measured noise of a 300-px silhouette's centroid is far below the
  // assumed 0.5 px; it is reported, bounded below by min_noise_px.
  const auto& last = run.obs.back();
  EXPECT_GE(last.sigma_px, TrackerOptions{}.min_noise_px);
  EXPECT_LT(last.sigma_px, 0.1);
}

// The same target already in view when the tracker starts: the model first
// holds the target itself, and finds it only as the target creeps off its
// first position (the difference at k = frame_gap finds nothing).
TEST(SilhouettePath, AcquiresALargeSlowTargetInViewFromTheStart) {
  const Scene scene({640, 480});
  constexpr int kFrames = 400, kFrom = 200;
  const auto shapes = [](int i) {
    return std::vector{Ellipse{SlowAt(FrameTime(i)), 150.0, 25.0, 70}};
  };
  Tracker before(scene.image(), DifferenceOnly());
  const FeedRun old = Feed(before, scene, kFrames, kFrom, shapes);
  Tracker tracker(scene.image(), Anywhere());
  const FeedRun run = Feed(tracker, scene, kFrames, kFrom, shapes);
  const double fraction_before = old.detected_after / static_cast<double>(kFrames - kFrom);
  const double fraction = run.detected_after / static_cast<double>(kFrames - kFrom);
  std::printf(
      "in view from frame 0: detected %.3f of frames %d-%d (difference only: %.3f); "
      "first detection at frame %lld\n",
      fraction, kFrom, kFrames - 1, fraction_before,
      run.obs.empty() ? -1LL : static_cast<long long>(run.obs.front().frame));
  EXPECT_GT(fraction, 0.97);
  EXPECT_GE(fraction, fraction_before);
  // Known limit: around acquisition (frames 77-82 here) a detection may be
  // a part of the silhouette (>100 px off); from frame 100 on all are right.
  int outliers = 0;
  for (const auto& o : run.obs) {
    if (o.state != io::DetectionState::kDetected) continue;
    const double err = (o.px - SlowAt(o.t)).norm();
    if (o.frame >= 100) {
      EXPECT_LT(err, 0.3) << "frame " << o.frame;
    } else if (err > 0.3) {
      ++outliers;
    }
  }
  std::printf("detections off by more than 0.3 px before frame 100: %d\n", outliers);
  EXPECT_LE(outliers, 3);
}

TEST(SilhouettePath, AStationaryLargeObjectDoesNotStartATrack) {
  // Something large appears and stays (a vehicle parks, a hangar door
  // opens): foreground against the model, but it does not move.
  const Scene scene({640, 480});
  Tracker tracker(scene.image(), Anywhere());
  const FeedRun run = Feed(tracker, scene, 120, 0, [](int i) {
    return i < kAppears ? std::vector<Ellipse>{}
                        : std::vector<Ellipse>{Ellipse{{300.0, 250.0}, 120.0, 30.0, 60}};
  });
  EXPECT_EQ(tracker.stats().tracks_started, 0);
  EXPECT_TRUE(run.obs.empty());
  EXPECT_GT(tracker.stats().background_candidates, 0);  // it was looked at, and refused
  EXPECT_GT(tracker.stats().rejected_candidates, 0);
}

TEST(SilhouettePath, AnIlluminationStepStartsNothingAndDoesNotStealTheTrack) {
  const Scene scene({640, 480});
  // Without a target: a global step of -35 grey levels is removed as the
  // frame-wide offset, so the whole frame is not foreground.
  Tracker empty(scene.image(), Anywhere());
  const FeedRun none = Feed(
      empty, scene, 80, 0, [](int) { return std::vector<Ellipse>{}; },
      [](int i) { return i >= 30 ? -35.0 : 0.0; });
  EXPECT_TRUE(none.obs.empty());
  EXPECT_EQ(empty.stats().tracks_started, 0);

  // With the slow target: the step at frame 100 does not lose it.
  Tracker tracker(scene.image(), Anywhere());
  const FeedRun run =
      Feed(tracker, scene, 200, 0, SlowTarget, [](int i) { return i >= 100 ? 30.0 : 0.0; });
  EXPECT_EQ(tracker.stats().tracks_started, 1);
  EXPECT_TRUE(tracker.tracking());
  int detected_after_step = 0;
  for (const auto& o : run.obs) {
    if (o.state != io::DetectionState::kDetected) continue;
    EXPECT_LT((o.px - SlowAt(o.t)).norm(), 0.5) << "frame " << o.frame;
    if (o.frame >= 100) ++detected_after_step;
  }
  EXPECT_GT(detected_after_step, 95);
}

TEST(SilhouettePath, ABirdCrossingDoesNotStealTheSlowTarget) {
  const Scene scene({640, 480});
  Tracker tracker(scene.image(), Anywhere());
  // A bird flies across below the aircraft's silhouette at 6 px per frame
  // from frame 60 to 140, through the tracking window.
  const auto shapes = [](int i) {
    std::vector<Ellipse> s = SlowTarget(i);
    if (i >= 60 && i < 140) s.push_back(Ellipse{{40.0 + 6.0 * (i - 60), 285.0}, 4.0, 2.5, 60});
    return s;
  };
  const FeedRun run = Feed(tracker, scene, 200, 0, shapes);
  EXPECT_EQ(tracker.stats().tracks_started, 1);
  EXPECT_EQ(tracker.stats().tracks_dropped, 0);
  for (const auto& o : run.obs) {
    EXPECT_LT((o.px - SlowAt(o.t)).norm(), 0.5) << "frame " << o.frame;
  }
}

TEST(CentroidNoise, EstimatesTheNoiseOfAConstantVelocitySequence) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> noise(0.0, 0.2);
  CentroidNoise n;
  TimeNs t = kT0;
  for (int i = 0; i < 2000; ++i) {
    // Uneven spacing (one or two frames), constant velocity.
    t += (i % 3 == 0 ? 2 : 1) * kFramePeriodNs;
    const double s = ToSeconds(t - kT0);
    const Eigen::Vector2d truth(100 + 45.0 * s, 200 - 3.0 * s);
    n.Add(t, truth + Eigen::Vector2d(noise(rng), noise(rng)), 0.2);
    if (i < 3) {
      EXPECT_EQ(n.sigma_px(), 0.0);  // not known yet
    }
  }
  EXPECT_NEAR(n.sigma_px(), 0.2, 0.03);
  // A gap restarts the triple (no second difference spans it) but keeps the
  // estimate.
  const int before = n.samples();
  n.Add(t + 10 * kNsPerSecond, {0, 0}, 0.2);
  EXPECT_EQ(n.samples(), before);
  EXPECT_NEAR(n.sigma_px(), 0.2, 0.03);
}

// Feeds n measurements of a target with constant acceleration, with noise
// from `next_noise`, to both estimators; their final sigmas.
template <class Noise>
std::pair<double, double> Estimate(int n, Noise&& next_noise) {
  CentroidNoise white;
  LongRunNoise long_run;
  TimeNs t = kT0;
  for (int i = 0; i < n; ++i) {
    t += (i % 5 == 0 ? 2 : 1) * kFramePeriodNs;  // a dropped frame now and then
    const double s = ToSeconds(t - kT0);
    const Eigen::Vector2d truth(100 + 45.0 * s + 3.0 * s * s, 200 - 3.0 * s - 1.0 * s * s);
    const Eigen::Vector2d px = truth + next_noise();
    white.Add(t, px, 0.2);
    long_run.Add(t, px, 1.0);
  }
  return {white.sigma_px(), long_run.sigma_px()};
}

TEST(LongRunNoise, IsTheWhiteNoiseSigmaForWhiteNoise) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, 0.3);
  const auto [white, long_run] =
      Estimate(6000, [&] { return Eigen::Vector2d(noise(rng), noise(rng)); });
  EXPECT_NEAR(white, 0.3, 0.05);
  EXPECT_NEAR(long_run, 0.3, 0.08);
  // Unknown until three differences of four blocks: 6 blocks.
  LongRunNoise n;
  for (int i = 0; i < 6 * LongRunNoise::kBlock - 1; ++i) n.Add(kT0 + i * kFramePeriodNs, {0, 0}, 1);
  EXPECT_EQ(n.sigma_px(), 0.0);
}

TEST(LongRunNoise, CoversNoiseCorrelatedFromFrameToFrameThatSecondDifferencesMiss) {
  // AR(1) noise, correlation 0.8 from one measurement to the next: marginal
  // sigma 0.5 px, long-run sigma 0.5·sqrt((1 + 0.8) / (1 - 0.8)) = 1.5 px.
  // A filter averaging N such measurements as independent with the
  // frame-to-frame figure would claim an error several times too small.
  std::mt19937_64 rng(8);
  const double rho = 0.8, marginal = 0.5;
  std::normal_distribution<double> drive(0.0, marginal * std::sqrt(1 - rho * rho));
  Eigen::Vector2d e(0, 0);
  const auto [white, long_run] = Estimate(12000, [&] {
    e = rho * e + Eigen::Vector2d(drive(rng), drive(rng));
    return e;
  });
  EXPECT_LT(white, 0.5 * marginal);
  // Blocks of 24 hold 2.7 correlation lengths: their means are a little
  // correlated and the third difference sees 1.23 px on average (a
  // simulation of 300000 samples), not quite 1.5.
  EXPECT_NEAR(long_run, 1.23, 0.2);
  EXPECT_GT(long_run, 4.0 * white);
  // A gap longer than max_gap_s starts the blocks again, keeping the estimate.
  LongRunNoise n;
  for (int i = 0; i < 7 * LongRunNoise::kBlock; ++i)
    n.Add(kT0 + i * kFramePeriodNs, Eigen::Vector2d(i % 2, 0), 1.0);
  const double before = n.sigma_px();
  EXPECT_GT(before, 0.0);
  n.Add(kT0 + 100 * kNsPerSecond, {0, 0}, 1.0);
  EXPECT_EQ(n.sigma_px(), before);
}

// The reported sigma_px follows the centroid noise the frames really have:
// the target's centre jitters by a known Gaussian amount each frame, and the
// RMS error of the detections against the jitter-free truth is what sigma_px
// should say.
TEST(SilhouettePath, ReportsTheCentroidNoiseItMeasures) {
  const Scene scene({640, 480});
  for (const double jitter_px : {0.0, 0.15, 0.4}) {
    std::mt19937_64 rng(11);
    std::normal_distribution<double> jitter(0.0, 1.0);
    std::vector<Eigen::Vector2d> offsets;
    for (int i = 0; i < 240; ++i) offsets.emplace_back(jitter(rng), jitter(rng));
    const Eigen::Vector2d start(60.0, 300.0), velocity(1.5, -0.1);
    const auto truth = [&](TimeNs t) {
      return start + velocity * (static_cast<double>(t - kT0) / kFramePeriodNs);
    };
    Tracker tracker(scene.image(), TrackerOptions{});
    const FeedRun run = Feed(tracker, scene, 240, 0, [&](int i) {
      return std::vector{Ellipse{truth(FrameTime(i)) + jitter_px * offsets[i], 12.0, 4.0, 70}};
    });
    ASSERT_EQ(tracker.stats().tracks_started, 1);
    double sum2 = 0, sum_sigma = 0;
    int n = 0;
    for (const auto& o : run.obs) {
      if (o.state != io::DetectionState::kDetected || o.frame < 60) continue;
      const Eigen::Vector2d e = o.px - truth(o.t);
      sum2 += 0.5 * e.squaredNorm();
      sum_sigma += o.sigma_px;
      ++n;
    }
    ASSERT_GT(n, 100);
    const double rms = std::sqrt(sum2 / n), reported = sum_sigma / n;
    std::printf("jitter %.2f px: RMS error per axis %.3f px, mean reported sigma_px %.3f px\n",
                jitter_px, rms, reported);
    EXPECT_GE(reported, TrackerOptions{}.min_noise_px);
    if (jitter_px > 0) {
      EXPECT_GT(reported, 0.75 * rms);
      EXPECT_LT(reported, 1.33 * rms);
    } else {
      EXPECT_LT(reported, 0.1);  // not the assumed 0.5 px
    }
  }
}

// A near-range installation: 1920×1080, f = 1800 px, a 737 climbing away
// from 300 m to 650 m just beside the camera, ~215 to ~100 px wide, moving
// ~0.8 px per frame, against the sky.
TEST(SilhouettePath, FollowsARenderedNearRange737) {
  camera::PinholeParams p;
  p.position_enu_m = {0, 0, 2};
  p.attitude = {0.0, 4.0, 0.0};
  p.focal_px = 1800;
  p.principal_point_px = {960, 540};
  const camera::Pinhole cam(p);
  const camera::ImageSize size{1920, 1080};
  sim::RenderOptions ro;
  ro.noise_sigma_gray = 2.0;
  const sim::SceneRenderer renderer(cam, size, ro);
  const auto type = sim::AircraftByName("737");
  std::mt19937_64 rng(17);
  constexpr int kFrames = 150;
  constexpr int kEmpty = 10;
  const Eigen::Vector3d start(-35.0, 300.0, 20.0), v(0.0, 75.0, 5.0);  // m, m/s
  std::vector<cv::Mat> planes;
  std::vector<sim::FrameTruth> truths;
  for (int i = 0; i < kFrames; ++i) {
    sim::SceneState s;
    s.t = FrameTime(i);
    s.video_time_s = i / 30.0;
    s.aircraft = type;
    if (i >= kEmpty) {
      const double dt = (i - kEmpty) / 30.0;
      s.pose = sim::AircraftPose{start + v * dt, v, v.normalized()};
    }
    const auto f = renderer.Render(s, rng);
    cv::Mat green;
    cv::extractChannel(f.image, green, 1);
    planes.push_back(green);
    truths.push_back(f.truth);
    if (i == kEmpty) cv::imwrite("/tmp/deptrack_near_737.png", f.image);
  }
  const auto first = truths[kEmpty], last = truths.back();
  std::printf(
      "737 from %.0f m to %.0f m, centroid (%.1f, %.1f) -> (%.1f, %.1f) px, area %.0f -> %.0f px\n",
      first.range_m, last.range_m, first.centroid_px.x(), first.centroid_px.y(),
      last.centroid_px.x(), last.centroid_px.y(), first.area_px, last.area_px);

  const auto run = [&](const TrackerOptions& o, double* worst) {
    Tracker tracker(size, o);
    int detected = 0, whole = 0;
    *worst = 0;
    for (int i = 0; i < kFrames; ++i) {
      video::Frame f;
      f.index = i;
      f.utc = FrameTime(i);
      f.plane = planes[static_cast<std::size_t>(i)];
      const auto obs = tracker.Process(f);
      const auto& truth = truths[static_cast<std::size_t>(i)];
      if (i < kEmpty + 10 || !truth.whole) continue;
      ++whole;
      if (!obs || obs->state != io::DetectionState::kDetected || obs->t != f.utc) continue;
      ++detected;
      *worst = std::max(*worst, (obs->px - truth.centroid_px).norm());
    }
    return whole > 0 ? static_cast<double>(detected) / whole : 0.0;
  };
  double worst_before = 0, worst = 0;
  const double before = run(DifferenceOnly(), &worst_before);
  const double after = run(Anywhere(), &worst);
  std::printf(
      "near-range 737: detected %.3f of whole-in-view frames, worst %.2f px "
      "(difference only: %.3f, worst %.2f px)\n",
      after, worst, before, worst_before);
  EXPECT_GT(after, 0.95);
  EXPECT_LT(worst, 1.0);
}

// The reported noise survives the 2-D track CSV; a bad sigma_px cell is a
// per-line error naming the column, and files without the column still read.
TEST(SilhouettePath, SigmaPxIsWrittenAndReadInTheTrackCsv) {
  testing::TempDir dir;
  io::Track2d track;
  track.camera = "master";
  io::Observation2d a;
  a.t = FrameTime(1);
  a.frame = 1;
  a.px = {100.25, 200.5};
  a.area_px = 900;
  a.sigma_px = 0.0312;
  io::Observation2d b = a;
  b.t = FrameTime(2);
  b.frame = 2;
  b.sigma_px = 0.0;  // unknown: an empty cell
  track.obs = {a, b};
  const std::string path = (dir.path() / "m.csv").string();
  io::WriteTrack2dCsv(path, track);
  const auto back = io::ReadTrack2dCsv(path, "master");
  ASSERT_TRUE(back.rejected.empty());
  ASSERT_EQ(back.value.obs.size(), 2u);
  EXPECT_NEAR(back.value.obs[0].sigma_px, 0.0312, 1e-9);
  EXPECT_EQ(back.value.obs[1].sigma_px, 0.0);

  const auto bad = io::ParseTrack2dCsv(
      "utc,frame,u_px,v_px,area_px,state,sigma_px\n"
      "11:29:13.0,1,100,200,30,detected,0.1\n"
      "11:29:13.1,2,100,200,30,detected,-0.5\n"
      "11:29:13.2,3,100,200,30,detected,abc\n",
      "t.csv", "m");
  ASSERT_EQ(bad.value.obs.size(), 1u);
  EXPECT_NEAR(bad.value.obs[0].sigma_px, 0.1, 1e-12);
  ASSERT_EQ(bad.rejected.size(), 2u);
  for (const auto& d : bad.rejected) {
    EXPECT_NE(d.str().find("t.csv:"), std::string::npos) << d.str();
    EXPECT_NE(d.str().find("sigma_px"), std::string::npos) << d.str();
  }
  const auto old =
      io::ParseTrack2dCsv("utc,frame,u_px,v_px,area_px\n11:29:13,1,100,200,30\n", "o.csv", "m");
  ASSERT_EQ(old.value.obs.size(), 1u);
  EXPECT_EQ(old.value.obs[0].sigma_px, 0.0);
}

// ---------------------------------------------------------------------------
// MeasureSilhouette on its own: a frame composed from an exact coverage map
// (an ellipse drawn at 16x and area-averaged down), so the truth is the
// coverage-weighted centroid.

struct Composed {
  cv::Mat plane;
  Eigen::Vector2d centroid_px{0, 0};
  double area_px = 0;
};

// `background(x, y)` and `shade(x, y)` are grey levels; the ellipse covers
// (centre, semi-axes) and is shaded by `shade` where it covers.
Composed Compose(cv::Size size, const Eigen::Vector2d& centre, double a, double b,
                 const std::function<double(int, int)>& background,
                 const std::function<double(int, int)>& shade, double noise_sigma,
                 std::uint64_t noise_seed = 99) {
  constexpr int kSuper = 16;
  cv::Mat big = cv::Mat::zeros(size.height * kSuper, size.width * kSuper, CV_8UC1);
  cv::ellipse(big,
              cv::Point(static_cast<int>(std::lround((centre.x() + 0.5) * kSuper - 0.5)),
                        static_cast<int>(std::lround((centre.y() + 0.5) * kSuper - 0.5))),
              cv::Size(static_cast<int>(std::lround(a * kSuper)),
                       static_cast<int>(std::lround(b * kSuper))),
              0.0, 0.0, 360.0, cv::Scalar(255), cv::FILLED);
  cv::Mat coverage;
  cv::resize(big, coverage, size, 0, 0, cv::INTER_AREA);
  coverage.convertTo(coverage, CV_64F, 1.0 / 255.0);
  cv::RNG rng(noise_seed);
  Composed c;
  c.plane.create(size, CV_8UC1);
  double sw = 0, sx = 0, sy = 0;
  for (int y = 0; y < size.height; ++y) {
    for (int x = 0; x < size.width; ++x) {
      const double w = coverage.at<double>(y, x);
      const double v = (1 - w) * background(x, y) + w * shade(x, y) + rng.gaussian(noise_sigma);
      c.plane.at<std::uint8_t>(y, x) = cv::saturate_cast<std::uint8_t>(v);
      if (w <= 0) continue;
      sw += w;
      sx += w * x;
      sy += w * y;
    }
  }
  if (sw > 0) c.centroid_px = {sx / sw, sy / sw};
  c.area_px = sw;
  return c;
}

TEST(MeasureSilhouette, GrowsFromAWingTipsBoxToTheWholeSilhouette) {
  // A 300 x 24 px silhouette; the box the caller gives is 10 px at its right
  // end (where a sideways difference blob lies).
  const Composed c = Compose(
      {640, 480}, {320.3, 240.6}, 150.0, 12.0, [](int, int) { return 180.0; },
      [](int, int) { return 80.0; }, 3.0);
  const auto s = MeasureSilhouette(c.plane, {460, 234, 10, 12}, 8, 4.0, 6.0);
  ASSERT_TRUE(s.has_value());
  EXPECT_LT((s->px - c.centroid_px).norm(), 0.2);
  EXPECT_NEAR(s->area_px, c.area_px, 0.05 * c.area_px);
  EXPECT_LE(s->bbox.x, 172);
  EXPECT_GE(s->bbox.x + s->bbox.width, 468);
}

TEST(MeasureSilhouette, AcrossALevelHorizonAndInBothTones) {
  // Sky (200) above row 240, ground (60) below; the silhouette (130) is
  // darker than the sky and brighter than the ground, half on each.
  const auto horizon = [](int, int y) { return y < 240 ? 200.0 : 60.0; };
  const Composed c = Compose(
      {640, 480}, {300.4, 239.7}, 60.0, 14.0, horizon, [](int, int) { return 130.0; }, 2.0);
  // From the last silhouette's box, as a running track gives it. (From a
  // box on a part of it, the border's profile shows it at a level between
  // the sky's and the ground's, which is also what a ramp of the
  // background looks like: that part is then taken for background.)
  const auto s = MeasureSilhouette(c.plane, {240, 225, 122, 30}, 8, 4.0, 6.0);
  ASSERT_TRUE(s.has_value());
  EXPECT_LT((s->px - c.centroid_px).norm(), 0.3);
  EXPECT_NEAR(s->area_px, c.area_px, 0.08 * c.area_px);
}

TEST(MeasureSilhouette, JoinsTheTwoTonesOfALowSunSilhouette) {
  // Shaded from 240 at its top to 90 at its bottom over a sky of 170: a
  // band across its middle departs from the sky by less than the threshold.
  // Measured from a box around its bright top only. (A box on a part of
  // the bright top whose window's sides all cross the bright part shows the
  // same border as a horizon with a bright ground below: that part is then
  // taken for background and only the top's cap is found.)
  const Eigen::Vector2d centre{320.2, 240.3};
  const Composed c = Compose(
      {640, 480}, centre, 30.0, 40.0, [](int, int) { return 170.0; },
      [&](int, int y) { return 165.0 - 75.0 * (y - centre.y()) / 40.0; }, 2.0);
  const auto s = MeasureSilhouette(c.plane, {294, 199, 52, 36}, 8, 4.0, 6.0);
  ASSERT_TRUE(s.has_value());
  EXPECT_GE(s->bbox.y + s->bbox.height, 275);  // reaches the dark bottom
  EXPECT_LT((s->px - c.centroid_px).norm(), 1.5);
}

TEST(MeasureSilhouette, ASilhouetteCutByTheImageEdgeIsRefused) {
  const Composed c = Compose(
      {640, 480}, {5.0, 240.0}, 40.0, 10.0, [](int, int) { return 180.0; },
      [](int, int) { return 80.0; }, 3.0);
  EXPECT_FALSE(MeasureSilhouette(c.plane, {20, 235, 10, 10}, 8, 4.0, 6.0).has_value());
}

// Blotchy grass below a level horizon at row 240, a plain sky above.
double SkyOverGrass(int x, int y) {
  if (y < 240) return 190.0;
  return 100.0 + 22.0 * std::sin(x / 7.3) * std::cos(y / 5.1) +
         14.0 * std::sin((x + 2.0 * y) / 11.0);
}

TEST(MeasureSilhouette, AgainstAReferenceOnTexturedGroundAcrossTheHorizon) {
  // A dark 737-like silhouette sitting on the horizon, its lower half in
  // front of the grass. The window's border alone cannot tell the grass
  // inside the window from the aircraft; the scene without the aircraft
  // (another frame's noise) can.
  const Composed c = Compose(
      {640, 480}, {300.4, 243.7}, 70.0, 12.0, SkyOverGrass, [](int, int) { return 55.0; }, 2.0);
  const Composed scene = Compose(
      {640, 480}, {-1000.0, -1000.0}, 1.0, 1.0, SkyOverGrass, [](int, int) { return 55.0; }, 2.0,
      7);
  const io::PixelBox box{228, 230, 146, 28};
  const auto with = MeasureSilhouette(c.plane, box, 8, 4.0, 6.0, scene.plane);
  ASSERT_TRUE(with.has_value());
  EXPECT_LT((with->px - c.centroid_px).norm(), 0.3);
  // Where the grass is as dark as the aircraft, it does not show.
  EXPECT_NEAR(with->area_px, c.area_px, 0.15 * c.area_px);
  // The border alone: no silhouette, or one off by more than a pixel.
  const auto without = MeasureSilhouette(c.plane, box, 8, 4.0, 6.0);
  if (without) {
    EXPECT_GT((without->px - c.centroid_px).norm(), 1.0);
  }
}

TEST(MeasureSilhouette, AReferenceOfAnotherSizeIsAnInputError) {
  const Composed c = Compose(
      {640, 480}, {320.0, 240.0}, 20.0, 5.0, [](int, int) { return 180.0; },
      [](int, int) { return 80.0; }, 2.0);
  const cv::Mat small(240, 320, CV_8UC1, cv::Scalar(180));
  EXPECT_THROW(MeasureSilhouette(c.plane, {300, 235, 40, 10}, 8, 4.0, 6.0, small), InputError);
}

}  // namespace
}  // namespace deptrack::track

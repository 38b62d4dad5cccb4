// Tests of the per-camera tracker on synthetic frames: a dark anti-aliased
// ellipse (the aircraft) moving over a noisy bright background, with birds,
// occlusions and illumination steps drawn in. Truth is the ellipse centre as
// a function of time, so every observation is checked at its own stamp.
#include "deptrack/track/tracker.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>
#include <sstream>

#include "deptrack/core/error.hpp"
#include "deptrack/video/source.hpp"
#include "deptrack/video/stamps.hpp"
#include "support/clip.hpp"
#include "support/support.hpp"

namespace deptrack::track {
namespace {

constexpr TimeNs kT0 = 1'374'838'153 * kNsPerSecond;  // 2013-07-26, a dissertation day
constexpr TimeNs kFramePeriodNs = kNsPerSecond / 30;

// A shape moving at constant velocity: centre(t) = start + velocity × frames.
struct MovingEllipse {
  Eigen::Vector2d start_px;
  Eigen::Vector2d velocity_px_per_frame;
  double semi_major_px = 12.0;
  double semi_minor_px = 4.0;
  int gray = 70;
  Eigen::Vector2d At(TimeNs t) const {
    const double frames = static_cast<double>(t - kT0) / static_cast<double>(kFramePeriodNs);
    return start_px + velocity_px_per_frame * frames;
  }
};

// Renders frames: a bright background with fresh-looking sensor noise (a
// bank of 17 noise images, so frames k apart never share noise for k < 17)
// and any number of ellipses drawn anti-aliased at sub-pixel positions.
class Scene {
 public:
  explicit Scene(cv::Size size, int background = 170, double noise_sigma = 4.0) : size_(size) {
    cv::RNG rng(12345);
    for (int i = 0; i < 17; ++i) {
      cv::Mat m(size, CV_8UC1);
      rng.fill(m, cv::RNG::NORMAL, background, noise_sigma);
      bank_.push_back(m);
    }
  }
  video::Frame Render(std::int64_t index, const std::vector<MovingEllipse>& shapes,
                      double brightness_offset = 0.0) const {
    video::Frame f;
    f.index = index;
    f.utc = kT0 + index * kFramePeriodNs;
    f.mono_ns = index * kFramePeriodNs;
    f.plane = bank_[static_cast<std::size_t>((index * 7) % 17)].clone();
    constexpr int kShift = 8;  // sub-pixel bits of cv::ellipse
    constexpr double kScale = 1 << kShift;
    for (const MovingEllipse& e : shapes) {
      const Eigen::Vector2d c = e.At(f.utc);
      cv::ellipse(f.plane,
                  cv::Point(static_cast<int>(std::lround(c.x() * kScale)),
                            static_cast<int>(std::lround(c.y() * kScale))),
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

struct FeedResult {
  std::vector<io::Observation2d> obs;
  std::vector<std::int64_t> processed;  // frame index of each observation's Process call
};

// Feeds frames [0, n) and collects the observations. `shapes_at(i)` gives
// the shapes drawn in frame i, `offset_at(i)` its brightness offset.
FeedResult Feed(
    Tracker& tracker, const Scene& scene, int n,
    const std::function<std::vector<MovingEllipse>(int)>& shapes_at,
    const std::function<double(int)>& offset_at = [](int) { return 0.0; }) {
  FeedResult run;
  for (int i = 0; i < n; ++i) {
    const auto o = tracker.Process(scene.Render(i, shapes_at(i), offset_at(i)));
    if (o) {
      run.obs.push_back(*o);
      run.processed.push_back(i);
    }
  }
  return run;
}

const MovingEllipse kAircraft{{60.0, 300.0}, {1.5, -0.1}};

TEST(Tracker, DetectsAMovingBlobAndLocatesItsCentroid) {
  const Scene scene({640, 480});
  Tracker tracker(scene.image(), TrackerOptions{});
  const FeedResult run = Feed(tracker, scene, 120, [](int) { return std::vector{kAircraft}; });
  ASSERT_TRUE(tracker.tracking());
  EXPECT_EQ(tracker.stats().tracks_started, 1);
  EXPECT_EQ(tracker.stats().frames, 120);
  // Confirmed after M of N frames, then one detection per frame.
  ASSERT_GT(run.obs.size(), 100u);
  EXPECT_LT(run.processed.front(), 4 + 6 + 1);
  double sum2 = 0;
  int detected = 0;
  for (const auto& o : run.obs) {
    ASSERT_EQ(o.state, io::DetectionState::kDetected);
    const Eigen::Vector2d truth = kAircraft.At(o.t);
    const double err = (o.px - truth).norm();
    EXPECT_LT(err, 0.5) << "frame " << o.frame;
    sum2 += err * err;
    ++detected;
    // The box holds both lobes of the difference blob around the centroid.
    EXPECT_LE(o.bbox.x, o.px.x());
    EXPECT_GE(o.bbox.x + o.bbox.width, o.px.x());
    EXPECT_LE(o.bbox.y, o.px.y());
    EXPECT_GE(o.bbox.y + o.bbox.height, o.px.y());
    EXPECT_GT(o.area_px, 12.0);
  }
  EXPECT_LT(std::sqrt(sum2 / detected), 0.2);
  EXPECT_EQ(tracker.stats().detections, detected);
  EXPECT_EQ(tracker.stats().coasted, 0);
}

TEST(Tracker, StampsTheMidpointOfTheTwoFramesWithoutBias) {
  const Scene scene({640, 480});
  TrackerOptions o;
  o.silhouette = false;  // the difference blob's own measurement and stamp
  o.adaptive_gap = false;
  o.frame_gap = 4;
  const MovingEllipse fast{{40.0, 250.0}, {2.0, 0.0}};
  Tracker tracker(scene.image(), o);
  const FeedResult run = Feed(tracker, scene, 150, [&](int) { return std::vector{fast}; });
  ASSERT_GT(run.obs.size(), 120u);
  double along_mid = 0, along_newer = 0;
  for (std::size_t i = 0; i < run.obs.size(); ++i) {
    const auto& obs = run.obs[i];
    // frame = the newer frame of the pair, t = midpoint of the pair's stamps.
    EXPECT_EQ(obs.frame, run.processed[i]);
    const TimeNs newer = kT0 + obs.frame * kFramePeriodNs;
    const TimeNs older = kT0 + (obs.frame - 4) * kFramePeriodNs;
    EXPECT_EQ(obs.t, older + (newer - older) / 2);
    along_mid += obs.px.x() - fast.At(obs.t).x();
    along_newer += obs.px.x() - fast.At(newer).x();
  }
  along_mid /= static_cast<double>(run.obs.size());
  along_newer /= static_cast<double>(run.obs.size());
  EXPECT_LT(std::abs(along_mid), 0.1);
  // The test would see the bias of stamping at the newer frame: half the
  // motion over k frames, 4 px here.
  EXPECT_NEAR(along_newer, -4.0, 0.1);
}

TEST(Tracker, GrowsTheFrameGapForASlowBlobAndShrinksItForAFastOne) {
  const Scene scene({640, 480});
  TrackerOptions o;
  o.frame_gap = 10;               // 0.4 px/frame × 10 = 4 px: enough to acquire ...
  o.gap_min_separation_px = 6.0;  // ... but the track asks for 6 px
  const MovingEllipse slow{{100.0, 300.0}, {0.4, 0.0}, 15.0, 6.0};
  Tracker tracker(scene.image(), o);
  const FeedResult run = Feed(tracker, scene, 100, [&](int) { return std::vector{slow}; });
  ASSERT_TRUE(tracker.tracking());
  EXPECT_EQ(tracker.stats().tracks_dropped, 0);
  // k grew until the two positions are ≥ 6 px apart, and no further than
  // gap_max_separation_px allows.
  EXPECT_GT(tracker.frame_gap(), o.frame_gap);
  EXPECT_GE(tracker.frame_gap() * 0.4, o.gap_min_separation_px);
  EXPECT_LE(tracker.frame_gap() * 0.4, o.gap_max_separation_px);
  for (const auto& obs : run.obs) EXPECT_LT((obs.px - slow.At(obs.t)).norm(), 0.5);

  TrackerOptions f;
  f.frame_gap = 6;  // 5 px/frame × 6 = 30 px > gap_max_separation_px = 10
  const MovingEllipse fast{{40.0, 300.0}, {5.0, 0.0}, 15.0, 6.0};
  Tracker fast_tracker(scene.image(), f);
  const FeedResult fast_run = Feed(fast_tracker, scene, 60, [&](int) { return std::vector{fast}; });
  ASSERT_TRUE(fast_tracker.tracking());
  EXPECT_LE(fast_tracker.frame_gap(), 2);  // ≤ 10 px apart
  for (const auto& obs : fast_run.obs) EXPECT_LT((obs.px - fast.At(obs.t)).norm(), 0.5);
}

TEST(Tracker, CoastsThroughAShortOcclusionAndReacquires) {
  const Scene scene({640, 480});
  TrackerOptions o;
  o.adaptive_gap = false;
  Tracker tracker(scene.image(), o);
  constexpr int kHideFrom = 50, kHideTo = 54;  // hidden in frames [50, 54]
  const FeedResult run = Feed(tracker, scene, 100, [](int i) {
    return i >= kHideFrom && i <= kHideTo ? std::vector<MovingEllipse>{} : std::vector{kAircraft};
  });
  EXPECT_EQ(tracker.stats().tracks_started, 1);
  EXPECT_EQ(tracker.stats().tracks_dropped, 0);
  EXPECT_TRUE(tracker.tracking());
  int coasting = 0;
  for (std::size_t i = 0; i < run.obs.size(); ++i) {
    const auto& obs = run.obs[i];
    const double err = (obs.px - kAircraft.At(obs.t)).norm();
    if (obs.state == io::DetectionState::kCoasting) {
      ++coasting;
      // Only pairs that include a hidden frame coast, and the prediction
      // stays on the aircraft.
      EXPECT_GE(run.processed[i], kHideFrom);
      EXPECT_LE(run.processed[i], kHideTo + o.frame_gap);
      EXPECT_LT(err, 1.0);
    } else {
      // Single lobes (the aircraft vanishing, reappearing) are refused, so
      // every detection is at the midpoint.
      EXPECT_LT(err, 0.5) << "frame " << obs.frame;
    }
  }
  EXPECT_GE(coasting, kHideTo - kHideFrom + 1);
  EXPECT_EQ(coasting, tracker.stats().coasted);
  // Re-acquired: the last frames are detections again.
  EXPECT_EQ(run.obs.back().state, io::DetectionState::kDetected);
  EXPECT_EQ(run.processed.back(), 99);
}

TEST(Tracker, DropsTheTrackAfterTooManyMisses) {
  const Scene scene({640, 480});
  TrackerOptions o;
  o.adaptive_gap = false;
  o.max_coast_frames = 6;
  Tracker tracker(scene.image(), o);
  constexpr int kGone = 40;
  const FeedResult run = Feed(tracker, scene, 80, [](int i) {
    return i < kGone ? std::vector{kAircraft} : std::vector<MovingEllipse>{};
  });
  EXPECT_FALSE(tracker.tracking());
  EXPECT_EQ(tracker.stats().tracks_started, 1);
  EXPECT_EQ(tracker.stats().tracks_dropped, 1);
  // After the last detection: exactly max_coast_frames + k coasting
  // observations, then nothing.
  std::size_t last_detected = 0;
  for (std::size_t i = 0; i < run.obs.size(); ++i) {
    if (run.obs[i].state == io::DetectionState::kDetected) last_detected = i;
  }
  EXPECT_EQ(run.processed[last_detected], kGone - 1);
  EXPECT_EQ(run.obs.size() - last_detected - 1,
            static_cast<std::size_t>(o.max_coast_frames + o.frame_gap));
  for (std::size_t i = last_detected + 1; i < run.obs.size(); ++i) {
    EXPECT_EQ(run.obs[i].state, io::DetectionState::kCoasting);
  }
}

TEST(Tracker, EndsTheTrackWhenTheAircraftLeavesTheImage) {
  const Scene scene({320, 240});
  TrackerOptions o;
  o.start_region = StartRegion::kFullFrame;
  const MovingEllipse exiting{{220.0, 120.0}, {2.0, 0.0}, 8.0, 3.0};
  Tracker tracker(scene.image(), o);
  const FeedResult run = Feed(tracker, scene, 90, [&](int) { return std::vector{exiting}; });
  EXPECT_EQ(tracker.stats().tracks_started, 1);
  EXPECT_EQ(tracker.stats().tracks_dropped, 1);
  EXPECT_FALSE(tracker.tracking());
  // No detection is reported beyond the edge (one cut by the edge coasts,
  // and a coasting prediction may lie just outside).
  for (const auto& obs : run.obs) {
    if (obs.state == io::DetectionState::kDetected) {
      EXPECT_LT(obs.px.x(), 320.0);
    }
  }
}

TEST(Tracker, SilhouetteIsMeasuredInTheNewerFrameAtItsStamp) {
  // A large (resolved) aircraft: the difference blob sees only its leading
  // and trailing edges; the silhouette gives its centroid at the newer
  // frame's time.
  const Scene scene({640, 480});
  TrackerOptions o;
  o.start_region = StartRegion::kFullFrame;
  const MovingEllipse big{{150.0, 240.0}, {2.0, 0.3}, 40.0, 9.0};
  Tracker tracker(scene.image(), o);
  const FeedResult run = Feed(tracker, scene, 100, [&](int) { return std::vector{big}; });
  int detected = 0;
  double worst = 0;
  for (std::size_t i = 0; i < run.obs.size(); ++i) {
    const auto& obs = run.obs[i];
    EXPECT_EQ(obs.t, kT0 + obs.frame * kFramePeriodNs);
    if (obs.state != io::DetectionState::kDetected) continue;
    ++detected;
    worst = std::max(worst, (obs.px - big.At(obs.t)).norm());
    // The area is the ellipse's (π a b, plus the anti-aliased rim cv::ellipse
    // draws), not the difference blob's.
    EXPECT_NEAR(obs.area_px, 3.14159 * 40 * 9, 0.15 * 3.14159 * 40 * 9);
  }
  EXPECT_GT(detected, 80);
  EXPECT_LT(worst, 0.3);
}

TEST(Tracker, EndsTheTrackWhenTheBlobStaysBelowTheEndArea) {
  const Scene scene({640, 480});
  TrackerOptions o;
  o.adaptive_gap = false;
  o.end_area_px = 200.0;  // the aircraft's difference blob is ~100 px: "too small" at once
  o.end_frames = 3;
  Tracker tracker(scene.image(), o);
  const FeedResult run = Feed(tracker, scene, 40, [](int) { return std::vector{kAircraft}; });
  // Each track is confirmed, then ended after end_frames detections below
  // end_area_px (and the blob, still there, starts the next one): runs of
  // exactly end_frames consecutive observations, no coasting: the track
  // ended rather than lost the aircraft.
  ASSERT_GE(tracker.stats().tracks_started, 2);
  EXPECT_GE(tracker.stats().tracks_dropped, tracker.stats().tracks_started - 1);
  EXPECT_EQ(tracker.stats().coasted, 0);
  std::vector<int> runs{1};
  for (std::size_t i = 1; i < run.obs.size(); ++i) {
    EXPECT_LT(run.obs[i].area_px, o.end_area_px);
    if (run.processed[i] == run.processed[i - 1] + 1) {
      ++runs.back();
    } else {
      EXPECT_GE(run.processed[i] - run.processed[i - 1], o.confirm_hits);  // a new confirmation
      runs.push_back(1);
    }
  }
  EXPECT_EQ(static_cast<std::int64_t>(runs.size()), tracker.stats().tracks_started);
  for (std::size_t r = 0; r + 1 < runs.size(); ++r) EXPECT_EQ(runs[r], o.end_frames);
}

TEST(Tracker, ABirdDoesNotStartATrack) {
  const Scene scene({640, 480});
  Tracker tracker(scene.image(), TrackerOptions{});
  // Bigger than acquire_min_area_px, but crossing the start region at
  // 15 px/frame, faster than any departing aircraft.
  const MovingEllipse bird{{0.0, 260.0}, {15.0, 1.0}, 4.0, 2.5, 60};
  // A faint speck moving like an aircraft, but below acquire_min_area_px.
  const MovingEllipse small{{50.0, 350.0}, {1.0, 0.0}, 0.8, 0.8, 120};
  const FeedResult run = Feed(tracker, scene, 40, [&](int) { return std::vector{bird, small}; });
  EXPECT_TRUE(run.obs.empty());
  EXPECT_EQ(tracker.stats().tracks_started, 0);
  EXPECT_GT(tracker.stats().rejected_candidates, 0);
}

TEST(Tracker, ABirdDoesNotStealARunningTrack) {
  // Following the silhouette (the default) and following the difference blob.
  for (const bool follow : {true, false}) {
    const Scene scene({640, 480});
    TrackerOptions options;
    options.silhouette_follow = follow;
    Tracker tracker(scene.image(), options);
    // Overtakes the aircraft from frame 40 on, passing 14 px above its centre
    // (8 px of clear sky between them), inside the tracking window.
    const Eigen::Vector2d at40 = kAircraft.At(kT0 + 40 * kFramePeriodNs);
    const MovingEllipse bird{{at40.x() - 90.0, at40.y() - 14.0},
                             {6.0, kAircraft.velocity_px_per_frame.y()},
                             3.0,
                             2.0,
                             60};
    const FeedResult run = Feed(tracker, scene, 100, [&](int i) {
      if (i < 40) return std::vector{kAircraft};
      MovingEllipse b = bird;
      b.start_px -= b.velocity_px_per_frame * 40;  // at the start position in frame 40
      return std::vector{kAircraft, b};
    });
    EXPECT_TRUE(tracker.tracking());
    EXPECT_EQ(tracker.stats().tracks_started, 1);
    EXPECT_EQ(tracker.stats().tracks_dropped, 0);
    for (const auto& obs : run.obs) {
      EXPECT_LT((obs.px - kAircraft.At(obs.t)).norm(), 1.0) << "frame " << obs.frame;
    }
    // The difference path sees the bird's blob and refuses it; the silhouette
    // path measures only the silhouette overlapping the aircraft's last box.
    if (follow) {
      EXPECT_GT(tracker.stats().silhouette_detections, 80);
    } else {
      EXPECT_GT(tracker.stats().rejected_candidates, 0);
    }
  }
}

TEST(Tracker, ALargeObjectAppearingBesideTheTrackDoesNotCaptureIt) {
  // A large dark object appears at frame 50 (a vehicle, a cloud's shadow
  // edge, a ghost of the scene) 6 px above the aircraft's path, ahead of it,
  // and stays: it is foreground in the background model, next to the
  // aircraft in every silhouette window while the aircraft passes it.
  const Scene scene({640, 480});
  Tracker tracker(scene.image(), TrackerOptions{});
  const Eigen::Vector2d at80 = kAircraft.At(kT0 + 80 * kFramePeriodNs);
  const MovingEllipse object{{at80.x(), at80.y() - 34.0}, {0.0, 0.0}, 30.0, 20.0, 60};
  const FeedResult run = Feed(tracker, scene, 130, [&](int i) {
    if (i < 50) return std::vector{kAircraft};
    return std::vector{kAircraft, object};
  });
  EXPECT_TRUE(tracker.tracking());
  EXPECT_EQ(tracker.stats().tracks_dropped, 0);
  int detected_after = 0;
  for (const auto& obs : run.obs) {
    if (obs.state != io::DetectionState::kDetected) continue;
    EXPECT_LT((obs.px - kAircraft.At(obs.t)).norm(), 1.0)
        << "frame " << obs.frame << " area " << obs.area_px << " box " << obs.bbox.width << "x"
        << obs.bbox.height << " sigma " << obs.sigma_px;
    if (obs.frame >= 50) ++detected_after;
  }
  EXPECT_GT(detected_after, 60);
}

TEST(Tracker, AnIlluminationStepIsSkippedNotDetected) {
  const Scene scene({640, 480});
  Tracker tracker(scene.image(), TrackerOptions{});
  const FeedResult run = Feed(
      tracker, scene, 100, [](int) { return std::vector{kAircraft}; },
      [](int i) { return i >= 50 ? 40.0 : 0.0; });
  EXPECT_TRUE(tracker.tracking());
  EXPECT_EQ(tracker.stats().tracks_started, 1);
  EXPECT_GT(tracker.stats().illumination_skips, 0);
  EXPECT_LE(tracker.stats().illumination_skips, TrackerOptions{}.frame_gap_max);
  for (const auto& obs : run.obs) {
    EXPECT_LT((obs.px - kAircraft.At(obs.t)).norm(), 1.0) << "frame " << obs.frame;
  }
  EXPECT_EQ(run.obs.back().state, io::DetectionState::kDetected);

  // Without an aircraft, a step in the start region starts nothing.
  Tracker empty(scene.image(), TrackerOptions{});
  const FeedResult none = Feed(
      empty, scene, 40, [](int) { return std::vector<MovingEllipse>{}; },
      [](int i) { return i >= 20 ? -35.0 : 0.0; });
  EXPECT_TRUE(none.obs.empty());
  EXPECT_EQ(empty.stats().tracks_started, 0);
  EXPECT_GT(empty.stats().illumination_skips, 0);
}

TEST(Tracker, AStationaryFlickerDoesNotStartATrack) {
  const Scene scene({640, 480});
  Tracker tracker(scene.image(), TrackerOptions{});
  // A reflection on the runway that blinks in place every other frame.
  const MovingEllipse glint{{150.0, 320.0}, {0.0, 0.0}, 6.0, 3.0, 40};
  const FeedResult run = Feed(tracker, scene, 60, [&](int i) {
    return (i / 3) % 2 == 0 ? std::vector{glint} : std::vector<MovingEllipse>{};
  });
  EXPECT_EQ(tracker.stats().tracks_started, 0);
  EXPECT_TRUE(run.obs.empty());
}

TEST(Tracker, FullFrameSearchFindsTheAircraftOutsideTheStartRegion) {
  const Scene scene({640, 480});
  const MovingEllipse elsewhere{{450.0, 80.0}, {1.5, 0.2}};
  Tracker windowed(scene.image(), TrackerOptions{});
  EXPECT_TRUE(Feed(windowed, scene, 40, [&](int) { return std::vector{elsewhere}; }).obs.empty());
  TrackerOptions o;
  o.search = SearchMode::kFullFrame;
  Tracker full(scene.image(), o);
  const FeedResult run = Feed(full, scene, 40, [&](int) { return std::vector{elsewhere}; });
  ASSERT_GT(run.obs.size(), 25u);
  for (const auto& obs : run.obs) EXPECT_LT((obs.px - elsewhere.At(obs.t)).norm(), 0.5);
}

TEST(Tracker, RejectsFramesOfTheWrongSizeTypeOrOrder) {
  const Scene scene({640, 480});
  Tracker tracker(scene.image(), TrackerOptions{});
  video::Frame small{0, kT0, 0, cv::Mat(240, 320, CV_8UC1, cv::Scalar(100)), {}};
  try {
    tracker.Process(small);
    FAIL() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("320x240"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("640x480"), std::string::npos) << e.what();
  }
  video::Frame colour{0, kT0, 0, cv::Mat(480, 640, CV_8UC3, cv::Scalar(1, 2, 3)), {}};
  EXPECT_THROW(tracker.Process(colour), InputError);
  EXPECT_THROW(tracker.Process(video::Frame{0, kT0, 0, cv::Mat(), {}}), InputError);
  EXPECT_FALSE(tracker.Process(scene.Render(5, {})).has_value());
  EXPECT_THROW(tracker.Process(scene.Render(5, {})), InputError);  // index repeated
  video::Frame backwards = scene.Render(6, {});
  backwards.utc = kT0;  // earlier than frame 5's stamp
  EXPECT_THROW(tracker.Process(backwards), InputError);
  EXPECT_EQ(tracker.stats().frames, 1);  // refused frames change nothing
}

TEST(Tracker, InvalidOptionsAreAConfigErrorNamingTheKey) {
  const auto expect_config_error = [](const TrackerOptions& o, const std::string& key) {
    EXPECT_NE(o.Validate().find(key), std::string::npos) << o.Validate();
    try {
      Tracker t({640, 480}, o);
      ADD_FAILURE() << "no ConfigError for " << key;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  EXPECT_EQ(TrackerOptions{}.Validate(), "");
  TrackerOptions o;
  o.diff_low_gray = 60;
  o.diff_high_gray = 50;
  expect_config_error(o, "diff_high_gray");
  o = {};
  o.open_kernel_px = 4;
  expect_config_error(o, "open_kernel_px");
  o = {};
  o.frame_gap = 12;
  o.frame_gap_max = 8;
  expect_config_error(o, "frame_gap_max");
  o = {};
  o.confirm_hits = 7;
  expect_config_error(o, "confirm_window");
  o = {};
  o.measurement_noise_px = 0;
  expect_config_error(o, "measurement_noise_px");
  o = {};
  o.gap_max_separation_px = 2;
  expect_config_error(o, "gap_max_separation_px");
  o = {};
  o.background_scale = 0;
  expect_config_error(o, "background_scale");
  o = {};
  o.background_rate = 0;
  expect_config_error(o, "background_rate");
  o = {};
  o.background_min_area_px = 1e9;  // beyond max_area_px
  expect_config_error(o, "background_min_area_px");
  o = {};
  o.min_noise_px = -0.1;
  expect_config_error(o, "min_noise_px");
  o = {};
  o.start_region = StartRegion::kRect;
  o.start_rect_x_px = 700;
  EXPECT_THROW(Tracker({640, 480}, o), ConfigError);  // outside the image
  EXPECT_THROW(Tracker({0, 480}, TrackerOptions{}), ConfigError);
}

TEST(TrackerOptionsToml, ReadsKeysKeepsDefaultsAndNamesBadKeys) {
  const toml::table t = toml::parse(R"(
frame_gap = 6
adaptive_gap = false
diff_low_gray = 30
window_margin_px = 20      # an integer where a real is expected is fine
search = "full_frame"
start_side = "right"
centroid = "binary"
)");
  const TrackerOptions o = TrackerOptionsFromToml(t, "cams.toml");
  EXPECT_EQ(o.frame_gap, 6);
  EXPECT_FALSE(o.adaptive_gap);
  EXPECT_EQ(o.diff_low_gray, 30);
  EXPECT_EQ(o.window_margin_px, 20.0);
  EXPECT_EQ(o.search, SearchMode::kFullFrame);
  EXPECT_EQ(o.start_side, StartSide::kRight);
  EXPECT_EQ(o.centroid, CentroidMode::kBinary);
  EXPECT_EQ(o.diff_high_gray, TrackerOptions{}.diff_high_gray);  // missing: default
  EXPECT_EQ(o.gate_chi2, TrackerOptions{}.gate_chi2);

  const auto expect_error = [](const std::string& text, const std::vector<std::string>& words) {
    const toml::table bad = toml::parse(text);
    try {
      TrackerOptionsFromToml(bad, "cams.toml");
      ADD_FAILURE() << "no ConfigError for " << text;
    } catch (const ConfigError& e) {
      for (const auto& w : words) {
        EXPECT_NE(std::string(e.what()).find(w), std::string::npos) << e.what();
      }
    }
  };
  expect_error("frame_gap = 3\nframe_gapp = 4\n", {"cams.toml:2", "unknown key 'frame_gapp'"});
  expect_error("frame_gap = 2.5\n", {"cams.toml:1", "frame_gap", "an integer"});
  expect_error("open = 1\n", {"open", "boolean"});
  expect_error("centroid = \"mean\"\n", {"centroid", "\"intensity\""});
  expect_error("diff_low_gray = 300\n", {"cams.toml", "diff_low_gray"});
  expect_error("frame_gap = 4\nbackground_rate = 1.5\n", {"cams.toml:2", "background_rate"});
  expect_error("background = \"yes\"\n", {"cams.toml:1", "background", "boolean"});
  expect_error("background_scale = 2.5\n", {"cams.toml:1", "background_scale", "an integer"});
}

TEST(TrackerOptionsToml, AFileWithoutATrackerTableOrNotTomlIsRefusedNamingIt) {
  const testing::TempDir dir;
  for (const auto& [text, needle] :
       {std::pair<std::string, std::string>{"[trackr]\nframe_gap = 3\n", "no [tracker] table"},
        {"[tracker\nframe_gap = 3\n", "t.toml:1:"}}) {
    const std::string path = dir.Write("t.toml", text);
    try {
      LoadTrackerOptions(path);
      ADD_FAILURE() << "no ConfigError for " << text;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(LoadTrackerOptions((dir.path() / "none.toml").string()), ConfigError);
}

TEST(TrackerOptionsToml, TheShippedExampleHoldsTheDefaults) {
  const std::string path = testing::RepoPath("config/tracker.toml");
  const TrackerOptions o = LoadTrackerOptions(path);
  const TrackerOptions d;
  EXPECT_EQ(o.frame_gap, d.frame_gap);
  EXPECT_EQ(o.adaptive_gap, d.adaptive_gap);
  EXPECT_EQ(o.frame_gap_max, d.frame_gap_max);
  EXPECT_EQ(o.gap_min_separation_px, d.gap_min_separation_px);
  EXPECT_EQ(o.gap_max_separation_px, d.gap_max_separation_px);
  EXPECT_EQ(o.diff_low_gray, d.diff_low_gray);
  EXPECT_EQ(o.diff_high_gray, d.diff_high_gray);
  EXPECT_EQ(o.open, d.open);
  EXPECT_EQ(o.open_kernel_px, d.open_kernel_px);
  EXPECT_EQ(o.close, d.close);
  EXPECT_EQ(o.close_kernel_px, d.close_kernel_px);
  EXPECT_EQ(o.search, d.search);
  EXPECT_EQ(o.start_region, d.start_region);
  EXPECT_EQ(o.start_side, d.start_side);
  EXPECT_EQ(o.start_side_width_px, d.start_side_width_px);
  EXPECT_EQ(o.start_row_top_px, d.start_row_top_px);
  EXPECT_EQ(o.start_row_bottom_px, d.start_row_bottom_px);
  EXPECT_EQ(o.start_rect_x_px, d.start_rect_x_px);
  EXPECT_EQ(o.start_rect_y_px, d.start_rect_y_px);
  EXPECT_EQ(o.start_rect_width_px, d.start_rect_width_px);
  EXPECT_EQ(o.start_rect_height_px, d.start_rect_height_px);
  EXPECT_EQ(o.window_margin_px, d.window_margin_px);
  EXPECT_EQ(o.window_sigma, d.window_sigma);
  EXPECT_EQ(o.window_coast_growth_px, d.window_coast_growth_px);
  EXPECT_EQ(o.acquire_min_area_px, d.acquire_min_area_px);
  EXPECT_EQ(o.track_min_area_px, d.track_min_area_px);
  EXPECT_EQ(o.max_area_px, d.max_area_px);
  EXPECT_EQ(o.merge_gap_px, d.merge_gap_px);
  EXPECT_EQ(o.lobe_pair_max_px, d.lobe_pair_max_px);
  EXPECT_EQ(o.gate_chi2, d.gate_chi2);
  EXPECT_EQ(o.centroid, d.centroid);
  EXPECT_EQ(o.max_lobe_imbalance, d.max_lobe_imbalance);
  EXPECT_EQ(o.max_area_ratio, d.max_area_ratio);
  EXPECT_EQ(o.accel_noise_px_s2, d.accel_noise_px_s2);
  EXPECT_EQ(o.measurement_noise_px, d.measurement_noise_px);
  EXPECT_EQ(o.confirm_hits, d.confirm_hits);
  EXPECT_EQ(o.confirm_window, d.confirm_window);
  EXPECT_EQ(o.max_speed_px_per_frame, d.max_speed_px_per_frame);
  EXPECT_EQ(o.min_speed_px_per_frame, d.min_speed_px_per_frame);
  EXPECT_EQ(o.max_vertical_ratio, d.max_vertical_ratio);
  EXPECT_EQ(o.max_coast_frames, d.max_coast_frames);
  EXPECT_EQ(o.end_area_px, d.end_area_px);
  EXPECT_EQ(o.end_frames, d.end_frames);
  EXPECT_EQ(o.max_tentatives, d.max_tentatives);
  EXPECT_EQ(o.illumination_grid_step_px, d.illumination_grid_step_px);
  EXPECT_EQ(o.illumination_jump_gray, d.illumination_jump_gray);
  EXPECT_EQ(o.illumination_compensation, d.illumination_compensation);
  EXPECT_EQ(o.max_changed_fraction, d.max_changed_fraction);
  EXPECT_EQ(o.silhouette, d.silhouette);
  EXPECT_EQ(o.silhouette_sigma, d.silhouette_sigma);
  EXPECT_EQ(o.silhouette_margin_px, d.silhouette_margin_px);
  EXPECT_EQ(o.silhouette_min_area_px, d.silhouette_min_area_px);
  EXPECT_EQ(o.silhouette_follow, d.silhouette_follow);
  EXPECT_EQ(o.background, d.background);
  EXPECT_EQ(o.background_scale, d.background_scale);
  EXPECT_EQ(o.background_rate, d.background_rate);
  EXPECT_EQ(o.background_diff_gray, d.background_diff_gray);
  EXPECT_EQ(o.background_min_area_px, d.background_min_area_px);
  EXPECT_EQ(o.background_warmup_frames, d.background_warmup_frames);
  EXPECT_EQ(o.measured_noise, d.measured_noise);
  EXPECT_EQ(o.min_noise_px, d.min_noise_px);
}

// --- The building blocks ---------------------------------------------------

TEST(PixelKalman, FollowsConstantVelocityAndGrowsUncertaintyWhenCoasting) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, 0.5);
  const Eigen::Vector2d p0(100, 200), v(45, -3);  // px, px/s
  PixelKalman kf(kT0, p0 + Eigen::Vector2d(noise(rng), noise(rng)), 0.5, 200.0);
  for (int i = 1; i <= 90; ++i) {
    const TimeNs t = kT0 + i * kFramePeriodNs;
    kf = kf.Predicted(t, 20.0);
    const Eigen::Vector2d truth = p0 + v * ToSeconds(t - kT0);
    kf.Update(truth + Eigen::Vector2d(noise(rng), noise(rng)), 0.5);
  }
  const TimeNs t_end = kT0 + 90 * kFramePeriodNs;
  EXPECT_LT((kf.position_px() - (p0 + v * ToSeconds(t_end - kT0))).norm(), 0.5);
  EXPECT_LT((kf.velocity_px_s() - v).norm(), 5.0);
  const PixelKalman later = kf.Predicted(t_end + kNsPerSecond / 2, 20.0);
  EXPECT_GT(later.position_sigma_px().x(), kf.position_sigma_px().x());
  EXPECT_NEAR(later.position_px().x(), kf.position_px().x() + kf.velocity_px_s().x() * 0.5, 1e-9);
  // Predicting in two steps equals one step (continuous-time process noise).
  const PixelKalman two =
      kf.Predicted(t_end + kNsPerSecond / 4, 20.0).Predicted(t_end + kNsPerSecond / 2, 20.0);
  EXPECT_NEAR(two.position_sigma_px().x(), later.position_sigma_px().x(), 1e-9);
  // The gate: a measurement 10 sigma away is far outside χ²(2) = 16.
  const double s = std::hypot(kf.position_sigma_px().x(), 0.5);
  EXPECT_NEAR(kf.Mahalanobis2(kf.position_px() + Eigen::Vector2d(10 * s, 0), 0.5), 100.0, 1e-6);
}

TEST(AdaptFrameGap, StepsTowardsTheTargetSeparation) {
  TrackerOptions o;                           // separation band [4, 10] px, k_max 30
  EXPECT_EQ(AdaptFrameGap(4, 0.5, o), 5);     // 2 px apart: grow
  EXPECT_EQ(AdaptFrameGap(10, 0.5, o), 10);   // 5 px: keep
  EXPECT_EQ(AdaptFrameGap(4, 3.0, o), 3);     // 12 px: shrink
  EXPECT_EQ(AdaptFrameGap(1, 20.0, o), 1);    // cannot go below 1
  EXPECT_EQ(AdaptFrameGap(30, 0.01, o), 30);  // nor above frame_gap_max
  o.adaptive_gap = false;
  EXPECT_EQ(AdaptFrameGap(9, 0.5, o), o.frame_gap);
}

TEST(BlobDetector, MergesTheTwoLobesAndMeasuresTheirBalance) {
  const Scene scene({200, 120}, 170, 0.0);
  const MovingEllipse e{{60.0, 60.0}, {8.0, 0.0}, 5.0, 3.0};  // moves 16 px in 2 frames
  const video::Frame a = scene.Render(0, {e});
  const video::Frame b = scene.Render(2, {e});
  TrackerOptions o;
  BlobDetector detector(o);
  // Apart by more than merge_gap_px: two single-signed lobes.
  const auto& apart = detector.Detect(b.plane, a.plane, {0, 0, 200, 120}, 0.0, o.merge_gap_px);
  ASSERT_EQ(apart.blobs.size(), 2u);
  for (const Blob& blob : apart.blobs) EXPECT_GT(std::abs(blob.balance), 0.95);
  // Merged with the predicted separation: one balanced blob at the midpoint.
  const auto& merged = detector.Detect(b.plane, a.plane, {0, 0, 200, 120}, 0.0, 20.0);
  ASSERT_EQ(merged.blobs.size(), 1u);
  EXPECT_LT(std::abs(merged.blobs[0].balance), 0.05);
  EXPECT_NEAR(merged.blobs[0].px.x(), 68.0, 0.05);
  EXPECT_NEAR(merged.blobs[0].px.y(), 60.0, 0.05);
  // Work stays in the window: a window that misses the blob finds nothing.
  EXPECT_TRUE(detector.Detect(b.plane, a.plane, {120, 0, 80, 120}, 0.0, 20.0).blobs.empty());
}

TEST(Tracker, FollowsASmallTargetSlowingToACrawl) {
  // A 6 x 3 px aircraft climbing away almost along the line of sight: 2.7
  // px per frame at first, 0.05 px per frame after 600 frames. Its
  // difference even frame_gap_max frames apart is then a pixel or two; the
  // silhouette where the last one was still finds it.
  const Scene scene({640, 480});
  const auto at = [](double frames) {
    return Eigen::Vector2d(100.0 + 400.0 * (1.0 - std::exp(-frames / 150.0)),
                           300.0 - 60.0 * (1.0 - std::exp(-frames / 150.0)));
  };
  Tracker tracker(scene.image(), TrackerOptions{});
  constexpr int kFrames = 700;
  const FeedResult run = Feed(tracker, scene, kFrames, [&](int i) {
    MovingEllipse e{at(i), {0.0, 0.0}, 3.0, 1.5};
    return std::vector{e};
  });
  EXPECT_TRUE(tracker.tracking());
  int late_detections = 0;
  for (const auto& o : run.obs) {
    if (o.state != io::DetectionState::kDetected) continue;
    const double frames = static_cast<double>(o.t - kT0) / static_cast<double>(kFramePeriodNs);
    EXPECT_LT((o.px - at(frames)).norm(), 0.5) << "frame " << o.frame;
    if (o.frame >= kFrames - 200) ++late_detections;
  }
  EXPECT_GE(late_detections, 190);
}

}  // namespace
}  // namespace deptrack::track

namespace deptrack::track {
namespace {

// Another aircraft-like object (a landing aircraft on the parallel runway)
// crosses the start region from frame 0, before the departure appears.
const MovingEllipse kLanding{{300.0, 200.0}, {-1.0, 0.0}, 10.0, 3.5, 80};

std::vector<MovingEllipse> LandingThenDeparture(int i) {
  if (i < 30) return {kLanding};
  return {kLanding, kAircraft};
}

TEST(MultiTracker, AnObjectHoldingATrackDoesNotKeepTheDepartureFromBeingFound) {
  const Scene scene({640, 480});
  constexpr int kFrames = 160;
  // One tracker (the control): it follows the first object and never
  // sees the departure.
  {
    TrackerOptions one;
    one.max_tracks = 1;
    MultiTracker tracker(scene.image(), one);
    int on_departure = 0;
    for (int i = 0; i < kFrames; ++i) {
      for (const auto& o : tracker.Process(scene.Render(i, LandingThenDeparture(i)))) {
        if (o.state == io::DetectionState::kDetected && (o.px - kAircraft.At(o.t)).norm() < 2.0)
          ++on_departure;
      }
    }
    EXPECT_EQ(on_departure, 0);
  }
  MultiTracker tracker(scene.image(), TrackerOptions{});
  std::vector<io::Observation2d> obs;
  for (int i = 0; i < kFrames; ++i) {
    for (auto& o : tracker.Process(scene.Render(i, LandingThenDeparture(i)))) obs.push_back(o);
  }
  for (auto& o : tracker.Flush()) obs.push_back(o);
  EXPECT_EQ(tracker.tracking(), 2);
  // Two ids, one per object; every detection lies on its object.
  int landing_id = -1, departure_id = -1, departure_detections = 0;
  for (const auto& o : obs) {
    if (o.state != io::DetectionState::kDetected) continue;
    const bool on_landing = (o.px - kLanding.At(o.t)).norm() < 1.0;
    const bool on_departure = (o.px - kAircraft.At(o.t)).norm() < 1.0;
    ASSERT_TRUE(on_landing || on_departure) << "frame " << o.frame << " track " << o.track;
    int& id = on_landing ? landing_id : departure_id;
    if (id < 0) id = o.track;
    EXPECT_EQ(o.track, id) << "frame " << o.frame;
    if (on_departure) ++departure_detections;
  }
  EXPECT_GE(landing_id, 0);
  EXPECT_GE(departure_id, 0);
  EXPECT_NE(landing_id, departure_id);
  // Confirmed within M of N frames of its appearance, then every frame.
  EXPECT_GT(departure_detections, kFrames - 30 - 12);
  // Released in time order.
  for (std::size_t i = 1; i < obs.size(); ++i) EXPECT_LE(obs[i - 1].t, obs[i].t) << i;
}

TEST(MultiTracker, TwoObjectsThatBecomeOneEndAsOneTrack) {
  // Two objects 40 px apart, the upper closing in on the lower at 0.5 px
  // per frame; from frame 80 on they are one object. Each had its own
  // track; one track is left, on the object.
  const Scene scene({640, 480});
  const MovingEllipse lower{{60.0, 300.0}, {1.5, 0.0}};
  constexpr int kJoin = 80;
  auto shapes = [&](int i) {
    MovingEllipse upper{{60.0, 300.0 - 0.5 * kJoin}, {1.5, 0.5}};
    if (i >= kJoin) upper = lower;
    return std::vector{lower, upper};
  };
  MultiTracker tracker(scene.image(), TrackerOptions{});
  std::set<int> ids_before, ids_after;
  int detections_after = 0;
  for (int i = 0; i < 160; ++i) {
    for (const auto& o : tracker.Process(scene.Render(i, shapes(i)))) {
      if (i < kJoin - 20) ids_before.insert(o.track);
      if (i > kJoin + 20) {
        ids_after.insert(o.track);
        if (o.state != io::DetectionState::kDetected) continue;
        ++detections_after;
        EXPECT_LT((o.px - lower.At(o.t)).norm(), 1.0) << "frame " << o.frame;
      }
    }
  }
  EXPECT_EQ(ids_before.size(), 2u);
  EXPECT_EQ(ids_after.size(), 1u);
  EXPECT_EQ(tracker.tracking(), 1);
  EXPECT_GT(detections_after, 50);
}

// A live camera's outage, on a rendered departure (the service tests'
// clip): the stream stops after 2 s and comes back 3 s later with the
// aircraft 90 px on, the frame numbers running on (the live source numbers
// what it delivers, not what the camera sent). The track is not lost and
// nothing from before the outage is taken for the aircraft: every
// detection after it is on the aircraft, within 2 px, on one track.
TEST(MultiTracker, FollowsTheAircraftAcrossAStreamBreak) {
  const testing::DepartureClip clip(8.0, 0.0);
  std::vector<video::Frame> frames;
  const auto source = video::OpenVideoFile(clip.videos[1]);
  while (auto f = source->Next()) frames.push_back(std::move(*f));
  const auto truth = video::ReadFrameStamps(video::StampsPathFor(clip.videos[1])).value;
  ASSERT_EQ(truth.size(), frames.size());
  constexpr std::size_t kBreak = 30, kMissed = 45;
  MultiTracker tracker({frames[0].plane.cols, frames[0].plane.rows}, TrackerOptions{});
  std::vector<io::Observation2d> obs;
  for (std::size_t i = 0; i + kMissed < frames.size(); ++i) {
    video::Frame f = frames[i < kBreak ? i : i + kMissed];
    f.index = static_cast<std::int64_t>(i);
    for (auto& o : tracker.Process(f)) obs.push_back(o);
  }
  for (auto& o : tracker.Flush()) obs.push_back(o);
  std::set<int> tracks_before, tracks_after;
  int detected_after = 0;
  for (const auto& o : obs) {
    if (o.frame < static_cast<std::int64_t>(kBreak)) tracks_before.insert(o.track);
    if (o.frame <= static_cast<std::int64_t>(kBreak)) continue;  // pairs across the break
    tracks_after.insert(o.track);
    if (o.state != io::DetectionState::kDetected) continue;
    ++detected_after;
    const auto& t = truth[static_cast<std::size_t>(o.frame) + kMissed].truth;
    ASSERT_TRUE(t && t->visible) << "frame " << o.frame;
    EXPECT_LT((o.px - Eigen::Vector2d(t->u_px, t->v_px)).norm(), 2.0) << "frame " << o.frame;
  }
  EXPECT_EQ(tracks_after.size(), 1u);
  EXPECT_EQ(tracks_after, tracks_before);  // the track from before goes on
  EXPECT_GT(detected_after, 40);
}

}  // namespace
}  // namespace deptrack::track

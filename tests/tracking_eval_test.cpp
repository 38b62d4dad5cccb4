// Continuity and false-track counting of the 2-D tracking evaluation on
// hand-built truth and tracks.
#include <gtest/gtest.h>

#include "deptrack/analysis/tracking.hpp"
#include "deptrack/core/error.hpp"

namespace deptrack::analysis {
namespace {

constexpr TimeNs kDt = kNsPerSecond / 10;

// An aircraft moving 2 px per frame along u, visible from frame 5 on.
CameraTruth MovingTruth(const std::string& name, int frames) {
  CameraTruth t;
  t.camera = name;
  for (int f = 0; f < frames; ++f)
    t.frames.push_back({f, f * kDt, f >= 5, {100.0 + 2 * f, 200.0}, f >= 5 ? 30.0 : 0.0});
  return t;
}

io::Observation2d Det(std::int64_t frame, TimeNs t, Eigen::Vector2d px) {
  io::Observation2d o;
  o.frame = frame;
  o.t = t;
  o.px = px;
  o.area_px = 30;
  return o;
}

TEST(EvaluateTracking, CountsTrackedFramesAtTheMidpointStamp) {
  const auto truth_a = MovingTruth("a", 40), truth_b = MovingTruth("b", 40);
  io::Track2d a{"a", TimeBase::kUnixEpoch, {}}, b{"b", TimeBase::kUnixEpoch, {}};
  for (int f = 6; f < 40; ++f) {
    // A difference of frames f-1 and f, stamped half-way, at the half-way position.
    const TimeNs t = f * kDt - kDt / 2;
    a.obs.push_back(Det(f, t, {100.0 + 2 * f - 1, 200.0}));
    if (f != 20 && f != 21) b.obs.push_back(Det(f, t, {100.0 + 2 * f - 1, 200.3}));
  }
  const auto e = EvaluateTracking({a, b}, {truth_a, truth_b});
  ASSERT_EQ(e.cameras.size(), 2u);
  EXPECT_EQ(e.cameras[0].trackable_frames, 35);  // frames 5..39
  EXPECT_EQ(e.cameras[0].tracked_frames, 34);    // frame 5 has no previous visible frame
  EXPECT_EQ(e.cameras[1].tracked_frames, 32);
  EXPECT_NEAR(e.continuity, 32.0 / 35.0, 1e-12);
  EXPECT_EQ(e.false_tracks, 0);
  EXPECT_EQ(e.cameras[1].tracks, 1);  // a 2-frame gap does not split it
}

TEST(EvaluateTracking, ABirdTrackIsFalseAndItsFramesDoNotCount) {
  const auto truth = MovingTruth("a", 60);
  io::Track2d a{"a", TimeBase::kUnixEpoch, {}};
  // Frames 10..19 follow a bird 80 px away; 40..59 the aircraft.
  for (int f = 10; f < 20; ++f) a.obs.push_back(Det(f, f * kDt, {300.0, 100.0 + 5 * f}));
  for (int f = 40; f < 60; ++f) a.obs.push_back(Det(f, f * kDt, {100.0 + 2 * f, 200.0}));
  const auto e = EvaluateTracking({a}, {truth});
  EXPECT_EQ(e.cameras[0].tracks, 2);
  EXPECT_EQ(e.cameras[0].false_tracks, 1);
  EXPECT_EQ(e.cameras[0].false_detections, 10);
  EXPECT_EQ(e.cameras[0].tracked_frames, 20);
  EXPECT_EQ(e.false_tracks, 1);
}

TEST(EvaluateTracking, DetectionsWhenNothingIsVisibleAreFalse) {
  const auto truth = MovingTruth("a", 20);
  io::Track2d a{"a", TimeBase::kUnixEpoch, {}};
  for (int f = 0; f < 4; ++f) a.obs.push_back(Det(f, f * kDt, {100.0 + 2 * f, 200.0}));
  const auto e = EvaluateTracking({a}, {truth});
  EXPECT_EQ(e.cameras[0].false_detections, 4);
  EXPECT_EQ(e.cameras[0].false_tracks, 1);
}

TEST(EvaluateTracking, FramesWithTheAircraftCutByTheEdgeAreNotTrackable) {
  auto truth_a = MovingTruth("a", 30), truth_b = MovingTruth("b", 30);
  for (auto& f : truth_b.frames) f.whole = f.frame < 20;  // b's view cuts it from frame 20
  io::Track2d a{"a", TimeBase::kUnixEpoch, {}};
  for (int f = 5; f < 30; ++f) a.obs.push_back(Det(f, f * kDt, {100.0 + 2 * f, 200.0}));
  const auto e = EvaluateTracking({a}, {truth_a, truth_b});
  EXPECT_EQ(e.cameras[0].trackable_frames, 15);  // frames 5..19
  EXPECT_EQ(e.cameras[0].partial_frames, 10);
  EXPECT_EQ(e.cameras[0].tracked_frames, 15);
}

// Continuity per range band, and the nearest and farthest trackable and
// tracked ranges: the aircraft recedes 100 m per frame from 0 to 5.9 km;
// the tracker only follows it from 1.5 km to 4 km.
TEST(EvaluateTracking, ContinuityByRangeBandAndTheTrackedRanges) {
  CameraTruth t{"a", {}};
  io::Track2d a{"a", TimeBase::kUnixEpoch, {}};
  for (int f = 0; f < 60; ++f) {
    TruthFrame tf{f, f * kDt, true, {100.0 + f, 200.0}, 30.0};
    tf.range_m = 100.0 * f;
    t.frames.push_back(tf);
    if (f >= 15 && f <= 40) a.obs.push_back(Det(f, f * kDt, {100.0 + f, 200.0}));
  }
  const auto e = EvaluateTracking({a}, {t});
  const auto& c = e.cameras[0];
  // Bands [0.3, 1), [1, 2), [2, 3), [3, 5) km: frames 3..9, 10..19, 20..29, 30..49.
  EXPECT_EQ(c.band_trackable[0], 7);
  EXPECT_EQ(c.band_tracked[0], 0);
  EXPECT_EQ(c.band_trackable[1], 10);
  EXPECT_EQ(c.band_tracked[1], 5);
  EXPECT_DOUBLE_EQ(c.band_continuity(2), 1.0);
  EXPECT_EQ(c.band_trackable[3], 20);
  EXPECT_EQ(c.band_tracked[3], 11);
  EXPECT_DOUBLE_EQ(c.first_trackable_m, 0.0);
  EXPECT_DOUBLE_EQ(c.last_trackable_m, 5900.0);
  EXPECT_DOUBLE_EQ(c.first_tracked_m, 1500.0);
  EXPECT_DOUBLE_EQ(c.last_tracked_m, 4000.0);
  EXPECT_NE(FormatTracking(e).find("1.50–4.00"), std::string::npos) << FormatTracking(e);
}

TEST(EvaluateTracking, ATrackWithoutTruthIsAnInputError) {
  io::Track2d a{"nobody", TimeBase::kUnixEpoch, {}};
  EXPECT_THROW(EvaluateTracking({a}, {MovingTruth("a", 5)}), InputError);
  TrackingOptions bad;
  bad.match_px = 0;
  EXPECT_THROW(EvaluateTracking({}, {}, bad), ConfigError);
}

}  // namespace
}  // namespace deptrack::analysis

// The departure-corridor start region and the fused track's stereo-support
// marking.
#include "deptrack/track/start_region.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "deptrack/fusion/output.hpp"
#include "deptrack/plan/plan.hpp"
#include "deptrack/site/site.hpp"
#include "support/support.hpp"

namespace deptrack {
namespace {

TEST(StartRegion, CoversWhereTheDepartureAppearsAndNothingWhenLookingAway) {
  const auto site = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  const auto runway = site.Runway();
  auto cam = plan::MakeNominalCamera(site, "master");
  const camera::ImageSize image{640, 480};
  const auto box = track::RunwayCorridorBox(cam, image, runway);
  ASSERT_TRUE(box.has_value());
  // A point of the climb-out (60 m up, 750 m before the DER) that
  // is in the image lies in the box.
  const auto px = cam.Project(runway.EnuFromRunway({-750.0, 0.0, 60.0}));
  ASSERT_TRUE(px && image.Contains(*px));
  EXPECT_GE(px->x(), box->x);
  EXPECT_LT(px->x(), box->x + box->width);
  EXPECT_GE(px->y(), box->y);
  EXPECT_LT(px->y(), box->y + box->height);
  bool applied = false;
  const auto o = track::WithRunwayStartRegion({}, cam, image, runway, &applied);
  EXPECT_TRUE(applied);
  EXPECT_EQ(o.start_region, track::StartRegion::kRect);
  EXPECT_EQ(o.start_rect_width_px, box->width);
  // The same camera turned round sees none of it: the options stay as given.
  auto p = cam.params();
  p.attitude.yaw_deg += 180;
  const camera::Pinhole away(p);
  EXPECT_FALSE(track::RunwayCorridorBox(away, image, runway).has_value());
  const auto unchanged = track::WithRunwayStartRegion({}, away, image, runway, &applied);
  EXPECT_FALSE(applied);
  EXPECT_EQ(unchanged.start_region, track::TrackerOptions{}.start_region);
}

TEST(StartRegion, HoldsADepartureThatTurnsPastTheDer) {
  // A camera near the DER aimed 35° left of the runway, where a departure
  // turning 40° left climbs away: the straight centreline is out of its
  // view, the turned path is in it.
  const auto site = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  const auto runway = site.Runway();
  auto p = plan::MakeNominalCamera(site, "master").params();
  p.position_enu_m = runway.EnuFromRunway({-200.0, 300.0, 3.0});
  const Eigen::Vector3d turned = runway.EnuFromRunway(
      {2000.0 * std::cos(40.0 * M_PI / 180.0), -2000.0 * std::sin(40.0 * M_PI / 180.0), 150.0});
  const Eigen::Vector3d d = turned - p.position_enu_m;
  p.attitude.yaw_deg = std::atan2(d.x(), d.y()) * 180.0 / M_PI;
  p.attitude.pitch_deg = std::atan2(d.z(), d.head<2>().norm()) * 180.0 / M_PI;
  p.attitude.roll_deg = 0;
  p.focal_px = 1500;
  p.principal_point_px = {320, 240};
  const camera::Pinhole cam(p);
  const camera::ImageSize image{640, 480};
  const auto px = cam.Project(turned);
  ASSERT_TRUE(px && image.Contains(*px));
  const auto box = track::RunwayCorridorBox(cam, image, runway);
  ASSERT_TRUE(box.has_value());
  EXPECT_GE(px->x(), box->x);
  EXPECT_LT(px->x(), box->x + box->width);
  EXPECT_GE(px->y(), box->y);
  EXPECT_LT(px->y(), box->y + box->height);
}

fusion::FusedState State(double t_s, const char* cameras, int segment = 0) {
  fusion::FusedState s;
  s.t = FromSeconds(1000 + t_s);
  s.cameras = cameras;
  s.segment = segment;
  return s;
}

TEST(StereoSupported, NeedsTwoCamerasWithinTheWindowInTheSameSegment) {
  const std::vector<fusion::FusedState> states{State(0.0, "master"),    State(0.05, "remote"),
                                               State(0.5, "master"),    State(2.0, "master"),
                                               State(3.0, "master"),    State(3.5, "master+remote"),
                                               State(5.0, "master", 1), State(5.2, "remote", 0)};
  const auto s = fusion::StereoSupported(states, 1.0);
  EXPECT_EQ(s, (std::vector<bool>{true, true, true, false, true, true, false, false}));
}

}  // namespace
}  // namespace deptrack

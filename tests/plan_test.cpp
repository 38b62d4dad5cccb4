// Installation planner on the shipped KOKC 17R site: nominal cameras, the
// stereo overlap on the centreline, and the predicted σ.
#include "deptrack/plan/plan.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "deptrack/core/error.hpp"
#include "deptrack/site/site.hpp"
#include "support/support.hpp"

namespace deptrack::plan {
namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;
constexpr double kRadPerDeg = std::numbers::pi / 180.0;

const site::Site& Kokc() {
  static const site::Site s = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  return s;
}

TEST(NominalCamera, PutsTheAimPointAtTheAimPixelAndAgreesWithTheSiteGeometry) {
  const site::Site& s = Kokc();
  const site::InstallationGeometry geom = site::ComputeInstallationGeometry(s);
  for (const site::CameraInstall& c : s.cameras) {
    const camera::Pinhole cam = MakeNominalCamera(s, c.name);
    const Eigen::Vector3d aim = s.Frame().EnuFromLla(s.Point(c.aim_point).lla);
    const auto uv = cam.Project(aim);
    ASSERT_TRUE(uv.has_value());
    EXPECT_NEAR(uv->x(), c.aim_u_px, 1e-6) << c.name;
    EXPECT_NEAR(uv->y(), c.aim_v_px, 1e-6) << c.name;
    EXPECT_NEAR(cam.params().focal_px, c.focal_length_mm * 1000 / c.pixel_pitch_um, 1e-9);
    EXPECT_NEAR(cam.params().attitude.roll_deg, 0.0, 1e-12);
    const Eigen::Vector3d box = s.Frame().EnuFromLla(s.Point(c.point).lla);
    EXPECT_NEAR((cam.Center() - box - Eigen::Vector3d(0, 0, c.mount_height_m)).norm(), 0, 1e-9);
    // The geo engineer's §4.4 geometry derives the same optical axis.
    for (const site::CameraGeometry& g : geom.cameras) {
      if (g.name != c.name) continue;
      const Eigen::Vector3d axis = cam.world_from_camera().col(2);
      EXPECT_LT(std::acos(std::min(1.0, axis.dot(g.axis_enu.normalized()))) * kDegPerRad, 1e-3)
          << c.name;
    }
  }
}

TEST(NominalCamera, OverridesSetFocalAndToeIn) {
  const site::Site& s = Kokc();
  NominalOverrides o;
  o.focal_mm = 25.0;
  o.toe_in_deg = 2.0;
  PlanOptions po;
  po.range_max_m = 0;
  po.overrides = o;
  const Plan p = MakePlan(s, po);
  for (const PlannedCamera& c : p.cameras) {
    EXPECT_NEAR(c.camera.params().focal_px, 25.0 * 1000 / 5.0, 1e-9);
    EXPECT_NEAR(c.toe_in_deg, 2.0, 0.02) << c.name;  // aim pixel is 0.5 px off the centre column
  }
  EXPECT_THROW(MakeNominalCamera(s, "nosuch"), ConfigError);
  PlanOptions bad;
  bad.range_step_m = 0;
  EXPECT_THROW(MakePlan(s, bad), ConfigError);
  bad = {};
  bad.overrides.toe_in_deg = 95;
  EXPECT_FALSE(bad.Validate().empty());
}

// The near and far ranges where a camera offset |x| from the centreline with
// horizontal toe-in τ and half field of view α sees the centreline:
// |x|/tan(τ + α) … |x|/tan(τ - α).
std::pair<double, double> ExpectedColumns(const Plan& p) {
  double lo = 0, hi = 1e9;
  for (const PlannedCamera& c : p.cameras) {
    const double half = std::atan(c.image.width / 2.0 / c.camera.params().focal_px);
    const double tau = c.toe_in_deg * kRadPerDeg;
    const double offset = std::abs(c.cross_m);
    lo = std::max(lo, offset / std::tan(tau + half));
    hi = std::min(hi, offset / std::tan(tau - half));
  }
  return {lo, hi};
}

TEST(Plan, KokcStereoOverlapOnTheCentrelineIsAbout08To4Km) {
  const Plan p = MakePlan(Kokc(), PlanOptions{});
  ASSERT_EQ(p.cameras.size(), 2u);
  EXPECT_NEAR(p.baseline_m, 145.46, 0.5);
  const Overlap& columns = p.overlaps.front();
  ASSERT_TRUE(columns.horizontal_only);
  ASSERT_EQ(columns.intervals_m.size(), 1u);
  const auto [lo, hi] = columns.intervals_m.front();
  // The dissertation's lens and toe-in: only about 0.8–4 km.
  EXPECT_GT(lo, 700);
  EXPECT_LT(lo, 900);
  EXPECT_GT(hi, 3600);
  EXPECT_LT(hi, 4300);
  // And what the small-angle geometry predicts (boxes sit within ~10 m of
  // range 0; grid step 10 m).
  const auto [elo, ehi] = ExpectedColumns(p);
  EXPECT_NEAR(lo, elo, 25);
  EXPECT_NEAR(hi, ehi, 60);
  // A full-image overlap at a height is not wider than the column one
  // (which is taken at height 0; columns lean slightly with height, ≤ 30 m
  // at 200 m up).
  for (size_t k = 1; k < p.overlaps.size(); ++k) {
    for (const auto& [a, b] : p.overlaps[k].intervals_m) {
      EXPECT_GE(a, lo - 30);
      EXPECT_LE(b, hi + 30);
    }
  }
  // Cells agree with the intervals.
  for (const PlanCell& c : p.cells) {
    if (c.all_see) {
      EXPECT_GE(c.range_m, lo - 30);
      EXPECT_LE(c.range_m, hi + 30);
    }
  }
}

TEST(Plan, SigmaGrowsWithRange) {
  const Plan p = MakePlan(Kokc(), PlanOptions{});
  for (const double h : p.options.heights_m) {
    const PlanCell* prev = nullptr;
    for (double r = 500; r <= p.options.range_max_m; r += p.options.range_step_m) {
      const PlanCell* c = p.Cell(r, h, 0.0);
      ASSERT_NE(c, nullptr);
      ASSERT_TRUE(c->has_bound) << r;
      if (prev != nullptr) {
        EXPECT_GT(c->sigma_along_m, prev->sigma_along_m) << r << " " << h;
        EXPECT_GT(c->sigma_cross_m, prev->sigma_cross_m) << r << " " << h;
        EXPECT_GT(c->sigma_height_m, prev->sigma_height_m) << r << " " << h;
        EXPECT_LT(c->intersection_angle_deg, prev->intersection_angle_deg);
      }
      prev = c;
    }
    // Depth error grows as range², lateral as range.
    const PlanCell* a = p.Cell(4000, h, 0.0);
    const PlanCell* b = p.Cell(8000, h, 0.0);
    EXPECT_NEAR(b->sigma_along_m / a->sigma_along_m, 4.0, 0.3);
    EXPECT_NEAR(b->sigma_cross_m / a->sigma_cross_m, 2.0, 0.1);
  }
  const std::string report = FormatPlan(p);
  EXPECT_NE(report.find("σ_along"), std::string::npos);
  EXPECT_NE(PlanCsv(p).find("range_m,along_m,cross_m,height_m,seen_by"), std::string::npos);
}

// --- Valid ranges (README "Valid ranges") -------------------------------------

TEST(PlanRanges, EveryHeightAndOffsetIsFiniteAndInRangeNamingTheElement) {
  struct Case {
    const char* what;
    void (*set)(PlanOptions&);
    const char* must_name;
  };
  const Case cases[] = {
      {"nan height",
       [](PlanOptions& o) {
         o.heights_m = {0, std::nan("")};
       },
       "heights_m element 2"},
      {"1e300 height", [](PlanOptions& o) { o.heights_m = {1e300}; }, "heights_m element 1"},
      {"height below the runway", [](PlanOptions& o) { o.heights_m = {-500}; }, "heights_m"},
      {"65 heights", [](PlanOptions& o) { o.heights_m.assign(65, 10.0); }, "at most 64"},
      {"inf offset",
       [](PlanOptions& o) {
         o.cross_m = {0, INFINITY};
       },
       "cross_m element 2"},
      {"range max 1e300", [](PlanOptions& o) { o.range_max_m = 1e300; }, "range_max_m"},
      {"range step nan", [](PlanOptions& o) { o.range_step_m = std::nan(""); }, "range_step_m"},
      {"range step 1 mm", [](PlanOptions& o) { o.range_step_m = 0.001; }, "range_step_m"},
      {"overlap step 0", [](PlanOptions& o) { o.overlap_step_m = 0; }, "overlap_step_m"},
      // 50 km at 1 m × 64 × 64 would be 2e8 Cramér-Rao bounds.
      {"a grid of 2e8 cells",
       [](PlanOptions& o) {
         o.range_max_m = 50000;
         o.range_step_m = 1;
         o.heights_m.assign(64, 10.0);
         o.cross_m.assign(64, 0.0);
       },
       "cells"},
      {"focal 1e9 mm", [](PlanOptions& o) { o.overrides.focal_mm = 1e9; }, "focal_mm"},
      {"focal nan", [](PlanOptions& o) { o.overrides.focal_mm = std::nan(""); }, "focal_mm"},
      {"toe-in nan", [](PlanOptions& o) { o.overrides.toe_in_deg = std::nan(""); }, "toe_in_deg"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    PlanOptions o;
    c.set(o);
    EXPECT_NE(o.Validate().find(c.must_name), std::string::npos) << o.Validate();
    try {
      MakePlan(Kokc(), o);
      ADD_FAILURE() << "planned";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(c.must_name), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(PlanOptions{}.Validate(), "");
}

}  // namespace
}  // namespace deptrack::plan

// The departure analysis on constructed profiles whose answers are known by
// hand: a climb exactly on 200 ft/NM, a dip below the 40:1 surface, a turn
// at 350 ft, a track that leaves the view below 400 ft, a margin inside its
// uncertainty, an obstacle's required gradient; both criteria sets; and the
// bad inputs (no track, a track that never leaves the runway, a runway with
// both ends equal, an obstacle behind the runway).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "deptrack/analysis/departure.hpp"
#include "deptrack/analysis/departure_io.hpp"
#include "deptrack/archive/catalogue.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/fusion/output.hpp"
#include "deptrack/site/site.hpp"
#include "support/support.hpp"

namespace deptrack::analysis {
namespace {
namespace fs = std::filesystem;

constexpr double kFt = 0.3048;
constexpr double kNm = 1852.0;

// A runway due north, 3000 m long, level, with the DER at the ENU origin.
RunwayGeometry Geometry(std::vector<Obstacle> obstacles = {}) {
  const geo::Lla der{35.0, -97.0, 300.0};
  const geo::LocalFrame frame(der);
  const geo::Lla start = frame.LlaFromEnu({0, -3000, 0});
  return {frame, geo::RunwayFrame(frame, start, der), 0.0, -27.0, std::move(obstacles)};
}

struct Climb {
  double ground_roll_m = 1500;   // before the DER, on the ground
  double rotate_along_m = -600;  // liftoff here
  double gradient = 300 * kFt / kNm;
  double end_along_m = 3.0 * kNm;
  double sigma_m = 1.0;  // each position axis
  double speed_mps = 75;
  // Optional changes: a height function of along (overrides the climb),
  // a turn (heading after it) at a height.
  std::function<double(double)> height;
  double turn_at_height_m = -1, turn_to_deg = 30;
};

// States every 0.1 s along the profile; heights above the DER elevation.
std::vector<TrackState> Make(const Climb& c, const RunwayGeometry& g) {
  std::vector<TrackState> out;
  double along = -c.ground_roll_m, cross = 0, heading = 0;
  const double dt = 0.1;
  const auto h_of = [&](double a) {
    if (c.height) return c.height(a);
    return a < c.rotate_along_m ? 0.0 : (a - c.rotate_along_m) * c.gradient;
  };
  for (int i = 0; along <= c.end_along_m; ++i) {
    const double h = h_of(along);
    if (c.turn_at_height_m > 0 && h >= c.turn_at_height_m) heading = c.turn_to_deg;
    TrackState s;
    s.t = static_cast<TimeNs>(i) * 100'000'000LL + 1'400'000'000'000'000'000LL;
    s.p_enu_m = g.runway.EnuFromRunway({along, cross, h});
    const double rad = heading * M_PI / 180;
    const double step = c.speed_mps * dt;
    const double next_h = h_of(along + step * std::cos(rad));
    // Along the runway's own axes (not north), so any runway works.
    s.v_enu_mps = g.runway.along_unit_enu() * c.speed_mps * std::cos(rad) +
                  g.runway.right_unit_enu() * c.speed_mps * std::sin(rad);
    s.v_enu_mps.z() = (next_h - h) / dt;
    s.p_cov_m2 = Eigen::Matrix3d::Identity() * c.sigma_m * c.sigma_m;
    s.v_cov = Eigen::Matrix3d::Identity() * 0.25;
    out.push_back(s);
    along += step * std::cos(rad);
    cross += step * std::sin(rad);
  }
  return out;
}

DepartureAnalysis Analyse(const Climb& c, const AnalysisOptions& o = {},
                          const RunwayGeometry& g = Geometry()) {
  return Analyze(MakeProfile(Make(c, g), TimeBase::kUnixEpoch, g), g, o);
}

const Figure& Get(const DepartureAnalysis& a, std::string_view key) {
  const Figure* f = a.Find(key);
  if (f == nullptr) throw std::runtime_error("no figure " + std::string(key));
  return *f;
}

TEST(DepartureAnalysis, AClimbOf300FtPerNmPassesEveryTerpsCriterion) {
  Climb c;
  const auto a = Analyse(c);
  const Figure& g = Get(a, "gradient_0_1nm");
  // From the DER elevation: the aircraft crosses the DER 600 m after
  // liftoff, at 97 ft, and climbs 300 ft/NM: (97 + 300) ft over 1 NM.
  const double at_der_ft = 600 * c.gradient / kFt;
  EXPECT_NEAR(g.value, at_der_ft + 300, 1.0);
  EXPECT_EQ(g.verdict, Verdict::kPass);
  EXPECT_NEAR(Get(a, "gradient_1_2nm").value, 300, 1.0);
  EXPECT_NEAR(Get(a, "der_crossing_height").value, at_der_ft, 0.5);
  EXPECT_EQ(Get(a, "der_crossing_height").verdict, Verdict::kPass);
  EXPECT_NEAR(Get(a, "liftoff_along").value, -600 / kFt + 10 / c.gradient, 30 / kFt);
  EXPECT_EQ(Get(a, "surface_clearance").verdict, Verdict::kPass);
  EXPECT_EQ(Get(a, "turn_height").verdict, Verdict::kPass);  // straight past 400 ft
  EXPECT_EQ(Get(a, "climb_area_containment").verdict, Verdict::kPass);
  EXPECT_NEAR(Get(a, "max_lateral_deviation").value, 0, 0.5);
  EXPECT_TRUE(a.failed.empty());
  EXPECT_TRUE(a.undecided.empty());
}

TEST(DepartureAnalysis, AClimbExactlyOn200FtPerNmIsNeitherPassNorFail) {
  Climb c;
  c.rotate_along_m = 0;  // from the DER elevation at the DER
  c.gradient = 200 * kFt / kNm;
  c.sigma_m = 0.3;
  const auto a = Analyse(c);
  const Figure& g = Get(a, "gradient_0_2nm");
  EXPECT_NEAR(g.value, 200, 0.5);
  EXPECT_NEAR(g.limit, 200, 1e-9);
  EXPECT_NEAR(g.margin, 0, 0.5);
  EXPECT_GT(g.sigma, 0);
  EXPECT_EQ(g.verdict, Verdict::kUndecided);
  EXPECT_EQ(Get(a, "gradient_1_2nm").verdict, Verdict::kUndecided);
  // On the ground at the DER: the 35 ft the criteria assume are not there.
  EXPECT_EQ(Get(a, "der_crossing_height").verdict, Verdict::kFail);
}

TEST(DepartureAnalysis, ADipBelowThe40To1SurfaceFailsWhereItIs) {
  Climb c;
  c.rotate_along_m = -600;
  // 300 ft/NM, but between 0.5 and 0.8 NM beyond the DER it sinks to
  // 100 ft/NM of the DER elevation (below 152 ft/NM), then climbs again.
  const double base_gradient = c.gradient;
  c.height = [base_gradient](double a) {
    const double h = a < -600 ? 0.0 : (a + 600) * base_gradient;
    const double lo = 0.5 * kNm, hi = 0.8 * kNm;
    if (a > lo && a < hi) return std::min(h, a * 100 * kFt / kNm);
    return h;
  };
  const auto a = Analyse(c);
  const Figure& s = Get(a, "surface_clearance");
  EXPECT_EQ(s.verdict, Verdict::kFail);
  EXPECT_LT(s.value, -20);  // ft below the surface
  EXPECT_GT(s.at_along_m, 0.5 * kNm);
  EXPECT_LT(s.at_along_m, 0.8 * kNm);
  EXPECT_NE(std::find(a.failed.begin(), a.failed.end(), "surface_clearance"), a.failed.end());
}

TEST(DepartureAnalysis, ATurnAt350FtFailsTheTurnHeight) {
  Climb c;
  c.turn_at_height_m = 350 * kFt;
  const auto a = Analyse(c);
  const Figure& t = Get(a, "turn_height");
  EXPECT_NEAR(t.value, 350, 3.0);
  EXPECT_NEAR(t.limit, 400, 1e-9);
  EXPECT_EQ(t.verdict, Verdict::kFail);
  // After the turn the offset grows, but the lateral figures stop at it.
  EXPECT_LT(std::abs(Get(a, "max_lateral_deviation").value), 5);
}

TEST(DepartureAnalysis, ATrackThatLeavesTheViewBelow400FtCannotDecideTheTurn) {
  Climb c;
  c.end_along_m = 0.5 * kNm;  // about 250 ft
  const auto a = Analyse(c);
  const Figure& t = Get(a, "turn_height");
  EXPECT_EQ(t.verdict, Verdict::kNotDecidable);
  EXPECT_NE(t.note.find("track ends"), std::string::npos) << t.note;
  EXPECT_EQ(Get(a, "gradient_0_1nm").verdict, Verdict::kNotDecidable);
  EXPECT_FALSE(std::isfinite(Get(a, "gradient_0_1nm").value));
  EXPECT_EQ(Get(a, "climb_area_containment").verdict, Verdict::kNotDecidable);
  EXPECT_EQ(Get(a, "der_crossing_height").verdict, Verdict::kPass);
}

TEST(DepartureAnalysis, AMarginInsideItsUncertaintyIsUndecided) {
  Climb c;
  // Crossing the DER at 37 ft with σ ≈ 2 ft: 2 ft over 35 ft is inside 3σ.
  c.gradient = 37 * kFt / 600;
  c.sigma_m = 2 * kFt;
  c.end_along_m = 0.3 * kNm;
  const auto a = Analyse(c);
  const Figure& d = Get(a, "der_crossing_height");
  EXPECT_NEAR(d.value, 37, 0.5);
  EXPECT_NEAR(d.margin, 2, 0.5);
  EXPECT_GT(d.sigma, 1.9);
  EXPECT_EQ(d.verdict, Verdict::kUndecided);
  EXPECT_NE(std::find(a.undecided.begin(), a.undecided.end(), "der_crossing_height"),
            a.undecided.end());
  // The same with one σ as the rule decides it.
  AnalysisOptions o;
  o.decision_sigma = 1.0;
  c.sigma_m = 0.5 * kFt;
  EXPECT_EQ(Get(Analyse(c, o), "der_crossing_height").verdict, Verdict::kPass);
}

TEST(DepartureAnalysis, AnObstacleNeedsTheGradientTerpsGivesIt) {
  // A 400 ft obstacle 2 NM beyond the DER needs 400 / (0.76 · 2) = 263 ft/NM.
  RunwayGeometry g = Geometry();
  const Eigen::Vector3d top = g.runway.EnuFromRunway({2 * kNm, 300, 400 * kFt});
  g.obstacles.push_back({"mast", g.frame.LlaFromEnu(top), 1.0});
  Climb c;
  const auto a = Analyse(c, {}, g);
  const Figure& r = Get(a, "obstacle_mast_gradient");
  EXPECT_NEAR(r.limit, 400 / (0.76 * 2), 0.5);
  EXPECT_EQ(r.verdict, Verdict::kPass);
  const Figure& v = Get(a, "obstacle_mast_vertical");
  const double h_at_2nm = (2 * kNm + 600) * c.gradient / kFt;
  EXPECT_NEAR(v.value, h_at_2nm - 400, 5.0);
  const Figure& s = Get(a, "obstacle_mast_slant");
  EXPECT_GT(s.value, 300 / kFt - 1);  // at least its 300 m offset
  EXPECT_LT(s.value, std::hypot(300 / kFt, h_at_2nm - 400) + 1);
  // A climb of 220 ft/NM is enough for the minimum, not for the mast.
  c.gradient = 220 * kFt / kNm;
  c.rotate_along_m = 0;
  EXPECT_EQ(Get(Analyse(c, {}, g), "obstacle_mast_gradient").verdict, Verdict::kFail);
}

TEST(DepartureAnalysis, AnObstacleBehindTheRunwayIsNamedNotAssessed) {
  RunwayGeometry g = Geometry();
  g.obstacles.push_back(
      {"hangar", g.frame.LlaFromEnu(g.runway.EnuFromRunway({-2000, 400, 20})), 0});
  const auto a = Analyse(Climb{}, {}, g);
  for (const char* k :
       {"obstacle_hangar_vertical", "obstacle_hangar_slant", "obstacle_hangar_gradient"}) {
    const Figure& f = Get(a, k);
    EXPECT_EQ(f.verdict, Verdict::kInfo) << k;
    EXPECT_NE(f.note.find("behind the DER"), std::string::npos) << f.note;
  }
  // No NaN reaches the JSON: unknown values are null.
  const auto j = AnalysisJson(a, g, {"d1", "17R", "site", "", 0});
  const std::string text = j.dump();
  EXPECT_EQ(text.find("NaN"), std::string::npos);
  EXPECT_EQ(text.find("nan"), std::string::npos);
  EXPECT_TRUE(j["figures"][0].contains("value"));
}

TEST(DepartureAnalysis, PansOpsMeasuresFrom5MetresInPerCent) {
  Climb c;
  c.rotate_along_m = 0;
  c.gradient = 0.04;
  AnalysisOptions o;
  o.criteria = CriteriaSet::kPansOps;
  const auto a = Analyse(c, o);
  const Figure& g = Get(a, "gradient_0_1nm");
  EXPECT_EQ(g.unit, "%");
  // From 5 m above the DER: (0.04 · 1852 − 5) / 1852.
  EXPECT_NEAR(g.value, 100 * (0.04 * kNm - 5) / kNm, 0.05);
  EXPECT_NEAR(g.limit, 3.3, 1e-9);
  EXPECT_EQ(g.verdict, Verdict::kPass);
  EXPECT_NEAR(Get(a, "turn_height").limit, 120, 1e-9);
  EXPECT_EQ(Get(a, "turn_height").unit, "m");
  // 0 m over the DER: below the 5 m PANS-OPS assumes.
  EXPECT_EQ(Get(a, "der_crossing_height").verdict, Verdict::kFail);
}

TEST(DepartureAnalysis, ATrackThatStartsBeyondTheDerSaysSo) {
  Climb c;
  const auto g = Geometry();
  auto states = Make(c, g);
  std::vector<TrackState> late;
  for (const auto& s : states)
    if (g.runway.FromEnu(s.p_enu_m).along_m > 200) late.push_back(s);
  const auto a = Analyze(MakeProfile(late, TimeBase::kUnixEpoch, g), g, {});
  EXPECT_TRUE(a.profile.starts_after_der);
  EXPECT_EQ(Get(a, "der_crossing_height").verdict, Verdict::kNotDecidable);
  EXPECT_NE(Get(a, "der_crossing_height").note.find("beyond the DER"), std::string::npos);
  EXPECT_EQ(Get(a, "liftoff_along").verdict, Verdict::kInfo);
  EXPECT_FALSE(std::isfinite(Get(a, "liftoff_along").value));
  // A gradient from the DER elevation needs only the far end.
  EXPECT_EQ(Get(a, "gradient_0_1nm").verdict, Verdict::kPass);
}

TEST(DepartureAnalysis, BadTracksGetAClearMessage) {
  const auto g = Geometry();
  EXPECT_THROW(
      {
        try {
          MakeProfile({}, TimeBase::kUnixEpoch, g);
        } catch (const InputError& e) {
          EXPECT_NE(std::string(e.what()).find("at least two"), std::string::npos);
          throw;
        }
      },
      InputError);
  auto one = Make(Climb{}, g);
  one.resize(1);
  EXPECT_THROW(MakeProfile(one, TimeBase::kUnixEpoch, g), InputError);
  // A track that stays on the runway.
  Climb roll;
  roll.rotate_along_m = 1e9;
  roll.end_along_m = -100;
  try {
    Analyse(roll);
    FAIL() << "a track on the runway was analysed";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("never leaves the runway"), std::string::npos);
  }
  // A value that is not finite, and time going backwards.
  auto bad = Make(Climb{}, g);
  bad[3].p_enu_m.x() = std::nan("");
  EXPECT_THROW(MakeProfile(bad, TimeBase::kUnixEpoch, g), InputError);
  auto back = Make(Climb{}, g);
  back[5].t = back[4].t;
  EXPECT_THROW(MakeProfile(back, TimeBase::kUnixEpoch, g), InputError);
}

TEST(DepartureAnalysis, ARunwayWithBothEndsEqualIsRefusedNamingTheKey) {
  const std::string text = R"([site]
name = "x"
origin = "A"
[[point]]
name = "A"
lat_deg = 35.0
lon_deg = -97.0
height = 300.0
height_unit = "m"
height_datum = "ellipsoid"
[runway]
name = "17"
start = "A"
departure_end = "A"
)";
  try {
    site::SiteFromToml(text, "same.toml");
    FAIL() << "a runway with both ends equal was accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("same.toml"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("departure_end"), std::string::npos) << e.what();
  }
}

TEST(DepartureAnalysis, SiteObstaclesAndTheClearwayRaiseTheElevation) {
  const std::string text = R"([site]
name = "x"
origin = "DER"
[[point]]
name = "Start"
lat_deg = 34.97297
lon_deg = -97.0
height = 300.0
height_unit = "m"
height_datum = "ellipsoid"
[[point]]
name = "DER"
lat_deg = 35.0
lon_deg = -97.0
height = 300.0
height_unit = "m"
height_datum = "ellipsoid"
[[point]]
name = "CWY"
lat_deg = 35.0018
lon_deg = -97.0
height = 301.5
height_unit = "m"
height_datum = "ellipsoid"
[[point]]
name = "Mast top"
lat_deg = 35.03
lon_deg = -97.0
height = 420.0
height_unit = "m"
height_datum = "ellipsoid"
[runway]
name = "36"
start = "Start"
departure_end = "DER"
clearway_end = "CWY"
[[obstacle]]
point = "Mast top"
accuracy_m = 2.0
)";
  const auto s = site::SiteFromToml(text, "cwy.toml");
  const auto g = RunwayGeometryFromSite(s);
  EXPECT_NEAR(g.elevation_offset_m, 1.5, 1e-6);
  ASSERT_EQ(g.obstacles.size(), 1u);
  EXPECT_EQ(g.obstacles[0].name, "Mast top");
  EXPECT_EQ(g.obstacles[0].sigma_m, 2.0);
  // Describe writes them back.
  const auto again = site::SiteFromToml(site::Describe(s), "again.toml");
  EXPECT_EQ(again.runway_clearway_end, "CWY");
  ASSERT_EQ(again.obstacles.size(), 1u);
  // A clearway end before the DER, and an obstacle naming no point.
  std::string bad = text;
  bad.replace(bad.find("clearway_end = \"CWY\""), 20, "clearway_end = \"Start\"");
  EXPECT_THROW(site::SiteFromToml(bad, "bad.toml"), ConfigError);
  bad = text;
  bad.replace(bad.find("point = \"Mast top\""), 17, "point = \"Nowhere\"");
  EXPECT_THROW(site::SiteFromToml(bad, "bad.toml"), ConfigError);
}

TEST(DepartureAnalysis, OptionsFromTomlAndTheirErrors) {
  const auto o = AnalysisOptionsFromToml(
      "[analysis]\ncriteria = \"pans-ops\"\nsegments_nm = [[0, 1.5], [1.5, 3]]\n"
      "decision_sigma = 2\n",
      "a.toml");
  EXPECT_EQ(o.criteria, CriteriaSet::kPansOps);
  ASSERT_EQ(o.segments_nm.size(), 2u);
  EXPECT_EQ(o.segments_nm[1].second, 3.0);
  EXPECT_EQ(o.decision_sigma, 2.0);
  const auto refused = [](const std::string& text, const std::string& needle) {
    try {
      AnalysisOptionsFromToml(text, "a.toml");
      ADD_FAILURE() << "accepted: " << text;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("a.toml:"), std::string::npos) << e.what();
    }
  };
  refused("[analysis]\ncriteria = \"icao\"\n", "criteria");
  refused("[analysis]\nsegments_nm = [[2, 1]]\n", "segments_nm");
  refused("[analysis]\nsegments_nm = [1, 2]\n", "segments_nm");
  refused("[analysis]\ndecision_sigma = 0.5\n", "decision_sigma");
  refused("[analysis]\nturn_heading = 15\n", "turn_heading");
}

TEST(DepartureAnalysis, TheFusedCsvCarriesTheFullCovarianceBackIn) {
  const auto g = Geometry();
  std::vector<fusion::FusedState> states;
  for (int i = 0; i < 5; ++i) {
    fusion::FusedState s;
    s.t = 1'400'000'000'000'000'000LL + i * 100'000'000LL;
    s.p_enu_m = {1.0 * i, 7.5 * i, 10.0 + i};
    s.v_enu_mps = {10, 75, 5};
    s.p_cov_m2 << 4, 1.5, 0.2, 1.5, 9, -0.3, 0.2, -0.3, 1;
    s.v_cov = Eigen::Vector3d(0.04, 0.09, 0.01).asDiagonal();
    s.cameras = "master+remote";
    states.push_back(s);
  }
  const std::string csv =
      fusion::FusedCsv(states, g.frame, g.runway, TimeBase::kUnixEpoch, "smoothed");
  const auto r = ParseFusedTrack(csv, "smoothed.csv", false);
  ASSERT_EQ(r.value.states.size(), 5u);
  EXPECT_TRUE(r.rejected.empty());
  EXPECT_NEAR(r.value.states[2].p_cov_m2(0, 1), 1.5, 1e-6);
  EXPECT_NEAR(r.value.states[2].p_cov_m2(2, 1), -0.3, 1e-6);
  EXPECT_NEAR(r.value.states[2].v_cov(1, 1), 0.09, 1e-4);
  // A bad cell rejects its line, naming the column.
  std::string broken = csv;
  broken.replace(broken.find(",0,master+remote,smoothed,"), 3, ",z,");
  const auto b = ParseFusedTrack(broken, "smoothed.csv", false);
  ASSERT_EQ(b.rejected.size(), 1u);
  EXPECT_NE(b.rejected[0].message.find("segment"), std::string::npos) << b.rejected[0].message;
  EXPECT_THROW(ParseFusedTrack("utc,e_m\n", "x.csv", false), InputError);
}

TEST(DepartureAnalysis, ExportsForAdsbToolsAndMaps) {
  const auto g = Geometry();
  const auto a = Analyse(Climb{}, {}, g);
  const DepartureInfo info{"20250101T000000.000Z-001", "36", "test", "", 40};
  const std::string adsb = AdsbCsv(a.profile, g, info.id);
  EXPECT_EQ(adsb.substr(0, adsb.find('\n')),
            "flight_id,timestamp,latitude,longitude,altitude,geoaltitude,groundspeed,track,"
            "vertical_rate,sigma_altitude_ft,sigma_horizontal_m");
  // The second row: 75 m/s is 145.8 kt, north, on the ground.
  const std::string row = adsb.substr(adsb.find('\n') + 1);
  EXPECT_NE(row.find(",145.8,0.0,0,"), std::string::npos) << row.substr(0, 200);
  // altitude (MSL) = geoaltitude − N = (300 + 27) m.
  EXPECT_NE(row.find(",1072.8,984.3,"), std::string::npos) << row.substr(0, 200);
  const auto gj = nlohmann::json::parse(GeoJson(a.profile, g, info));
  EXPECT_EQ(gj["type"], "FeatureCollection");
  EXPECT_EQ(gj["features"][0]["geometry"]["coordinates"].size(), a.profile.points.size());
  EXPECT_NEAR(gj["features"][0]["geometry"]["coordinates"][0][1].get<double>(), 35.0 - 0.0135,
              0.001);
  const std::string kml = Kml(a.profile, g, info);
  EXPECT_NE(kml.find("<altitudeMode>absolute</altitudeMode>"), std::string::npos);
  EXPECT_NE(kml.find("-97.00000000,34.98"), std::string::npos);
  const std::string profile = ProfileCsv(a.profile, g);
  EXPECT_EQ(std::count(profile.begin(), profile.end(), '\n'),
            static_cast<long>(a.profile.points.size() + 1));
}

// `deptrack analyze` through the binary, on departure folders as the
// recorder writes them (smoothed.csv, site.toml): every output written, the
// departure catalogued, a broken folder named while the others still go.
TEST(AnalyzeCommand, AnalysesFoldersWritesEveryOutputAndCataloguesThem) {
  const testing::TempDir dir;
  const auto s = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  const auto g = RunwayGeometryFromSite(s);
  std::vector<fusion::FusedState> states;
  for (const TrackState& t : Make(Climb{}, g)) {
    fusion::FusedState f;
    f.t = t.t;
    f.p_enu_m = t.p_enu_m;
    f.v_enu_mps = t.v_enu_mps;
    f.p_cov_m2 = t.p_cov_m2;
    f.v_cov = t.v_cov;
    f.cameras = "master+remote";
    states.push_back(f);
  }
  const fs::path good = dir.path() / "departures" / "20140804T120000.000Z-001";
  const fs::path bad = dir.path() / "departures" / "20140804T130000.000Z-002";
  fs::create_directories(good);
  fs::create_directories(bad);
  const std::string csv =
      fusion::FusedCsv(states, g.frame, g.runway, TimeBase::kUnixEpoch, "smoothed");
  dir.Write("departures/20140804T120000.000Z-001/smoothed.csv", csv);
  dir.Write("departures/20140804T120000.000Z-001/site.toml", site::Describe(s));
  dir.Write("departures/20140804T130000.000Z-002/smoothed.csv",
            csv.substr(0, csv.find('\n', csv.find('\n') + 1) + 1));  // one state
  dir.Write("departures/20140804T130000.000Z-002/site.toml", site::Describe(s));
  const fs::path out = dir.path() / "analysis";
  const fs::path db = dir.path() / "catalogue.sqlite";
  const std::string log = (dir.path() / "log.txt").string();
  const std::string cmd = std::string(DEPTRACK_BINARY) + " analyze " +
                          (dir.path() / "departures").string() + " --out " + out.string() +
                          " --db " + db.string() + " --box kokc1 > " + log + " 2>&1";
  const int status = std::system(cmd.c_str());
  const std::string text = testing::ReadFile(log);
  ASSERT_TRUE(WIFEXITED(status)) << text;
  EXPECT_EQ(WEXITSTATUS(status), 65) << text;  // one folder could not be analysed
  EXPECT_NE(text.find("20140804T130000.000Z-002/smoothed.csv"), std::string::npos) << text;
  EXPECT_NE(text.find("at least two"), std::string::npos) << text;
  const fs::path res = out / good.filename();
  for (const char* f : {"analysis.json", "profile.csv", "adsb.csv", "track.geojson", "track.kml"})
    EXPECT_TRUE(fs::exists(res / f)) << f;
  const auto j = nlohmann::json::parse(testing::ReadFile((res / "analysis.json").string()));
  EXPECT_EQ(j["format"], "deptrack-analysis/1");
  EXPECT_EQ(j["runway"]["name"], "17R");
  EXPECT_EQ(j["verdict"], "pass") << j["failed"] << j["undecided"] << j["not_decidable"];
  const auto cat = archive::OpenCatalogue(db.string(), false);
  const auto rows = cat->Find({});
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0].id, "kokc1/20140804T120000.000Z-001");
  EXPECT_EQ(rows[0].verdict, "pass");
}

}  // namespace
}  // namespace deptrack::analysis

// Tests of the synthetic departure and of what a camera reports of it.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <set>

#include "deptrack/core/error.hpp"
#include "deptrack/sim/flight.hpp"
#include "deptrack/sim/matrix.hpp"
#include "deptrack/sim/scenario.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/video/stamps.hpp"
#include "support/support.hpp"

namespace deptrack {
namespace {

// A runway heading south, 3 km long, with its start at the frame origin.
geo::RunwayFrame SouthRunway(const geo::LocalFrame& frame) {
  return geo::RunwayFrame(frame, frame.LlaFromEnu({0, 0, 0}), frame.LlaFromEnu({0, -3000, 0}));
}

sim::DepartureOptions Calm() {
  sim::DepartureOptions o;
  o.jitter_accel_mps2 = 0.0;
  o.rate_hz = 20;
  o.duration_s = 120;
  return o;
}

TEST(Departure, RollsLiftsOffAndClimbsAtTheGradient) {
  const geo::LocalFrame frame({35.4, -97.6, 360});
  const auto runway = SouthRunway(frame);
  const auto o = Calm();
  const auto track = sim::SimulateDeparture(runway, o);
  ASSERT_GT(track.size(), 100u);
  // Brake release at the runway start, on the runway surface.
  const Eigen::Vector3d start =
      runway.EnuFromRunway({-runway.length_m(), 0, runway.start_height_m()});
  EXPECT_LT((track.front().p_enu_m - start).norm(), 1e-6);
  EXPECT_NEAR(track.front().v_enu_mps.norm(), 0.0, 1e-9);
  EXPECT_EQ(track[1].t - track[0].t, kNsPerSecond / 20);
  // Lift-off distance of a uniform acceleration to Vr: v²/2a. Until then the
  // aircraft is on the (sloping) runway surface.
  const double liftoff = o.rotate_speed_mps * o.rotate_speed_mps / (2 * o.roll_accel_mps2);
  for (const auto& s : track) {
    const auto r = runway.FromEnu(s.p_enu_m);
    const double from_start = r.along_m + runway.length_m();
    if (from_start < liftoff - 5) {
      EXPECT_NEAR(r.height_m, runway.start_height_m() * (1 - from_start / runway.length_m()), 1e-6);
      EXPECT_NEAR(r.cross_m, 0.0, 1e-6);
    }
  }
  // Well after rotation the climb gradient holds: height gained per metre
  // flown along the runway frame.
  const auto a = runway.FromEnu(track[track.size() / 2].p_enu_m);
  const auto b = runway.FromEnu(track.back().p_enu_m);
  EXPECT_NEAR((b.height_m - a.height_m) / (b.along_m - a.along_m), o.climb_gradient, 1e-4);
  // The flight stays on the centreline and heads south.
  EXPECT_NEAR(b.cross_m, 0.0, 1e-6);
  EXPECT_LT(track.back().v_enu_mps.y(), -40.0);
}

TEST(Departure, TurnsByTheRequestedAngleAfterTheTurnHeight) {
  const geo::LocalFrame frame({35.4, -97.6, 360});
  auto o = Calm();
  o.turn_height_m = 150;
  o.turn_deg = 90;  // right turn: from south to west
  const auto track = sim::SimulateDeparture(SouthRunway(frame), o);
  const auto& last = track.back();
  const double heading = std::atan2(last.v_enu_mps.x(), last.v_enu_mps.y()) * 180 / M_PI;
  EXPECT_NEAR(std::abs(heading), 90.0, 0.5);  // west
  EXPECT_LT(last.v_enu_mps.x(), 0.0);
  for (const auto& s : track) {
    if (s.p_enu_m.z() - track.front().p_enu_m.z() < 149) {
      EXPECT_NEAR(s.p_enu_m.x(), 0.0, 1e-6);
    }
  }
}

TEST(Departure, JitterIsSeededAndBounded) {
  const geo::LocalFrame frame({35.4, -97.6, 360});
  sim::DepartureOptions o;
  o.seed = 7;
  const auto a = sim::SimulateDeparture(SouthRunway(frame), o);
  const auto b = sim::SimulateDeparture(SouthRunway(frame), o);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.back().p_enu_m, b.back().p_enu_m);
  o.seed = 8;
  const auto c = sim::SimulateDeparture(SouthRunway(frame), o);
  EXPECT_NE(a.back().p_enu_m, c.back().p_enu_m);
  double max_dev = 0;
  for (const auto& s : c) max_dev = std::max(max_dev, std::abs(s.p_enu_m.x()));
  EXPECT_GT(max_dev, 0.1);   // it does deviate
  EXPECT_LT(max_dev, 60.0);  // but like a flown aircraft, not a random walk
}

TEST(Observe, StampsPixelsAndClockOffset) {
  const geo::LocalFrame frame({35.4, -97.6, 360});
  auto o = Calm();
  const auto track = sim::SimulateDeparture(SouthRunway(frame), o);
  camera::PinholeParams p;
  p.position_enu_m = {70, 300, 2};
  p.attitude = {180.0 + 3.2, 1.0, 0.0};  // looking south, toed in
  p.focal_px = 2000;
  p.principal_point_px = {320, 240};
  const camera::Pinhole cam(p);
  const camera::ImageSize image{640, 480};
  sim::ObservationOptions obs;
  obs.pixel_sigma_px = 0.0;
  obs.clock_offset_s = 0.4;
  const auto t2d = sim::ObserveTrack(cam, image, track, obs, "master");
  ASSERT_GT(t2d.obs.size(), 100u);
  EXPECT_EQ(t2d.camera, "master");
  for (const auto& ob : t2d.obs) {
    // stamp + offset = true time
    const auto s = sim::InterpolateState(track, ob.t + FromSeconds(0.4));
    const auto px = cam.Project(s.p_enu_m);
    ASSERT_TRUE(px);
    EXPECT_LT((*px - ob.px).norm(), 1e-9);
    EXPECT_TRUE(image.Contains(ob.px));
    EXPECT_GE(ob.area_px, obs.min_area_px - 0.5);
  }
  // The apparent size shrinks with range.
  EXPECT_GT(t2d.obs.front().area_px, t2d.obs.back().area_px);
}

TEST(Observe, NoiseAndOutliersHaveTheRequestedSize) {
  const geo::LocalFrame frame({35.4, -97.6, 360});
  const auto track = sim::SimulateDeparture(SouthRunway(frame), Calm());
  camera::PinholeParams p;
  p.position_enu_m = {70, 300, 2};
  p.attitude = {183.2, 1.0, 0.0};
  p.focal_px = 2000;
  p.principal_point_px = {320, 240};
  const camera::Pinhole cam(p);
  sim::ObservationOptions clean, noisy;
  clean.pixel_sigma_px = 0.0;
  noisy.pixel_sigma_px = 0.5;
  noisy.outlier_fraction = 0.05;
  noisy.outlier_px = 40;
  const auto a = sim::ObserveTrack(cam, {640, 480}, track, clean, "m");
  const auto b = sim::ObserveTrack(cam, {640, 480}, track, noisy, "m");
  // Compare frames present in both (noise can push a point out of the image).
  double ss = 0;
  int n = 0, outliers = 0;
  size_t j = 0;
  for (const auto& ob : b.obs) {
    while (j < a.obs.size() && a.obs[j].frame < ob.frame) ++j;
    if (j == a.obs.size() || a.obs[j].frame != ob.frame) continue;
    const double e = (ob.px - a.obs[j].px).norm();
    if (e > 10) {
      ++outliers;
      continue;
    }
    ss += (ob.px - a.obs[j].px).squaredNorm();
    ++n;
  }
  ASSERT_GT(n, 500);
  EXPECT_NEAR(std::sqrt(ss / (2 * n)), 0.5, 0.05);
  const double frac = static_cast<double>(outliers) / (n + outliers);
  EXPECT_NEAR(frac, 0.05, 0.02);
}

TEST(Truth, SampledAtTheGpsRateInLla) {
  const geo::LocalFrame frame({35.4, -97.6, 360});
  const auto track = sim::SimulateDeparture(SouthRunway(frame), Calm());
  const auto truth = sim::ToTruthTrack(track, frame, 5.0, TimeBase::kUnixEpoch);
  ASSERT_GT(truth.samples.size(), 500u);
  EXPECT_EQ(truth.samples[1].t - truth.samples[0].t, kNsPerSecond / 5);
  const auto& s = truth.samples[300];
  const Eigen::Vector3d back = frame.EnuFromLla(s.lla);
  EXPECT_LT((back - sim::InterpolateState(track, s.t).p_enu_m).norm(), 1e-6);
}

// The validation departure variants of the KOKC scenario.
class DepartureVariants : public ::testing::Test {
 protected:
  DepartureVariants() : site_(site::LoadSite(testing::RepoPath("config/kokc_17r.toml"))) {}
  sim::Scenario Make(const std::string& kind) const {
    sim::ScenarioOptions o;
    o.departure = kind;
    return sim::MakeScenario(site_, o);
  }
  site::Site site_;
};

double MaxSpeed(const std::vector<sim::StateEnu>& states) {
  double v = 0;
  for (const auto& s : states) v = std::max(v, s.v_enu_mps.norm());
  return v;
}

TEST_F(DepartureVariants, DefaultIsTheDepartureTheDataSetAlwaysHad) {
  const auto a = Make("default");
  const auto b = sim::MakeScenario(site_, sim::ScenarioOptions{});
  ASSERT_EQ(a.departure.states.size(), b.departure.states.size());
  EXPECT_EQ(a.departure.states.back().p_enu_m, b.departure.states.back().p_enu_m);
  EXPECT_EQ(a.departure_aircraft.name, "737");
  // The calibration flights do not depend on the departure chosen.
  const auto hard = Make("hard");
  for (size_t i = 0; i < a.calibration_flights.size(); ++i)
    EXPECT_EQ(a.calibration_flights[i].states.back().p_enu_m,
              hard.calibration_flights[i].states.back().p_enu_m);
  for (const auto& r : a.departure_render) {
    EXPECT_FALSE(r.clouds || r.illumination_step || r.bird_count > 0 || r.shake_sigma_px > 0);
    EXPECT_TRUE(r.second_track.empty() && r.occluder_px.empty());
  }
}

TEST_F(DepartureVariants, SenecaIsSlowerAndClimbsLess) {
  const auto jet = Make("default"), twin = Make("seneca");
  EXPECT_EQ(twin.departure_aircraft.name, "seneca");
  EXPECT_LT(MaxSpeed(twin.departure.states), 0.7 * MaxSpeed(jet.departure.states));
  const auto runway = site_.Runway();
  const auto h = [&](const sim::Scenario& s) {
    return runway.FromEnu(s.departure.states.back().p_enu_m).height_m;
  };
  EXPECT_LT(h(twin), h(jet));
}

TEST_F(DepartureVariants, TurnStartsWhereTheCamerasSeeIt) {
  const auto sc = Make("turn");
  EXPECT_EQ(sc.departure_aircraft.name, "747");
  const auto& st = sc.departure.states;
  auto heading = [](const sim::StateEnu& s) {
    return std::atan2(s.v_enu_mps.x(), s.v_enu_mps.y()) * 180 / M_PI;
  };
  EXPECT_NEAR(std::remainder(heading(st.back()) - heading(st[st.size() / 4]), 360.0), 35.0,
              2.0);  // right
  // First instant the heading has changed by 2°: some camera reports the
  // aircraft then.
  TimeNs turning = 0;
  const double h0 = heading(st[st.size() / 4]);
  for (const auto& s : st)
    if (s.v_enu_mps.norm() > 10 && std::abs(std::remainder(heading(s) - h0, 360.0)) > 2) {
      turning = s.t;
      break;
    }
  ASSERT_GT(turning, 0);
  bool seen = false;
  for (const auto& track : sc.departure.tracks)
    for (const auto& o : track.obs) seen = seen || std::abs(o.t - turning) < kNsPerSecond;
  EXPECT_TRUE(seen);
}

TEST_F(DepartureVariants, HardSwitchesOnEveryHardCase) {
  const auto sc = Make("hard");
  ASSERT_EQ(sc.departure_render.size(), site_.cameras.size());
  for (const auto& r : sc.departure_render) {
    EXPECT_TRUE(r.clouds);
    EXPECT_TRUE(r.illumination_step);
    EXPECT_GT(r.bird_count, 0);
    EXPECT_GT(r.shake_sigma_px, 0);
    EXPECT_EQ(r.occluder_px.size(), 4u);
    ASSERT_FALSE(r.second_track.empty());
    // The second aircraft lands on a runway ~350 m to the left.
    const auto touchdown = site_.Runway().FromEnu(r.second_track.back().p_enu_m);
    EXPECT_NEAR(touchdown.cross_m, -350.0, 20.0);
    EXPECT_LT(r.second_track.back().v_enu_mps.norm(), 1.0);  // stopped
  }
}

TEST_F(DepartureVariants, UnknownDepartureIsAConfigError) {
  sim::ScenarioOptions o;
  o.departure = "loop";
  try {
    sim::MakeScenario(site_, o);
    ADD_FAILURE();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("default, seneca, turn, hard"), std::string::npos);
  }
}

TEST_F(DepartureVariants, VideosSidecarsAndTheVideoRateTruth) {
  testing::TempDir dir;
  sim::ScenarioOptions o;
  const auto sc = sim::MakeScenario(site_, o);
  sim::DepartureVideoOptions v;
  v.max_seconds = 0.5;
  const auto out = sim::WriteDepartureVideos(dir.path().string(), sc, site_, o, v);
  ASSERT_EQ(out.videos.size(), site_.cameras.size());
  for (size_t c = 0; c < site_.cameras.size(); ++c) {
    const auto& video = out.videos[c];
    EXPECT_EQ(video.video_path,
              (dir.path() / ("departure_" + site_.cameras[c].name + ".avi")).string());
    const auto stamps = video::ReadFrameStamps(video.stamps_path);
    ASSERT_EQ(stamps.value.size(), 8u);  // 0.5 s at 15 Hz
    // Frame 0 at brake release plus the camera's phase, minus the clock offset.
    EXPECT_EQ(stamps.value[0].utc, sc.departure.states.front().t +
                                       FromSeconds(0.017 * static_cast<double>(c)) -
                                       FromSeconds(o.clock_offset_s));
  }
  const auto truth = io::ReadTruthCsv(out.truth_path, std::nullopt);
  EXPECT_TRUE(truth.rejected.empty());
  ASSERT_EQ(truth.value.samples.size(), 8u);
  const auto frame = site_.Frame();
  for (const auto& s : truth.value.samples) {
    const Eigen::Vector3d p = sim::InterpolateState(sc.departure.states, s.t).p_enu_m;
    EXPECT_LT((frame.EnuFromLla(s.lla) - p).norm(), 1e-3);
  }
  EXPECT_NE(testing::ReadFile(out.truth_path).find("utc,lat_deg,lon_deg,h_ellipsoid_m,e_m,n_m,u_m"),
            std::string::npos);
}

// --- Valid ranges (README "Valid ranges") -------------------------------------

// The ConfigError message of f(), or "no error".
template <typename F>
std::string ConfigErrorOf(F&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "no error";
}

TEST_F(DepartureVariants, AbsurdScenarioOptionsAreRefusedBeforeAnythingIsSimulated) {
  struct Case {
    const char* what;
    void (*set)(sim::ScenarioOptions&);
    const char* must_name;
  };
  const Case cases[] = {
      // 1e6 Hz ran for hours (and above ~1e9 Hz the frame step rounds to 0 ns).
      {"frame rate 1e6", [](sim::ScenarioOptions& o) { o.frame_rate_hz = 1e6; }, "frame_rate_hz"},
      {"frame rate 1e12", [](sim::ScenarioOptions& o) { o.frame_rate_hz = 1e12; }, "frame_rate_hz"},
      {"frame rate nan", [](sim::ScenarioOptions& o) { o.frame_rate_hz = std::nan(""); },
       "frame_rate_hz"},
      {"frame rate 0.01", [](sim::ScenarioOptions& o) { o.frame_rate_hz = 0.01; }, "frame_rate_hz"},
      {"GPS rate inf", [](sim::ScenarioOptions& o) { o.truth_rate_hz = INFINITY; },
       "truth_rate_hz"},
      {"clock offset 1e18", [](sim::ScenarioOptions& o) { o.clock_offset_s = 1e18; },
       "clock_offset_s"},
      {"clock offset nan", [](sim::ScenarioOptions& o) { o.clock_offset_s = std::nan(""); },
       "clock_offset_s"},
      {"seed 2^64 - 1 (a wrapped -1)", [](sim::ScenarioOptions& o) { o.seed = ~0ULL; }, "seed"},
      {"pixel sigma inf", [](sim::ScenarioOptions& o) { o.pixel_sigma_px = INFINITY; },
       "pixel_sigma_px"},
      {"outliers 0.5", [](sim::ScenarioOptions& o) { o.outlier_fraction = 0.5; },
       "outlier_fraction"},
      {"yaw error nan", [](sim::ScenarioOptions& o) { o.yaw_error_deg = std::nan(""); },
       "yaw_error_deg"},
      {"span 1e300", [](sim::ScenarioOptions& o) { o.span_m = 1e300; }, "span_m"},
      {"t0 before 1970", [](sim::ScenarioOptions& o) { o.t0 = -1; }, "t0"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    sim::ScenarioOptions o;
    c.set(o);
    EXPECT_NE(o.Validate().find(c.must_name), std::string::npos) << o.Validate();
    const std::string msg = ConfigErrorOf([&] { sim::MakeScenario(site_, o); });
    EXPECT_NE(msg.find(c.must_name), std::string::npos) << msg;
  }
  // The edges are valid.
  sim::ScenarioOptions edge;
  edge.frame_rate_hz = sim::kMaxRateHz;
  edge.seed = sim::kMaxSeed;
  edge.clock_offset_s = -sim::kMaxClockOffsetS;
  EXPECT_EQ(edge.Validate(), "");
}

TEST_F(DepartureVariants, VideoOptionsAreBoundedBeforeAnyFileIsWritten) {
  testing::TempDir dir;
  const sim::ScenarioOptions o;
  const auto sc = sim::MakeScenario(site_, o);
  for (const double seconds : {-1.0, std::nan(""), 1e300, sim::kMaxVideoSeconds + 1}) {
    SCOPED_TRACE(seconds);
    sim::DepartureVideoOptions v;
    v.max_seconds = seconds;
    const std::string msg =
        ConfigErrorOf([&] { sim::WriteDepartureVideos(dir.path().string(), sc, site_, o, v); });
    EXPECT_NE(msg.find("max_seconds"), std::string::npos) << msg;
  }
  // Options that MakeScenario would have refused are refused here too.
  sim::ScenarioOptions fast = o;
  fast.frame_rate_hz = 1e6;
  const std::string msg =
      ConfigErrorOf([&] { sim::WriteDepartureVideos(dir.path().string(), sc, site_, fast, {}); });
  EXPECT_NE(msg.find("frame_rate_hz"), std::string::npos) << msg;
  EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}

TEST(SimRanges, FlightObservationAndTruthOptionsAreChecked) {
  const geo::LocalFrame frame({35.4, -97.6, 360});
  const auto runway = SouthRunway(frame);
  auto departure_error = [&](void (*set)(sim::DepartureOptions&)) {
    sim::DepartureOptions d = Calm();
    set(d);
    return ConfigErrorOf([&] { sim::SimulateDeparture(runway, d); });
  };
  // A day-long or endless departure would integrate for ever at 5 ms steps.
  EXPECT_NE(
      departure_error([](sim::DepartureOptions& d) { d.duration_s = 1e300; }).find("duration_s"),
      std::string::npos);
  EXPECT_NE(departure_error([](sim::DepartureOptions& d) { d.rate_hz = 0; }).find("rate_hz"),
            std::string::npos);
  EXPECT_NE(departure_error([](sim::DepartureOptions& d) {
              d.climb_gradient = std::nan("");
            }).find("climb_gradient"),
            std::string::npos);
  const auto track = sim::SimulateDeparture(runway, Calm());
  // A GPS rate whose step rounds to zero would never end.
  EXPECT_NE(ConfigErrorOf([&] {
              sim::ToTruthTrack(track, frame, 1e12, TimeBase::kUnixEpoch);
            }).find("rate_hz"),
            std::string::npos);
  const camera::Pinhole cam(camera::PinholeParams{});
  sim::ObservationOptions obs;
  obs.rate_hz = 1e10;
  EXPECT_NE(ConfigErrorOf([&] {
              sim::ObserveTrack(cam, {640, 480}, track, obs, "master");
            }).find("rate_hz"),
            std::string::npos);
  obs = {};
  obs.clock_offset_s = 1e18;
  EXPECT_NE(ConfigErrorOf([&] {
              sim::ObserveTrack(cam, {640, 480}, track, obs, "master");
            }).find("clock_offset_s"),
            std::string::npos);
}

// --- The scenario matrix ------------------------------------------------------

TEST(ScenarioMatrix, CoversTheInstallationsTheTrackerMustWorkOn) {
  const auto& m = sim::ScenarioMatrix();
  ASSERT_GE(m.size(), 12u);
  EXPECT_EQ(m.front().name, "kokc");
  EXPECT_FALSE(m.front().installation);  // the shipped site, default departure
  std::set<std::string> placements, types, names;
  std::set<int> widths;
  std::set<double> rates;
  double min_baseline = 1e9, max_baseline = 0, min_f = 1e9, max_f = 0, min_g = 1, max_g = 0;
  int turning = 0, straight = 0, distractors = 0, low_quality = 0, h264 = 0, bright_top = 0,
      overcast = 0, temporal_noise = 0, one_sided = 0;
  for (const auto& e : m) {
    EXPECT_TRUE(names.insert(e.name).second) << "duplicate entry " << e.name;
    EXPECT_FALSE(e.description.empty()) << e.name;
    EXPECT_EQ(e.scenario.Validate(), "") << e.name;
    EXPECT_EQ(e.video.Validate(), "") << e.name;
    distractors += e.distractor ? 1 : 0;
    low_quality += e.video.jpeg_quality < 60 ? 1 : 0;
    h264 += e.video.codec == "h264" ? 1 : 0;
    if (!e.installation) continue;
    const auto& i = *e.installation;
    EXPECT_EQ(i.Validate(), "") << e.name;
    placements.insert(std::string(sim::ToString(i.placement)));
    widths.insert(i.image_width);
    rates.insert(e.scenario.frame_rate_hz);
    min_baseline = std::min(min_baseline, i.baseline_m);
    max_baseline = std::max(max_baseline, i.baseline_m);
    min_f = std::min(min_f, i.focal_px);
    max_f = std::max(max_f, i.focal_px);
    one_sided += i.straddle ? 0 : 1;
    ASSERT_TRUE(e.scenario.custom) << e.name;
    const auto& d = *e.scenario.custom;
    types.insert(d.aircraft);
    min_g = std::min(min_g, d.climb_gradient);
    max_g = std::max(max_g, d.climb_gradient);
    (d.turn_deg != 0 ? turning : straight)++;
    const auto& look = d.look;
    if (look.aircraft_top_bgr && (*look.aircraft_top_bgr)[1] > look.sky_horizon_bgr[1])
      ++bright_top;                              // a silhouette partly brighter than the sky
    if (look.aircraft_bgr[1] > 120) ++overcast;  // a grey aircraft, low contrast
    if (look.row_noise_sigma_gray > 0 || look.fixed_pattern_sigma_gray > 0 ||
        look.gain_flicker_sigma > 0)
      ++temporal_noise;
  }
  EXPECT_EQ(placements, (std::set<std::string>{"start", "middle", "end"}));
  EXPECT_EQ(widths, (std::set<int>{640, 1280, 1920}));
  EXPECT_EQ(rates, (std::set<double>{25.0, 30.0}));
  EXPECT_EQ(types, (std::set<std::string>{"seneca", "737", "747"}));
  EXPECT_LE(min_baseline, 60);
  EXPECT_GE(max_baseline, 300);
  EXPECT_LE(min_f, 1500);
  EXPECT_GE(max_f, 9000);
  EXPECT_LE(min_g, 0.03);
  EXPECT_GE(max_g, 0.12);
  EXPECT_GE(turning, 3);
  EXPECT_GE(straight, 3);
  EXPECT_GE(distractors, 2);
  EXPECT_GE(low_quality, 1);
  EXPECT_GE(h264, 1);
  EXPECT_GE(bright_top, 2);
  EXPECT_GE(overcast, 2);
  EXPECT_GE(temporal_noise, 3);
  EXPECT_GE(one_sided, 2);
  EXPECT_THROW(sim::MatrixEntryByName("nowhere"), ConfigError);
}

// Every synthetic installation is a valid site file, its boxes are where
// the entry says, and both cameras see the calibration flights and the
// departure (otherwise the entry would measure nothing).
TEST(ScenarioMatrix, EveryInstallationIsAValidSiteThatSeesItsFlights) {
  for (const auto& e : sim::ScenarioMatrix()) {
    if (!e.installation) continue;
    SCOPED_TRACE(e.name);
    const auto toml = sim::InstallationSiteToml(e.name, *e.installation, *e.scenario.custom);
    const auto site = site::SiteFromToml(toml, e.name + "/site.toml");
    ASSERT_EQ(site.Validate(), "");
    ASSERT_EQ(site.cameras.size(), 2u);
    const auto runway = site.Runway();
    const auto frame = site.Frame();
    const auto master = runway.FromEnu(frame.EnuFromLla(site.Point("Master box").lla));
    const auto remote = runway.FromEnu(frame.EnuFromLla(site.Point("Remote box").lla));
    EXPECT_NEAR(std::hypot(master.cross_m - remote.cross_m, master.along_m - remote.along_m),
                e.installation->baseline_m, 0.01);
    if (e.installation->straddle) {
      EXPECT_GT(master.cross_m, 0);  // the aircraft passes between the boxes
      EXPECT_LT(remote.cross_m, 0);
    } else {
      EXPECT_LT(master.cross_m, 0);
      EXPECT_LT(remote.cross_m, 0);
    }
    const auto sc = sim::MakeScenario(site, e.scenario);
    EXPECT_EQ(sc.departure_aircraft.name, e.scenario.custom->aircraft);
    auto in_image = [&](const io::Track2d& t) {
      int n = 0;
      for (const auto& o : t.obs) n += o.state == io::DetectionState::kDetected ? 1 : 0;
      return n;
    };
    for (size_t c = 0; c < 2; ++c) {
      EXPECT_GE(in_image(sc.departure.tracks[c]), 100) << site.cameras[c].name << " departure";
      int calib = 0;
      for (const auto& f : sc.calibration_flights) calib += in_image(f.tracks[c]);
      EXPECT_GE(calib, 200) << site.cameras[c].name << " calibration flights";
    }
  }
}

}  // namespace
}  // namespace deptrack

// The hypothesis selector on the KOKC nominal pair: a simulated 3 %
// climb-out seen by both cameras (master 15 Hz, remote 25 Hz, frames offset
// in time) beside other targets each camera's tracker also follows: a bird
// near the master, an aircraft on approach, a shaking pole, a wrong early
// target; a tracker restart; bad input and options.
#include "deptrack/fusion/association.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <numbers>
#include <string>

#include "deptrack/core/error.hpp"
#include "deptrack/plan/plan.hpp"
#include "deptrack/sim/flight.hpp"
#include "deptrack/site/site.hpp"
#include "support/support.hpp"

namespace deptrack::fusion {
namespace {

constexpr double kSigmaPx = 0.4;
constexpr TimeNs kT0 = 1'374'838'153 * kNsPerSecond;  // brake release
constexpr int kMaster = 0;
constexpr int kRemote = 1;

TimeNs At(double s) { return kT0 + FromSeconds(s); }

// One measurement of a camera's hypothesis, and which target it is of.
struct Shot {
  int hypothesis = 0;
  std::string target;
  PixelMeasurement m;
};

// The KOKC nominal pair and what each camera's tracker reports. Every
// target's path starts at brake release, so a camera's frames of all its
// targets share their stamps.
struct Scene {
  site::Site site = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  std::vector<camera::Pinhole> cams;
  std::vector<camera::ImageSize> sizes;
  std::vector<sim::StateEnu> departure;
  std::vector<Shot> shots;

  Scene() {
    for (const site::CameraInstall& c : site.cameras) {
      cams.push_back(plan::MakeNominalCamera(site, c.name));
      sizes.push_back(plan::NominalImageSize(site, c.name));
    }
    sim::DepartureOptions d;
    d.t0 = kT0;
    d.climb_gradient = 0.03;
    d.duration_s = 75.0;  // in both cameras' view from about 37 s
    d.seed = 9;
    departure = sim::SimulateDeparture(site.Runway(), d);
  }
  std::vector<const camera::Camera*> ptrs() const { return {&cams[0], &cams[1]}; }

  // Camera `cam` reports `path` (within its image) as hypothesis `id`,
  // between `from` and `until`; returns the number of measurements.
  int See(int cam, int id, const std::string& target, const std::vector<sim::StateEnu>& path,
          TimeNs from = 0, TimeNs until = std::numeric_limits<TimeNs>::max(),
          double area_px = 0.0) {
    sim::ObservationOptions o;
    o.rate_hz = cam == kMaster ? 15.0 : 25.0;
    o.phase = cam == kMaster ? 0 : 11'000'000;
    o.pixel_sigma_px = kSigmaPx;
    o.span_m = target == "bird" ? 0.8 : 12.0;
    o.seed = std::hash<std::string>{}(target) + static_cast<std::uint64_t>(10 * cam + id);
    const io::Track2d track = sim::ObserveTrack(cams[static_cast<std::size_t>(cam)],
                                                sizes[static_cast<std::size_t>(cam)], path, o, "");
    int n = 0;
    for (const io::Observation2d& obs : track.obs) {
      if (obs.t < from || obs.t >= until) continue;
      // The box's larger side: the simulated blob is its apparent span wide
      // and a quarter of that tall.
      const double extent_px = 2.0 * std::sqrt(obs.area_px);
      shots.push_back({id, target, {obs.t, cam, obs.px, kSigmaPx, obs.frame, area_px, extent_px}});
      ++n;
    }
    return n;
  }
};

// A path over the departure's time span from a function of seconds since
// brake release (velocity by central difference).
std::vector<sim::StateEnu> Path(const std::function<Eigen::Vector3d(double)>& p) {
  std::vector<sim::StateEnu> out;
  constexpr double kStep = 0.02;
  for (double s = 0.0; s <= 75.0 + 1e-9; s += kStep) {
    out.push_back({At(s), p(s), (p(s + 1e-3) - p(s - 1e-3)) / 2e-3});
  }
  return out;
}

// Per target and camera: measurements offered and passed, the stamps of the
// first of each.
struct Tally {
  int offered = 0, passed = 0;
  TimeNs first_offered = 0;
  TimeNs first_passed = std::numeric_limits<TimeNs>::max();
  int held_after_first_pass = 0;
};
using Tallies = std::map<std::pair<std::string, int>, Tally>;

// Offers every shot in time order (the pipeline's merge); `each` sees the
// selector after every offer.
Tallies Replay(HypothesisSelector& sel, std::vector<Shot> shots,
               const std::function<void(const Shot&, const HypothesisSelector&)>& each = {}) {
  std::stable_sort(shots.begin(), shots.end(),
                   [](const Shot& a, const Shot& b) { return a.m.t < b.m.t; });
  Tallies tallies;
  for (const Shot& s : shots) {
    Tally& t = tallies[{s.target, s.m.camera}];
    if (t.offered++ == 0) t.first_offered = s.m.t;
    if (sel.Offer(s.hypothesis, s.m)) {
      ++t.passed;
      t.first_passed = std::min(t.first_passed, s.m.t);
    } else if (t.passed > 0) {
      ++t.held_after_first_pass;
    }
    if (each) each(s, sel);
  }
  return tallies;
}

// Adds the departure as hypothesis master_id of the master and remote_id of
// the remote and replays the scene: the departure is selected in both
// cameras, passed from then on, and none of `other`'s measurements pass.
void ExpectOnlyTheDepartureSelected(Scene& sc, const std::string& other, int master_id,
                                    int remote_id) {
  sc.See(kMaster, master_id, "departure", sc.departure);
  sc.See(kRemote, remote_id, "departure", sc.departure);
  HypothesisSelector sel(sc.ptrs(), AssociationOptions{});
  const Tallies t = Replay(sel, sc.shots);
  EXPECT_EQ(sel.selected(kMaster), master_id);
  EXPECT_EQ(sel.selected(kRemote), remote_id);
  for (const int cam : {kMaster, kRemote}) {
    EXPECT_EQ(t.at({other, cam}).passed, 0) << cam;
    const Tally& d = t.at({"departure", cam});
    EXPECT_EQ(d.held_after_first_pass, 0) << cam;
    EXPECT_GT(d.passed, 0.9 * d.offered) << cam;
  }
}

TEST(Association, ABirdSeenByTheMasterOnlyIsNeverPassed) {
  // A bird 250-350 m from the master, drifting across its view and bobbing,
  // from before the departure enters the view until after it is selected;
  // the remote camera, 145 m to the side, does not see it.
  Scene sc;
  const camera::Ray ray = sc.cams[kMaster].BackProject({150.0, 200.0});
  const Eigen::Vector3d across = ray.direction_enu.cross(Eigen::Vector3d::UnitZ()).normalized();
  const auto bird = Path([&](double s) {
    const double u = s - 28.0;
    return Eigen::Vector3d(ray.origin_enu_m + (250.0 + 7.0 * u) * ray.direction_enu +
                           1.1 * u * across +
                           Eigen::Vector3d(0, 0, 1.5 * std::sin(2.0 * std::numbers::pi * u / 3.0)));
  });
  const int bird_shots = sc.See(kMaster, 2, "bird", bird, At(28.0), At(45.0));
  ASSERT_GT(bird_shots, 150);
  ASSERT_EQ(sc.See(kRemote, 2, "bird", bird, At(28.0), At(45.0)), 0);
  ASSERT_GT(sc.See(kMaster, 1, "departure", sc.departure), 400);
  ASSERT_GT(sc.See(kRemote, 7, "departure", sc.departure), 700);

  HypothesisSelector sel(sc.ptrs(), AssociationOptions{});
  const Tallies t = Replay(sel, sc.shots);
  EXPECT_EQ(sel.selected(kMaster), 1);
  EXPECT_EQ(sel.selected(kRemote), 7);
  EXPECT_EQ(t.at({"bird", kMaster}).passed, 0);
  for (const int cam : {kMaster, kRemote}) {
    // Held only until the pair qualifies, soon after the remote camera (the
    // later one) first sees the aircraft; never after.
    const Tally& d = t.at({"departure", cam});
    EXPECT_LT(ToSeconds(d.first_passed - t.at({"departure", kRemote}).first_offered), 1.0) << cam;
    EXPECT_EQ(d.held_after_first_pass, 0) << cam;
    EXPECT_GT(d.passed, 0.9 * d.offered) << cam;
  }
  EXPECT_EQ(sel.stats().selections, 2);
  EXPECT_EQ(sel.stats().switches, 0);
  EXPECT_EQ(sel.stats().offered, sel.stats().passed + sel.stats().held);
}

// An aircraft landing northbound 25 m east of the extended centreline on a
// 3° glide path at 70 m/s, touching down 300 m south of the cameras; in
// both cameras' view about 22-43 s after brake release.
std::vector<sim::StateEnu> Landing(const Scene& sc) {
  const geo::RunwayFrame& rw = sc.site.Runway();
  const double glide = 3.0 * std::numbers::pi / 180.0;
  const Eigen::Vector3d touchdown =
      sc.departure.front().p_enu_m + 660.0 * rw.along_unit_enu() - 25.0 * rw.right_unit_enu();
  return Path([&](double s) {
    const double to_go = 70.0 * (55.0 - s);  // metres along the path before touchdown
    return Eigen::Vector3d(touchdown + to_go * std::cos(glide) * rw.along_unit_enu() +
                           to_go * std::sin(glide) * Eigen::Vector3d::UnitZ());
  });
}

TEST(Association, ALandingAircraftIsStereoConsistentButNeverSelected) {
  Scene sc;
  const auto landing = Landing(sc);
  ASSERT_GT(sc.See(kMaster, 3, "landing", landing, 0, At(50.0)), 150);
  ASSERT_GT(sc.See(kRemote, 4, "landing", landing, 0, At(50.0)), 250);
  {
    // Alone: its pixels are of one point, but its descent is not a departure's.
    HypothesisSelector alone(sc.ptrs(), AssociationOptions{});
    Replay(alone, sc.shots);
    EXPECT_GT(alone.stats().consistent, 0.95 * static_cast<double>(alone.stats().evaluations));
    EXPECT_GT(alone.stats().evaluations, 300);
    EXPECT_EQ(alone.stats().passed, 0);
    EXPECT_EQ(alone.selected(kMaster), std::nullopt);
  }
  ExpectOnlyTheDepartureSelected(sc, "landing", 1, 2);
}

TEST(Association, AShakingPoleBothCamerasSeeIsNeverSelected) {
  // A pole top near the cameras' aim point, 1.3 km out, swaying 5 cm at
  // 2 Hz, tracked from 12 s before the departure enters the view:
  // stereo-consistent, but not moving like an aircraft.
  Scene sc;
  const camera::Ray ray = sc.cams[kMaster].BackProject({330.0, 400.0});
  const Eigen::Vector3d top = ray.origin_enu_m + 1300.0 * ray.direction_enu;
  const auto pole = Path([&](double s) {
    return Eigen::Vector3d(top +
                           Eigen::Vector3d(0.05 * std::sin(4.0 * std::numbers::pi * s), 0, 0));
  });
  ASSERT_GT(sc.See(kRemote, 1, "pole", pole, At(25.0)), 1200);
  ASSERT_GT(sc.See(kMaster, 1, "pole", pole, At(25.0)), 700);
  ExpectOnlyTheDepartureSelected(sc, "pole", 2, 2);
}

TEST(Association, ABirdBothCamerasSeeFlyingLikeADepartureIsTooSmallToBeSelected) {
  // A bird (0.8 m span) 1.2 km out near the cameras' aim, flying away from
  // them at 20 m/s and climbing, tracked by both cameras from 12 s before
  // the departure enters the view: stereo-consistent, and its motion is
  // within a departure's bounds; its boxes make it under a metre across.
  Scene sc;
  const camera::Ray ray = sc.cams[kMaster].BackProject({330.0, 300.0});
  const Eigen::Vector3d across = ray.direction_enu.cross(Eigen::Vector3d::UnitZ()).normalized();
  const auto bird = Path([&](double s) {
    const double u = s - 25.0;
    return Eigen::Vector3d(ray.origin_enu_m + (1200.0 + 20.0 * u) * ray.direction_enu +
                           0.5 * u * across + Eigen::Vector3d(0, 0, 0.8 * u));
  });
  ASSERT_GT(sc.See(kMaster, 1, "bird", bird, At(25.0), At(33.0)), 100);
  ASSERT_GT(sc.See(kRemote, 1, "bird", bird, At(25.0), At(33.0)), 150);
  {
    // Without the size check its pair is selected: the premise.
    AssociationOptions o;
    o.min_aircraft_size_m = 0.0;
    HypothesisSelector unchecked(sc.ptrs(), o);
    const Tallies t = Replay(unchecked, sc.shots);
    EXPECT_GT(t.at({"bird", kMaster}).passed, 0);
    EXPECT_GT(t.at({"bird", kRemote}).passed, 0);
  }
  ExpectOnlyTheDepartureSelected(sc, "bird", 2, 2);
}

TEST(Association, AHypothesisAfterATrackerRestartIsAdoptedWhileTheOtherCameraKeepsItsSelection) {
  // The master's tracker loses the aircraft at 50 s and finds it again as a
  // new hypothesis 0.2 s later. Its old hypothesis ends forget_s after its
  // last measurement; then the new one is adopted at once, being
  // consistent with the remote camera's selection all along.
  Scene sc;
  const TimeNs restart = At(50.0);
  sc.See(kMaster, 1, "departure", sc.departure, 0, restart);
  const TimeNs last_old = sc.shots.back().m.t;
  sc.See(kMaster, 4, "restarted", sc.departure, restart + FromSeconds(0.2));
  sc.See(kRemote, 3, "departure", sc.departure);
  const AssociationOptions opts;
  HypothesisSelector sel(sc.ptrs(), opts);
  TimeNs adopted = 0;
  int remote_lost = 0;
  const Tallies t = Replay(sel, sc.shots, [&](const Shot& s, const HypothesisSelector& h) {
    if (s.m.t > restart && h.selected(kRemote) != 3) ++remote_lost;
    if (adopted == 0 && h.selected(kMaster) == 4) adopted = s.m.t;
  });
  EXPECT_EQ(remote_lost, 0);
  const double after = ToSeconds(adopted - last_old);
  EXPECT_GE(after, opts.forget_s);
  EXPECT_LT(after, opts.forget_s + 0.1);
  const Tally& restarted = t.at({"restarted", kMaster});
  EXPECT_EQ(restarted.first_passed, adopted);
  EXPECT_EQ(restarted.held_after_first_pass, 0);
  EXPECT_EQ(t.at({"departure", kRemote}).held_after_first_pass, 0);
  EXPECT_EQ(sel.stats().ended, 1);
  EXPECT_EQ(sel.stats().selections, 3);
  EXPECT_EQ(sel.stats().switches, 0);
}

TEST(Association, AWrongEarlyChoiceIsReplaced) {
  // Until 45 s the master's first hypothesis follows something 10 % farther
  // along the remote camera's line of sight than the aircraft (the remote
  // camera cannot tell them apart, and it moves like a departure); then it
  // sinks away. The master finds the aircraft itself 1.5 s after the first.
  Scene sc;
  const Eigen::Vector3d remote = sc.cams[kRemote].Center();
  const double diverge_s = 45.0;
  const auto wrong = Path([&](double s) {
    const Eigen::Vector3d p = sim::InterpolateState(sc.departure, At(s)).p_enu_m;
    return Eigen::Vector3d(remote + 1.1 * (p - remote) -
                           Eigen::Vector3d(0, 0, 6.0 * std::max(0.0, s - diverge_s)));
  });
  ASSERT_GT(sc.See(kMaster, 1, "wrong", wrong, 0, At(50.0)), 100);
  const TimeNs first = sc.shots.front().m.t;
  sc.See(kMaster, 2, "departure", sc.departure, std::max(first, At(37.0)) + FromSeconds(1.5));
  sc.See(kRemote, 5, "departure", sc.departure);

  HypothesisSelector sel(sc.ptrs(), AssociationOptions{});
  TimeNs chosen_wrong = 0, replaced = 0;
  Replay(sel, sc.shots, [&](const Shot& s, const HypothesisSelector& h) {
    if (chosen_wrong == 0 && h.selected(kMaster) == 1 && h.selected(kRemote) == 5)
      chosen_wrong = s.m.t;
    if (replaced == 0 && h.selected(kMaster) == 2) replaced = s.m.t;
  });
  ASSERT_GT(chosen_wrong, 0);
  ASSERT_GT(replaced, chosen_wrong);
  const double after = ToSeconds(replaced - At(diverge_s));
  EXPECT_GT(after, 0.0);
  EXPECT_LT(after, 1.5);
  EXPECT_EQ(sel.selected(kMaster), 2);
  EXPECT_EQ(sel.selected(kRemote), 5);
  EXPECT_EQ(sel.stats().switches, 1);
}

// The departure's fin: 25 m behind the reference point along the velocity
// and 8 m above it, plus `shift_enu` (a second, separate object).
std::vector<sim::StateEnu> Fin(const Scene& sc, const Eigen::Vector3d& shift_enu = {0, 0, 0}) {
  return Path([&](double s) {
    const sim::StateEnu x = sim::InterpolateState(sc.departure, At(s));
    const Eigen::Vector3d back =
        x.v_enu_mps.norm() > 1.0 ? x.v_enu_mps.normalized() : Eigen::Vector3d(0, 0, 0);
    return Eigen::Vector3d(x.p_enu_m - 25.0 * back + Eigen::Vector3d(0, 0, 8.0) + shift_enu);
  });
}

// Both cameras follow the fin (`part_area_px`) from the first frame and the
// whole aircraft (`whole_area_px`, path `whole`) only from 2 s later, as
// when the body enters the view cut by the image edge and its centroid is
// not yet of one point in both images.
struct PartThenWhole {
  TimeNs part_selected = 0, whole_selected = 0, whole_seen = 0;
  HypothesisSelector sel;
};
PartThenWhole RunPartThenWhole(Scene& sc, const std::vector<sim::StateEnu>& whole,
                               double part_area_px, double whole_area_px) {
  const auto fin = Fin(sc);
  sc.See(kMaster, 1, "fin", fin, 0, std::numeric_limits<TimeNs>::max(), part_area_px);
  sc.See(kRemote, 1, "fin", fin, 0, std::numeric_limits<TimeNs>::max(), part_area_px);
  const TimeNs first =
      std::min_element(sc.shots.begin(), sc.shots.end(), [](const Shot& a, const Shot& b) {
        return a.m.t < b.m.t;
      })->m.t;
  PartThenWhole r{0, 0, first + FromSeconds(2.0),
                  HypothesisSelector(sc.ptrs(), AssociationOptions{})};
  sc.See(kMaster, 2, "whole", whole, r.whole_seen, std::numeric_limits<TimeNs>::max(),
         whole_area_px);
  sc.See(kRemote, 2, "whole", whole, r.whole_seen, std::numeric_limits<TimeNs>::max(),
         whole_area_px);
  Replay(r.sel, sc.shots, [&](const Shot& s, const HypothesisSelector& h) {
    if (r.part_selected == 0 && h.selected(kMaster) == 1 && h.selected(kRemote) == 1)
      r.part_selected = s.m.t;
    if (r.whole_selected == 0 && h.selected(kMaster) == 2 && h.selected(kRemote) == 2)
      r.whole_selected = s.m.t;
  });
  return r;
}

TEST(Association, TheWholeAircraftReplacesAPartOfItSelectedFirst) {
  Scene sc;
  const PartThenWhole r = RunPartThenWhole(sc, sc.departure, 150.0, 4000.0);
  ASSERT_GT(r.part_selected, 0);
  ASSERT_GT(r.whole_selected, r.part_selected);
  // Soon after the whole's pair qualifies.
  EXPECT_LT(ToSeconds(r.whole_selected - r.whole_seen), 1.5);
  EXPECT_EQ(r.sel.stats().wholes, 1);
  EXPECT_EQ(r.sel.stats().switches, 0);
  EXPECT_EQ(r.sel.stats().selections, 4);
  // The stamp from which the pipeline drops the part's states.
  EXPECT_EQ(r.sel.part_selected_since(), r.part_selected);
  EXPECT_EQ(r.sel.selected(kMaster), 2);
  EXPECT_EQ(r.sel.selected(kRemote), 2);
}

TEST(Association, APartStaysSelectedAgainstADetectionNotLargerOrNotMovingWithIt) {
  {
    // About the fin's size: nothing tells which is the aircraft's whole.
    Scene sc;
    const PartThenWhole r = RunPartThenWhole(sc, sc.departure, 150.0, 200.0);
    EXPECT_GT(r.part_selected, 0);
    EXPECT_EQ(r.whole_selected, 0);
    EXPECT_EQ(r.sel.stats().wholes, 0);
  }
  {
    // Larger and at the departure's velocity, but 300 m to the side: another
    // object, not the fin's aircraft.
    Scene sc;
    const PartThenWhole r =
        RunPartThenWhole(sc, Fin(sc, 300.0 * sc.site.Runway().right_unit_enu()), 150.0, 4000.0);
    EXPECT_GT(r.part_selected, 0);
    EXPECT_EQ(r.whole_selected, 0);
    EXPECT_EQ(r.sel.stats().wholes, 0);
    EXPECT_EQ(r.sel.selected(kMaster), 1);
  }
}

TEST(Association, RejectsBadInputAndOptions) {
  Scene sc;
  HypothesisSelector sel(sc.ptrs(), AssociationOptions{});
  const PixelMeasurement m{At(40.0), kMaster, {320, 240}, 0.5, 7};
  EXPECT_FALSE(sel.Offer(1, m));
  const auto expect_input = [&](const PixelMeasurement& bad, const char* what) {
    try {
      sel.Offer(1, bad);
      ADD_FAILURE() << "no InputError for " << what;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  PixelMeasurement bad = m;
  bad.t += 1'000'000;
  bad.camera = 2;
  expect_input(bad, "camera index 2");
  bad.camera = -1;
  expect_input(bad, "camera index -1");
  bad = m;
  bad.t += 1'000'000;
  bad.px.y() = std::nan("");
  expect_input(bad, "non-finite pixel");
  bad.px.y() = std::numeric_limits<double>::infinity();
  expect_input(bad, "non-finite pixel");
  bad = m;
  bad.t += 1'000'000;
  bad.sigma_px = 0;
  expect_input(bad, "sigma_px");
  bad.sigma_px = std::nan("");
  expect_input(bad, "sigma_px");
  bad = m;
  bad.t += 1'000'000;
  bad.area_px = -1;
  expect_input(bad, "area_px");
  bad.area_px = std::nan("");
  expect_input(bad, "area_px");
  bad.area_px = 0;
  bad.extent_px = -3;
  expect_input(bad, "extent_px");
  expect_input(m, "not later than its previous");
  EXPECT_EQ(sel.stats().offered, 1);
  // Another hypothesis, or another camera, may have an earlier stamp.
  PixelMeasurement earlier = m;
  earlier.t -= 1'000'000;
  EXPECT_NO_THROW(sel.Offer(2, earlier));
  earlier.camera = kRemote;
  EXPECT_NO_THROW(sel.Offer(1, earlier));

  const auto expect_config = [&](const AssociationOptions& o, const char* field) {
    EXPECT_NE(o.Validate().find(field), std::string::npos) << o.Validate();
    EXPECT_THROW(HypothesisSelector(sc.ptrs(), o), ConfigError);
  };
  AssociationOptions o;
  o.min_consistent = 0;
  expect_config(o, "min_consistent");
  o = {};
  o.window = 5;
  expect_config(o, "window");
  o = {};
  o.max_pair_dt_s = 0;
  expect_config(o, "max_pair_dt_s");
  o = {};
  o.max_normalised_residual = std::nan("");
  expect_config(o, "max_normalised_residual");
  o = {};
  o.max_speed_mps = -1;
  expect_config(o, "max_speed_mps");
  o = {};
  o.min_speed_mps = 200;
  expect_config(o, "min_speed_mps");
  o = {};
  o.max_descent_mps = std::numeric_limits<double>::infinity();
  expect_config(o, "max_descent_mps");
  o = {};
  o.min_motion_span_s = 0;
  expect_config(o, "min_motion_span_s");
  o = {};
  o.forget_s = -2;
  expect_config(o, "forget_s");
  o = {};
  o.history_s = 0.1;
  expect_config(o, "history_s");
  o = {};
  o.max_part_distance_m = 0;
  expect_config(o, "max_part_distance_m");
  o = {};
  o.min_whole_area_ratio = 0.9;
  expect_config(o, "min_whole_area_ratio");
  o = {};
  o.min_aircraft_size_m = -1.0;
  expect_config(o, "min_aircraft_size_m");
  EXPECT_TRUE(AssociationOptions{}.Validate().empty());
  EXPECT_THROW(HypothesisSelector({sc.ptrs()[0]}, AssociationOptions{}), ConfigError);
  EXPECT_THROW(HypothesisSelector({sc.ptrs()[0], nullptr}, AssociationOptions{}), ConfigError);
}

}  // namespace
}  // namespace deptrack::fusion

// Stereo fusion filter and smoother: a simulated KOKC departure seen by the
// nominal camera pair with unsynchronised 15 Hz frames, against the exact
// trajectory; the RTS smoother against batch least squares on a linear toy
// problem; gating, resets, bad input, and the fused CSV.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <cmath>
#include <functional>
#include <map>
#include <memory>
#include <numbers>
#include <random>
#include <set>
#include <sstream>

#include "deptrack/analysis/evaluate.hpp"
#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/fusion/centroid.hpp"
#include "deptrack/fusion/filter.hpp"
#include "deptrack/fusion/output.hpp"
#include "deptrack/plan/plan.hpp"
#include "deptrack/sim/flight.hpp"
#include "deptrack/sim/render.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/triangulate/output.hpp"
#include "deptrack/triangulate/pairing.hpp"
#include "deptrack/triangulate/systematic.hpp"
#include "deptrack/triangulate/triangulate.hpp"
#include "support/support.hpp"

namespace deptrack::fusion {
namespace {

constexpr double kSigmaPx = 0.5;

// The KOKC nominal pair watching a 3 % climb-out; the remote camera's frames
// are 23 ms after the master's.
struct KokcRun {
  site::Site site = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  std::vector<camera::Pinhole> cams;
  std::vector<std::string> names;
  std::vector<sim::StateEnu> states;
  std::vector<io::Track2d> tracks;

  std::vector<const camera::Camera*> ptrs() const {
    std::vector<const camera::Camera*> p;
    for (const auto& c : cams) p.push_back(&c);
    return p;
  }
  std::vector<PixelMeasurement> Measurements() const {
    std::vector<PixelMeasurement> m;
    for (size_t c = 0; c < tracks.size(); ++c) {
      for (const auto& o : tracks[c].obs)
        m.push_back({o.t, static_cast<int>(c), o.px, kSigmaPx, o.frame});
    }
    std::stable_sort(m.begin(), m.end(), [](const auto& a, const auto& b) { return a.t < b.t; });
    return m;
  }
  Eigen::Vector3d Truth(TimeNs t) const { return sim::InterpolateState(states, t).p_enu_m; }
};

KokcRun MakeRun(double duration_s = 60.0) {
  KokcRun r;
  sim::DepartureOptions d;
  d.t0 = FromSeconds(1374838153.0);
  d.climb_gradient = 0.03;
  d.duration_s = duration_s;
  d.seed = 9;
  r.states = sim::SimulateDeparture(r.site.Runway(), d);
  uint64_t seed = 200;
  for (const site::CameraInstall& c : r.site.cameras) {
    r.cams.push_back(plan::MakeNominalCamera(r.site, c.name));
    r.names.push_back(c.name);
    sim::ObservationOptions o;
    o.rate_hz = 15;
    o.phase = c.name == "remote" ? 23'000'000 : 0;
    o.pixel_sigma_px = kSigmaPx;
    o.seed = ++seed;
    r.tracks.push_back(sim::ObserveTrack(r.cams.back(), plan::NominalImageSize(r.site, c.name),
                                         r.states, o, c.name));
  }
  return r;
}

const KokcRun& SharedRun() {
  static const KokcRun run = MakeRun();
  return run;
}

double Nees(const FusedState& s, const Eigen::Vector3d& truth) {
  const Eigen::Vector3d e = s.p_enu_m - truth;
  return e.dot(s.p_cov_m2.ldlt().solve(e));
}

// The run's measurements with camera `cam`'s pixels before `until` replaced
// by the projection of another point, `wrong(truth)`.
std::vector<PixelMeasurement> WithWrongTarget(
    const KokcRun& run, int cam, TimeNs until,
    const std::function<Eigen::Vector3d(const Eigen::Vector3d&)>& wrong) {
  std::vector<PixelMeasurement> m = run.Measurements();
  for (auto& x : m) {
    if (x.camera != cam || x.t >= until) continue;
    const auto px = run.cams[static_cast<size_t>(cam)].Project(wrong(run.Truth(x.t)));
    if (px) x.px = *px;
  }
  return m;
}

TEST(Fusion, APairOffTheEpipolarLineStartsNoTrack) {
  // For its first 10 s the master camera follows something 8 m above the
  // aircraft (a bird): paired with the remote camera's aircraft the two
  // pixels are of no one point (the triangulation finds them inconsistent),
  // so no track starts until the master finds the aircraft.
  const KokcRun& run = SharedRun();
  const TimeNs until =
      std::max(run.tracks[0].obs.front().t, run.tracks[1].obs.front().t) + FromSeconds(10.0);
  const auto m = WithWrongTarget(run, 0, until, [](const Eigen::Vector3d& p) {
    return Eigen::Vector3d(p + Eigen::Vector3d(0, 0, 8.0));
  });
  const FusionResult res = FuseOffline(run.ptrs(), run.names, m, FilterOptions{});
  ASSERT_FALSE(res.filtered.empty());
  EXPECT_GE(res.filtered.front().t, until);
  for (const auto& s : res.smoothed) EXPECT_LT((s.p_enu_m - run.Truth(s.t)).norm(), 5.0);
}

TEST(Fusion, ACameraLockedOutRestartsOnATrackBothCamerasSupport) {
  // For its first 10 s the master camera follows a point 10 % farther along
  // the remote camera's line of sight (the remote camera cannot tell them
  // apart), so the track starts 100-200 m off. When the master finds the
  // aircraft, its measurements are gated while the remote camera's are
  // still accepted: the filter restarts on the pair both cameras support.
  const KokcRun& run = SharedRun();
  const Eigen::Vector3d remote = run.cams[1].params().position_enu_m;
  const TimeNs until = run.Measurements().front().t + FromSeconds(10.0);
  const auto m = WithWrongTarget(run, 0, until, [&](const Eigen::Vector3d& p) {
    return Eigen::Vector3d(remote + 1.1 * (p - remote));
  });
  // The remote camera's pixels are those of the wrong point too.
  const FusionResult res = FuseOffline(run.ptrs(), run.names, m, FilterOptions{});
  ASSERT_FALSE(res.filtered.empty());
  EXPECT_GT((res.filtered.front().p_enu_m - run.Truth(res.filtered.front().t)).norm(), 50.0);
  EXPECT_GE(res.stats.one_camera_restarts, 1);
  // From 5 s after the master found the aircraft the smoothed track is on it.
  int late = 0;
  for (const auto& s : res.smoothed) {
    if (s.t < until + FromSeconds(5.0)) continue;
    ++late;
    EXPECT_LT((s.p_enu_m - run.Truth(s.t)).norm(), 5.0);
  }
  EXPECT_GT(late, 100);
}

TEST(Fusion, AFewBiasedDetectionsOfOneCameraDoNotRestartTheTrackTheOtherSupports) {
  // 20 s in, the remote camera's detections go 6 px off (12 sigma: its
  // tracker latched onto a compression artefact beside the aircraft) for
  // 1.15 s, then it has none for 3 s. Its gated measurements lock it out,
  // and the next paired with the master's starts a candidate some 20 m
  // along the master's ray (3.3 m per pixel of disparity there); the
  // remote's one or two later detections cannot confirm it, so the live
  // track (the master's alone meanwhile) is kept, and the remote's good
  // detections rejoin it.
  const KokcRun& run = SharedRun();
  const TimeNs from = run.Measurements().front().t + FromSeconds(20.0);
  const TimeNs bias_until = from + FromSeconds(1.15);
  const TimeNs gap_until = bias_until + FromSeconds(3.0);
  std::vector<PixelMeasurement> m;
  for (PixelMeasurement x : run.Measurements()) {
    if (x.camera == 1 && x.t >= from && x.t < gap_until) {
      if (x.t >= bias_until) continue;
      x.px.x() += 6.0;
    }
    m.push_back(x);
  }
  const auto max_error = [&](const FusionResult& r) {
    double e = 0.0;
    for (const auto& s : r.smoothed) e = std::max(e, (s.p_enu_m - run.Truth(s.t)).norm());
    return e;
  };
  const FusionResult res = FuseOffline(run.ptrs(), run.names, m, FilterOptions{});
  EXPECT_EQ(res.stats.one_camera_restarts, 0);
  EXPECT_GE(res.stats.candidates_dropped, 1);
  EXPECT_EQ(res.stats.segments, 1);
  EXPECT_LT(max_error(res), 3.0);
  // Taking the fresh start at once (the candidate confirmed by its own two
  // samples) starts a segment on the biased pair.
  FilterOptions at_once;
  at_once.restart_confirm_hits = 1;
  const FusionResult bad = FuseOffline(run.ptrs(), run.names, m, at_once);
  EXPECT_GE(bad.stats.one_camera_restarts, 1);
  EXPECT_GT(max_error(bad), 8.0);
}

TEST(Fusion, SmoothedTrackIsFarBetterThanRawTriangulation) {
  const KokcRun& run = SharedRun();
  ASSERT_GT(run.tracks[0].obs.size(), 300u);
  ASSERT_GT(run.tracks[1].obs.size(), 300u);
  const FusionResult res = FuseOffline(run.ptrs(), run.names, run.Measurements(), FilterOptions{});
  EXPECT_EQ(res.stats.segments, 1);
  EXPECT_EQ(res.stats.resets, 0);
  EXPECT_LE(res.stats.gated, 3);  // no outliers in the data: only the gate's false alarms
  ASSERT_EQ(res.filtered.size(), res.smoothed.size());
  // Unsynchronised cameras: one state per measurement time.
  EXPECT_EQ(static_cast<std::int64_t>(res.filtered.size()),
            res.stats.accepted + 1);  // +1: the initial triangulation

  // Raw per-frame optimal triangulation at paired instants, over the same span.
  const auto paired = triangulate::PairByTime(run.tracks);
  const auto rows =
      triangulate::TriangulateInstants(paired, run.ptrs(), triangulate::Method::kOptimal, kSigmaPx);
  double raw2 = 0, smooth2 = 0, filt2 = 0;
  int n_raw = 0;
  for (const auto& r : rows) {
    if (!r.estimate || !r.estimate->ok()) continue;
    raw2 += (r.estimate->p_enu_m - run.Truth(r.t)).squaredNorm();
    ++n_raw;
  }
  ASSERT_GT(n_raw, 300);
  for (size_t k = 0; k < res.smoothed.size(); ++k) {
    smooth2 += (res.smoothed[k].p_enu_m - run.Truth(res.smoothed[k].t)).squaredNorm();
    filt2 += (res.filtered[k].p_enu_m - run.Truth(res.filtered[k].t)).squaredNorm();
  }
  const double raw_rms = std::sqrt(raw2 / n_raw);
  const double smooth_rms = std::sqrt(smooth2 / static_cast<double>(res.smoothed.size()));
  const double filt_rms = std::sqrt(filt2 / static_cast<double>(res.filtered.size()));
  EXPECT_LT(filt_rms, 0.8 * raw_rms) << "raw " << raw_rms << " filtered " << filt_rms;
  EXPECT_LT(smooth_rms, 0.4 * raw_rms) << "raw " << raw_rms << " smoothed " << smooth_rms;
  // The smoother's covariance is no larger than the filter's.
  for (size_t k = 0; k < res.smoothed.size(); ++k) {
    EXPECT_LE(res.smoothed[k].p_cov_m2.trace(), res.filtered[k].p_cov_m2.trace() * (1 + 1e-9));
  }
}

TEST(Fusion, InitialisesFromATriangulationOfBothCameras) {
  const KokcRun& run = SharedRun();
  StereoFilter f(run.ptrs(), run.names, FilterOptions{});
  const auto meas = run.Measurements();
  EXPECT_EQ(f.Add(meas[0]), Outcome::kBuffered);
  EXPECT_FALSE(f.Current().has_value());
  Outcome o = Outcome::kBuffered;
  size_t k = 1;
  for (; k < meas.size() && o == Outcome::kBuffered; ++k) o = f.Add(meas[k]);
  ASSERT_EQ(o, Outcome::kInitialised);
  // The master sees the aircraft first; the remote's first or second frame
  // completes a pair (its frames are 23 ms after the master's).
  const size_t first_remote = static_cast<size_t>(
      std::find_if(meas.begin(), meas.end(), [](const auto& x) { return x.camera == 1; }) -
      meas.begin());
  EXPECT_GT(first_remote, 1u);
  EXPECT_LE(k, first_remote + 3);
  const auto cur = f.Current();
  ASSERT_TRUE(cur.has_value());
  EXPECT_EQ(cur->cameras, "master+remote");
  EXPECT_EQ(cur->segment, 0);
  // The triangulated position, within its covariance; velocity from the prior.
  EXPECT_LT(Nees(*cur, run.Truth(cur->t)), 16.3);  // χ²(3) p 0.001
  EXPECT_NEAR(std::sqrt(cur->v_cov(0, 0)), FilterOptions{}.init_velocity_sigma_mps, 1e-9);
  EXPECT_GT(cur->p_cov_m2(1, 1), 0.01);
  EXPECT_EQ(f.stats().segments, 1);
}

TEST(Fusion, FilteredCovarianceIsConsistent) {
  const KokcRun& run = SharedRun();
  for (const MotionModel model :
       {MotionModel::kConstantVelocity, MotionModel::kConstantAcceleration}) {
    FilterOptions o;
    o.model = model;
    const FusionResult res = FuseOffline(run.ptrs(), run.names, run.Measurements(), o);
    double nees = 0, within = 0;
    for (const FusedState& s : res.filtered) {
      const double e = Nees(s, run.Truth(s.t));
      nees += e;
      within += e < 11.34;  // χ²(3) p 0.01
    }
    const double n = static_cast<double>(res.filtered.size());
    EXPECT_GT(nees / n, 2.0) << ToString(model);  // 3 expected
    EXPECT_LT(nees / n, 4.5) << ToString(model);
    EXPECT_GT(within / n, 0.95) << ToString(model);
  }
}

TEST(Fusion, OneCameraAloneStillUpdatesTheTrack) {
  KokcRun run = MakeRun();
  const TimeNs t_off = run.tracks[0].obs[200].t, t_on = t_off + kNsPerSecond;
  std::erase_if(run.tracks[1].obs,
                [&](const io::Observation2d& o) { return o.t >= t_off && o.t < t_on; });
  const FusionResult res = FuseOffline(run.ptrs(), run.names, run.Measurements(), FilterOptions{});
  EXPECT_EQ(res.stats.resets, 0);
  int master_frames = 0;
  for (const auto& o : run.tracks[0].obs) master_frames += o.t >= t_off && o.t < t_on;
  int alone = 0;
  double worst_nees = 0;
  for (size_t k = 0; k < res.filtered.size(); ++k) {
    const FusedState& s = res.filtered[k];
    if (k > 0) {
      EXPECT_LE(res.filtered[k].t - res.filtered[k - 1].t, kNsPerSecond / 15 + 1'000'000);
    }
    if (s.t < t_off || s.t >= t_on) continue;
    EXPECT_EQ(s.cameras, "master");
    ++alone;
    const double err = (s.p_enu_m - run.Truth(s.t)).norm();
    EXPECT_LT(err, 10.0);
    worst_nees = std::max(worst_nees, Nees(s, run.Truth(s.t)));
  }
  EXPECT_EQ(alone, master_frames);  // every master frame of the stretch updated the track
  EXPECT_GE(alone, 14);
  EXPECT_LT(worst_nees, 25.0);
}

// Pixel direction in camera `cam` along which a point moves when it slides
// along the other camera's ray: the epipolar line, where a centroid error
// changes only the depth and triangulation cannot see it.
Eigen::Vector2d EpipolarDirection(const camera::Camera& cam, const camera::Camera& other,
                                  const Eigen::Vector3d& p) {
  const Eigen::Vector3d along = (p - other.Center()).normalized();
  const Eigen::Vector2d d = *cam.Project(p + 20.0 * along) - *cam.Project(p);
  return d.normalized();
}

TEST(Fusion, GatesGrossErrorsAlongTheEpipolarLine) {
  KokcRun run = MakeRun();
  const auto cams = run.ptrs();
  std::set<std::int64_t> bad_frames;
  auto& remote = run.tracks[1].obs;
  int unseen_by_triangulation = 0;
  for (size_t k = 100; k < remote.size() - 50 && bad_frames.size() < 20; k += 9) {
    const Eigen::Vector3d p = run.Truth(remote[k].t);
    remote[k].px += 40.0 * EpipolarDirection(*cams[1], *cams[0], p);
    bad_frames.insert(remote[k].frame);
    // Triangulating it with the master's (exact-time) pixel: still "ok".
    const auto e = triangulate::Triangulate({{cams[0], *cams[0]->Project(p), kSigmaPx, "master"},
                                             {cams[1], remote[k].px, kSigmaPx, "remote"}},
                                            triangulate::Method::kOptimal);
    unseen_by_triangulation += e.ok();
  }
  ASSERT_EQ(bad_frames.size(), 20u);
  EXPECT_GE(unseen_by_triangulation, 18);

  StereoFilter f(cams, run.names, FilterOptions{});
  int bad_gated = 0;
  for (const PixelMeasurement& m : run.Measurements()) {
    const Outcome o = f.Add(m);
    if (m.camera == 1 && bad_frames.count(m.frame)) bad_gated += o == Outcome::kGated;
  }
  EXPECT_EQ(bad_gated, 20);
  EXPECT_GE(f.stats().gated, 20);
  EXPECT_LE(f.stats().gated, 23);
  EXPECT_EQ(f.stats().resets, 0);
  // The track is unharmed.
  const auto sm = f.Smoothed();
  double worst = 0;
  for (const auto& s : sm) worst = std::max(worst, (s.p_enu_m - run.Truth(s.t)).norm());
  EXPECT_LT(worst, 5.0);
}

TEST(Fusion, ResetsAndReinitialisesAfterAGapOrALostTrack) {
  KokcRun run = MakeRun();
  // A 6 s gap in both cameras (longer than max_coast_s = 5 s).
  const TimeNs gap0 = run.tracks[0].obs[60].t, gap1 = gap0 + 6 * kNsPerSecond;
  for (auto& t : run.tracks)
    std::erase_if(t.obs, [&](const io::Observation2d& o) { return o.t >= gap0 && o.t < gap1; });
  // Later both cameras jump 60 px right (locked onto something else) for 3 s.
  const TimeNs jump0 = gap1 + 4 * kNsPerSecond, jump1 = jump0 + 3 * kNsPerSecond;
  for (auto& t : run.tracks)
    for (auto& o : t.obs)
      if (o.t >= jump0 && o.t < jump1) o.px.x() += 60.0;
  StereoFilter f(run.ptrs(), run.names, FilterOptions{});
  std::vector<Outcome> outcomes;
  for (const PixelMeasurement& m : run.Measurements()) outcomes.push_back(f.Add(m));
  EXPECT_EQ(f.stats().resets, 3);  // gap, jump, jump back
  EXPECT_EQ(f.stats().segments, 4);
  EXPECT_EQ(std::count(outcomes.begin(), outcomes.end(), Outcome::kReset), 3);
  const auto filtered = f.Filtered();
  const auto smoothed = f.Smoothed();
  ASSERT_EQ(filtered.size(), smoothed.size());
  for (size_t k = 1; k < filtered.size(); ++k) {
    EXPECT_GE(filtered[k].segment, filtered[k - 1].segment);
    // Segments are smoothed separately: a segment's last state is its filtered one.
    if (filtered[k].segment != filtered[k - 1].segment) {
      EXPECT_EQ(smoothed[k - 1].p_enu_m, filtered[k - 1].p_enu_m);
    }
  }
  EXPECT_EQ(filtered.back().segment, 3);
  // The last segment tracks the aircraft again.
  EXPECT_LT((smoothed.back().p_enu_m - run.Truth(smoothed.back().t)).norm(), 10.0);
}

TEST(Fusion, ARestartDropsTheStatesOfAReplacedTargetAndStartsAgainFromTheNextMeasurements) {
  const KokcRun& run = SharedRun();
  const std::vector<PixelMeasurement> m = run.Measurements();
  ASSERT_GT(m.size(), 400u);
  StereoFilter f(run.ptrs(), run.names, FilterOptions{});
  for (std::size_t k = 0; k < 200; ++k) f.Add(m[k]);
  const std::size_t before = f.Filtered().size();
  ASSERT_GT(before, 100u);
  EXPECT_EQ(f.Filtered().back().segment, 0);

  // Drop the states from measurement 150's stamp on: the others stay as they were.
  const TimeNs from = m[150].t;
  const std::vector<FusedState> kept(f.Filtered().begin(), f.Filtered().end());
  const std::size_t dropped = f.Restart(from);
  EXPECT_GT(dropped, 0u);
  EXPECT_EQ(f.Filtered().size(), before - dropped);
  EXPECT_EQ(f.stats().discarded, static_cast<std::int64_t>(dropped));
  for (const FusedState& s : f.Filtered()) EXPECT_LT(s.t, from);
  EXPECT_EQ(f.Filtered().back().p_enu_m, kept[f.Filtered().size() - 1].p_enu_m);
  EXPECT_FALSE(f.Current().has_value());

  // The next segment starts from the measurements after the restart only.
  for (std::size_t k = 200; k < 260; ++k) f.Add(m[k]);
  ASSERT_TRUE(f.Current().has_value());
  EXPECT_EQ(f.Current()->segment, 1);
  EXPECT_GT(f.Filtered()[before - dropped].t, m[199].t);
  EXPECT_EQ(f.Smoothed().size(), f.Filtered().size());

  // A segment dropped whole leaves no gap in the segment numbers.
  f.Restart(m[200].t);
  for (std::size_t k = 260; k < 320; ++k) f.Add(m[k]);
  ASSERT_TRUE(f.Current().has_value());
  EXPECT_EQ(f.Current()->segment, 1);
  EXPECT_LT((f.Current()->p_enu_m - run.Truth(f.Current()->t)).norm(), 10.0);
  // Without a stamp nothing is dropped.
  const std::size_t n = f.Filtered().size();
  EXPECT_EQ(f.Restart(), 0u);
  EXPECT_EQ(f.Filtered().size(), n);
}

TEST(Fusion, RejectsBadInputAndOptions) {
  const KokcRun& run = SharedRun();
  StereoFilter f(run.ptrs(), run.names, FilterOptions{});
  PixelMeasurement m{FromSeconds(100.0), 0, {320, 240}, 0.5, 1};
  f.Add(m);
  PixelMeasurement earlier = m;
  earlier.t -= 1'000'000;
  EXPECT_THROW(f.Add(earlier), InputError);
  PixelMeasurement bad = m;
  bad.camera = 2;
  EXPECT_THROW(f.Add(bad), InputError);
  bad = m;
  bad.sigma_px = 0;
  EXPECT_THROW(f.Add(bad), InputError);
  bad = m;
  bad.px.x() = std::nan("");
  EXPECT_THROW(f.Add(bad), InputError);
  EXPECT_EQ(f.stats().measurements, 1);

  const auto expect_config = [&](const FilterOptions& o, const char* field) {
    EXPECT_NE(o.Validate().find(field), std::string::npos) << o.Validate();
    EXPECT_THROW(StereoFilter(run.ptrs(), run.names, o), ConfigError);
  };
  FilterOptions o;
  o.accel_psd = 0;
  expect_config(o, "accel_psd");
  o = {};
  o.gate_chi2 = -1;
  expect_config(o, "gate_chi2");
  o = {};
  o.max_consecutive_gated = 0;
  expect_config(o, "max_consecutive_gated");
  o = {};
  o.init_max_dt_s = std::nan("");
  expect_config(o, "init_max_dt_s");
  EXPECT_TRUE(FilterOptions{}.Validate().empty());
  EXPECT_THROW(StereoFilter({run.ptrs()[0]}, {"master"}, FilterOptions{}), ConfigError);
  EXPECT_THROW(StereoFilter(run.ptrs(), {"master"}, FilterOptions{}), ConfigError);
  EXPECT_THROW(StereoFilter({run.ptrs()[0], nullptr}, run.names, FilterOptions{}), ConfigError);
}

// --- The smoother on a linear-Gaussian problem ---------------------------------

// Kalman filter + RTS on a 3-D constant-velocity model with direct position
// measurements, irregular steps, compared with the exact solution: the
// minimum of the joint negative log-likelihood of all states (prior,
// process noise, measurements) and the inverse of its information matrix.
// The linear measurement z = H x as a measurement model.
kalman::MeasurementModel Linear(const Eigen::MatrixXd& h) {
  return [h](const Eigen::VectorXd& x) {
    return std::optional<kalman::Linearisation>(kalman::Linearisation{h * x, h});
  };
}

TEST(Rts, EqualsBatchLeastSquaresOnALinearGaussianProblem) {
  const MotionModel model = MotionModel::kConstantVelocity;
  const int n = kalman::StateSize(model), steps = 25;
  const double psd = 0.7;
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01(0, 1);
  std::uniform_real_distribution<double> dt_dist(0.02, 0.3);
  Eigen::VectorXd m0(n);
  m0 << 10, -20, 3, 1, 2, -0.5;
  Eigen::MatrixXd p0 = Eigen::MatrixXd::Identity(n, n) * 4.0;
  p0.bottomRightCorner(3, 3) *= 25.0;
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(3, n);
  h.leftCols(3).setIdentity();
  Eigen::MatrixXd r = Eigen::Matrix3d::Identity() * 0.3 * 0.3;
  r(2, 2) = 0.1;

  std::vector<double> dts(steps, 0.0);
  std::vector<Eigen::VectorXd> z(steps);
  Eigen::VectorXd x_true = m0;
  for (int k = 0; k < steps; ++k) {
    if (k > 0) {
      dts[k] = dt_dist(rng);
      x_true = kalman::Transition(model, dts[k]) * x_true;
      x_true += Eigen::VectorXd::NullaryExpr(n, [&] { return 0.2 * n01(rng); });
    }
    z[k] = h * x_true + Eigen::Vector3d(0.3 * n01(rng), 0.3 * n01(rng), 0.3 * n01(rng));
  }

  std::vector<kalman::Step> kf;
  for (int k = 0; k < steps; ++k) {
    kalman::Step s;
    if (k == 0) {
      s.first = true;
      s.x_pred = m0;
      s.p_pred = p0;
      s.transition = Eigen::MatrixXd::Identity(n, n);
    } else {
      s.first = false;
      s.transition = kalman::Transition(model, dts[k]);
      s.x_pred = s.transition * kf.back().x_filt;
      s.p_pred = s.transition * kf.back().p_filt * s.transition.transpose() +
                 kalman::ProcessNoise(model, dts[k], psd);
    }
    s.x_filt = s.x_pred;
    s.p_filt = s.p_pred;
    kalman::IteratedUpdate(s.x_filt, s.p_filt, z[k], Linear(h), r);
    kf.push_back(s);
  }
  const kalman::Smoothed sm = kalman::RtsSmooth(kf);

  // Batch: information matrix and vector over all states.
  const int big = n * steps;
  Eigen::MatrixXd info = Eigen::MatrixXd::Zero(big, big);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(big);
  const Eigen::MatrixXd p0i = p0.inverse(), ri = r.inverse();
  info.block(0, 0, n, n) += p0i;
  b.segment(0, n) += p0i * m0;
  for (int k = 0; k < steps; ++k) {
    info.block(n * k, n * k, n, n) += h.transpose() * ri * h;
    b.segment(n * k, n) += h.transpose() * ri * z[k];
    if (k == 0) continue;
    const Eigen::MatrixXd f = kalman::Transition(model, dts[k]);
    const Eigen::MatrixXd qi = kalman::ProcessNoise(model, dts[k], psd).inverse();
    // (x_k - F x_{k-1})ᵀ Q⁻¹ (x_k - F x_{k-1})
    info.block(n * k, n * k, n, n) += qi;
    info.block(n * (k - 1), n * (k - 1), n, n) += f.transpose() * qi * f;
    info.block(n * k, n * (k - 1), n, n) -= qi * f;
    info.block(n * (k - 1), n * k, n, n) -= f.transpose() * qi;
  }
  const Eigen::VectorXd x_batch = info.ldlt().solve(b);
  const Eigen::MatrixXd cov_batch = info.inverse();
  for (int k = 0; k < steps; ++k) {
    EXPECT_LT((sm.x[k] - x_batch.segment(n * k, n)).cwiseAbs().maxCoeff(), 1e-6) << k;
    EXPECT_LT((sm.p[k] - cov_batch.block(n * k, n * k, n, n)).cwiseAbs().maxCoeff(), 1e-6) << k;
  }
  // The last smoothed state is the last filtered one, and smoothing helps.
  EXPECT_LT((sm.x.back() - kf.back().x_filt).norm(), 1e-12);
  EXPECT_LT(sm.p[steps / 2].trace(), kf[steps / 2].p_filt.trace());

  // A second segment smooths on its own.
  std::vector<kalman::Step> two = kf;
  two.insert(two.end(), kf.begin(), kf.end());
  const kalman::Smoothed sm2 = kalman::RtsSmooth(two);
  for (int k = 0; k < steps; ++k) {
    EXPECT_LT((sm2.x[k] - sm.x[k]).norm(), 1e-9);
    EXPECT_LT((sm2.x[steps + k] - sm.x[k]).norm(), 1e-9);
  }
}

TEST(Kalman, ProcessNoiseIsTheIntegralOfTheDrivingNoise) {
  // For constant acceleration, Q(dt) = ∫₀^dt F(s) G q Gᵀ F(s)ᵀ ds; check by
  // a midpoint sum, and that Q composes: F(b) Q(a) F(b)ᵀ + Q(b) = Q(a + b).
  for (const MotionModel m : {MotionModel::kConstantVelocity, MotionModel::kConstantAcceleration}) {
    const int n = kalman::StateSize(m);
    const double a = 0.13, bb = 0.29, q = 1.7;
    const Eigen::MatrixXd fb = kalman::Transition(m, bb);
    const Eigen::MatrixXd composed =
        fb * kalman::ProcessNoise(m, a, q) * fb.transpose() + kalman::ProcessNoise(m, bb, q);
    EXPECT_LT((composed - kalman::ProcessNoise(m, a + bb, q)).cwiseAbs().maxCoeff(), 1e-12);
    Eigen::MatrixXd g = Eigen::MatrixXd::Zero(n, 3);
    g.bottomRows(3).setIdentity();
    Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(n, n);
    const int parts = 2000;
    for (int i = 0; i < parts; ++i) {
      const double s = (i + 0.5) * a / parts;
      const Eigen::MatrixXd f = kalman::Transition(m, s);
      sum += f * g * q * g.transpose() * f.transpose() * (a / parts);
    }
    EXPECT_LT((sum - kalman::ProcessNoise(m, a, q)).cwiseAbs().maxCoeff(), 1e-7);
  }
}

// --- The innovation gate ----------------------------------------------------------

// A pixel innovation along `dir` whose squared Mahalanobis distance under S
// is exactly d2.
Eigen::Vector2d InnovationAt(const Eigen::Matrix2d& s, Eigen::Vector2d dir, double d2) {
  dir.normalize();
  return dir * std::sqrt(d2 / dir.dot(s.ldlt().solve(dir)));
}

TEST(Kalman, UpdateGatesOnTheMahalanobisDistanceOfTheInnovation) {
  // State (x, y), H = I, P and R unequal and not diagonal-equal, so that a
  // gate on |ν|², on νᵀ(HPHᵀ)⁻¹ν, νᵀR⁻¹ν or νᵀSν differs from νᵀS⁻¹ν.
  Eigen::MatrixXd p0(2, 2), r(2, 2), jac = Eigen::MatrixXd::Identity(2, 2);
  p0 << 4.0, 1.0, 1.0, 2.0;
  r << 0.5, 0.0, 0.0, 1.5;
  const Eigen::Matrix2d s = jac * p0 * jac.transpose() + r;
  const Eigen::VectorXd x0 = Eigen::Vector2d(10.0, -3.0);
  const Eigen::VectorXd h = x0;  // linear measurement of the state
  const double gate = FilterOptions{}.gate_chi2;
  for (const Eigen::Vector2d& dir : {Eigen::Vector2d(1, 0), Eigen::Vector2d(0.3, -1)}) {
    for (const double f : {1.0 - 1e-6, 1.0 + 1e-6}) {
      const Eigen::Vector2d nu = InnovationAt(s, dir, f * gate);
      Eigen::VectorXd x = x0;
      Eigen::MatrixXd p = p0;
      const double d2 = kalman::IteratedUpdate(x, p, h + nu, Linear(jac), r, gate);
      EXPECT_NEAR(d2, f * gate, 1e-9 * gate);
      if (f < 1.0) {
        // Accepted: the Kalman step x + P Hᵀ S⁻¹ ν.
        const Eigen::Vector2d expect = x0 + p0 * s.inverse() * nu;
        EXPECT_LT((x - expect).norm(), 1e-9) << f;
      } else {
        EXPECT_EQ(x, x0) << f;  // rejected: untouched
        EXPECT_EQ(p, p0) << f;
      }
    }
  }
  // Exactly on the gate is not beyond it: accepted (S = I, ν = (2, 0)).
  Eigen::MatrixXd half = 0.5 * Eigen::MatrixXd::Identity(2, 2);
  Eigen::VectorXd x = Eigen::Vector2d(0, 0);
  Eigen::MatrixXd p = half;
  EXPECT_EQ(kalman::IteratedUpdate(x, p, Eigen::Vector2d(2, 0), Linear(jac), half, 4.0), 4.0);
  EXPECT_NE(x, Eigen::VectorXd(Eigen::Vector2d(0, 0)));
}

TEST(Kalman, TheIteratedUpdateReachesTheIntersectionOneLinearStepStopsShortOf) {
  // The master camera alone has fixed the aircraft's bearing: the prior is
  // 1 m across the master's ray and 400 m along it, centred 600 m beyond
  // the aircraft. One noiseless remote pixel then fixes the range. Range
  // enters the remote's pixel as 1/range, so one linearised step stops short
  // and claims a small covariance there; relinearising reaches the point.
  const KokcRun& run = SharedRun();
  const Eigen::Vector3d truth = run.Truth(run.Measurements().front().t + FromSeconds(20.0));
  const Eigen::Vector3d master = run.cams[0].params().position_enu_m;
  const Eigen::Vector3d ray = (truth - master).normalized();
  Eigen::VectorXd x0 = Eigen::VectorXd::Zero(6);
  x0.head<3>() = truth + 600.0 * ray;
  Eigen::MatrixXd p0 = Eigen::MatrixXd::Identity(6, 6) * 100.0;
  p0.block<3, 3>(0, 0) =
      Eigen::Matrix3d::Identity() + (400.0 * 400.0 - 1.0) * ray * ray.transpose();
  const camera::Camera& remote = run.cams[1];
  const kalman::MeasurementModel model =
      [&](const Eigen::VectorXd& x) -> std::optional<kalman::Linearisation> {
    const auto h = remote.Project(x.head<3>());
    if (!h) return std::nullopt;
    kalman::Linearisation lin{*h, Eigen::MatrixXd::Zero(2, 6)};
    lin.jac.leftCols<3>() = remote.ProjectionJacobian(x.head<3>());
    return lin;
  };
  const Eigen::Vector2d z = *remote.Project(truth);
  const Eigen::MatrixXd r = 0.25 * Eigen::MatrixXd::Identity(2, 2);
  const auto solve = [&](int iterations) {
    Eigen::VectorXd x = x0;
    Eigen::MatrixXd p = p0;
    const double d2 = kalman::IteratedUpdate(x, p, z, model, r, 0.0, iterations);
    EXPECT_TRUE(std::isfinite(d2));
    const Eigen::Vector3d e = x.head<3>() - truth;
    return std::pair{e.norm(), std::sqrt(e.dot(p.block<3, 3>(0, 0).ldlt().solve(e)))};
  };
  const auto [ekf_error, ekf_sigmas] = solve(1);
  const auto [iekf_error, iekf_sigmas] = solve(8);
  EXPECT_GT(ekf_error, 50.0);
  EXPECT_GT(ekf_sigmas, 10.0);  // far outside the covariance it claims
  EXPECT_LT(iekf_error, 2.0);
  EXPECT_LT(iekf_sigmas, 3.0);
  // Undefined at the prior (behind the camera): no update.
  Eigen::VectorXd x = x0;
  Eigen::MatrixXd p = p0;
  const kalman::MeasurementModel nowhere = [](const Eigen::VectorXd&) {
    return std::optional<kalman::Linearisation>{};
  };
  EXPECT_TRUE(std::isinf(kalman::IteratedUpdate(x, p, z, nowhere, r)));
  EXPECT_EQ(x, x0);
}

TEST(Fusion, GateAcceptsJustInsideAndRejectsJustOutsideTheChiSquareThreshold) {
  const KokcRun& run = SharedRun();
  const auto cams = run.ptrs();
  const std::vector<PixelMeasurement> ms = run.Measurements();
  const FilterOptions opts;
  StereoFilter f(cams, run.names, opts);
  // Up to an accepted measurement, so the current state is at its stamp.
  size_t k = 0;
  while (k < ms.size() && !(f.Add(ms[k++]) == Outcome::kAccepted && k > 300)) {
  }
  ASSERT_LT(k, ms.size());
  ASSERT_TRUE(f.Current().has_value());
  ASSERT_EQ(f.Current()->t, ms[k - 1].t);
  // A measurement from the camera that did not give the last one, at the
  // same instant: no prediction, so the innovation covariance is
  // J P Jᵀ + σ² I at the current state.
  const FusedState cur = *f.Current();
  const int cam = ms[k - 1].camera == 0 ? 1 : 0;
  const Eigen::Vector2d h = *cams[cam]->Project(cur.p_enu_m);
  const Eigen::Matrix<double, 2, 3> j = cams[cam]->ProjectionJacobian(cur.p_enu_m);
  const Eigen::Matrix2d s =
      j * cur.p_cov_m2 * j.transpose() + kSigmaPx * kSigmaPx * Eigen::Matrix2d::Identity();
  for (const Eigen::Vector2d& dir : {Eigen::Vector2d(1, 0), Eigen::Vector2d(-0.4, 1)}) {
    for (const double frac : {1.0 - 1e-4, 1.0 + 1e-4}) {
      StereoFilter g = f;
      PixelMeasurement m{cur.t, cam, h + InnovationAt(s, dir, frac * opts.gate_chi2), kSigmaPx, -1};
      const Outcome o = g.Add(m);
      EXPECT_EQ(o, frac < 1.0 ? Outcome::kAccepted : Outcome::kGated)
          << "d² = " << frac << " × gate, direction " << dir.transpose();
      EXPECT_EQ(g.stats().gated, f.stats().gated + (frac < 1.0 ? 0 : 1));
    }
  }
}

// --- Output ------------------------------------------------------------------

std::vector<std::string> SplitCsv(const std::string& line) {
  std::vector<std::string> f;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) f.push_back(cell);
  if (!line.empty() && line.back() == ',') f.emplace_back();
  return f;
}

TEST(FusedCsv, WritesEveryStateWithPositionSigmaAndVelocity) {
  const KokcRun& run = SharedRun();
  auto meas = run.Measurements();
  meas.resize(200);
  const FusionResult res = FuseOffline(run.ptrs(), run.names, meas, FilterOptions{});
  ASSERT_GT(res.smoothed.size(), 100u);
  const testing::TempDir dir;
  const std::string path = (dir.path() / "fused.csv").string();
  WriteFusedCsv(path, res.smoothed, run.site.Frame(), run.site.Runway(), TimeBase::kUnixEpoch,
                "smoothed");
  std::stringstream text(testing::ReadFile(path));
  std::string line;
  std::getline(text, line);
  EXPECT_EQ(line, FusedCsvHeader());
  const auto header = SplitCsv(line);
  ASSERT_EQ(header.size(), 26u);
  const auto col = [&](const char* name) {
    return static_cast<size_t>(std::find(header.begin(), header.end(), name) - header.begin());
  };
  size_t k = 0;
  while (std::getline(text, line)) {
    ASSERT_LT(k, res.smoothed.size());
    const auto f = SplitCsv(line);
    ASSERT_EQ(f.size(), header.size()) << line;
    const FusedState& s = res.smoothed[k];
    EXPECT_EQ(ParseUtc(f[col("utc")])->t, s.t);
    EXPECT_NEAR(std::stod(f[col("n_m")]), s.p_enu_m.y(), 6e-4);
    EXPECT_NEAR(std::stod(f[col("sigma_n_m")]), std::sqrt(s.p_cov_m2(1, 1)), 6e-4);
    EXPECT_NEAR(std::stod(f[col("vn_mps")]), s.v_enu_mps.y(), 6e-4);
    const auto rc = run.site.Runway().FromEnu(s.p_enu_m);
    EXPECT_NEAR(std::stod(f[col("height_above_runway_m")]), rc.height_m, 6e-4);
    EXPECT_EQ(f[col("cameras")], s.cameras);
    EXPECT_EQ(f[col("status")], "smoothed");
    // No boxes in this run: the size is not measured, the cell empty.
    EXPECT_EQ(f[col("size_m")], "");
    // The covariance's off-diagonal terms and the velocity σ.
    EXPECT_NEAR(std::stod(f[col("cov_en_m2")]), s.p_cov_m2(0, 1),
                1e-5 * std::abs(s.p_cov_m2(0, 1)) + 1e-9);
    EXPECT_NEAR(std::stod(f[col("sigma_vu_mps")]), std::sqrt(s.v_cov(2, 2)), 6e-5);
    ++k;
  }
  EXPECT_EQ(k, res.smoothed.size());
  // The evaluator finds its columns by name and rejects no row.
  const auto back = analysis::ReadPointsCsv(path);
  EXPECT_EQ(back.value.rows, static_cast<int>(res.smoothed.size()));
  EXPECT_TRUE(back.rejected.empty());

  EXPECT_THROW(WriteFusedCsv(path, res.smoothed, run.site.Frame(), run.site.Runway(),
                             TimeBase::kUnixEpoch, "raw"),
               InputError);
  EXPECT_THROW(WriteFusedCsv((dir.path() / "no/such/dir/f.csv").string(), res.smoothed,
                             run.site.Frame(), run.site.Runway(), TimeBase::kUnixEpoch, "filtered"),
               InputError);
}

// The centroid model against the renderer's truth: the silhouette centroid
// minus the projection of the trajectory point, per camera, for each type
// along a KOKC departure (climbing, turning a little).
TEST(CentroidModel, OffsetMatchesTheRenderedSilhouette) {
  const site::Site site = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  for (const char* type_name : {"seneca", "737"}) {
    SCOPED_TRACE(type_name);
    const sim::AircraftType type = sim::AircraftByName(type_name);
    const CentroidModel model(type);
    for (const char* cam_name : {"master", "remote"}) {
      SCOPED_TRACE(cam_name);
      const camera::Pinhole cam = plan::MakeNominalCamera(site, cam_name);
      const camera::ImageSize size = plan::NominalImageSize(site, cam_name);
      sim::RenderOptions ro;
      ro.noise_sigma_gray = 0.0;
      const sim::SceneRenderer renderer(cam, size, ro);
      std::mt19937_64 rng(1);
      int compared = 0;
      double max_offset = 0.0;
      for (double range : {1200.0, 2000.0, 3000.0}) {
        // The centreline point at this range seen by the camera, 3 % climb,
        // heading 5° off the runway.
        const Eigen::Vector3d aim =
            cam.BackProject(Eigen::Vector2d(size.width / 2.0, size.height / 2.0)).direction_enu;
        Eigen::Vector3d p = cam.Center() + range * aim;
        p.z() = 0.03 * range;
        const double hdg = (183.0 + 5.0) * std::numbers::pi / 180.0;
        const Eigen::Vector3d v(75.0 * std::sin(hdg), 75.0 * std::cos(hdg), 2.5);
        sim::SceneState st;
        st.aircraft = type;
        st.pose = sim::AircraftPose{p, v, v};
        const sim::RenderedFrame f = renderer.Render(st, rng);
        if (!f.truth.visible || !f.truth.whole || !f.truth.reference_px) continue;
        const auto o = model.OffsetPx(cam, p, v);
        ASSERT_TRUE(o);
        const Eigen::Vector2d truth = f.truth.centroid_px - *f.truth.reference_px;
        max_offset = std::max(max_offset, truth.norm());
        // Anti-aliased rendering (8 sub-rows per pixel row, coverage per
        // pixel) against exact spans: up to 0.06 px for a Seneca 24 px wide.
        EXPECT_NEAR((*o - truth).norm(), 0.0, 0.06 + 0.02 * truth.norm())
            << "range " << range << ": model " << o->transpose() << ", rendered "
            << truth.transpose();
        ++compared;
      }
      EXPECT_GE(compared, 2);
      EXPECT_GT(max_offset, 0.0);
    }
  }
}

// The fused states carry the systematic covariance on top of the filter's.
TEST(CentroidModel, TheUnknownTypeBoundCoversEveryTypesOffsetSeenInStereo) {
  // Each type's body model seen by two cameras from every azimuth, low and
  // high, close together and far apart, near and far: the triangulated
  // silhouette centroid lies within 3σ of the unknown-type bound (of the
  // type's size) from the reference point, along the velocity and across.
  const triangulate::CentroidOffset bound = triangulate::UnknownTypeCentroidOffset();
  const double deg = std::numbers::pi / 180.0;
  const Eigen::Vector3d v(0.0, 70.0, 5.0), p(0.0, 0.0, 0.0);
  const Eigen::Vector3d fwd = v.normalized();
  const Eigen::Vector3d right = fwd.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d up = right.cross(fwd);
  for (const std::string& name : sim::KnownAircraftNames()) {
    SCOPED_TRACE(name);
    const sim::AircraftType type = sim::AircraftByName(name);
    const double size = std::max(type.length_m, type.span_m);
    const CentroidModel model(type);
    double worst_along = 0.0, worst_across = 0.0;
    for (double range : {400.0, 2500.0})
      for (double az = 0.0; az < 360.0; az += 15.0)
        for (double el : {0.5, 3.0, 20.0})
          for (double between : {1.0, 4.0, 12.0}) {
            std::vector<camera::Pinhole> cams;
            for (double a : {az, az + between}) {
              // From the aircraft towards the camera: azimuth from the nose.
              const Eigen::Vector3d dir(std::sin(a * deg) * std::cos(el * deg),
                                        std::cos(a * deg) * std::cos(el * deg),
                                        -std::sin(el * deg));
              camera::PinholeParams pp;
              pp.position_enu_m = p + range * dir;
              pp.attitude.yaw_deg = std::atan2(-dir.x(), -dir.y()) / deg;
              pp.attitude.pitch_deg = std::asin(-dir.z()) / deg;
              pp.focal_px = 3000.0;
              pp.principal_point_px = {960.0, 540.0};
              cams.emplace_back(pp);
            }
            std::vector<triangulate::View> views;
            for (const camera::Pinhole& c : cams) {
              const auto ref = c.Project(p);
              const auto off = model.OffsetPx(c, p, v);
              ASSERT_TRUE(ref && off);
              views.push_back({&c, *ref + *off, 0.5, ""});
            }
            const triangulate::Estimate e =
                triangulate::Triangulate(views, triangulate::Method::kOptimal);
            const Eigen::Vector3d d = e.p_enu_m - p;
            worst_along = std::max(worst_along, std::abs(d.dot(fwd)));
            worst_across = std::max({worst_across, std::abs(d.dot(right)), std::abs(d.dot(up))});
          }
    EXPECT_LE(worst_along, 3.0 * bound.along_fraction * size);
    EXPECT_LE(worst_across, 3.0 * bound.across_fraction * size);
    // Not a bound so loose that it says nothing: the worst case uses a good
    // part of it.
    if (name == "747") {
      EXPECT_GT(worst_along, 1.5 * bound.along_fraction * size);
    }
  }
}

TEST(StereoFilter, TheCentroidBoundIsAFractionOfTheSizeTheBoxesMeasure) {
  // The same departure with detections boxed as a 737 (39.5 m) and as a
  // 747 (70.7 m) would be: the measured size, and the along-track σ with it.
  const KokcRun& run = SharedRun();
  std::vector<camera::CameraCalibration> cals;
  for (std::size_t c = 0; c < run.cams.size(); ++c) {
    camera::CameraCalibration cal;
    cal.name = run.names[c];
    cal.image = plan::NominalImageSize(run.site, run.names[c]);
    cal.pinhole = run.cams[c].params();
    cals.push_back(cal);
  }
  FilterOptions opts;
  opts.systematic = std::make_shared<const triangulate::SystematicModel>(
      cals, triangulate::UnknownTypeCentroidOffset());
  std::map<double, std::vector<FusedState>> smoothed;
  for (const double size : {39.5, 70.7}) {
    StereoFilter f(run.ptrs(), run.names, opts);
    for (PixelMeasurement m : run.Measurements()) {
      m.extent_px =
          size * std::sqrt(0.5 * [&] {
            const auto j =
                run.cams[static_cast<std::size_t>(m.camera)].ProjectionJacobian(run.Truth(m.t));
            return (j * j.transpose()).trace();
          }());
      f.Add(m);
    }
    smoothed[size] = f.Smoothed();
    ASSERT_FALSE(smoothed[size].empty());
    EXPECT_NEAR(smoothed[size].back().size_m, size / 0.9, 0.03 * size) << size;
    // Filtered states carry the size measured so far; the first ones none.
    EXPECT_EQ(f.Filtered().front().size_m, 0.0);
  }
  const FusedState& a = smoothed[39.5].back();
  const FusedState& b = smoothed[70.7].back();
  const Eigen::Vector3d along = a.v_enu_mps.normalized();
  const double ratio = std::sqrt(along.dot(b.p_cov_m2 * along) / along.dot(a.p_cov_m2 * along));
  EXPECT_NEAR(ratio, 70.7 / 39.5, 0.1);
}

TEST(StereoFilter, SystematicCovarianceIsAddedToEveryOutputState) {
  const site::Site site = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  std::vector<camera::CameraCalibration> cals;
  for (const char* name : {"master", "remote"}) {
    camera::CameraCalibration cal;
    cal.name = name;
    cal.image = plan::NominalImageSize(site, name);
    cal.pinhole = plan::MakeNominalCamera(site, name).params();
    cal.sigma = {{"yaw_deg", 0.01}, {"east_m", 0.3}};
    cals.push_back(cal);
  }
  const triangulate::SystematicModel sys(cals, triangulate::UnknownTypeCentroidOffset());
  const Eigen::Vector3d p(0.0, -2000.0, 60.0), v(0.0, -75.0, 2.0);
  const Eigen::Matrix3d c = sys.Covariance(p, v, sys.ViewsSeeing(p));
  // Yaw 0.01° at 2 km with a 145 m baseline: metres along-track.
  EXPECT_GT(std::sqrt(c(1, 1)), 3.0);
  EXPECT_LT(std::sqrt(c(1, 1)), 60.0);
  EXPECT_EQ(sys.ViewsSeeing(p).size(), 2u);
}

}  // namespace
}  // namespace deptrack::fusion

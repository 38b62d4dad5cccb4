// Triangulation, time pairing and the point CSV: seeded random KOKC-like
// camera rigs, noiseless round trips, Monte-Carlo checks of the covariance,
// and the failure statuses.
#include "deptrack/triangulate/triangulate.hpp"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <numbers>
#include <random>
#include <sstream>

#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/plan/plan.hpp"
#include "deptrack/sim/flight.hpp"
#include "deptrack/site/site.hpp"
#include "deptrack/triangulate/job.hpp"
#include "deptrack/triangulate/output.hpp"
#include "deptrack/triangulate/pairing.hpp"
#include "deptrack/triangulate/sync.hpp"
#include "deptrack/triangulate/systematic.hpp"
#include "support/camera_harness.hpp"
#include "support/nominal.hpp"
#include "support/support.hpp"

namespace deptrack::triangulate {
namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;

double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

// A KOKC-like rig: cameras beside the runway (alternately ~70 m east and
// west of the origin, a third one near the centreline behind them), all
// aimed near a common point 0.8–3 km down the runway; intrinsics from the
// camera harness.
struct Rig {
  std::vector<std::unique_ptr<camera::Camera>> cameras;
  Eigen::Vector3d aim_enu_m;
  std::vector<const camera::Camera*> ptrs() const {
    std::vector<const camera::Camera*> p;
    for (const auto& c : cameras) p.push_back(c.get());
    return p;
  }
};

Rig RandomRig(uint64_t seed, int n, bool distortion = false, bool dlt_second = false) {
  std::mt19937_64 rng(seed);
  Rig rig;
  rig.aim_enu_m = {Uniform(rng, -5, 5), -Uniform(rng, 800, 3000), Uniform(rng, 0, 100)};
  for (int i = 0; i < n; ++i) {
    testing::KokcCameraOptions o;
    o.distortion = distortion;
    o.min_focal_px = 5000;
    camera::PinholeParams p = testing::RandomKokcPinholeParams(rng, o);
    const double east =
        i == 2 ? Uniform(rng, -10, 10) : (i % 2 == 0 ? 1 : -1) * Uniform(rng, 60, 80);
    p.position_enu_m = {east, i == 2 ? Uniform(rng, 50, 100) : Uniform(rng, 0, 2),
                        Uniform(rng, -2, 1)};
    const Eigen::Vector3d d = rig.aim_enu_m - p.position_enu_m;
    p.attitude.yaw_deg = std::atan2(d.x(), d.y()) * kDegPerRad + Uniform(rng, -0.5, 0.5);
    p.attitude.pitch_deg =
        std::atan2(d.z(), d.head<2>().norm()) * kDegPerRad + Uniform(rng, -0.5, 0.5);
    p.attitude.roll_deg = Uniform(rng, -2, 2);
    if (dlt_second && i == 1) {
      rig.cameras.push_back(
          std::make_unique<camera::Dlt>(camera::Dlt::FromPinhole(camera::Pinhole(p))));
    } else {
      rig.cameras.push_back(std::make_unique<camera::Pinhole>(p));
    }
  }
  return rig;
}

// A point near the rig's aim point, within the cameras' fields of view.
Eigen::Vector3d RandomPointNearAim(const Rig& rig, std::mt19937_64& rng) {
  return rig.aim_enu_m +
         Eigen::Vector3d(Uniform(rng, -20, 20), Uniform(rng, -400, 400), Uniform(rng, -15, 15));
}

std::vector<View> Views(const Rig& rig, const Eigen::Vector3d& p, double sigma_px = 0.5,
                        std::mt19937_64* noise = nullptr) {
  std::vector<View> v;
  for (size_t i = 0; i < rig.cameras.size(); ++i) {
    Eigen::Vector2d px = *rig.cameras[i]->Project(p);
    if (noise != nullptr) {
      std::normal_distribution<double> n(0.0, sigma_px);
      px += Eigen::Vector2d(n(*noise), n(*noise));
    }
    v.push_back({rig.cameras[i].get(), px, sigma_px, "cam" + std::to_string(i)});
  }
  return v;
}

double WeightedCost(const std::vector<View>& views, const Eigen::Vector3d& p) {
  double c = 0;
  for (const View& v : views)
    c += (v.px - *v.camera->Project(p)).squaredNorm() / (v.sigma_px * v.sigma_px);
  return c;
}

double RelativeError(const Eigen::Vector3d& p, const Eigen::Vector3d& truth, const Rig& rig) {
  return (p - truth).norm() / (truth - rig.cameras[0]->Center()).norm();
}

// --- Noiseless round trips ----------------------------------------------------

struct RoundTripCase {
  int n_views;
  bool distortion;
  bool dlt_second;
};

class RoundTrip : public ::testing::TestWithParam<RoundTripCase> {};

TEST_P(RoundTrip, AllMethodsRecoverTheNoiselessPoint) {
  const RoundTripCase c = GetParam();
  for (uint64_t seed = 1; seed <= 60; ++seed) {
    const Rig rig = RandomRig(seed, c.n_views, c.distortion, c.dlt_second);
    std::mt19937_64 rng(seed * 7919);
    const Eigen::Vector3d truth = RandomPointNearAim(rig, rng);
    const std::vector<View> views = Views(rig, truth);
    for (Method m : {Method::kMidpoint, Method::kLinear, Method::kOptimal}) {
      const Estimate e = Triangulate(views, m);
      EXPECT_EQ(e.status, Status::kOk) << ToString(m) << " seed " << seed;
      EXPECT_LT(RelativeError(e.p_enu_m, truth, rig), 1e-6) << ToString(m) << " seed " << seed;
      EXPECT_LT(e.reproj_rms_px, 1e-4) << ToString(m) << " seed " << seed;
      ASSERT_EQ(e.residuals_px.size(), views.size());
      EXPECT_TRUE(e.has_covariance);
      EXPECT_GT(e.intersection_angle_deg, 1.0);  // 140 m baseline at ≤ 3.4 km
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Views, RoundTrip,
                         ::testing::Values(RoundTripCase{2, false, false},
                                           RoundTripCase{2, true, false},
                                           RoundTripCase{2, false, true},
                                           RoundTripCase{3, false, false},
                                           RoundTripCase{3, true, true}));

TEST(Midpoint, ShortestSegmentBetweenKnownSkewRays) {
  // Ray a along +x through the origin, ray b along +y at z = 2 through
  // (5, -3, 2): closest points (5, 0, 0) and (5, 0, 2).
  const camera::Ray a{{0, 0, 0}, {1, 0, 0}};
  const camera::Ray b{{5, -3, 2}, {0, 1, 0}};
  const MidpointResult m = Midpoint(a, b);
  EXPECT_NEAR((m.p_enu_m - Eigen::Vector3d(5, 0, 1)).norm(), 0.0, 1e-12);
  EXPECT_NEAR(m.gap_m, 2.0, 1e-12);
  EXPECT_NEAR(m.range_a_m, 5.0, 1e-12);
  EXPECT_NEAR(m.range_b_m, 3.0, 1e-12);
  EXPECT_NEAR(m.angle_deg, 90.0, 1e-9);
  EXPECT_FALSE(m.near_parallel);
  EXPECT_FALSE(m.behind);
}

TEST(Midpoint, GapOfNoisyRaysMatchesTheirSeparation) {
  // Two KOKC-like rays through a point, one shifted sideways by 1 m
  // perpendicular to both: the gap is 1 m and the midpoint 0.5 m off.
  const Eigen::Vector3d p(3, -2000, 150);
  const Eigen::Vector3d oa(74, 1, 0), ob(-71, 1, -0.5);
  const Eigen::Vector3d da = (p - oa).normalized(), db = (p - ob).normalized();
  const Eigen::Vector3d n = da.cross(db).normalized();
  const MidpointResult m = Midpoint({oa, da}, {ob + n, db});
  EXPECT_NEAR(m.gap_m, 1.0, 1e-9);
  EXPECT_NEAR((m.p_enu_m - (p + 0.5 * n)).norm(), 0.0, 1e-6);
}

// --- Noise: optimal vs linear, covariance vs Monte Carlo -------------------------

TEST(Optimal, NeverWorseThanLinearInReprojectionError) {
  for (uint64_t seed = 100; seed < 160; ++seed) {
    const Rig rig = RandomRig(seed, 2 + static_cast<int>(seed % 2), seed % 3 == 0);
    std::mt19937_64 rng(seed);
    const Eigen::Vector3d truth = RandomPointNearAim(rig, rng);
    const std::vector<View> views = Views(rig, truth, 2.0, &rng);
    const Estimate lin = Triangulate(views, Method::kLinear);
    const Estimate mid = Triangulate(views, Method::kMidpoint);
    const Estimate opt = Triangulate(views, Method::kOptimal);
    ASSERT_EQ(opt.status, Status::kOk) << seed;
    const double c_opt = WeightedCost(views, opt.p_enu_m);
    EXPECT_LE(c_opt, WeightedCost(views, lin.p_enu_m) * (1 + 1e-12) + 1e-12) << seed;
    EXPECT_LE(c_opt, WeightedCost(views, mid.p_enu_m) * (1 + 1e-12) + 1e-12) << seed;
    EXPECT_LE(opt.reproj_rms_px, lin.reproj_rms_px + 1e-9) << seed;
    // Optimality: the weighted gradient Jᵀ W r vanishes at the estimate.
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (size_t i = 0; i < views.size(); ++i) {
      g += views[i].camera->ProjectionJacobian(opt.p_enu_m).transpose() * opt.residuals_px[i] /
           (views[i].sigma_px * views[i].sigma_px);
    }
    EXPECT_LT(g.norm(), 1e-6) << seed;
  }
}

TEST(Optimal, MinimisesTheInverseVarianceWeightedCostWithUnequalSigmas) {
  // One sharp camera (0.2 px) and one blurred (3 px), both measurements
  // noisy: the optimum of Σ|r_i|²/σ_i² has zero gradient Σ J_iᵀ r_i / σ_i²
  // and a cost no lower anywhere nearby. A 1/σ (or unweighted) solver lands
  // elsewhere: there the σ²-weighted gradient does not vanish.
  for (uint64_t seed = 300; seed < 310; ++seed) {
    const Rig rig = RandomRig(seed, 2);
    std::mt19937_64 rng(seed);
    const Eigen::Vector3d truth = RandomPointNearAim(rig, rng);
    std::vector<View> views = Views(rig, truth);
    const double sig[2] = {0.2, 3.0};
    std::normal_distribution<double> n(0.0, 1.0);
    for (size_t i = 0; i < 2; ++i) {
      views[i].sigma_px = sig[i];
      views[i].px += sig[i] * Eigen::Vector2d(n(rng), n(rng));
    }
    const Estimate e = Triangulate(views, Method::kOptimal);
    ASSERT_NE(e.status, Status::kDegenerate) << seed;
    Eigen::Vector3d grad = Eigen::Vector3d::Zero();
    double scale = 0.0;  // the size of the individual terms
    for (const View& v : views) {
      const Eigen::Vector2d r = v.px - *v.camera->Project(e.p_enu_m);
      const Eigen::Vector3d term =
          v.camera->ProjectionJacobian(e.p_enu_m).transpose() * r / (v.sigma_px * v.sigma_px);
      grad += term;
      scale += term.norm();
    }
    EXPECT_LT(grad.norm(), 1e-6 * scale) << "seed " << seed;
    // A minimum: every small step raises the weighted cost.
    const double c0 = WeightedCost(views, e.p_enu_m);
    const Eigen::Matrix3d cov = e.covariance_enu_m2;
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    for (int a = 0; a < 3; ++a) {
      const Eigen::Vector3d step =
          0.1 * std::sqrt(eig.eigenvalues()(a)) * eig.eigenvectors().col(a);
      EXPECT_GT(WeightedCost(views, e.p_enu_m + step), c0) << seed << " axis " << a;
      EXPECT_GT(WeightedCost(views, e.p_enu_m - step), c0) << seed << " axis " << a;
    }
  }
}

TEST(Optimal, CovarianceMatchesMonteCarloScatter) {
  constexpr int kTrials = 2000;
  constexpr double kSigmaPx = 0.5;
  for (uint64_t seed : {11u, 12u}) {
    const Rig rig = RandomRig(seed, 2);
    std::mt19937_64 rng(seed);
    const Eigen::Vector3d truth = RandomPointNearAim(rig, rng);
    const auto crb = CramerRaoCovariance(rig.ptrs(), truth, kSigmaPx);
    ASSERT_TRUE(crb.has_value());
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    Eigen::Matrix3d mean_reported = Eigen::Matrix3d::Zero();
    std::vector<Eigen::Vector3d> pts;
    for (int t = 0; t < kTrials; ++t) {
      const Estimate e = Triangulate(Views(rig, truth, kSigmaPx, &rng), Method::kOptimal);
      ASSERT_EQ(e.status, Status::kOk);
      pts.push_back(e.p_enu_m);
      mean += e.p_enu_m / kTrials;
      mean_reported += e.covariance_enu_m2 / kTrials;
    }
    for (const auto& p : pts) scatter += (p - mean) * (p - mean).transpose() / (kTrials - 1);
    // Compare along the CRB's principal axes (depth is the long one) and in ENU.
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(*crb);
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d axis = eig.eigenvectors().col(k);
      const double sigma_mc = std::sqrt(axis.dot(scatter * axis));
      const double sigma_crb = std::sqrt(eig.eigenvalues()(k));
      EXPECT_NEAR(sigma_mc / sigma_crb, 1.0, 0.10) << "seed " << seed << " axis " << k;
      EXPECT_NEAR(std::sqrt(axis.dot(mean_reported * axis)) / sigma_crb, 1.0, 0.02);
      const double sigma_enu_mc = std::sqrt(scatter(k, k));
      EXPECT_NEAR(sigma_enu_mc / std::sqrt((*crb)(k, k)), 1.0, 0.10) << "seed " << seed;
    }
    // Bias well below the scatter.
    EXPECT_LT((mean - truth).norm(), 0.2 * std::sqrt(eig.eigenvalues()(2)));
  }
}

TEST(Optimal, CovarianceOfNoiselessDataIsTheCramerRaoBound) {
  for (uint64_t seed = 200; seed < 230; ++seed) {
    const Rig rig = RandomRig(seed, 2 + static_cast<int>(seed % 2), seed % 2 == 0);
    std::mt19937_64 rng(seed);
    const Eigen::Vector3d truth = RandomPointNearAim(rig, rng);
    std::vector<View> views = Views(rig, truth);
    std::vector<double> sig;
    for (size_t i = 0; i < views.size(); ++i) {
      views[i].sigma_px = 0.3 + 0.4 * static_cast<double>(i);
      sig.push_back(views[i].sigma_px);
    }
    const Estimate e = Triangulate(views, Method::kOptimal);
    const auto crb = CramerRaoCovariance(rig.ptrs(), truth, sig);
    ASSERT_TRUE(crb && e.has_covariance);
    EXPECT_LT((e.covariance_enu_m2 - *crb).norm(), 1e-6 * crb->norm()) << seed;
    // The bound shrinks with the pixel noise as σ².
    const auto crb_half =
        CramerRaoCovariance(rig.ptrs(), truth, std::vector<double>(sig.size(), 0.25));
    const auto crb_one = CramerRaoCovariance(rig.ptrs(), truth, 0.5);
    ASSERT_TRUE(crb_half && crb_one);
    EXPECT_NEAR(crb_one->trace() / crb_half->trace(), 4.0, 1e-9);
  }
}

TEST(CramerRao, SingleCameraHasNoBoundAndPointBehindHasNone) {
  const Rig rig = RandomRig(5, 2);
  EXPECT_FALSE(CramerRaoCovariance({rig.cameras[0].get()}, rig.aim_enu_m, 0.5).has_value());
  const Eigen::Vector3d behind =
      rig.cameras[0]->Center() - (rig.aim_enu_m - rig.cameras[0]->Center());
  EXPECT_FALSE(CramerRaoCovariance(rig.ptrs(), behind, 0.5).has_value());
}

// --- Failure statuses -------------------------------------------------------------

TEST(Status, NearParallelRaysAreFlagged) {
  const Rig rig = RandomRig(21, 2);
  // A point 2000 km away: the 145 m baseline subtends ~0.004°.
  const Eigen::Vector3d dir = (rig.aim_enu_m - rig.cameras[0]->Center()).normalized();
  const Eigen::Vector3d far = rig.cameras[0]->Center() + 2e6 * dir;
  const std::vector<View> views = Views(rig, far);
  for (Method m : {Method::kMidpoint, Method::kLinear, Method::kOptimal}) {
    const Estimate e = Triangulate(views, m);
    EXPECT_EQ(e.status, Status::kSmallAngle) << ToString(m);
    EXPECT_LT(e.intersection_angle_deg, 0.1);
    EXPECT_TRUE(e.p_enu_m.allFinite());
  }
  const MidpointResult mp = Midpoint(views[0].camera->BackProject(views[0].px),
                                     views[1].camera->BackProject(views[1].px));
  EXPECT_TRUE(mp.near_parallel);

  // Exactly parallel rays: degenerate or behind, never NaN.
  const camera::Ray a{{0, 0, 0}, {0, -1, 0}}, b{{145, 0, 0}, {0, -1, 0}};
  const MidpointResult par = Midpoint(a, b);
  EXPECT_TRUE(par.near_parallel);
  EXPECT_TRUE(par.p_enu_m.allFinite());
  EXPECT_NEAR(par.gap_m, 145.0, 1e-9);
}

TEST(Status, PointBehindACameraIsFlagged) {
  const Rig rig = RandomRig(31, 2);
  // Camera 1 turned round to look north: the aim point is in front of
  // camera 0 and behind camera 1, whose linear projection still maps it to
  // a pixel (the pinhole's Project refuses it).
  camera::PinholeParams turned = dynamic_cast<const camera::Pinhole&>(*rig.cameras[1]).params();
  turned.attitude.yaw_deg += 180.0;
  const camera::Pinhole cam1(turned);
  const Eigen::Vector3d behind = rig.aim_enu_m;
  ASSERT_TRUE(rig.cameras[0]->Project(behind).has_value());
  ASSERT_FALSE(cam1.Project(behind).has_value());
  const Eigen::Vector3d h = cam1.LinearProjection() * behind.homogeneous();
  const std::vector<View> views = {
      {rig.cameras[0].get(), *rig.cameras[0]->Project(behind), 0.5, "a"},
      {&cam1, h.hnormalized(), 0.5, "b"}};
  for (Method m : {Method::kMidpoint, Method::kLinear, Method::kOptimal}) {
    const Estimate e = Triangulate(views, m);
    EXPECT_EQ(e.status, Status::kBehindCamera) << ToString(m);
    EXPECT_TRUE(e.p_enu_m.allFinite());
    EXPECT_FALSE(e.has_covariance);
    EXPECT_EQ(e.reproj_rms_px, 0.0);
  }
  const MidpointResult mp = Midpoint(views[0].camera->BackProject(views[0].px),
                                     views[1].camera->BackProject(views[1].px));
  EXPECT_TRUE(mp.behind);
  EXPECT_LT(mp.range_b_m, 0.0);
}

TEST(Status, FewerThanTwoViewsIsDegenerate) {
  const Rig rig = RandomRig(41, 1);
  const std::vector<View> one = Views(rig, rig.aim_enu_m);
  for (Method m : {Method::kMidpoint, Method::kLinear, Method::kOptimal}) {
    EXPECT_EQ(Triangulate(one, m).status, Status::kDegenerate);
    EXPECT_EQ(Triangulate({}, m).status, Status::kDegenerate);
  }
}

TEST(Status, IterationLimitIsReportedAsNotConverged) {
  const Rig rig = RandomRig(51, 2);
  std::mt19937_64 rng(51);
  const Eigen::Vector3d truth = RandomPointNearAim(rig, rng);
  const std::vector<View> views = Views(rig, truth, 1.0, &rng);
  Options opts;
  opts.max_iterations = 1;
  // Start 300 m off: one step cannot converge.
  const Estimate e = Optimal(views, truth + Eigen::Vector3d(30, 300, 20), opts);
  EXPECT_EQ(e.status, Status::kNotConverged);
  EXPECT_EQ(e.iterations, 1);
  EXPECT_EQ(Optimal(views, truth + Eigen::Vector3d(30, 300, 20)).status, Status::kOk);
}

TEST(Status, GrossErrorAcrossTheEpipolarLineIsInconsistent) {
  const Rig rig = RandomRig(61, 2);
  std::mt19937_64 rng(61);
  const Eigen::Vector3d truth = RandomPointNearAim(rig, rng);
  std::vector<View> views = Views(rig, truth);
  // A 40 px error straight down in one camera: the epipolar lines of this
  // side-by-side pair are nearly horizontal, so it cannot be absorbed.
  views[1].px.y() += 40.0;
  const Estimate bad = Triangulate(views, Method::kOptimal);
  EXPECT_EQ(bad.status, Status::kInconsistent);
  EXPECT_EQ(ToString(bad.status), "inconsistent");
  // Ordinary noise (1σ) is not flagged.
  views[1].px.y() -= 40.0 - 0.5;
  EXPECT_EQ(Triangulate(views, Method::kOptimal).status, Status::kOk);
}

TEST(Method, ParsesNamesAndRejectsOthers) {
  EXPECT_EQ(ParseMethod("optimal", "--method"), Method::kOptimal);
  EXPECT_EQ(ParseMethod("linear", "--method"), Method::kLinear);
  EXPECT_EQ(ParseMethod("midpoint", "--method"), Method::kMidpoint);
  EXPECT_THROW(ParseMethod("best", "--method"), InputError);
  EXPECT_TRUE(Options{}.Validate().empty());
  Options bad;
  bad.max_iterations = 0;
  EXPECT_FALSE(bad.Validate().empty());
}

// --- Pairing ------------------------------------------------------------------------

// Pixel of a target moving linearly in the image, pixels at time t (ns).
// Seconds are counted from 2013-07-26 so that double keeps sub-ns precision.
constexpr TimeNs kEpoch = 1'374'838'153 * kNsPerSecond;
Eigen::Vector2d LinearMotionPx(TimeNs t, double offset) {
  const double s = ToSeconds(t - kEpoch);
  return {100.0 + 37.5 * s + offset, 400.0 - 12.25 * s - offset};
}

io::Track2d Track(const std::string& name, TimeNs t0, TimeNs dt, int n, double offset,
                  TimeBase base = TimeBase::kUnixEpoch) {
  io::Track2d tr;
  tr.camera = name;
  tr.base = base;
  for (int i = 0; i < n; ++i) {
    io::Observation2d o;
    o.t = t0 + i * dt;
    o.frame = i;
    o.px = LinearMotionPx(o.t, offset);
    tr.obs.push_back(o);
  }
  return tr;
}

TEST(Pairing, InterpolatesUnsynchronisedCamerasExactlyForLinearMotion) {
  const TimeNs t0 = kEpoch;
  const io::Track2d a = Track("master", t0, kNsPerSecond / 30, 60, 0.0);
  // 25 Hz, starting 7 ms later.
  const io::Track2d b = Track("remote", t0 + 7'000'000, kNsPerSecond / 25, 50, 3.0);
  const PairedTracks p = PairByTime({a, b});
  ASSERT_EQ(p.cameras, (std::vector<std::string>{"master", "remote"}));
  EXPECT_EQ(p.base, TimeBase::kUnixEpoch);
  // Union of stamps: every detection of both cameras is an instant.
  EXPECT_EQ(p.instants.size(), a.obs.size() + b.obs.size());
  int interpolated = 0, measured = 0;
  for (size_t i = 0; i < p.instants.size(); ++i) {
    const Instant& inst = p.instants[i];
    if (i > 0) {
      EXPECT_GT(inst.t, p.instants[i - 1].t);
    }
    ASSERT_EQ(inst.samples.size(), 2u);
    for (int k = 0; k < 2; ++k) {
      const CameraSample& s = inst.samples[k];
      if (!s.present()) continue;
      EXPECT_NEAR((s.px - LinearMotionPx(inst.t, k == 0 ? 0.0 : 3.0)).norm(), 0.0, 1e-9);
      if (s.kind == SampleKind::kInterpolated) {
        ++interpolated;
        EXPECT_LT(s.sigma_scale, 1.0);
        EXPECT_GE(s.sigma_scale, std::sqrt(0.5) - 1e-12);
      } else {
        ++measured;
        EXPECT_EQ(s.sigma_scale, 1.0);
      }
    }
  }
  EXPECT_EQ(measured, static_cast<int>(a.obs.size() + b.obs.size()));
  // Every instant inside both tracks' spans has both cameras.
  EXPECT_GT(interpolated, 100);
  EXPECT_EQ(p.instants.front().samples[1].kind, SampleKind::kAbsent);  // before remote starts

  // Reference mode: one instant per master detection.
  PairingOptions ref;
  ref.reference = PairingReference::kFirstTrack;
  const PairedTracks pr = PairByTime({a, b}, ref);
  EXPECT_EQ(pr.instants.size(), a.obs.size());
  EXPECT_GE(pr.unused_detections, 0);
}

TEST(Pairing, GapsLongerThanMaxGapAreNotInterpolated) {
  const TimeNs t0 = 0;
  io::Track2d a = Track("a", t0, 10'000'000, 100, 0.0);  // 100 Hz, 1 s
  io::Track2d b = Track("b", t0 + 5'000'000, 20'000'000, 50, 1.0);
  // Remove b's detections between 0.4 s and 0.65 s: a 0.26 s hole.
  std::erase_if(b.obs,
                [](const io::Observation2d& o) { return o.t > 400'000'000 && o.t < 650'000'000; });
  const PairedTracks p = PairByTime({a, b});
  for (const Instant& inst : p.instants) {
    const CameraSample& s = inst.samples[1];
    if (inst.t > 505'000'000 && inst.t < 545'000'000) {
      // Both brackets (0.385 s, 0.665 s) further than 0.1 s away.
      EXPECT_FALSE(s.present()) << inst.t;
      EXPECT_EQ(inst.CountPresent(), 1);
    }
    if (inst.t > 400'000'000 && inst.t < 480'000'000) {
      // The later bracket is > 0.1 s away.
      EXPECT_FALSE(s.present()) << inst.t;
    }
  }
  PairingOptions wide;
  wide.max_gap = kNsPerSecond / 2;
  for (const Instant& inst : PairByTime({a, b}, wide).instants) {
    if (inst.t > 385'000'000 && inst.t < 665'000'000) {
      EXPECT_EQ(inst.samples[1].kind, SampleKind::kInterpolated) << inst.t;
    }
  }
}

TEST(Pairing, MonocularRowsAreKeptAndNoneDetectionsIgnored) {
  io::Track2d a = Track("master", 0, 33'333'333, 30, 0.0);
  io::Track2d b = Track("remote", 0, 33'333'333, 10, 2.0);  // stops after 0.33 s
  b.obs[3].state = io::DetectionState::kNone;               // "320 240 0"
  b.obs[3].px = {320, 240};
  const PairedTracks p = PairByTime({a, b});
  EXPECT_EQ(p.ignored_none, 1);
  ASSERT_EQ(p.instants.size(), 30u);
  // The kNone detection neither appears nor blocks interpolation across it.
  EXPECT_EQ(p.instants[3].samples[1].kind, SampleKind::kInterpolated);
  EXPECT_NEAR((p.instants[3].samples[1].px - LinearMotionPx(p.instants[3].t, 2.0)).norm(), 0, 1e-9);
  int mono = 0;
  for (const Instant& inst : p.instants) mono += inst.CountPresent() == 1;
  EXPECT_EQ(mono, 20);

  // Through triangulation and the CSV, monocular rows survive with empty
  // numeric fields.
  const Rig rig = RandomRig(3, 2);
  const std::vector<PointRow> rows = TriangulateInstants(p, rig.ptrs(), Method::kOptimal, 0.5);
  ASSERT_EQ(rows.size(), 30u);
  const PointsSummary sum = Summarise(rows);
  EXPECT_EQ(sum.rows, 30);
  EXPECT_EQ(sum.monocular, 20);
  EXPECT_EQ(sum.points + sum.failed, 10);
  const geo::LocalFrame frame(geo::Lla{35.402778, -97.605833, 365.3});
  const geo::RunwayFrame runway(frame, {35.40595, -97.6057, 363.7}, {35.379, -97.6057, 357.9});
  const std::string csv = PointsCsv(rows, p.base, frame, runway);
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, PointsCsvHeader());
  int n_lines = 0, n_mono = 0;
  while (std::getline(in, line)) {
    ++n_lines;
    EXPECT_EQ(std::count(line.begin(), line.end(), ','), 17) << line;
    if (line.ends_with(",monocular")) {
      ++n_mono;
      EXPECT_NE(line.find(",,,,,,,,,,,,,master,"), std::string::npos) << line;
    }
  }
  EXPECT_EQ(n_lines, 30);
  EXPECT_EQ(n_mono, 20);
}

TEST(Pairing, MixedTimeBasesAreRejected) {
  const io::Track2d a = Track("master", 0, 33'333'333, 5, 0.0, TimeBase::kUnixEpoch);
  const io::Track2d b = Track("remote", 0, 33'333'333, 5, 0.0, TimeBase::kTimeOfDay);
  EXPECT_THROW(PairByTime({a, b}), InputError);
  EXPECT_THROW(PairByTime({}), InputError);
  PairingOptions bad;
  bad.max_gap = -1;
  EXPECT_THROW(PairByTime({a}, bad), InputError);
}

// --- End to end: pairing → triangulation → CSV against a simulated truth --------

TEST(Output, CsvRowsRoundTripThePointInEveryFrame) {
  const Rig rig = RandomRig(77, 2);
  const geo::LocalFrame frame(geo::Lla{35.402778, -97.605833, 365.3});
  const geo::RunwayFrame runway(frame, {35.40595, -97.6057, 363.7}, {35.379, -97.6057, 357.9});
  const Eigen::Vector3d truth = rig.aim_enu_m;
  PairedTracks p;
  p.cameras = {"master", "remote"};
  p.base = TimeBase::kTimeOfDay;
  Instant inst;
  inst.t = 11 * 3600 * kNsPerSecond + 29 * 60 * kNsPerSecond + 13 * kNsPerSecond + 200'000'000;
  for (int k = 0; k < 2; ++k)
    inst.samples.push_back({SampleKind::kMeasured, *rig.cameras[k]->Project(truth), 1.0});
  p.instants.push_back(inst);
  const auto rows = TriangulateInstants(p, rig.ptrs(), Method::kLinear, 0.5);
  std::istringstream in(PointsCsv(rows, p.base, frame, runway));
  std::string header, line;
  std::getline(in, header);
  std::getline(in, line);
  std::vector<std::string> f;
  std::stringstream ss(line);
  for (std::string cell; std::getline(ss, cell, ',');) f.push_back(cell);
  ASSERT_EQ(f.size(), 18u);
  EXPECT_EQ(f[0], "11:29:13.200000000");
  EXPECT_NEAR(std::stod(f[1]), truth.x(), 2e-3);
  EXPECT_NEAR(std::stod(f[2]), truth.y(), 2e-3);
  EXPECT_NEAR(std::stod(f[3]), truth.z(), 2e-3);
  const geo::Lla lla = frame.LlaFromEnu(truth);
  EXPECT_NEAR(std::stod(f[4]), lla.lat_deg, 1e-8);
  EXPECT_NEAR(std::stod(f[5]), lla.lon_deg, 1e-8);
  EXPECT_NEAR(std::stod(f[6]), lla.h_ellipsoid_m, 2e-3);
  const geo::RunwayCoords rc = runway.FromEnu(truth);
  EXPECT_NEAR(std::stod(f[7]), rc.along_m, 2e-3);
  EXPECT_NEAR(std::stod(f[8]), rc.cross_m, 2e-3);
  EXPECT_NEAR(std::stod(f[9]), rc.height_m, 2e-3);
  const auto crb = CramerRaoCovariance(rig.ptrs(), truth, 0.5);
  EXPECT_NEAR(std::stod(f[12]), std::sqrt((*crb)(2, 2)), 2e-3);
  EXPECT_EQ(f[13], "master+remote");
  EXPECT_EQ(f[14], "linear");
  EXPECT_EQ(f[17], "ok");
}

// --- A whole run: simulated departure seen by the KOKC nominal pair ---------------

namespace job_test {

struct KokcRun {
  site::Site site = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  std::vector<camera::CameraCalibration> cals;
  std::vector<io::Track2d> tracks;
  std::vector<sim::StateEnu> states;
};

// Unsynchronised 15 Hz cameras (the remote 23 ms late) on a 3 % climb.
KokcRun MakeKokcRun() {
  KokcRun r;
  sim::DepartureOptions d;
  d.t0 = FromSeconds(1374838153.0);
  d.climb_gradient = 0.03;
  d.duration_s = 110;
  d.seed = 9;
  r.states = sim::SimulateDeparture(r.site.Runway(), d);
  uint64_t seed = 100;
  for (const site::CameraInstall& c : r.site.cameras) {
    camera::CameraCalibration cal;
    cal.name = c.name;
    cal.image = plan::NominalImageSize(r.site, c.name);
    cal.frame_origin = r.site.Frame().origin();
    cal.pinhole = plan::MakeNominalCamera(r.site, c.name).params();
    cal.provenance.created_utc = "2013-07-26T11:00:00Z";
    cal.provenance.tool = "triangulate_test";
    cal.provenance.method = "nominal installation";
    r.cals.push_back(cal);
    sim::ObservationOptions o;
    o.rate_hz = 15;
    o.phase = c.name == "remote" ? 23'000'000 : 0;
    o.pixel_sigma_px = 0.5;
    o.seed = ++seed;
    r.tracks.push_back(sim::ObserveTrack(*cal.MakeCamera(), cal.image, r.states, o, c.name));
  }
  return r;
}

TEST(Job, TriangulatesASimulatedDepartureWithinItsStatedSigma) {
  const KokcRun run = MakeKokcRun();
  ASSERT_GT(run.tracks[0].obs.size(), 100u);
  ASSERT_GT(run.tracks[1].obs.size(), 100u);
  JobOptions jo;
  jo.systematic_uncertainty = false;  // pixel noise only: the tracks are exact projections
  const JobResult res = RunJob(run.cals, run.tracks, run.site, jo);
  EXPECT_EQ(res.summary.rows,
            static_cast<int>(run.tracks[0].obs.size() + run.tracks[1].obs.size()));
  EXPECT_GT(res.summary.points, 1000);
  EXPECT_GT(res.summary.monocular, 0);  // each camera alone at the ends of the overlap
  EXPECT_EQ(res.summary.failed, 0);
  // Normalised errors against the exact trajectory: about χ²(3).
  double chi2 = 0;
  int n = 0, within_3sigma = 0;
  for (const PointRow& row : res.rows) {
    if (!row.estimate || !row.estimate->ok()) continue;
    const Eigen::Vector3d err =
        row.estimate->p_enu_m - sim::InterpolateState(run.states, row.t).p_enu_m;
    chi2 += err.dot(row.estimate->covariance_enu_m2.inverse() * err);
    ++n;
    const Eigen::Vector3d sig = row.estimate->SigmaEnuM();
    within_3sigma += (err.array().abs() < 3 * sig.array()).all();
  }
  ASSERT_GT(n, 1000);
  EXPECT_NEAR(chi2 / n, 3.0, 0.5);
  EXPECT_GT(within_3sigma, 0.97 * n);
  EXPECT_LT(res.summary.median_reproj_rms_px, 0.6);
}

TEST(Job, RejectsMismatchedFramesAndMissingCalibrations) {
  KokcRun run = MakeKokcRun();
  std::vector<camera::CameraCalibration> moved = run.cals;
  moved[1].frame_origin.lat_deg += 1e-6;  // 0.11 m north
  EXPECT_THROW(RunJob(moved, run.tracks, run.site, JobOptions{}), ConfigError);
  EXPECT_THROW(RunJob({run.cals[0]}, run.tracks, run.site, JobOptions{}), ConfigError);
  std::vector<io::Track2d> mixed = run.tracks;
  mixed[1].base = TimeBase::kTimeOfDay;
  EXPECT_THROW(RunJob(run.cals, mixed, run.site, JobOptions{}), InputError);
}

TEST(Job, CommandWritesThePointCsvAndExitsWithConfigErrorOnAFrameMismatch) {
  const KokcRun run = MakeKokcRun();
  const testing::TempDir dir;
  std::string args;
  for (size_t k = 0; k < run.cals.size(); ++k) {
    const std::string cal = (dir.path() / (run.cals[k].name + ".toml")).string();
    const std::string trk = (dir.path() / (run.cals[k].name + ".csv")).string();
    camera::SaveCalibration(cal, run.cals[k]);
    io::WriteTrack2dCsv(trk, run.tracks[k]);
    args += " --calib " + cal + " --track " + run.cals[k].name + "=" + trk;
  }
  const std::string out = (dir.path() / "points.csv").string();
  const std::string cmd = std::string(DEPTRACK_BINARY) + " triangulate" + args + " --site " +
                          testing::RepoPath("config/kokc_17r.toml") + " --out " + out;
  ASSERT_EQ(std::system((cmd + " > " + (dir.path() / "stdout.txt").string()).c_str()), 0) << cmd;
  const std::string csv = testing::ReadFile(out);
  EXPECT_EQ(csv.substr(0, csv.find('\n')), PointsCsvHeader());
  EXPECT_NE(testing::ReadFile((dir.path() / "stdout.txt").string()).find("monocular"),
            std::string::npos);

  camera::CameraCalibration moved = run.cals[0];
  moved.frame_origin.h_ellipsoid_m += 0.5;
  camera::SaveCalibration((dir.path() / "master.toml").string(), moved);
  const int status = std::system((cmd + " > /dev/null 2>&1").c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 78);
}

}  // namespace job_test

// --- Calibration covariance: propagated against Monte Carlo -----------------

namespace systematic_test {

// The KOKC nominal pair as calibrations with a full, correlated covariance
// of realistic size (position 0.3 m, attitude 0.004–0.008°, focal 6 px,
// principal point 3 px, k1 2e-3, clock 1 ms).
std::vector<camera::CameraCalibration> CalibrationsWithCovariance(
    const site::Site& site, camera::ModelKind model = camera::ModelKind::kPinhole) {
  std::vector<camera::CameraCalibration> out;
  std::mt19937_64 rng(77);
  std::normal_distribution<double> n01;
  for (const char* name : {"master", "remote"}) {
    camera::CameraCalibration cal;
    cal.name = name;
    cal.image = plan::NominalImageSize(site, name);
    cal.frame_origin = site.Frame().origin();
    const camera::Pinhole cam = plan::MakeNominalCamera(site, name);
    cal.pinhole = cam.params();
    cal.dlt = camera::Dlt::FromPinhole(cam).matrix();
    cal.preferred = model;
    std::vector<std::string> names = cal.ModelParameterNames();
    Eigen::VectorXd sd(12);
    if (model == camera::ModelKind::kPinhole) {
      sd << 0.3, 0.3, 0.3, 0.008, 0.006, 0.004, 6.0, 3.0, 3.0, 2e-3, 1e-4, 1e-3;
    } else {
      const std::vector<double> c = cal.ModelParameterValues();
      for (int i = 0; i < 11; ++i) sd(i) = 2e-5 * std::abs(c[static_cast<size_t>(i)]) + 1e-12;
      sd(11) = 1e-3;
    }
    // A random correlation matrix (B Bᵀ normalised), strongly correlated.
    Eigen::MatrixXd b(12, 12);
    for (int i = 0; i < 12; ++i)
      for (int j = 0; j < 12; ++j) b(i, j) = n01(rng);
    Eigen::MatrixXd corr = b * b.transpose() + 0.5 * Eigen::MatrixXd::Identity(12, 12);
    const Eigen::VectorXd d = corr.diagonal().cwiseSqrt().cwiseInverse();
    corr = d.asDiagonal() * corr * d.asDiagonal();
    const Eigen::MatrixXd cov = sd.asDiagonal() * corr * sd.asDiagonal();
    names.push_back("clock_offset_s");
    cal.covariance.parameters = names;
    cal.covariance.matrix = cov;
    for (int i = 0; i < 11; ++i) cal.sigma[names[static_cast<size_t>(i)]] = sd(i);
    cal.fit.clock_offset_sigma_s = sd(11);
    cal.provenance.created_utc = "2013-07-26T11:00:00Z";
    out.push_back(cal);
  }
  return out;
}

// Draw calibrations from the stored covariance, triangulate the same
// (exact) pixels with each, and compare the spread of the points with the
// propagated covariance.
void CheckAgainstMonteCarlo(camera::ModelKind model, const Eigen::Vector3d& p) {
  const site::Site site = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  const auto cals = CalibrationsWithCovariance(site, model);
  // Round trip through the file format: the model reads what was written.
  std::vector<camera::CameraCalibration> loaded;
  for (const auto& c : cals)
    loaded.push_back(camera::CalibrationFromToml(camera::CalibrationToToml(c), c.name + ".toml"));
  const SystematicModel sys(loaded, CentroidOffset{});
  ASSERT_TRUE(sys.FullCovariance(0));
  std::vector<SystematicModel::ViewWeight> w = {{0, 0.5}, {1, 0.5}};
  const Eigen::Matrix3d propagated = sys.CalibrationCovariance(p, Eigen::Vector3d::Zero(), w);
  std::vector<std::unique_ptr<camera::Camera>> truth;
  std::vector<Eigen::Vector2d> px;
  for (const auto& c : loaded) {
    truth.push_back(c.MakeCamera());
    px.push_back(*truth.back()->Project(p));
  }
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01;
  const int draws = 4000;
  std::vector<Eigen::Vector3d> err;
  for (int k = 0; k < draws; ++k) {
    std::vector<std::unique_ptr<camera::Camera>> drawn;
    std::vector<View> views;
    for (size_t i = 0; i < loaded.size(); ++i) {
      const Eigen::MatrixXd cov = loaded[i].ModelCovarianceWithClock().topLeftCorner(11, 11);
      const Eigen::MatrixXd l = cov.llt().matrixL();
      Eigen::VectorXd z(11);
      for (int j = 0; j < 11; ++j) z(j) = n01(rng);
      const Eigen::VectorXd dtheta = l * z;
      std::vector<double> theta = loaded[i].ModelParameterValues();
      for (int j = 0; j < 11; ++j) theta[static_cast<size_t>(j)] += dtheta(j);
      drawn.push_back(loaded[i].MakeCameraWith(theta));
      views.push_back({drawn.back().get(), px[i], 0.5, loaded[i].name});
    }
    const Estimate e = Triangulate(views, Method::kOptimal);
    // A calibration error of a pixel or more is "inconsistent" against the
    // 0.5 px noise: the point is still the least-squares one.
    ASSERT_TRUE(e.ok() || e.status == Status::kInconsistent) << ToString(e.status);
    err.push_back(e.p_enu_m - p);
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& e : err) mean += e / draws;
  Eigen::Matrix3d sample = Eigen::Matrix3d::Zero();
  for (const auto& e : err) sample += (e - mean) * (e - mean).transpose() / (draws - 1);
  // Per axis: the variance ratio of 4000 draws has a standard error of 2.2 %.
  for (int a = 0; a < 3; ++a) {
    SCOPED_TRACE(a);
    EXPECT_NEAR(sample(a, a) / propagated(a, a), 1.0, 0.08)
        << "sample σ " << std::sqrt(sample(a, a)) << " m, propagated "
        << std::sqrt(propagated(a, a)) << " m";
  }
  // The pinhole's along-track variance is above the pixel-noise figure:
  // the calibration term is not negligible here.
  if (model == camera::ModelKind::kPinhole) {
    const auto crb = CramerRaoCovariance({truth[0].get(), truth[1].get()}, p, 0.5);
    ASSERT_TRUE(crb);
    EXPECT_GT(propagated(1, 1), (*crb)(1, 1));
  }
  // χ² coverage: the normalised errors are χ²(3).
  const Eigen::Matrix3d inv = propagated.inverse();
  double chi2 = 0.0;
  int inside = 0;
  for (const auto& e : err) {
    const double c = e.dot(inv * e);
    chi2 += c / draws;
    inside += c <= 14.16;  // χ²(3) at p = 0.9973 (the 3σ of one axis)
  }
  EXPECT_NEAR(chi2, 3.0, 0.25);
  EXPECT_GT(inside, 0.99 * draws);
}

TEST(Systematic, PinholeCovarianceMatchesMonteCarloOverCalibrationDraws) {
  CheckAgainstMonteCarlo(camera::ModelKind::kPinhole, {3.0, -2500.0, 75.0});
  CheckAgainstMonteCarlo(camera::ModelKind::kPinhole, {-6.0, -1200.0, 30.0});
}

TEST(Systematic, DltCovarianceMatchesMonteCarloOverCalibrationDraws) {
  CheckAgainstMonteCarlo(camera::ModelKind::kDlt, {3.0, -2500.0, 75.0});
}

TEST(Systematic, ClockOffsetMovesThePixelByTheImageMotion) {
  const site::Site site = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  // The clock offset uncorrelated with the rest, so that its term only adds.
  std::vector<camera::CameraCalibration> cals = CalibrationsWithCovariance(site);
  for (auto& c : cals) {
    const double var = c.covariance.matrix(11, 11);
    c.covariance.matrix.row(11).setZero();
    c.covariance.matrix.col(11).setZero();
    c.covariance.matrix(11, 11) = var;
  }
  const SystematicModel sys(cals, CentroidOffset{});
  const Eigen::Vector3d p(3.0, -2000.0, 60.0), v(0.0, -80.0, 3.0);
  const auto j = sys.ParameterJacobian(0, p, v);
  const auto cam = CalibrationsWithCovariance(site)[0].MakeCamera();
  const double dt = 1e-3;
  // A frame stamped t was taken at t - δτ: at p - v δτ.
  const Eigen::Vector2d moved = (*cam->Project(p - v * dt) - *cam->Project(p)) / dt;
  EXPECT_NEAR((j.col(11) - moved).norm(), 0.0, 1e-3 * moved.norm());
  // With the velocity the clock term adds variance; without, it adds none.
  std::vector<SystematicModel::ViewWeight> w = {{0, 0.5}, {1, 0.5}};
  EXPECT_GT(sys.CalibrationCovariance(p, v, w).trace(),
            sys.CalibrationCovariance(p, Eigen::Vector3d::Zero(), w).trace());
}

TEST(Systematic, OneCameraGetsNoCalibrationTermAlongItsLineOfSight) {
  const site::Site site = site::LoadSite(testing::RepoPath("config/kokc_17r.toml"));
  const auto cals = CalibrationsWithCovariance(site);
  const SystematicModel sys(cals, CentroidOffset{});
  const Eigen::Vector3d p(3.0, -2000.0, 60.0);
  const Eigen::Matrix3d c = sys.CalibrationCovariance(p, Eigen::Vector3d::Zero(), {{0, 0.5}});
  const Eigen::Vector3d los = (p - cals[0].MakeCamera()->Center()).normalized();
  EXPECT_LT(los.dot(c * los), 1e-9 * c.trace());
  EXPECT_GT(c.trace(), 0.0);
}

TEST(Systematic, CentroidOffsetBoundLiesAlongTheVelocityAndScalesWithTheSize) {
  const SystematicModel sys({}, UnknownTypeCentroidOffset());
  const Eigen::Vector3d v(0, -70, 0);
  // Not measured: the largest aircraft's size.
  Eigen::Matrix3d c = sys.CentroidCovariance(v);
  EXPECT_NEAR(std::sqrt(c(1, 1)), 0.09 * kLargestAircraftSizeM, 1e-9);
  EXPECT_NEAR(std::sqrt(c(0, 0)), 0.035 * kLargestAircraftSizeM, 1e-9);
  EXPECT_NEAR(std::sqrt(c(2, 2)), 0.035 * kLargestAircraftSizeM, 1e-9);
  EXPECT_NEAR(c(0, 1), 0.0, 1e-12);
  // A measured 40 m aircraft.
  c = sys.CentroidCovariance(v, 40.0);
  EXPECT_NEAR(std::sqrt(c(1, 1)), 3.6, 1e-9);
  EXPECT_NEAR(std::sqrt(c(0, 0)), 1.4, 1e-9);
  // A known type's size wins over a measured one.
  const SystematicModel known({}, KnownTypeCentroidOffset(70.7));
  EXPECT_NEAR(std::sqrt(known.CentroidCovariance(v, 40.0)(1, 1)), 0.09 * 70.7, 1e-9);
  CentroidOffset bad = UnknownTypeCentroidOffset();
  bad.size_m = -1;
  EXPECT_NE(bad.Validate().find("size_m"), std::string::npos);
  bad = UnknownTypeCentroidOffset();
  bad.along_fraction = 2;
  EXPECT_NE(bad.Validate().find("along_fraction"), std::string::npos);
}

TEST(Systematic, TheRawPointsSizeComesFromTheDeparturesBoxesOnly) {
  // Two tracks of one camera at the same stamps: the departure's (fused,
  // 80 px = 40 m) and another object's the fusion left (fused = 0, 400 px).
  camera::PinholeParams pp;
  pp.focal_px = 2000.0;
  pp.principal_point_px = {960, 540};
  const camera::Pinhole cam(pp);
  const std::vector<const camera::Camera*> cams = {&cam};
  std::vector<PointRow> rows;
  io::Track2d track;
  track.camera = "master";
  for (int k = 0; k < 20; ++k) {
    const TimeNs t = (1000 + k) * (kNsPerSecond / 10);
    PointRow row;
    row.t = t;
    row.cameras = {"master", "remote"};
    Estimate e;
    e.p_enu_m = Eigen::Vector3d(0.0, 1000.0, 0.0);
    e.has_covariance = true;
    e.status = Status::kOk;
    row.estimate = e;
    rows.push_back(row);
    for (const auto& [px, fused] : {std::pair{400, 0}, std::pair{80, 1}}) {
      io::Observation2d o;
      o.t = t;
      o.state = io::DetectionState::kDetected;
      o.bbox = {100, 100, px, px / 4};
      o.fused = fused;
      track.obs.push_back(o);
    }
  }
  EXPECT_NEAR(MeasuredSizeM(rows, {track}, cams), 40.25 / 0.9, 1e-9);
  // Without boxes: not measured.
  for (io::Observation2d& o : track.obs) o.bbox = {};
  EXPECT_EQ(MeasuredSizeM(rows, {track}, cams), 0.0);
}

TEST(Systematic, SizeFromTheDetectionsBoxesIsTheirNinetiethPercentileExtent) {
  camera::PinholeParams pp;
  pp.focal_px = 2000.0;
  pp.principal_point_px = {960, 540};
  const camera::Pinhole cam(pp);  // at the origin, looking north
  const Eigen::Vector3d p(0.0, 1000.0, 0.0);
  // 80 px at 1 km through a 2000 px lens: 40 m.
  EXPECT_NEAR(SizeEstimate::ExtentM(cam, p, 80.0), 40.0, 1e-6);
  EXPECT_EQ(SizeEstimate::ExtentM(cam, Eigen::Vector3d(0.0, -1000.0, 0.0), 80.0), 0.0);
  EXPECT_EQ(SizeEstimate::ExtentM(cam, p, 0.0), 0.0);

  SizeEstimate size;
  for (int k = 0; k + 1 < SizeEstimate::kMinSamples; ++k) size.Add(36.0);
  EXPECT_EQ(size.SizeM(), 0.0);  // too few yet
  size.Add(std::nan(""));        // ignored
  size.Add(-3.0);
  EXPECT_EQ(size.samples(), SizeEstimate::kMinSamples - 1);
  // 90 boxes of the whole 36 m span, 10 of the fuselage alone (wings too
  // faint), 5 grown by a merge: the whole's extent over 0.9.
  size = {};
  for (int k = 0; k < 90; ++k) size.Add(36.0);
  for (int k = 0; k < 10; ++k) size.Add(6.0);
  EXPECT_NEAR(size.SizeM(), 36.25 / 0.9, 1e-9);
  for (int k = 0; k < 5; ++k) size.Add(300.0);  // beyond the histogram: its last bin
  EXPECT_NEAR(size.SizeM(), 36.25 / 0.9, 1e-9);
}

}  // namespace systematic_test

// ---------------------------------------------------------------------------
// The pair's synchronisation from a departure both cameras tracked.

// A KOKC departure (the nominal cameras) seen by both at `rate_hz`, the
// remote's frames exposed `phase_s` after the master's and its stamps
// `late_s` behind (stamp = exposure - late_s), pixels with noise `sigma_px`.
struct SyncCase : testing::NominalDeparture {
  std::vector<SyncSample> Samples(const camera::Pinhole& cam, double rate_hz, double phase_s,
                                  double late_s, double sigma_px, std::mt19937& rng, double from_s,
                                  double seconds) const {
    std::normal_distribution<double> noise(0, sigma_px);
    std::vector<SyncSample> out;
    const TimeNs t0 = t_begin + FromSeconds(from_s + phase_s);
    for (int i = 0; i < static_cast<int>(seconds * rate_hz); ++i) {
      const TimeNs t = t0 + FromSeconds(i / rate_hz);
      const auto px = cam.Project(sim::InterpolateState(states, t).p_enu_m);
      if (!px || !image.Contains(*px)) continue;
      out.push_back({t - FromSeconds(late_s), *px + Eigen::Vector2d(noise(rng), noise(rng)),
                     std::max(sigma_px, 0.05)});
    }
    return out;
  }
};

const SyncCase& TheSyncCase() {
  static const SyncCase c;
  return c;
}

// A remote camera 120 ms late (an MJPEG camera beside an H.264 one), at
// 15 and 25 fps, the frames of the two not exposed together: the check
// finds the delay within 10 ms and trusts it; with the stamps as they are
// the pairs do not meet.
TEST(Sync, FindsACameraDelayedBy120MsWithinTenMilliseconds) {
  const SyncCase& c = TheSyncCase();
  for (const double rate : {15.0, 25.0}) {
    SCOPED_TRACE(rate);
    std::mt19937 rng(17);
    // 12 s of the climb out from when both cameras see it airborne.
    const auto a = c.Samples(c.master, rate, 0.0, 0.0, 0.5, rng, 0.5, 12);
    const auto b = c.Samples(c.remote, rate, 0.023, 0.120, 0.5, rng, 0.5, 12);
    ASSERT_GT(a.size(), 100u);
    const SyncEstimate e = EstimateSyncOffset(c.master, a, c.remote, b);
    ASSERT_TRUE(e.ok) << e.why;
    EXPECT_TRUE(e.trusted) << e.why;
    EXPECT_NEAR(e.offset_s, 0.120, 0.010);
    EXPECT_GT(e.sigma_s, 0.0);
    EXPECT_LT(e.sigma_s, 0.010);
    EXPECT_GT(e.chi2_per_pair_at_zero, 4 * e.chi2_per_pair);
    EXPECT_GT(e.pairs, 100);
  }
}

// Its σ describes its error: over 40 departures' worth of noise, about
// 99.7 % of the errors within 3σ (at least 38 of 40), and not all inside
// 1σ (a σ too wide would throw the check's power away).
TEST(Sync, ItsSigmaDescribesItsError) {
  const SyncCase& c = TheSyncCase();
  int inside3 = 0, inside1 = 0;
  constexpr int kRuns = 40;
  for (int run = 0; run < kRuns; ++run) {
    std::mt19937 rng(100 + run);
    const double late = 0.03 * (run % 7) - 0.09;
    const auto a = c.Samples(c.master, 15, 0.0, 0.0, 0.7, rng, 0.5, 10);
    const auto b = c.Samples(c.remote, 15, 0.031, late, 0.7, rng, 0.5, 10);
    const SyncEstimate e = EstimateSyncOffset(c.master, a, c.remote, b);
    ASSERT_TRUE(e.ok) << e.why;
    const double z = std::abs(e.offset_s - late) / e.sigma_s;
    inside3 += z <= 3;
    inside1 += z <= 1;
  }
  EXPECT_GE(inside3, 38);
  EXPECT_LT(inside1, kRuns);
  EXPECT_GE(inside1, kRuns / 2);
}

// Nothing moves (a parked aircraft): every offset is as good, and the
// check says so instead of guessing. Too few shared samples is no
// estimate, and bad options are refused.
TEST(Sync, NoMotionIsNotTrustedAndTooFewPairsIsNoEstimate) {
  const SyncCase& c = TheSyncCase();
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 0.5);
  const Eigen::Vector3d p = sim::InterpolateState(c.states, c.t_begin + FromSeconds(3)).p_enu_m;
  std::vector<SyncSample> a, b;
  for (int i = 0; i < 150; ++i) {
    const TimeNs t = c.t_begin + FromSeconds(i / 15.0);
    a.push_back({t, *c.master.Project(p) + Eigen::Vector2d(noise(rng), noise(rng)), 0.5});
    b.push_back({t + FromSeconds(0.02),
                 *c.remote.Project(p) + Eigen::Vector2d(noise(rng), noise(rng)), 0.5});
  }
  const SyncEstimate still = EstimateSyncOffset(c.master, a, c.remote, b);
  EXPECT_FALSE(still.ok && still.trusted) << still.offset_s << " ± " << still.sigma_s;
  const auto few = c.Samples(c.master, 15, 0.0, 0.0, 0.5, rng, 0.5, 1);
  const SyncEstimate none = EstimateSyncOffset(c.master, few, c.remote, few);
  EXPECT_FALSE(none.ok);
  EXPECT_NE(none.why.find("pairs"), std::string::npos) << none.why;
  SyncOptions bad;
  bad.step_s = 0;
  EXPECT_THROW(EstimateSyncOffset(c.master, a, c.remote, b, bad), ConfigError);
}

}  // namespace
}  // namespace deptrack::triangulate

// The landing-aid module (the NASA report's seven algorithms): the lighting
// model, the projection and its Jacobians, image synthesis, the features and
// their Jacobians and covariance, the position fixes, each algorithm's
// convergence on a noiseless approach, and bad input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "deptrack/core/error.hpp"
#include "deptrack/landing/config.hpp"
#include "deptrack/landing/estimators.hpp"
#include "deptrack/landing/evaluate.hpp"
#include "deptrack/landing/model.hpp"
#include "deptrack/landing/simulate.hpp"
#include "support/support.hpp"

namespace deptrack::landing {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

int CountKind(const std::vector<Light>& ls, LightKind k) {
  return static_cast<int>(
      std::count_if(ls.begin(), ls.end(), [k](const Light& l) { return l.kind == k; }));
}

// `p` with its state `c` (x_b, y_b, z_b, ψ, θ, φ) moved by `by`.
Pose Moved(Pose p, int c, double by) {
  if (c < 3) {
    p.x(c) += by;
  } else {
    double* angle[] = {&p.psi, &p.theta, &p.phi};
    *angle[c - 3] += by;
  }
  return p;
}

// A pose on the report's glide path at height h.
Pose GlidePathPose(double h) {
  Pose p;
  const double t = (400.0 - h) / 11.5;
  p.x = Eigen::Vector3d(-6633.0 + 220.0 * t, 0.0, -h);
  p.theta = -3.0 * kDeg;
  return p;
}

TEST(LandingLighting, StandardLayoutHasTheReportsSpacings) {
  const std::vector<Light> ls = BuildLayout(LightingOptions{});
  // Edge lights every 200 ft on both sides of an 8000 ft runway, at ±100 ft.
  EXPECT_EQ(CountKind(ls, LightKind::kEdge), 2 * 41);
  // Centreline lights from 75 ft every 50 ft.
  EXPECT_EQ(CountKind(ls, LightKind::kCentreline), 159);
  // Threshold bar 10 ft before the threshold, 5 ft apart, 45 ft beyond the edges.
  EXPECT_EQ(CountKind(ls, LightKind::kThresholdBar), 59);
  // 30 approach bars of 5, the 1000 ft cross bar of 8 a side.
  EXPECT_EQ(CountKind(ls, LightKind::kApproachBar), 150);
  EXPECT_EQ(CountKind(ls, LightKind::kCrossBar), 16);
  EXPECT_EQ(CountKind(ls, LightKind::kTerminatingBar), 11);
  EXPECT_EQ(CountKind(ls, LightKind::kWingBar), 5);
  double ymin = 1e9, ymax = -1e9;
  for (const Light& l : ls) {
    if (l.kind == LightKind::kThresholdBar) {
      EXPECT_DOUBLE_EQ(l.p.x(), -10.0);
      ymin = std::min(ymin, l.p.y());
      ymax = std::max(ymax, l.p.y());
    }
    if (l.kind == LightKind::kCrossBar) {
      EXPECT_DOUBLE_EQ(l.p.x(), -1000.0);
    }
    if (l.kind == LightKind::kEdge) {
      EXPECT_DOUBLE_EQ(std::abs(l.p.y()), 100.0);
    }
  }
  EXPECT_DOUBLE_EQ(ymin, -145.0);
  EXPECT_DOUBLE_EQ(ymax, 145.0);
  EXPECT_NO_THROW(ValidateLayout(ls, "standard"));
}

TEST(LandingLighting, DegenerateLayoutsAreRefusedWithAReason) {
  LightingOptions only_centreline;
  only_centreline.edge_spacing_ft = 0;
  only_centreline.touchdown_zone = false;
  only_centreline.threshold_bar_spacing_ft = 0;
  only_centreline.approach_length_ft = 0;
  const std::vector<Light> line = BuildLayout(only_centreline);
  ASSERT_GE(line.size(), 8u);
  try {
    ValidateLayout(line, "one-line.toml");
    FAIL() << "a layout on one line was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("one-line.toml"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("one line"), std::string::npos) << e.what();
  }
  const std::vector<Light> few(line.begin(), line.begin() + 3);
  EXPECT_THROW(ValidateLayout(few, "few"), InputError);
  std::vector<Light> bad = BuildLayout(LightingOptions{});
  bad[5].p.x() = std::nan("");
  EXPECT_THROW(ValidateLayout(bad, "nan"), InputError);
}

TEST(LandingGeometry, RotationIsTheReportsEquation33) {
  const double psi = 0.3, theta = -0.2, phi = 0.1;
  const Eigen::Matrix3d r = CameraFromRunway(psi, theta, phi);
  const double cs = std::cos(psi), ss = std::sin(psi), ct = std::cos(theta), st = std::sin(theta);
  const double cp = std::cos(phi), sp = std::sin(phi);
  Eigen::Matrix3d eq;
  eq << cs * ct, ss * ct, -st,                                   //
      -ss * cp + cs * st * sp, cs * cp + ss * st * sp, ct * sp,  //
      ss * sp + cs * st * cp, -cs * sp + ss * st * cp, ct * cp;
  EXPECT_LT((r - eq).norm(), 1e-12);
  EXPECT_LT((r * r.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  Eigen::Matrix3d dpsi, dtheta, dphi;
  CameraFromRunwayDerivatives(psi, theta, phi, dpsi, dtheta, dphi);
  const double h = 1e-6;
  EXPECT_LT(
      (dpsi -
       (CameraFromRunway(psi + h, theta, phi) - CameraFromRunway(psi - h, theta, phi)) / (2 * h))
          .norm(),
      1e-8);
  EXPECT_LT(
      (dtheta -
       (CameraFromRunway(psi, theta + h, phi) - CameraFromRunway(psi, theta - h, phi)) / (2 * h))
          .norm(),
      1e-8);
  EXPECT_LT(
      (dphi -
       (CameraFromRunway(psi, theta, phi + h) - CameraFromRunway(psi, theta, phi - h)) / (2 * h))
          .norm(),
      1e-8);
}

TEST(LandingGeometry, ProjectionAndItsJacobianAgainstFiniteDifferences) {
  const CameraIntrinsics cam;
  Pose level;
  level.x = Eigen::Vector3d(-1000, 0, -100);
  // On the optic axis: the image centre; 10 ft right at 1000 ft: f·10/1000 px right.
  EXPECT_LT((*Project(level, cam, Eigen::Vector3d(0, 0, -100)) - Eigen::Vector2d(256, 256)).norm(),
            1e-9);
  EXPECT_LT((*Project(level, cam, Eigen::Vector3d(0, 10, -100)) - Eigen::Vector2d(262, 256)).norm(),
            1e-9);
  EXPECT_FALSE(Project(level, cam, Eigen::Vector3d(-2000, 0, 0)));  // behind
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 50; ++trial) {
    Pose p;
    p.x = Eigen::Vector3d(-3000 + 500 * u(rng), 50 * u(rng), -200 + 100 * u(rng));
    p.psi = 0.2 * u(rng);
    p.theta = -0.05 + 0.05 * u(rng);
    p.phi = 0.1 * u(rng);
    const Eigen::Vector3d light(1000 * u(rng), 100 * u(rng), 0.0);
    Eigen::Matrix<double, 2, 6> jac;
    const std::optional<Eigen::Vector2d> uv = ProjectWithJacobian(p, cam, light, jac);
    ASSERT_TRUE(uv);
    EXPECT_LT((*uv - *Project(p, cam, light)).norm(), 1e-9);
    for (int c = 0; c < 6; ++c) {
      const double h = c < 3 ? 1e-4 : 1e-7;
      const Pose a = Moved(p, c, h), b = Moved(p, c, -h);
      const Eigen::Vector2d fd = (*Project(a, cam, light) - *Project(b, cam, light)) / (2 * h);
      EXPECT_LT((jac.col(c) - fd).norm(), 1e-4 * std::max(1.0, fd.norm())) << "column " << c;
    }
  }
}

TEST(LandingImage, ALightLandsOnThePixelTheCameraModelGives) {
  const CameraIntrinsics cam;
  const Pose pose = GlidePathPose(300);
  SensorOptions s;
  const Light one{Eigen::Vector3d(-2000, 30, 0), LightKind::kExtra};
  const Eigen::Vector2d uv = *Project(pose, cam, one.p);
  const std::vector<Eigen::Vector2d> img = SynthesiseImage({one}, pose, cam, s, 1);
  ASSERT_EQ(img.size(), 1u);
  EXPECT_EQ(img[0], Eigen::Vector2d(std::floor(uv.x() + 0.5), std::floor(uv.y() + 0.5)));
  // Two lights a tenth of a foot apart far away share a pixel: one image light.
  const Light twin{one.p + Eigen::Vector3d(0, 0.1, 0), LightKind::kExtra};
  EXPECT_EQ(SynthesiseImage({one, twin}, pose, cam, s, 1).size(), 1u);
  // Behind the camera or outside the view: nothing.
  EXPECT_TRUE(SynthesiseImage({{Eigen::Vector3d(-8000, 0, 0), LightKind::kExtra}}, pose, cam, s, 1)
                  .empty());
  EXPECT_TRUE(
      SynthesiseImage({{Eigen::Vector3d(-6000, 3000, 0), LightKind::kExtra}}, pose, cam, s, 1)
          .empty());
  // Half the lights missing: about half are seen.
  const std::vector<Light> layout = BuildLayout(LightingOptions{});
  int before = 0;
  s.missing_fraction = 0.5;
  const size_t seen = SynthesiseImage(layout, pose, cam, s, 7, &before).size();
  EXPECT_GT(seen, 0.4 * before);
  EXPECT_LT(seen, 0.6 * before);
}

TEST(LandingSimulation, NoiselessApproachFollowsTheGlidePath) {
  ApproachOptions a;
  a.accel_psd = 0;
  a.angular_accel_psd = 0;
  SensorOptions s;
  const Approach ap = SimulateApproach(a, s, BuildLayout(LightingOptions{}), CameraIntrinsics{}, 1);
  ASSERT_GT(ap.frames.size(), 300u);
  for (const Frame& f : ap.frames) {
    EXPECT_NEAR(f.truth->pos.x(), -6633 + 220 * f.t_s, 1e-6);
    EXPECT_NEAR(f.truth->height_ft(), 400 - 11.5 * f.t_s, 1e-6);
    EXPECT_FALSE(f.lights.empty());
  }
  // Ends at the last frame above the end height, near the touchdown point (1000 ft).
  EXPECT_GT(ap.frames.back().truth->height_ft(), a.end_height_ft);
  EXPECT_NEAR(ap.frames.back().truth->pos.x(), 1000, 30);
  // GPS at 1 Hz with a bias within ±100 m.
  int gps = 0;
  for (const Frame& f : ap.frames) gps += f.gps.has_value();
  EXPECT_NEAR(gps, 35, 1);
  EXPECT_LE(ap.gps_bias.cwiseAbs().maxCoeff(), s.gps_bias_max_ft);
}

TEST(LandingFeatures, FeaturesOfAKnownSet) {
  const std::vector<Eigen::Vector2d> sq = {{0, 0}, {2, 0}, {0, 2}, {2, 2}};
  const Features z = ImageFeatures(sq);
  EXPECT_NEAR(z(0), 1.0, 1e-12);
  EXPECT_NEAR(z(1), 1.0, 1e-12);
  EXPECT_NEAR(z(2), (0 + 2 + 2 + std::sqrt(8.0)) / 4, 1e-12);
  EXPECT_NEAR(z(3), 1.0, 1e-12);                   // σ_v
  EXPECT_NEAR(z(4), std::sqrt(8.0 / 8.0), 1e-12);  // Σ(du+dv)²/(2M) = (4+0+0+4)/8
  EXPECT_NEAR(z(5), 1.0, 1e-12);                   // σ_u
}

// The features' Jacobian (eqs. 6.47–6.70 through 6.17–6.46) against central
// differences of the features of the predicted image, for the position and
// the attitude, at poses along the glide path.
TEST(LandingFeatures, JacobianAgainstFiniteDifferences) {
  const std::vector<Light> layout = BuildLayout(LightingOptions{});
  const CameraIntrinsics cam;
  for (double h : {350.0, 200.0, 100.0, 40.0}) {
    Pose pose = GlidePathPose(h);
    pose.psi = -4 * kDeg;
    pose.x.y() = 12.0;
    // A fixed set of lights (those in view), so merging cannot change under the step.
    const PredictedImage img0 = PredictImage(layout, pose, cam);
    std::vector<Light> fixed;
    for (const Light& l : layout) {
      const auto uv = Project(pose, cam, l.p);
      if (uv && InsideWindow(cam, *uv, 5.0)) fixed.push_back(l);
    }
    const auto features_at = [&](const Pose& p) {
      std::vector<Eigen::Vector2d> uv;
      for (const Light& l : fixed) uv.push_back(*Project(p, cam, l.p));
      return ImageFeatures(uv);
    };
    std::vector<Eigen::Vector2d> uv;
    std::vector<Eigen::MatrixXd> jac;
    for (const Light& l : fixed) {
      Eigen::Matrix<double, 2, 6> j;
      uv.push_back(*ProjectWithJacobian(pose, cam, l.p, j));
      jac.push_back(j);
    }
    const std::optional<Eigen::MatrixXd> an = FeatureJacobian(uv, jac);
    ASSERT_TRUE(an);
    for (int c = 0; c < 6; ++c) {
      const double step = c < 3 ? 1e-3 : 1e-6;
      const Pose a = Moved(pose, c, step), b = Moved(pose, c, -step);
      const Features fd = (features_at(a) - features_at(b)) / (2 * step);
      EXPECT_LT((an->col(c) - fd).norm(), 1e-4 * std::max(1.0, fd.norm()))
          << "h " << h << " column " << c << "\nanalytic " << an->col(c).transpose()
          << "\nfinite   " << fd.transpose();
    }
    EXPECT_GT(img0.uv.size(), 50u);
  }
}

// The features' covariance from pixel noise and from lights not seen,
// against a Monte Carlo of both.
TEST(LandingFeatures, CovarianceMatchesMonteCarlo) {
  const std::vector<Light> layout = BuildLayout(LightingOptions{});
  const CameraIntrinsics cam;
  const PredictedImage img = PredictImage(layout, GlidePathPose(200), cam);
  const std::vector<Eigen::Vector2d>& uv = img.uv;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> uni(0, 1);
  const int n = 4000;
  const auto empirical = [&](auto draw) {
    std::vector<Features> zs;
    Features mean = Features::Zero();
    for (int i = 0; i < n; ++i) {
      zs.push_back(ImageFeatures(draw()));
      mean += zs.back();
    }
    mean /= n;
    Eigen::Matrix<double, 6, 6> c = Eigen::Matrix<double, 6, 6>::Zero();
    for (const Features& z : zs) c += (z - mean) * (z - mean).transpose();
    return Eigen::Matrix<double, 6, 6>(c / (n - 1));
  };
  const Eigen::Matrix<double, 6, 6> pix = empirical([&] {
    std::vector<Eigen::Vector2d> q = uv;
    for (Eigen::Vector2d& p : q) p += Eigen::Vector2d(g(rng), g(rng));
    return q;
  });
  const Eigen::Matrix<double, 6, 6> pix_an = FeatureCovariance(uv, 0.0, 1.0, 0.0);
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(std::sqrt(pix(i, i)), std::sqrt(pix_an(i, i)), 0.08 * std::sqrt(pix_an(i, i))) << i;
  }
  // 20 % of the lights not seen.
  std::vector<Eigen::Vector2d> kept;
  for (const Eigen::Vector2d& p : uv)
    if (uni(rng) >= 0.2) kept.push_back(p);
  const Eigen::Matrix<double, 6, 6> miss = empirical([&] {
    std::vector<Eigen::Vector2d> q;
    for (const Eigen::Vector2d& p : uv)
      if (uni(rng) >= 0.2) q.push_back(p);
    return q;
  });
  const Eigen::Matrix<double, 6, 6> miss_an =
      FeatureCovariance(kept, 0.0, 0.0, static_cast<double>(uv.size()));
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(std::sqrt(miss(i, i)), std::sqrt(miss_an(i, i)), 0.3 * std::sqrt(miss(i, i))) << i;
  }
}

// With unquantised image positions and lights that do not share pixels, the
// position fixes of algorithms I–IV are exact (the inverse perspective
// projection of eqs. 4.13–4.16 in ray form).
TEST(LandingFixes, ExactOnAnIdealImage) {
  LightingOptions o;
  o.runway_length_ft = 2000;  // no far lights bunched at the horizon
  o.centreline_spacing_ft = 0;
  o.touchdown_zone = false;
  const std::vector<Light> layout = BuildLayout(o);
  const CameraIntrinsics cam;
  const Pose pose = GlidePathPose(300);
  SensorOptions s;
  s.quantise = false;
  FixInput in;
  in.image = SynthesiseImage(layout, pose, cam, s, 1);
  const PredictedImage pred = PredictImage(layout, pose, cam);
  in.model = pred.world;
  ASSERT_EQ(in.image.size(), in.model.size());
  in.theta = pose.theta;
  in.cam = cam;
  in.altitude_ft = 300;
  in.guess = pose.x + Eigen::Vector3d(300, 20, -30);
  for (int a = 1; a <= 4; ++a) {
    std::string why;
    const std::optional<PositionFix> fix = PositionFixFor(static_cast<Algorithm>(a), in, &why);
    ASSERT_TRUE(fix) << a << ": " << why;
    EXPECT_LT((fix->pos - pose.x).norm(), 1e-2)
        << "algorithm " << a << ": " << fix->pos.transpose();
    EXPECT_TRUE(fix->cov.allFinite());
  }
  // No lights: a reason, not a crash.
  in.image.clear();
  std::string why;
  EXPECT_FALSE(PositionFixFor(Algorithm::kIV, in, &why));
  EXPECT_NE(why.find("image light"), std::string::npos) << why;
}

// Each algorithm on a noiseless approach (no flight noise, no pixel
// quantisation) from the report's initial errors: within half the CAT I
// requirement (Table 3.2: 56.1 ft across, 13.45 ft in height) at its
// decision height, and a tenth of it across.
TEST(LandingAlgorithms, ConvergeOnANoiselessApproach) {
  Scenario s;
  s.approach.accel_psd = 0;
  s.approach.angular_accel_psd = 0;
  s.sensors.quantise = false;
  s.sensors.altimeter_sigma_ft = 0.1;
  // The filters assume the grid's rounding still: with no noise at all a
  // filter trusts every rounding of its own model exactly.
  s.filters_match_sensors = false;
  s.estimator.pixel_sigma_px = 0.05;
  s.estimator.altimeter_sigma_ft = 0.1;
  s.estimator.accel_psd = 1e-4;
  s.estimator.angular_accel_psd = 1e-6;
  for (int a = 1; a <= 7; ++a) {
    Scenario sa = s;
    sa.estimator.iterated = a == 7;
    const RunResult r = RunApproach(static_cast<Algorithm>(a), sa, 1);
    // VII starts 10° off in yaw and 3° in pitch: it is judged at CAT II.
    const CategoryError& e = r.at[a == 7 ? 1 : 0];
    ASSERT_TRUE(e.valid) << a;
    EXPECT_LT(std::abs(e.lateral_ft), 5.61) << "algorithm " << a;
    if (EstimatesHeight(static_cast<Algorithm>(a))) {
      EXPECT_LT(std::abs(e.vertical_ft), 6.7) << "algorithm " << a;
    }
    EXPECT_TRUE(std::isfinite(e.lateral_sigma_ft) && e.lateral_sigma_ft > 0);
  }
}

// Frames without lights (the camera blinded) and a stretch with two: every
// estimate stays finite and says why the image was not used.
TEST(LandingAlgorithms, FramesWithoutLightsNeverGiveNaN) {
  Scenario s;
  ApproachOptions ap = s.approach;
  const std::vector<Light> layout = BuildLayout(s.lighting);
  Approach approach = SimulateApproach(ap, s.sensors, layout, s.camera, 3);
  for (size_t k = 100; k < 130; ++k) approach.frames[k].lights.clear();
  for (size_t k = 130; k < 135; ++k) approach.frames[k].lights.resize(2);
  for (int a = 1; a <= 7; ++a) {
    InitialGuess init;
    init.pos = approach.frames[0].truth->pos + Eigen::Vector3d(1000, 100, -100);
    auto est = MakeEstimator(static_cast<Algorithm>(a), layout, s.camera, s.estimator, init);
    for (size_t k = 0; k < approach.frames.size(); ++k) {
      const Estimate e = est->Step(approach.frames[k]);
      ASSERT_TRUE(e.pos.allFinite() && e.pos_cov.allFinite())
          << "algorithm " << a << " frame " << k;
      if (k >= 100 && k < 135) {
        EXPECT_FALSE(e.image_used) << a << " " << k;
        EXPECT_FALSE(e.note.empty()) << a << " " << k;
      }
    }
  }
}

TEST(LandingConfig, ShippedConfigIsTheDefaults) {
  const Scenario s = LoadScenario(testing::RepoPath("config/landing.toml"));
  const Scenario d;
  EXPECT_EQ(BuildLayout(s.lighting).size(), BuildLayout(d.lighting).size());
  EXPECT_DOUBLE_EQ(s.approach.start_along_ft, -6633.0);
  EXPECT_DOUBLE_EQ(s.camera.focal_px, 600.0);
  EXPECT_DOUBLE_EQ(s.vii_yaw_deg, -10.0);
}

TEST(LandingConfig, BadKeysAreNamedWithTheirLine) {
  const auto message = [](const std::string& text) {
    try {
      ScenarioFromToml(text, "l.toml");
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(message("[approach]\nspeed_fps = -5\n").find("approach.speed_fps"), std::string::npos);
  EXPECT_NE(message("[approach]\nspeeed = 5\n").find("l.toml:2"), std::string::npos);
  EXPECT_NE(message("[camera]\nfocal_px = \"600\"\n").find("focal_px"), std::string::npos);
  EXPECT_NE(message("[runway]\n").find("unknown table"), std::string::npos);
  EXPECT_NE(message("[[light]]\nx_ft = 5\n").find("y_ft"), std::string::npos);
  EXPECT_NE(message("[lighting]\nedge_spacing_ft = 0.001\n").find("edge_spacing_ft"),
            std::string::npos);
  EXPECT_NE(message("[sensors]\nmissing_fraction = 1.5\n").find("missing_fraction"),
            std::string::npos);
  EXPECT_NE(message("[approach\n").find("TOML syntax"), std::string::npos);
}

TEST(LandingCli, RunsTheAlgorithmsAndRefusesAnUnknownOne) {
  const testing::ShellRun ok =
      testing::Shell(std::string(DEPTRACK_BINARY) + " landing-sim --algorithm 5 --runs 2 2>&1");
  EXPECT_EQ(ok.exit_code, 0) << ok.output;
  EXPECT_NE(ok.output.find("CAT IIIb&c"), std::string::npos) << ok.output;
  EXPECT_NE(ok.output.find("Table 6.1"), std::string::npos) << ok.output;
  const testing::ShellRun bad =
      testing::Shell(std::string(DEPTRACK_BINARY) + " landing-sim --algorithm 9 --runs 1 2>&1");
  EXPECT_EQ(bad.exit_code, 78) << bad.output;
  EXPECT_NE(bad.output.find("--algorithm '9'"), std::string::npos) << bad.output;
}

// At the true pose, the features of the quantised image differ from those
// of the prediction only by the rounding, which their covariance covers:
// lights of one bar share a row and round alike, so they are not
// independent (a covariance that took them so was 5σ off).
TEST(LandingFeatures, CovarianceCoversTheRoundingAtTheTruth) {
  const std::vector<Light> layout = BuildLayout(LightingOptions{});
  const CameraIntrinsics cam;
  const SensorOptions s;
  for (double h : {380.0, 300.0, 200.0, 150.0, 100.0, 60.0, 30.0}) {
    const Pose pose = GlidePathPose(h);
    const std::vector<Eigen::Vector2d> img = SynthesiseImage(layout, pose, cam, s, 1);
    const LightSelection sel = SelectLights(layout, pose, cam, img, 2.0, 1.5);
    const PredictedImage pred = PredictImage(sel.model, pose, cam, -1e12);
    ASSERT_EQ(sel.image.size(), pred.uv.size()) << h;
    const Features r = ImageFeatures(sel.image) - ImageFeatures(pred.uv);
    const Eigen::Matrix<double, 6, 6> c = FeatureCovariance(pred.uv, 1.0 / 12.0, 0.0, 0.0);
    for (int i = 0; i < 6; ++i)
      EXPECT_LT(std::abs(r(i)), 3.5 * std::sqrt(c(i, i))) << h << " " << i;
  }
}

}  // namespace
}  // namespace deptrack::landing

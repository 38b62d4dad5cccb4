// Tests of the calibration: linear DLTs on exact data, the degeneracy
// diagnosis, the clock residual's derivative, recovery of a known KOKC-like
// camera from noisy synthetic flights (with a clock offset and gross
// outliers), a known fixed clock offset, the degenerate straight departure,
// coplanar flights, refusals (fits far outside their priors, failed solves
// with Ceres's reason), glog routed through spdlog, a calibration checked
// against the site, and the `deptrack calibrate` command end to end.
#include <fmt/format.h>
#include <glog/logging.h>
#include <gtest/gtest.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdlib>
#include <numbers>
#include <random>
#include <set>
#include <thread>

#include "deptrack/calib/calibrate.hpp"
#include "deptrack/calib/residuals.hpp"
#include "deptrack/calib/site_consistency.hpp"
#include "deptrack/calib/synthetic.hpp"
#include "deptrack/camera/calibration_file.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/logging.hpp"
#include "deptrack/site/site.hpp"
#include "support/camera_harness.hpp"
#include "support/support.hpp"

namespace deptrack::calib {
namespace {

using testing::RepoPath;
using testing::TempDir;

const site::Site& Kokc() {
  static const site::Site s = site::LoadSite(RepoPath("config/kokc_17r.toml"));
  return s;
}

// Points a camera sees, spread over the image and 300 m – 3 km deep.
void SeenPoints(const camera::Camera& cam, int n, std::uint64_t seed,
                std::vector<Eigen::Vector3d>* p3, std::vector<Eigen::Vector2d>* p2) {
  std::mt19937_64 rng(seed);
  for (int i = 0; i < n; ++i) {
    p3->push_back(testing::RandomPointInFront(cam, rng, 300.0, 3000.0));
    p2->push_back(*cam.Project(p3->back()));
  }
}

double MaxReprojectionPx(const Eigen::Matrix<double, 3, 4>& p,
                         const std::vector<Eigen::Vector3d>& p3,
                         const std::vector<Eigen::Vector2d>& p2) {
  double worst = 0.0;
  for (size_t i = 0; i < p3.size(); ++i) {
    worst = std::max(worst, ((p * p3[i].homogeneous()).hnormalized() - p2[i]).norm());
  }
  return worst;
}

// ---------------------------------------------------------------------------
// Linear pieces
// ---------------------------------------------------------------------------

TEST(LinearDlt, HartleyRecoversExactGeneralCameraFromNoiselessPoints) {
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    const auto truth = testing::RandomGeneralDlt(seed);
    const camera::Dlt cam(truth.matrix);
    std::vector<Eigen::Vector3d> p3;
    std::vector<Eigen::Vector2d> p2;
    SeenPoints(cam, 60, seed, &p3, &p2);
    const LinearDlt lin = LinearDltHartley(p3, p2);
    EXPECT_LT(MaxReprojectionPx(lin.matrix, p3, p2), 1e-6) << "seed " << seed;
    const camera::Dlt fit(lin.matrix);
    EXPECT_LT((fit.matrix() - cam.matrix()).norm() / cam.matrix().norm(), 1e-8) << "seed " << seed;
    // Exact data: one null direction, far below the next singular value.
    EXPECT_LT(lin.singular_values(11), 1e-9 * lin.singular_values(10));
  }
}

TEST(LinearDlt, DissertationLeastSquaresIsExactOnNoiselessPoints) {
  for (std::uint64_t seed = 2; seed <= 6; seed += 2) {  // origin in front: c34 = 1 is fine
    const auto truth = testing::RandomGeneralDlt(seed);
    const camera::Dlt cam(truth.matrix);
    std::vector<Eigen::Vector3d> p3;
    std::vector<Eigen::Vector2d> p2;
    SeenPoints(cam, 60, seed + 100, &p3, &p2);
    const auto p = LinearDltDissertation(p3, p2);
    EXPECT_DOUBLE_EQ(p(2, 3), 1.0);
    EXPECT_LT(MaxReprojectionPx(p, p3, p2), 1e-5) << "seed " << seed;
  }
}

TEST(LinearDlt, HartleyNormalisationHasTheStatedMeanDistances) {
  std::vector<Eigen::Vector3d> p3 = {{0, 0, 0}, {100, 0, 0}, {0, 2000, 0}, {5, 5, 300}};
  std::vector<Eigen::Vector2d> p2 = {{0, 0}, {640, 0}, {0, 480}, {320, 240}};
  const Eigen::Matrix4d t3 = HartleyNormalisation3d(p3);
  const Eigen::Matrix3d t2 = HartleyNormalisation2d(p2);
  double d3 = 0, d2 = 0;
  Eigen::Vector3d c3 = Eigen::Vector3d::Zero();
  for (const auto& p : p3) c3 += (t3 * p.homogeneous()).hnormalized();
  for (const auto& p : p3) d3 += ((t3 * p.homogeneous()).hnormalized() - c3 / 4).norm();
  Eigen::Vector2d c2 = Eigen::Vector2d::Zero();
  for (const auto& p : p2) c2 += (t2 * p.homogeneous()).hnormalized();
  for (const auto& p : p2) d2 += ((t2 * p.homogeneous()).hnormalized() - c2 / 4).norm();
  EXPECT_NEAR(c3.norm(), 0.0, 1e-12);
  EXPECT_NEAR(c2.norm(), 0.0, 1e-12);
  EXPECT_NEAR(d3 / 4, std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(d2 / 4, std::sqrt(2.0), 1e-12);
}

TEST(LinearDlt, RotationFromKnownCentreAndIntrinsicsIsExact) {
  const camera::Pinhole cam = testing::RandomKokcCamera(5);
  std::vector<Eigen::Vector3d> p3;
  std::vector<Eigen::Vector2d> p2;
  SeenPoints(cam, 20, 9, &p3, &p2);
  const auto& p = cam.params();
  const Eigen::Matrix3d r =
      CameraFromWorldFromBearings(p3, p2, p.position_enu_m, p.focal_px, p.principal_point_px);
  EXPECT_LT((r - cam.world_from_camera().transpose()).norm(), 1e-9);
}

// ---------------------------------------------------------------------------
// Diagnosis
// ---------------------------------------------------------------------------

struct Scene {
  std::vector<Eigen::Vector3d> p3;
  std::vector<Eigen::Vector2d> p2;
};

Scene ProjectAll(const camera::Camera& cam, const std::vector<Eigen::Vector3d>& p3, double noise_px,
                 std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, noise_px);
  Scene s;
  for (const auto& p : p3) {
    const auto px = cam.Project(p);
    if (!px) continue;
    s.p3.push_back(p);
    s.p2.push_back(*px + Eigen::Vector2d(n(rng), n(rng)));
  }
  return s;
}

TEST(Diagnosis, SeparatesLinePlaneAndVolume) {
  const camera::Pinhole cam = testing::RandomKokcCamera(3, {false, 2000.0, 3000.0});
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Eigen::Vector3d> line, plane, volume;
  const Eigen::Vector3d a(0, -600, 30), dir = Eigen::Vector3d(0.02, -1, 0.08).normalized();
  const Eigen::Vector3d side = dir.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d up = side.cross(dir).normalized();
  for (int i = 0; i < 400; ++i) {
    const double s = 2000.0 * u(rng);
    line.push_back(a + s * dir + 0.5 * (u(rng) - 0.5) * side);     // ±0.25 m off the line
    plane.push_back(a + s * dir + 0.2 * s * (u(rng) - 0.5) * up);  // a vertical fan
    volume.push_back(a + s * dir + 0.2 * s * (u(rng) - 0.5) * up + 0.2 * s * (u(rng) - 0.5) * side);
  }
  const CalibrationOptions opt;
  const Scene l = ProjectAll(cam, line, 0.5, 1), p = ProjectAll(cam, plane, 0.5, 2),
              v = ProjectAll(cam, volume, 0.5, 3);
  const Diagnosis dl = DiagnoseControlPoints(l.p3, l.p2, cam.Center(), opt);
  const Diagnosis dp = DiagnoseControlPoints(p.p3, p.p2, cam.Center(), opt);
  const Diagnosis dv = DiagnoseControlPoints(v.p3, v.p2, cam.Center(), opt);
  EXPECT_EQ(dl.verdict, Verdict::kNearlyCollinear) << dl.text;
  EXPECT_EQ(dp.verdict, Verdict::kNearlyCoplanar) << dp.text;
  EXPECT_EQ(dv.verdict, Verdict::kWellConditioned) << dv.text;
  EXPECT_FALSE(dl.dlt_determined);
  EXPECT_FALSE(dp.dlt_determined);  // a plane leaves the DLT a pencil of solutions
  EXPECT_TRUE(dv.dlt_determined);
  EXPECT_LT(dl.collinearity, 0.02);
  EXPECT_LT(dp.coplanarity, 0.02);
  EXPECT_NE(dl.text.find("nearly collinear"), std::string::npos);
  EXPECT_NE(dp.text.find("σ3/σ2"), std::string::npos);
  EXPECT_TRUE(dv.have_center);
  EXPECT_GT(dv.range_max_m, dv.range_min_m);
}

TEST(Diagnosis, TooFewPoints) {
  const Diagnosis d =
      DiagnoseControlPoints({{0, 0, 0}, {1, 2, 3}}, {{0, 0}, {1, 1}}, std::nullopt, {});
  EXPECT_EQ(d.verdict, Verdict::kTooFewPoints);
}

// ---------------------------------------------------------------------------
// Truth interpolation and the clock residual
// ---------------------------------------------------------------------------

io::TruthTrack TurningTruth(const geo::LocalFrame& frame, TimeNs gap_at = -1) {
  io::TruthTrack t;
  for (int i = 0; i <= 100; ++i) {
    const TimeNs ts = 1'000 * kNsPerSecond + i * 200'000'000LL;
    if (gap_at >= 0 && ts > gap_at && ts < gap_at + 3 * kNsPerSecond) continue;
    const double s = 0.2 * i;
    t.samples.push_back(
        {ts, frame.LlaFromEnu({800.0 * std::sin(0.05 * s), -1000.0 - 45.0 * s, 20.0 + 3.0 * s})});
  }
  return t;
}

TEST(TruthCurve, MatchesInterpolateTruthEnuAndKnowsItsGaps) {
  const geo::LocalFrame frame(Kokc().Frame().origin());
  const io::TruthTrack truth = TurningTruth(frame, 1'010 * kNsPerSecond);
  const TruthCurve curve(truth, frame, truth.samples.front().t, 2 * kNsPerSecond);
  for (double t : {0.0, 0.37, 4.9, 17.25, 19.999}) {
    const TimeNs ts = truth.samples.front().t + FromSeconds(t);
    const auto ref = io::InterpolateTruthEnu(truth, frame, ts);
    ASSERT_TRUE(ref.has_value()) << t;
    double p[3];
    curve.Position(curve.ToRelativeS(ts), p);
    EXPECT_LT((Eigen::Vector3d(p[0], p[1], p[2]) - *ref).norm(), 1e-6) << t;
  }
  EXPECT_TRUE(curve.Covers(1.0, 8.0));
  EXPECT_FALSE(curve.Covers(8.0, 14.0));   // the 3 s gap after t = 10 s
  EXPECT_FALSE(curve.Covers(-0.5, 1.0));   // before the track
  EXPECT_FALSE(curve.Covers(15.0, 21.0));  // after it
}

TEST(ClockResidual, AutodiffDerivativeMatchesFiniteDifferences) {
  const geo::LocalFrame frame(Kokc().Frame().origin());
  const io::TruthTrack truth = TurningTruth(frame);
  const TruthCurve curve(truth, frame, truth.samples.front().t, 2 * kNsPerSecond);
  const camera::Pinhole cam = testing::RandomKokcCamera(11, {true, 2000.0, 3000.0});
  const auto& p = cam.params();
  const Eigen::Vector3d aa = camera::CameraFromWorldAngleAxis(p.attitude);
  double aa_[3] = {aa.x(), aa.y(), aa.z()};
  double c_[3] = {p.position_enu_m.x(), p.position_enu_m.y(), p.position_enu_m.z()};
  double in_[5] = {p.focal_px, p.principal_point_px.x(), p.principal_point_px.y(), p.k1, p.k2};
  std::unique_ptr<ceres::CostFunction> cost(
      PinholeClockReprojectionError::Create({300.0, 200.0}, &curve, 7.33, 1.0 / 0.5));
  for (double offset : {-0.91, 0.05, 0.43}) {  // not on a truth knot (kink)
    double off = offset;
    const double* params[4] = {aa_, c_, in_, &off};
    double r[2], j_aa[6], j_c[6], j_in[10], j_off[2];
    double* jac[4] = {j_aa, j_c, j_in, j_off};
    ASSERT_TRUE(cost->Evaluate(params, r, jac));
    // Central differences on all blocks (steps inside one truth interval).
    const auto numeric = [&](double* x, int k, double h) {
      const double x0 = x[k];
      double rp[2], rm[2];
      x[k] = x0 + h;
      cost->Evaluate(params, rp, nullptr);
      x[k] = x0 - h;
      cost->Evaluate(params, rm, nullptr);
      x[k] = x0;
      return Eigen::Vector2d((rp[0] - rm[0]) / (2 * h), (rp[1] - rm[1]) / (2 * h));
    };
    const Eigen::Vector2d d_off = numeric(&off, 0, 1e-5);
    EXPECT_NEAR(j_off[0], d_off.x(), 1e-4 * (1 + std::abs(d_off.x())));
    EXPECT_NEAR(j_off[1], d_off.y(), 1e-4 * (1 + std::abs(d_off.y())));
    EXPECT_GT(std::hypot(j_off[0], j_off[1]), 0.1);  // the aircraft moves across the image
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector2d d = numeric(c_, k, 1e-3);
      EXPECT_NEAR(j_c[k], d.x(), 1e-4 * (1 + std::abs(d.x())));
      EXPECT_NEAR(j_c[3 + k], d.y(), 1e-4 * (1 + std::abs(d.y())));
      const Eigen::Vector2d da = numeric(aa_, k, 1e-7);
      EXPECT_NEAR(j_aa[k], da.x(), 1e-4 * (1 + std::abs(da.x())));
      EXPECT_NEAR(j_aa[3 + k], da.y(), 1e-4 * (1 + std::abs(da.y())));
    }
    const Eigen::Vector2d df = numeric(in_, 0, 1e-3);
    EXPECT_NEAR(j_in[0], df.x(), 1e-5 * (1 + std::abs(df.x())));
  }
}

// ---------------------------------------------------------------------------
// Calibration of a known camera from synthetic flights
// ---------------------------------------------------------------------------

double Sigma(const CalibrationReport& r, const std::string& key) { return r.pinhole_sigma.at(key); }

// True value within 4σ, and σ below a useful limit.
void ExpectWithin4Sigma(double est, double truth, double sigma, double sigma_max,
                        const std::string& what) {
  EXPECT_GT(sigma, 0.0) << what;
  EXPECT_LT(sigma, sigma_max) << what;
  EXPECT_LT(std::abs(est - truth), 4.0 * sigma)
      << what << ": est " << est << " truth " << truth << " σ " << sigma;
}

void ExpectRecovered(const SyntheticCalibration& syn, const CalibrationReport& r) {
  ASSERT_TRUE(r.pinhole.has_value());
  const auto& p = *r.pinhole;
  const auto& t = syn.truth;
  ExpectWithin4Sigma(p.position_enu_m.x(), t.position_enu_m.x(), Sigma(r, "east_m"), 0.5, "east");
  ExpectWithin4Sigma(p.position_enu_m.y(), t.position_enu_m.y(), Sigma(r, "north_m"), 0.5, "north");
  ExpectWithin4Sigma(p.position_enu_m.z(), t.position_enu_m.z(), Sigma(r, "up_m"), 0.5, "up");
  ExpectWithin4Sigma(p.attitude.yaw_deg, t.attitude.yaw_deg, Sigma(r, "yaw_deg"), 0.1, "yaw");
  ExpectWithin4Sigma(p.attitude.pitch_deg, t.attitude.pitch_deg, Sigma(r, "pitch_deg"), 0.1,
                     "pitch");
  ExpectWithin4Sigma(p.attitude.roll_deg, t.attitude.roll_deg, Sigma(r, "roll_deg"), 0.1, "roll");
  ExpectWithin4Sigma(p.focal_px, t.focal_px, Sigma(r, "focal_px"), 20.0, "focal");
  ExpectWithin4Sigma(p.principal_point_px.x(), t.principal_point_px.x(), Sigma(r, "cx_px"), 12.0,
                     "cx");
  ExpectWithin4Sigma(p.principal_point_px.y(), t.principal_point_px.y(), Sigma(r, "cy_px"), 12.0,
                     "cy");
  // Position to ~1 m as the issue asks (much better in practice).
  EXPECT_LT((p.position_enu_m - t.position_enu_m).norm(), 1.0);
}

TEST(Calibrate, RecoversKnownCameraFromThreeFlightsWithTurns) {
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), {});
  const CalibrationResult res = Calibrate(syn.input, {});
  const CalibrationReport& r = res.report;
  ASSERT_TRUE(res.ok()) << FormatReport(r);
  EXPECT_EQ(r.diagnosis.verdict, Verdict::kWellConditioned) << r.diagnosis.text;
  ExpectRecovered(syn, r);
  // Residual per axis ≈ the 0.5 px noise; the weighting σ estimated alike.
  EXPECT_NEAR(r.pinhole_residuals.rms_axis_px, 0.5, 0.05);
  EXPECT_NEAR(r.pixel_sigma_px, 0.5, 0.05);
  EXPECT_EQ(r.n_outliers, 0);
  // Well-conditioned: the full DLT is fitted too, equally good, and physical.
  ASSERT_TRUE(r.dlt.has_value());
  EXPECT_NEAR(r.dlt_residuals.rms_axis_px, 0.5, 0.05);
  EXPECT_NEAR(r.dlt_aspect, 1.0, 0.01);
  EXPECT_LT(std::abs(r.dlt_skew_px), 20.0);
  EXPECT_EQ(r.preferred, camera::ModelKind::kPinhole) << r.preference_reason;
  EXPECT_EQ(r.dlt_sigma.size(), 11u);
  // The calibration holds both models, the σ by name, and where it came from.
  ASSERT_TRUE(res.calibration.has_value());
  const auto& cal = *res.calibration;
  EXPECT_TRUE(cal.pinhole.has_value());
  ASSERT_TRUE(cal.dlt.has_value());
  EXPECT_DOUBLE_EQ((*cal.dlt)(2, 3), 1.0);
  for (const char* key : {"east_m", "north_m", "up_m", "yaw_deg", "pitch_deg", "roll_deg",
                          "focal_px", "cx_px", "cy_px", "k1", "k2", "c11", "c33"}) {
    EXPECT_TRUE(cal.sigma.count(key)) << key;
  }
  EXPECT_EQ(cal.fit.n_points, r.n_used);
  EXPECT_NE(cal.fit.diagnosis.find("well-conditioned"), std::string::npos);
  const std::string text = FormatReport(r);
  EXPECT_NE(text.find("well-conditioned"), std::string::npos);
  EXPECT_NE(text.find("pinhole"), std::string::npos);
}

TEST(Calibrate, RecoversKnownCameraWithoutPriors) {
  CalibrationOptions opt;
  opt.use_position_prior = false;
  opt.use_hardware_prior = false;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), {}, opt);
  const CalibrationResult res = Calibrate(syn.input, opt);
  ASSERT_TRUE(res.ok()) << FormatReport(res.report);
  const auto& p = *res.report.pinhole;
  const auto& t = syn.truth;
  // Without priors the narrow field of view trades principal point against
  // attitude: σ grows, the truth is still inside 4σ.
  for (const auto& [est, truth, key] :
       {std::tuple{p.position_enu_m.x(), t.position_enu_m.x(), "east_m"},
        std::tuple{p.position_enu_m.y(), t.position_enu_m.y(), "north_m"},
        std::tuple{p.attitude.yaw_deg, t.attitude.yaw_deg, "yaw_deg"},
        std::tuple{p.focal_px, t.focal_px, "focal_px"},
        std::tuple{p.principal_point_px.x(), t.principal_point_px.x(), "cx_px"}}) {
    EXPECT_LT(std::abs(est - truth), 4.0 * Sigma(res.report, key)) << key;
  }
  EXPECT_GT(Sigma(res.report, "cx_px"), 12.0);          // weaker than with the 10 px prior
  EXPECT_EQ(res.report.pinhole_sigma.count("k1"), 0u);  // held at 0, not free
}

TEST(Calibrate, EstimatesAClockOffset) {
  SyntheticCalibrationOptions so;
  so.clock_offset_s = 0.4;
  CalibrationOptions opt;
  opt.estimate_clock_offset = true;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so, opt);
  const CalibrationResult res = Calibrate(syn.input, opt);
  const CalibrationReport& r = res.report;
  ASSERT_TRUE(res.ok()) << FormatReport(r);
  EXPECT_TRUE(r.clock_estimated);
  EXPECT_NEAR(r.clock_scan_best_s, 0.4, 0.051);  // the coarse scan lands next to it
  EXPECT_NEAR(r.clock_offset_s, 0.4, 0.020);
  EXPECT_GT(r.clock_offset_sigma_s, 0.0);
  EXPECT_LT(std::abs(r.clock_offset_s - 0.4), 4.0 * r.clock_offset_sigma_s + 1e-3);
  ExpectRecovered(syn, r);
  EXPECT_NEAR(res.calibration->fit.clock_offset_s, r.clock_offset_s, 1e-12);
}

TEST(Calibrate, FindsALargeClockOffsetWithoutPriors) {
  // 1.3 s is far outside the basin of a local refinement; the coarse scan
  // finds it, and the DLT (blurred by the misaligned truth before the scan)
  // is judged only after the alignment.
  SyntheticCalibrationOptions so;
  so.clock_offset_s = 1.3;
  CalibrationOptions opt;
  opt.estimate_clock_offset = true;
  opt.use_position_prior = false;
  opt.use_hardware_prior = false;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so, opt);
  const CalibrationResult res = Calibrate(syn.input, opt);
  ASSERT_TRUE(res.ok()) << FormatReport(res.report);
  EXPECT_EQ(res.report.diagnosis.verdict, Verdict::kWellConditioned);
  EXPECT_NEAR(res.report.clock_offset_s, 1.3, 0.020);
  EXPECT_NEAR(res.report.pinhole_residuals.rms_axis_px, 0.5, 0.05);
}

TEST(Calibrate, WithoutClockEstimationAnOffsetShowsInTheResidualsAndThePrior) {
  // 0.4 s of clock error unmodelled: the residuals are worse than the
  // 0.5 px noise, and the camera is pulled so far from its survey point
  // that the fit is refused rather than reported as a calibration.
  SyntheticCalibrationOptions so;
  so.clock_offset_s = 0.4;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so);
  const CalibrationResult res = Calibrate(syn.input, {});
  EXPECT_FALSE(res.ok());
  EXPECT_NE(res.report.refusal.find("σ allowed"), std::string::npos) << res.report.refusal;
  EXPECT_GT(res.report.pinhole_residuals.rms_axis_px, 0.6);  // worse than the 0.5 px noise
}

TEST(Calibrate, FlagsInjectedGrossOutliers) {
  SyntheticCalibrationOptions so;
  so.outlier_fraction = 0.02;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so);
  // Which detections were corrupted: > 10 px from the true projection.
  const camera::Pinhole truth_cam(syn.truth);
  std::set<std::pair<int, TimeNs>> injected;
  for (size_t f = 0; f < syn.input.flights.size(); ++f) {
    for (const auto& o : syn.input.flights[f].track.obs) {
      const auto s = sim::InterpolateState(syn.trajectories[f], o.t);
      if ((*truth_cam.Project(s.p_enu_m) - o.px).norm() > 10.0) {
        injected.insert({static_cast<int>(f), o.t});
      }
    }
  }
  ASSERT_GT(injected.size(), 20u);
  CalibrationOptions opt;
  opt.report_worst = 1000;
  const CalibrationResult res = Calibrate(syn.input, opt);
  const CalibrationReport& r = res.report;
  ASSERT_TRUE(res.ok()) << FormatReport(r);
  std::set<std::pair<int, TimeNs>> flagged;
  for (const auto& w : r.worst_outliers) flagged.insert({w.flight, w.t_video});
  EXPECT_EQ(r.n_outliers, static_cast<int>(r.worst_outliers.size()));
  for (const auto& k : injected) EXPECT_TRUE(flagged.count(k)) << "missed outlier";
  EXPECT_LE(flagged.size(), injected.size() + 3);  // hardly any good point flagged
  EXPECT_GT(r.worst_outliers.front().residual_px, 30.0);
  ExpectRecovered(syn, r);
  EXPECT_NEAR(r.pinhole_residuals.rms_axis_px, 0.5, 0.05);
  EXPECT_EQ(res.calibration->fit.n_outliers, r.n_outliers);
}

TEST(Calibrate, StraightDepartureWithoutPriorsIsRefusedAsCollinear) {
  SyntheticCalibrationOptions so;
  so.flights = OneStraightFlight();
  CalibrationOptions opt;
  opt.use_position_prior = false;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so, opt);
  const CalibrationResult res = Calibrate(syn.input, opt);
  EXPECT_FALSE(res.ok());
  EXPECT_FALSE(res.calibration.has_value());  // nothing to write
  EXPECT_EQ(res.report.diagnosis.verdict, Verdict::kNearlyCollinear) << res.report.diagnosis.text;
  EXPECT_NE(res.report.refusal.find("collinear"), std::string::npos);
  EXPECT_NE(FormatReport(res.report).find("REFUSED"), std::string::npos);
  // The dissertation's least squares refuses it too.
  opt.method = "dissertation";
  EXPECT_FALSE(Calibrate(syn.input, opt).ok());
}

TEST(Calibrate, StraightDepartureWithPriorsIsFittedAndFlagged) {
  SyntheticCalibrationOptions so;
  so.flights = OneStraightFlight();
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so);
  const CalibrationResult res = Calibrate(syn.input, {});
  const CalibrationReport& r = res.report;
  ASSERT_TRUE(res.ok()) << FormatReport(r);
  EXPECT_EQ(r.diagnosis.verdict, Verdict::kNearlyCollinear);
  EXPECT_FALSE(r.dlt.has_value());  // never a DLT that only fits by accident
  EXPECT_FALSE(res.calibration->dlt.has_value());
  EXPECT_EQ(res.calibration->preferred, camera::ModelKind::kPinhole);
  EXPECT_NE(r.action.find("priors"), std::string::npos);
  EXPECT_NE(res.calibration->fit.diagnosis.find("nearly collinear"), std::string::npos);
  // Held by the priors, the camera is still right within its (larger) σ.
  const auto& p = *r.pinhole;
  EXPECT_LT(std::abs(p.position_enu_m.y() - syn.truth.position_enu_m.y()), 4 * Sigma(r, "north_m"));
  EXPECT_LT(std::abs(p.attitude.yaw_deg - syn.truth.attitude.yaw_deg), 4 * Sigma(r, "yaw_deg"));
  EXPECT_LT(std::abs(p.attitude.roll_deg - syn.truth.attitude.roll_deg), 4 * Sigma(r, "roll_deg"));
  // Less is known about the roll than with turns.
  const CalibrationResult turns = Calibrate(MakeSyntheticCalibration(Kokc(), {}).input, {});
  ASSERT_TRUE(turns.ok());
  EXPECT_GT(Sigma(r, "roll_deg"), 3.0 * Sigma(turns.report, "roll_deg"));
}

TEST(Calibrate, CoplanarFlightsAreDetected) {
  // Three straight departures with different climb gradients and no jitter:
  // all in the vertical plane of the centreline.
  SyntheticCalibrationOptions so;
  so.flights = {{0.0, 1e9, 0.05, 0.0, 0.0, 31},
                {0.0, 1e9, 0.08, 0.0, 0.0, 32},
                {0.0, 1e9, 0.11, 0.0, 0.0, 33}};
  CalibrationOptions none;
  none.use_position_prior = false;
  none.use_hardware_prior = false;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so, none);
  const CalibrationResult refused = Calibrate(syn.input, none);
  EXPECT_FALSE(refused.ok());
  EXPECT_EQ(refused.report.diagnosis.verdict, Verdict::kNearlyCoplanar)
      << refused.report.diagnosis.text;
  EXPECT_NE(refused.report.refusal.find("coplanar"), std::string::npos);

  const SyntheticCalibration with_priors = MakeSyntheticCalibration(Kokc(), so);
  const CalibrationResult fitted = Calibrate(with_priors.input, {});
  ASSERT_TRUE(fitted.ok()) << FormatReport(fitted.report);
  EXPECT_EQ(fitted.report.diagnosis.verdict, Verdict::kNearlyCoplanar);
  EXPECT_FALSE(fitted.report.dlt.has_value());
}

TEST(Calibrate, RefusesTooFewPoints) {
  SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), {});
  syn.input.flights.resize(1);
  syn.input.flights[0].track.obs.resize(5);
  const CalibrationResult res = Calibrate(syn.input, {});
  EXPECT_FALSE(res.ok());
  EXPECT_EQ(res.report.diagnosis.verdict, Verdict::kTooFewPoints);
  EXPECT_NE(res.report.refusal.find("too few"), std::string::npos);
}

TEST(Calibrate, DetectionsWithoutTruthOrNotDetectedAreCountedNotUsed) {
  SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), {});
  auto& obs = syn.input.flights[0].track.obs;
  obs[0].state = io::DetectionState::kNone;
  obs[1].state = io::DetectionState::kCoasting;
  obs.push_back(obs.back());
  obs.back().t += 3600 * kNsPerSecond;  // an hour after the truth ends
  const CalibrationResult res = Calibrate(syn.input, {});
  ASSERT_TRUE(res.ok());
  EXPECT_EQ(res.report.points.not_detected, 2);
  EXPECT_EQ(res.report.points.without_truth, 1);
}

TEST(Calibrate, TimeOfDayTracksArePlacedOnTheTruthsDay) {
  SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), {});
  for (auto& f : syn.input.flights) {
    f.track.base = TimeBase::kTimeOfDay;
    for (auto& o : f.track.obs) o.t %= kNsPerDay;
  }
  const CalibrationResult res = Calibrate(syn.input, {});
  ASSERT_TRUE(res.ok()) << FormatReport(res.report);
  EXPECT_EQ(res.report.points.without_truth, 0);
  EXPECT_FALSE(res.report.notes.empty());
}

TEST(CalibrationOptions, ValidateNamesTheField) {
  EXPECT_EQ(CalibrationOptions{}.Validate(), "");
  CalibrationOptions o;
  o.robust_scale_px = -1;
  EXPECT_NE(o.Validate().find("robust_scale_px"), std::string::npos);
  o = {};
  o.method = "magic";
  EXPECT_NE(o.Validate().find("method"), std::string::npos);
  o = {};
  o.min_points = 3;
  EXPECT_NE(o.Validate().find("min_points"), std::string::npos);
  o = {};
  o.estimate_clock_offset = true;
  o.clock_scan_step_s = 5.0;
  EXPECT_NE(o.Validate().find("clock_scan_step_s"), std::string::npos);
  o = {};
  o.position_sigma_m = 0;
  EXPECT_NE(o.Validate().find("position_sigma_m"), std::string::npos);
  EXPECT_THROW(Calibrate({}, o), ConfigError);
  EXPECT_NE(CalibrationOptions{}.Describe().find("outlier_k = 5"), std::string::npos);
}

// ---------------------------------------------------------------------------
// A known, fixed clock offset
// ---------------------------------------------------------------------------

// video stamp + offset = GPS time: the truth is interpolated at stamp +
// offset. Applied with the wrong sign the truth is misaligned by twice the
// offset (0.8 s ≈ 50 m of flight here) and the camera moves by metres.
TEST(Calibrate, AKnownFixedClockOffsetIsAppliedToTheTruthWithItsSign) {
  SyntheticCalibrationOptions so;
  so.clock_offset_s = 0.4;
  CalibrationOptions opt;
  opt.clock_offset_s = so.clock_offset_s;  // known, not estimated
  opt.estimate_clock_offset = false;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so, opt);
  // Every control point pairs a detection with the truth at stamp + offset,
  // where the true camera imaged it: exactly, up to the centroid noise.
  const geo::LocalFrame frame(syn.input.frame_origin);
  const std::vector<ControlPoint> pts = BuildControlPoints(
      syn.input.flights, frame, opt.clock_offset_s, FromSeconds(opt.truth_max_gap_s), 0.0);
  ASSERT_GT(pts.size(), 100u);
  const camera::Pinhole truth_cam(syn.truth);
  double worst_px = 0.0;
  for (const ControlPoint& p : pts) {
    const auto s = sim::InterpolateState(syn.trajectories[static_cast<size_t>(p.flight)],
                                         p.t_video + FromSeconds(so.clock_offset_s));
    // The control point's truth is the aircraft at GPS time stamp + offset
    // (up to the 5 Hz truth's linear interpolation of a smooth path).
    EXPECT_LT((p.p_enu_m - s.p_enu_m).norm(), 0.5) << FormatUtc(p.t_video, TimeBase::kUnixEpoch);
    worst_px = std::max(worst_px, (*truth_cam.Project(p.p_enu_m) - p.px).norm());
  }
  EXPECT_LT(worst_px, 6.0 * so.pixel_sigma_px);  // noise only: no 0.8 s misalignment

  const CalibrationResult res = Calibrate(syn.input, opt);
  const CalibrationReport& r = res.report;
  ASSERT_TRUE(res.ok()) << FormatReport(r);
  EXPECT_FALSE(r.clock_estimated);
  EXPECT_EQ(r.clock_offset_s, so.clock_offset_s);
  EXPECT_EQ(res.calibration->fit.clock_offset_s, so.clock_offset_s);
  EXPECT_EQ(r.clock_offset_sigma_s, 0.0);
  ExpectRecovered(syn, r);
  // Residuals are the centroid noise alone.
  EXPECT_NEAR(r.pinhole_residuals.rms_axis_px, so.pixel_sigma_px, 0.1 * so.pixel_sigma_px);
  EXPECT_EQ(r.n_outliers, 0);
}

// ---------------------------------------------------------------------------
// A fit far outside its priors is refused
// ---------------------------------------------------------------------------

// The master's input with the remote camera's tracks of the same flights
// (the synthetic trajectories do not depend on the camera).
SyntheticCalibration MasterWithRemoteTracks(const CalibrationOptions& opt) {
  SyntheticCalibrationOptions so;
  SyntheticCalibration master = MakeSyntheticCalibration(Kokc(), so, opt);
  so.camera = "remote";
  const SyntheticCalibration remote = MakeSyntheticCalibration(Kokc(), so, opt);
  for (size_t f = 0; f < master.input.flights.size(); ++f) {
    master.input.flights[f].track = remote.input.flights[f].track;
    master.input.flights[f].track.camera = "master";
  }
  return master;
}

TEST(Calibrate, RefusesACameraFittedFromTheOtherCamerasTracks) {
  const CalibrationOptions opt;
  const SyntheticCalibration syn = MasterWithRemoteTracks(opt);
  const Eigen::Vector3d master_survey = *syn.input.priors.position_enu_m;
  CalibrationOptions remote_opt;
  SyntheticCalibrationOptions rso;
  rso.camera = "remote";
  const Eigen::Vector3d remote_survey =
      *MakeSyntheticCalibration(Kokc(), rso, remote_opt).input.priors.position_enu_m;
  // The two boxes are far more than the threshold apart: the case is real.
  ASSERT_GT((remote_survey - master_survey).norm(),
            10.0 * kMaxPriorDeviationSigma * opt.position_sigma_m);

  const CalibrationResult res = Calibrate(syn.input, opt);
  EXPECT_FALSE(res.ok()) << FormatReport(res.report);
  EXPECT_FALSE(res.calibration.has_value());  // nothing to write
  const std::string& why = res.report.refusal;
  EXPECT_NE(why.find("from its surveyed position"), std::string::npos) << why;
  EXPECT_NE(why.find(fmt::format("±{:g} m", opt.position_sigma_m)), std::string::npos) << why;
  EXPECT_NE(why.find(fmt::format("{:g}σ allowed", kMaxPriorDeviationSigma)), std::string::npos)
      << why;
  EXPECT_NE(why.find("another camera's"), std::string::npos) << why;
  EXPECT_NE(why.find("survey point"), std::string::npos) << why;
  // The distance it names is the fitted camera's distance from the survey.
  ASSERT_TRUE(res.report.pinhole.has_value());
  const double d = (res.report.pinhole->position_enu_m - master_survey).norm();
  EXPECT_GT(d, kMaxPriorDeviationSigma * opt.position_sigma_m);
  EXPECT_NE(why.find(fmt::format("{:.2f} m", d)), std::string::npos) << why;
  EXPECT_NE(FormatReport(res.report).find("REFUSED"), std::string::npos);
}

TEST(Calibrate, PositionPriorRefusalSitsAtTheDocumentedThreshold) {
  // A true camera displaced from its survey point east by (threshold ∓ 3)
  // prior σ: the data hold the fitted position near the truth (σ ≪ the
  // prior's), so one side is accepted and the other refused.
  const CalibrationOptions opt;
  const double sigma = opt.position_sigma_m;
  for (const double n_sigma : {kMaxPriorDeviationSigma - 3.0, kMaxPriorDeviationSigma + 3.0}) {
    SyntheticCalibrationOptions so;
    so.position_error_m = Eigen::Vector3d(n_sigma * sigma, 0.0, 0.0);
    const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so, opt);
    const CalibrationResult res = Calibrate(syn.input, opt);
    ASSERT_TRUE(res.report.pinhole.has_value()) << FormatReport(res.report);
    const double d = (res.report.pinhole->position_enu_m - *syn.input.priors.position_enu_m).norm();
    if (n_sigma < kMaxPriorDeviationSigma) {
      EXPECT_TRUE(res.ok()) << n_sigma << "σ: " << res.report.refusal;
      EXPECT_LE(d, kMaxPriorDeviationSigma * sigma);
    } else {
      EXPECT_FALSE(res.ok()) << n_sigma << "σ: fitted " << d << " m from the survey";
      EXPECT_GT(d, kMaxPriorDeviationSigma * sigma);
      EXPECT_NE(res.report.refusal.find("surveyed position"), std::string::npos)
          << res.report.refusal;
    }
  }
}

TEST(Calibrate, RefusesAFocalLengthFarFromTheHardwarePrior) {
  // The lens is not the one the site file names: 10 prior σ longer.
  const CalibrationOptions opt;
  SyntheticCalibrationOptions so;
  so.focal_error_frac = 2.0 * kMaxPriorDeviationSigma * opt.focal_sigma_frac;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so, opt);
  const CalibrationResult res = Calibrate(syn.input, opt);
  EXPECT_FALSE(res.ok()) << FormatReport(res.report);
  EXPECT_NE(res.report.refusal.find("focal length"), std::string::npos) << res.report.refusal;
  EXPECT_NE(res.report.refusal.find("focal_length_mm or pixel_pitch_um"), std::string::npos)
      << res.report.refusal;
  // Without the hardware prior nothing contradicts it and the fit stands.
  CalibrationOptions free = opt;
  free.use_hardware_prior = false;
  const SyntheticCalibration syn_free = MakeSyntheticCalibration(Kokc(), so, free);
  const CalibrationResult ok = Calibrate(syn_free.input, free);
  ASSERT_TRUE(ok.ok()) << FormatReport(ok.report);
  EXPECT_LT(std::abs(ok.report.pinhole->focal_px - syn.truth.focal_px),
            4.0 * Sigma(ok.report, "focal_px"));
}

// ---------------------------------------------------------------------------
// A failed optimisation says what failed; glog goes through spdlog
// ---------------------------------------------------------------------------

// The flights' truth replaced by a helix around the camera: wherever the
// start looks, many control points are behind it and Ceres cannot evaluate
// the residuals.
CalibrationInput TruthAroundTheCamera() {
  SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), {});
  const geo::LocalFrame frame(syn.input.frame_origin);
  const Eigen::Vector3d c = *syn.input.priors.position_enu_m;
  for (auto& f : syn.input.flights) {
    auto& samples = f.truth.samples;
    const double n = static_cast<double>(samples.size());
    for (size_t i = 0; i < samples.size(); ++i) {
      const double a = 2.0 * std::numbers::pi * static_cast<double>(i) / n;
      samples[i].lla = frame.LlaFromEnu(
          c + Eigen::Vector3d(800.0 * std::sin(a), 800.0 * std::cos(a), 50.0 + 300.0 * i / n));
    }
  }
  return syn.input;
}

TEST(Calibrate, AFailedFitNamesCeresTerminationAndTheLikelyCause) {
  const CalibrationResult res = Calibrate(TruthAroundTheCamera(), {});
  ASSERT_FALSE(res.ok());
  const std::string& why = res.report.refusal;
  EXPECT_NE(why.find("the pinhole fit failed: "), std::string::npos) << why;
  // Not an empty reason: Ceres's termination type, its message, and why.
  EXPECT_NE(why.find("Ceres terminated with FAILURE"), std::string::npos) << why;
  EXPECT_NE(why.find("Residual and Jacobian evaluation failed"), std::string::npos) << why;
  EXPECT_NE(why.find("behind the starting camera"), std::string::npos) << why;
  EXPECT_NE(why.find("the start from the survey"), std::string::npos) << why;
}

TEST(Logging, GlogGoesThroughSpdlogAtMappedLevelsAndNotToStderr) {
  auto sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(1000);
  sink->set_pattern("%l|%v");
  auto logger = std::make_shared<spdlog::logger>("glog-test", sink);
  logger->set_level(spdlog::level::trace);
  const auto previous = spdlog::default_logger();
  spdlog::set_default_logger(logger);
  // Idempotent and safe to race.
  std::vector<std::thread> threads;
  for (int i = 0; i < 4; ++i) threads.emplace_back([] { InitLogging(); });
  for (auto& t : threads) t.join();
  InitLogging();
  EXPECT_TRUE(LoggingInitialised());
  EXPECT_TRUE(google::IsGoogleLoggingInitialized());
  EXPECT_EQ(SpdlogLevelForGlogSeverity(google::GLOG_INFO), spdlog::level::debug);
  EXPECT_EQ(SpdlogLevelForGlogSeverity(google::GLOG_WARNING), spdlog::level::warn);
  EXPECT_EQ(SpdlogLevelForGlogSeverity(google::GLOG_ERROR), spdlog::level::err);
  EXPECT_EQ(SpdlogLevelForGlogSeverity(google::GLOG_FATAL), spdlog::level::critical);

  ::testing::internal::CaptureStderr();
  LOG(INFO) << "routine solver line";
  LOG(WARNING) << "a solver warning";
  LOG(ERROR) << "a solver error";
  // A failed fit: Ceres's own complaints arrive through spdlog only.
  const CalibrationResult res = Calibrate(TruthAroundTheCamera(), {});
  const std::string err = ::testing::internal::GetCapturedStderr();
  EXPECT_FALSE(res.ok());
  EXPECT_EQ(err, "");
  const std::vector<std::string> lines = sink->last_formatted();
  const auto has = [&](const std::string& prefix, const std::string& text) {
    for (const auto& l : lines) {
      if (l.rfind(prefix, 0) == 0 && l.find(text) != std::string::npos) return true;
    }
    return false;
  };
  EXPECT_TRUE(has("debug|ceres: ", "routine solver line"));
  EXPECT_TRUE(has("warning|ceres: ", "a solver warning"));
  EXPECT_TRUE(has("error|ceres: ", "a solver error"));
  spdlog::set_default_logger(previous);
}

// ---------------------------------------------------------------------------
// A calibration file against the site
// ---------------------------------------------------------------------------

camera::CameraCalibration TrueCalibration(const std::string& camera) {
  SyntheticCalibrationOptions so;
  so.camera = camera;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so);
  camera::CameraCalibration cal;
  cal.name = camera;
  cal.image = syn.input.image;
  cal.frame_origin = syn.input.frame_origin;
  cal.pinhole = syn.truth;
  return cal;
}

std::string CheckMessage(const camera::CameraCalibration& cal, const SiteConsistencyLimits& lim) {
  try {
    CheckCalibrationAgainstSite(cal, "cal/master.toml", Kokc(), lim);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(SiteConsistency, AcceptsTheSitesOwnCamerasAndNamesBothFilesOtherwise) {
  const SiteConsistencyLimits lim;
  const std::string site_path = Kokc().source;
  ASSERT_FALSE(site_path.empty());
  for (const char* name : {"master", "remote"}) {
    EXPECT_EQ(CheckMessage(TrueCalibration(name), lim), "") << name;
  }
  // A camera the site does not have.
  camera::CameraCalibration cal = TrueCalibration("master");
  cal.name = "side-left";
  std::string m = CheckMessage(cal, lim);
  EXPECT_NE(m.find("cal/master.toml"), std::string::npos) << m;
  EXPECT_NE(m.find(site_path), std::string::npos) << m;
  EXPECT_NE(m.find("'side-left'"), std::string::npos) << m;
  // Another image size.
  cal = TrueCalibration("master");
  cal.image.width *= 2;
  m = CheckMessage(cal, lim);
  EXPECT_NE(m.find(fmt::format("{}x{}", cal.image.width, cal.image.height)), std::string::npos)
      << m;
  EXPECT_NE(m.find(site_path), std::string::npos) << m;
  EXPECT_NE(m.find("cal/master.toml"), std::string::npos) << m;
  cal.image.width /= 2;
  cal.image.height += 1;
  EXPECT_NE(CheckMessage(cal, lim), "");
  // Another ENU frame (origin moved 1 m north, the models with it).
  cal = TrueCalibration("master");
  const geo::LocalFrame frame(cal.frame_origin);
  cal.frame_origin = frame.LlaFromEnu({0.0, 1.0, 0.0});
  m = CheckMessage(cal, lim);
  EXPECT_NE(m.find("origin"), std::string::npos) << m;
  EXPECT_NE(m.find(site_path), std::string::npos) << m;
}

TEST(SiteConsistency, ACameraCentreAwayFromItsSurveyPointIsRefusedBeyondTheLimit) {
  const SiteConsistencyLimits lim;
  // The remote's camera under the master's name: 145 m from the master box.
  camera::CameraCalibration cal = TrueCalibration("remote");
  cal.name = "master";
  std::string m = CheckMessage(cal, lim);
  EXPECT_NE(m.find("surveyed position"), std::string::npos) << m;
  EXPECT_NE(m.find(Kokc().source), std::string::npos) << m;
  EXPECT_NE(m.find("cal/master.toml"), std::string::npos) << m;
  // Just inside and just outside the limit, along up (derived from the
  // survey: PriorsFromSite is the surveyed position).
  CalibrationOptions survey;
  survey.use_hardware_prior = false;
  const Eigen::Vector3d surveyed = *PriorsFromSite(Kokc(), "master", survey).position_enu_m;
  cal = TrueCalibration("master");
  for (const double f : {0.99, 1.01}) {
    cal.pinhole->position_enu_m = surveyed + Eigen::Vector3d(0, 0, f * lim.max_position_offset_m);
    EXPECT_EQ(CheckMessage(cal, lim).empty(), f < 1.0) << f;
  }
  // A DLT-only calibration is judged by the DLT's centre.
  cal = TrueCalibration("remote");
  cal.name = "master";
  cal.dlt = camera::Dlt::FromPinhole(camera::Pinhole(*cal.pinhole)).matrix();
  cal.pinhole.reset();
  cal.preferred = camera::ModelKind::kDlt;
  m = CheckMessage(cal, lim);
  EXPECT_NE(m.find("DLT centre"), std::string::npos) << m;
  cal = TrueCalibration("master");
  cal.dlt = camera::Dlt::FromPinhole(camera::Pinhole(*cal.pinhole)).matrix();
  cal.pinhole.reset();
  EXPECT_EQ(CheckMessage(cal, lim), "");
}

// ---------------------------------------------------------------------------
// The command
// ---------------------------------------------------------------------------

int RunDeptrack(const std::string& args, const std::string& out_path) {
  const std::string cmd = std::string(DEPTRACK_BINARY) + " " + args + " > " + out_path + " 2>&1";
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// Writes each synthetic flight's truth and master track as CSV files in
// `dir` (gps<i>.csv, master<i>.csv); returns the matching --truth/--track
// arguments.
std::string WriteFlightFiles(const SyntheticCalibration& syn, const TempDir& dir) {
  std::string args;
  for (size_t i = 0; i < syn.input.flights.size(); ++i) {
    const std::string truth = (dir.path() / ("gps" + std::to_string(i) + ".csv")).string();
    const std::string track = (dir.path() / ("master" + std::to_string(i) + ".csv")).string();
    io::WriteTruthCsv(truth, syn.input.flights[i].truth);
    io::WriteTrack2dCsv(track, syn.input.flights[i].track);
    args += " --truth " + truth + " --track " + track;
  }
  return args;
}

TEST(CalibrateCommand, FitsFromFilesWritesTheCalibrationAndRefusesAStraightFlight) {
  const TempDir dir;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), {});
  std::string args = "calibrate --site " + RepoPath("config/kokc_17r.toml") + " --camera master";
  args += WriteFlightFiles(syn, dir);
  // A damaged line: reported with file and line, the rest used.
  {
    const std::string track0 = (dir.path() / "master0.csv").string();
    std::string text = testing::ReadFile(track0);
    text += "not-a-time,1,2,3,4\n";
    dir.Write("master0.csv", text);
  }
  const std::string cal_path = (dir.path() / "master.toml").string();
  const std::string log = (dir.path() / "log.txt").string();
  ASSERT_EQ(RunDeptrack(args + " --out " + cal_path, log), 0) << testing::ReadFile(log);
  const std::string out = testing::ReadFile(log);
  EXPECT_NE(out.find("master0.csv:"), std::string::npos) << out;
  EXPECT_NE(out.find("well-conditioned"), std::string::npos) << out;
  const camera::CameraCalibration cal = camera::LoadCalibration(cal_path);
  ASSERT_TRUE(cal.pinhole.has_value());
  EXPECT_LT((cal.pinhole->position_enu_m - syn.truth.position_enu_m).norm(), 1.0);
  EXPECT_EQ(cal.name, "master");

  // The straight departure without the survey: exit 65, nothing written.
  SyntheticCalibrationOptions so;
  so.flights = OneStraightFlight();
  const SyntheticCalibration straight = MakeSyntheticCalibration(Kokc(), so);
  const std::string truth = (dir.path() / "gps_s.csv").string();
  const std::string track = (dir.path() / "master_s.csv").string();
  io::WriteTruthCsv(truth, straight.input.flights[0].truth);
  io::WriteTrack2dCsv(track, straight.input.flights[0].track);
  const std::string out2 = (dir.path() / "straight.toml").string();
  EXPECT_EQ(RunDeptrack("calibrate --site " + RepoPath("config/kokc_17r.toml") +
                            " --camera master --no-position-prior --truth " + truth + " --track " +
                            track + " --out " + out2,
                        log),
            65)
      << testing::ReadFile(log);
  EXPECT_NE(testing::ReadFile(log).find("nearly collinear"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(out2));
  // Unpaired files are bad input.
  EXPECT_EQ(RunDeptrack("calibrate --site " + RepoPath("config/kokc_17r.toml") +
                            " --camera master --truth " + truth,
                        log),
            65);
}

TEST(CalibrateCommand, ImportsTheDissertationLayoutWithTimeOfDayStamps) {
  // The master's detections in the Appendix C layout (remote x, y, area,
  // master x, y, area, UTC as HHMMSS.sss; the remote saw nothing: 320 240 0),
  // against full-date GPS truth; one row's time cell is a spreadsheet day
  // fraction.
  const TempDir dir;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), {});
  std::string args = "calibrate --site " + RepoPath("config/kokc_17r.toml") + " --camera master";
  for (size_t i = 0; i < syn.input.flights.size(); ++i) {
    std::string csv;
    int row = 0;
    for (const auto& o : syn.input.flights[i].track.obs) {
      const TimeNs tod = o.t % kNsPerDay;
      const std::string hms = FormatUtc(tod, TimeBase::kTimeOfDay);  // HH:MM:SS.fffffffff
      const std::string utc = hms.substr(0, 2) + hms.substr(3, 2) + hms.substr(6, 6);
      csv += fmt::format("320,240,0,{:.2f},{:.2f},{:.0f},{}\n", o.px.x(), o.px.y(), o.area_px,
                         ++row == 10 ? std::string("0.4786") : utc);
    }
    const std::string track = dir.Write("flight" + std::to_string(i) + ".csv", csv);
    const std::string truth = (dir.path() / ("gps" + std::to_string(i) + ".csv")).string();
    io::WriteTruthCsv(truth, syn.input.flights[i].truth);
    args += " --dissertation-csv " + track + " --truth " + truth;
  }
  const std::string log = (dir.path() / "log.txt").string();
  ASSERT_EQ(RunDeptrack(args, log), 0) << testing::ReadFile(log);
  const std::string out = testing::ReadFile(log);
  EXPECT_NE(out.find("flight0.csv:10:"), std::string::npos) << out;
  EXPECT_NE(out.find("placed on the truth's day"), std::string::npos) << out;
  EXPECT_NE(out.find("well-conditioned"), std::string::npos) << out;
}

TEST(CalibrateCommand, AFixedClockOffsetOptionIsAppliedAndWritten) {
  const TempDir dir;
  SyntheticCalibrationOptions so;
  so.clock_offset_s = 0.4;
  const SyntheticCalibration syn = MakeSyntheticCalibration(Kokc(), so);
  std::string args = "calibrate --site " + RepoPath("config/kokc_17r.toml") + " --camera master" +
                     fmt::format(" --clock-offset {:g}", so.clock_offset_s);
  args += WriteFlightFiles(syn, dir);
  const std::string cal_path = (dir.path() / "master.toml").string();
  const std::string log = (dir.path() / "log.txt").string();
  ASSERT_EQ(RunDeptrack(args + " --out " + cal_path, log), 0) << testing::ReadFile(log);
  const camera::CameraCalibration cal = camera::LoadCalibration(cal_path);
  ASSERT_TRUE(cal.pinhole.has_value());
  EXPECT_EQ(cal.fit.clock_offset_s, so.clock_offset_s);
  EXPECT_LT((cal.pinhole->position_enu_m - syn.truth.position_enu_m).norm(), 1.0);
  EXPECT_NEAR(cal.fit.rms_px, std::sqrt(2.0) * so.pixel_sigma_px, 0.15 * so.pixel_sigma_px);
}

}  // namespace
}  // namespace deptrack::calib

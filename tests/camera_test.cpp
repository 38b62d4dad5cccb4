// Camera models: one harness every model passes, then model-specific checks
// (attitude conventions, Ceres template, DLT ↔ pinhole, the dissertation's
// printed master matrix).
#include "deptrack/camera/camera.hpp"

#include <ceres/jet.h>
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <iostream>
#include <memory>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>

#include "support/camera_harness.hpp"

namespace deptrack::camera {
namespace {

using deptrack::testing::KokcCameraOptions;
using deptrack::testing::RandomGeneralDlt;
using deptrack::testing::RandomKokcCamera;
using deptrack::testing::RandomPointInFront;

constexpr int kCamerasPerModel = 25;
constexpr int kPointsPerCamera = 100;
constexpr double kRangeMinM = 200.0;
constexpr double kRangeMaxM = 8000.0;

// ------------------------------------------------------------------ harness

struct ModelCase {
  std::string name;
  std::function<std::unique_ptr<Camera>(uint64_t seed)> make;
};

std::ostream& operator<<(std::ostream& os, const ModelCase& c) { return os << c.name; }

std::vector<ModelCase> AllModels() {
  return {
      {"PinholeNoDistortion",
       [](uint64_t s) { return std::make_unique<Pinhole>(RandomKokcCamera(s)); }},
      {"PinholeK1K2",
       [](uint64_t s) {
         KokcCameraOptions o;
         o.distortion = true;
         return std::make_unique<Pinhole>(RandomKokcCamera(s, o));
       }},
      {"DltFromPinhole",
       [](uint64_t s) { return std::make_unique<Dlt>(Dlt::FromPinhole(RandomKokcCamera(s))); }},
      {"DltGeneralSkewAspect",
       [](uint64_t s) { return std::make_unique<Dlt>(RandomGeneralDlt(s).matrix); }},
  };
}

class CameraModelTest : public ::testing::TestWithParam<ModelCase> {};

// Distance from p to the line through the ray, and p's parameter along it.
double DistanceToRay(const Ray& ray, const Eigen::Vector3d& p, double* t_m) {
  const Eigen::Vector3d d = p - ray.origin_enu_m;
  *t_m = d.dot(ray.direction_enu);
  return (d - *t_m * ray.direction_enu).norm();
}

TEST_P(CameraModelTest, ProjectThenBackProjectPassesThroughThePoint) {
  double worst_rel = 0.0;
  for (uint64_t seed = 1; seed <= kCamerasPerModel; ++seed) {
    const auto cam = GetParam().make(seed);
    std::mt19937_64 rng(seed * 7919);
    for (int i = 0; i < kPointsPerCamera; ++i) {
      const Eigen::Vector3d p = RandomPointInFront(*cam, rng, kRangeMinM, kRangeMaxM);
      const auto px = cam->Project(p);
      ASSERT_TRUE(px.has_value()) << "seed " << seed;
      EXPECT_TRUE((ImageSize{640, 480}.Contains(*px))) << px->transpose();
      const Ray ray = cam->BackProject(*px);
      EXPECT_NEAR(ray.direction_enu.norm(), 1.0, 1e-14);
      EXPECT_LT((ray.origin_enu_m - cam->Center()).norm(), 1e-12 * (1.0 + cam->Center().norm()));
      double t_m = 0.0;
      const double dist_m = DistanceToRay(ray, p, &t_m);
      const double range_m = (p - cam->Center()).norm();
      EXPECT_GT(t_m, 0.0) << "back-projected ray points away from the scene";
      worst_rel = std::max(worst_rel, dist_m / range_m);
      ASSERT_LT(dist_m / range_m, 1e-9) << "seed " << seed << " point " << i;
    }
  }
  std::cout << GetParam().name << ": worst ray miss / range = " << worst_rel << "\n";
}

TEST_P(CameraModelTest, JacobianMatchesCentralDifferences) {
  double worst_rel = 0.0;
  for (uint64_t seed = 1; seed <= kCamerasPerModel; ++seed) {
    const auto cam = GetParam().make(seed);
    std::mt19937_64 rng(seed * 104729);
    for (int i = 0; i < 20; ++i) {
      const Eigen::Vector3d p = RandomPointInFront(*cam, rng, kRangeMinM, kRangeMaxM);
      const Eigen::Matrix<double, 2, 3> j = cam->ProjectionJacobian(p);
      Eigen::Matrix<double, 2, 3> num;
      const double h_m = 1e-4 * (p - cam->Center()).norm();
      for (int k = 0; k < 3; ++k) {
        Eigen::Vector3d dp = Eigen::Vector3d::Zero();
        dp(k) = h_m;
        num.col(k) = (*cam->Project(p + dp) - *cam->Project(p - dp)) / (2.0 * h_m);
      }
      const double rel = (j - num).norm() / j.norm();
      worst_rel = std::max(worst_rel, rel);
      ASSERT_LT(rel, 1e-7) << "seed " << seed << "\nanalytic\n" << j << "\nnumeric\n" << num;
    }
  }
  std::cout << GetParam().name << ": worst |J - J_fd| / |J| = " << worst_rel << "\n";
}

TEST_P(CameraModelTest, PointsBehindTheCameraDoNotProject) {
  for (uint64_t seed = 1; seed <= kCamerasPerModel; ++seed) {
    const auto cam = GetParam().make(seed);
    std::mt19937_64 rng(seed * 31);
    for (int i = 0; i < kPointsPerCamera; ++i) {
      const Eigen::Vector3d p = RandomPointInFront(*cam, rng, kRangeMinM, kRangeMaxM);
      const Eigen::Vector3d mirrored = cam->Center() - (p - cam->Center());
      EXPECT_TRUE(cam->Project(p).has_value());
      EXPECT_FALSE(cam->Project(mirrored).has_value()) << "seed " << seed;
    }
    EXPECT_FALSE(cam->Project(cam->Center()).has_value());
  }
}

TEST_P(CameraModelTest, LinearProjectionAgreesWithUndistortedPixel) {
  for (uint64_t seed = 1; seed <= kCamerasPerModel; ++seed) {
    const auto cam = GetParam().make(seed);
    const Eigen::Matrix<double, 3, 4> p_lin = cam->LinearProjection();
    std::mt19937_64 rng(seed * 17);
    for (int i = 0; i < kPointsPerCamera; ++i) {
      const Eigen::Vector3d p = RandomPointInFront(*cam, rng, kRangeMinM, kRangeMaxM);
      const Eigen::Vector3d h = p_lin.leftCols<3>() * p + p_lin.col(3);
      const Eigen::Vector2d linear_px = h.head<2>() / h.z();
      const Eigen::Vector2d undistorted = cam->UndistortPixel(*cam->Project(p));
      EXPECT_LT((linear_px - undistorted).norm(), 1e-8) << "seed " << seed;
    }
    // P C = 0: the centre is the right null vector of the linear matrix.
    const Eigen::Vector3d pc = p_lin.leftCols<3>() * cam->Center() + p_lin.col(3);
    EXPECT_LT(pc.norm(), 1e-10 * p_lin.norm() * (1.0 + cam->Center().norm()));
  }
}

INSTANTIATE_TEST_SUITE_P(AllModels, CameraModelTest, ::testing::ValuesIn(AllModels()),
                         [](const ::testing::TestParamInfo<ModelCase>& param_info) {
                           return param_info.param.name;
                         });

// ------------------------------------------------------------------ attitude

constexpr double kRadPerDeg = std::numbers::pi / 180.0;

Eigen::Vector3d Axis(const Eigen::Matrix3d& world_from_camera, int i) {
  return world_from_camera.col(i);
}

TEST(AttitudeTest, ZeroAttitudeLooksNorthWithXEastAndYDown) {
  const Eigen::Matrix3d r = WorldFromCamera({});
  EXPECT_LT((Axis(r, 0) - Eigen::Vector3d(1, 0, 0)).norm(), 1e-15);
  EXPECT_LT((Axis(r, 1) - Eigen::Vector3d(0, 0, -1)).norm(), 1e-15);
  EXPECT_LT((Axis(r, 2) - Eigen::Vector3d(0, 1, 0)).norm(), 1e-15);
}

TEST(AttitudeTest, SignConventions) {
  // Yaw clockwise from north: 90° looks east, x then points south.
  Eigen::Matrix3d r = WorldFromCamera({90.0, 0.0, 0.0});
  EXPECT_LT((Axis(r, 2) - Eigen::Vector3d(1, 0, 0)).norm(), 1e-15);
  EXPECT_LT((Axis(r, 0) - Eigen::Vector3d(0, -1, 0)).norm(), 1e-15);
  // Yaw 180° looks south down runway 17R.
  r = WorldFromCamera({180.0, 0.0, 0.0});
  EXPECT_LT((Axis(r, 2) - Eigen::Vector3d(0, -1, 0)).norm(), 1e-15);
  // Pitch up raises the optical axis.
  r = WorldFromCamera({0.0, 10.0, 0.0});
  EXPECT_NEAR(Axis(r, 2).z(), std::sin(10.0 * kRadPerDeg), 1e-15);
  EXPECT_NEAR(Axis(r, 2).y(), std::cos(10.0 * kRadPerDeg), 1e-15);
  // Roll clockwise seen from behind: the camera's right (x) dips down.
  r = WorldFromCamera({0.0, 0.0, 10.0});
  EXPECT_NEAR(Axis(r, 0).z(), -std::sin(10.0 * kRadPerDeg), 1e-15);
  EXPECT_LT((Axis(r, 2) - Eigen::Vector3d(0, 1, 0)).norm(), 1e-15);
  // A point up and to the right of the optical axis of a level north camera
  // is imaged right (u > cx) and up (v < cy).
  PinholeParams pp;
  pp.focal_px = 1000.0;
  pp.principal_point_px = Eigen::Vector2d(320, 240);
  const auto px = Pinhole(pp).Project(Eigen::Vector3d(10.0, 1000.0, 10.0));
  ASSERT_TRUE(px.has_value());
  EXPECT_GT(px->x(), 320.0);
  EXPECT_LT(px->y(), 240.0);
}

TEST(AttitudeTest, RandomRoundTripRecoversAngles) {
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> yaw(0.0, 360.0), pitch(-89.0, 89.0), roll(-179.0, 179.0);
  for (int i = 0; i < 2000; ++i) {
    const Attitude a{yaw(rng), pitch(rng), roll(rng)};
    const Eigen::Matrix3d r = WorldFromCamera(a);
    EXPECT_LT((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 1e-14);
    EXPECT_NEAR(r.determinant(), 1.0, 1e-14);
    const Attitude b = AttitudeFromWorldFromCamera(r);
    EXPECT_NEAR(b.yaw_deg, a.yaw_deg, 1e-9);
    EXPECT_NEAR(b.pitch_deg, a.pitch_deg, 1e-9);
    EXPECT_NEAR(b.roll_deg, a.roll_deg, 1e-9);
    EXPECT_GE(b.yaw_deg, 0.0);
    EXPECT_LT(b.yaw_deg, 360.0);
    const Attitude c = AttitudeFromCameraFromWorldAngleAxis(CameraFromWorldAngleAxis(a));
    EXPECT_LT((WorldFromCamera(c) - r).norm(), 1e-13);
  }
}

TEST(AttitudeTest, NearGimbalLockRoundTripsTheRotation) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> yaw(0.0, 360.0), roll(-179.0, 179.0);
  for (const double pitch :
       {90.0, -90.0, 90.0 - 1e-12, -90.0 + 1e-12, 90.0 - 1e-7, -90.0 + 1e-7, 89.99}) {
    for (int i = 0; i < 200; ++i) {
      const Attitude a{yaw(rng), pitch, roll(rng)};
      const Eigen::Matrix3d r = WorldFromCamera(a);
      const Attitude b = AttitudeFromWorldFromCamera(r);
      EXPECT_TRUE(std::isfinite(b.yaw_deg) && std::isfinite(b.pitch_deg) &&
                  std::isfinite(b.roll_deg));
      EXPECT_NEAR(b.pitch_deg, pitch, 1e-6);
      EXPECT_LT((WorldFromCamera(b) - r).norm(), 1e-11) << "pitch " << pitch;
    }
  }
}

// ------------------------------------------- first-principles camera axes

// The camera's axes in ENU straight from the README's words, independent of
// WorldFromCamera: the optical axis at azimuth `yaw` clockwise from north and
// `pitch` above the horizon; the unrolled right axis horizontal, the unrolled
// down axis completing x right / y down / z forward (down = forward × right);
// roll turns the body clockwise seen from behind, so the right axis dips.
struct Axes {
  Eigen::Vector3d right, down, forward;
  // camera_from_world: rows are the camera axes in ENU.
  Eigen::Matrix3d CameraFromWorld() const {
    Eigen::Matrix3d r;
    r.row(0) = right.transpose();
    r.row(1) = down.transpose();
    r.row(2) = forward.transpose();
    return r;
  }
};

Axes AxesFromWords(double yaw_deg, double pitch_deg, double roll_deg) {
  const double y = yaw_deg * std::numbers::pi / 180.0, p = pitch_deg * std::numbers::pi / 180.0,
               r = roll_deg * std::numbers::pi / 180.0;
  Axes a;
  a.forward = Eigen::Vector3d(std::sin(y) * std::cos(p), std::cos(y) * std::cos(p), std::sin(p));
  const Eigen::Vector3d right0(std::cos(y), -std::sin(y), 0.0);
  const Eigen::Vector3d down0 = a.forward.cross(right0);
  a.right = std::cos(r) * right0 + std::sin(r) * down0;
  a.down = std::cos(r) * down0 - std::sin(r) * right0;
  return a;
}

struct KnownAttitude {
  double yaw, pitch, roll;
};
// KOKC-like (looking south, slightly up, small roll) and far from it.
const KnownAttitude kKnownAttitudes[] = {
    {183.2, 2.5, 0.7},   {176.9, -1.2, -2.3}, {10.0, -4.0, -1.5},
    {271.5, 30.0, 12.0}, {95.0, 60.0, -40.0},
};

TEST(AttitudeTest, WorldFromCameraMatchesTheAxesInWords) {
  for (const KnownAttitude& k : kKnownAttitudes) {
    const Axes a = AxesFromWords(k.yaw, k.pitch, k.roll);
    const Eigen::Matrix3d r = WorldFromCamera({k.yaw, k.pitch, k.roll});
    EXPECT_LT((r.col(0) - a.right).norm(), 1e-14) << k.yaw << " " << k.pitch << " " << k.roll;
    EXPECT_LT((r.col(1) - a.down).norm(), 1e-14);
    EXPECT_LT((r.col(2) - a.forward).norm(), 1e-14);
  }
}

TEST(PinholeTest, ProjectsAnOffAxisPointWhereItsAnglesSay) {
  // A point seen tan α to the right of and tan β above the optical axis, at
  // depth d: u = cx + f tan α · D, v = cy - f tan β · D with the radial
  // factor D = 1 + k1 r² + k2 r⁴, r² = tan²α + tan²β.
  for (const KnownAttitude& k : kKnownAttitudes) {
    const Axes a = AxesFromWords(k.yaw, k.pitch, k.roll);
    PinholeParams pp;
    pp.position_enu_m = Eigen::Vector3d(72.5, -3.0, 1.5);
    pp.attitude = {k.yaw, k.pitch, k.roll};
    pp.focal_px = 8333.0;
    pp.principal_point_px = Eigen::Vector2d(323.0, 236.5);
    pp.k1 = 0.8;
    pp.k2 = -3.0;
    const Pinhole cam(pp);
    const double tan_a = 0.021, tan_b = 0.013, depth = 2500.0;
    const Eigen::Vector3d p =
        pp.position_enu_m + depth * (a.forward + tan_a * a.right - tan_b * a.down);
    const double r2 = tan_a * tan_a + tan_b * tan_b;
    const double radial = 1.0 + pp.k1 * r2 + pp.k2 * r2 * r2;
    const auto px = cam.Project(p);
    ASSERT_TRUE(px.has_value());
    EXPECT_NEAR(px->x(), 323.0 + 8333.0 * tan_a * radial, 1e-8);
    EXPECT_NEAR(px->y(), 236.5 - 8333.0 * tan_b * radial, 1e-8);
    // The linear model (what the DLT sees) is the same without D.
    const Eigen::Vector3d h = cam.ProjectionMatrix() * p.homogeneous();
    EXPECT_NEAR(h.x() / h.z(), 323.0 + 8333.0 * tan_a, 1e-8);
    EXPECT_NEAR(h.y() / h.z(), 236.5 - 8333.0 * tan_b, 1e-8);
  }
}

// ------------------------------------------------------- pinhole specifics

std::array<double, 5> Intrinsics(const PinholeParams& p) {
  return {p.focal_px, p.principal_point_px.x(), p.principal_point_px.y(), p.k1, p.k2};
}

TEST(PinholeTest, TemplateWithDoubleMatchesProject) {
  double worst_px = 0.0;
  KokcCameraOptions o;
  o.distortion = true;
  for (uint64_t seed = 1; seed <= kCamerasPerModel; ++seed) {
    const Pinhole cam = RandomKokcCamera(seed, o);
    const Eigen::Vector3d aa = CameraFromWorldAngleAxis(cam.params().attitude);
    const auto intr = Intrinsics(cam.params());
    std::mt19937_64 rng(seed);
    for (int i = 0; i < kPointsPerCamera; ++i) {
      const Eigen::Vector3d p = RandomPointInFront(cam, rng, kRangeMinM, kRangeMaxM);
      double uv[2];
      ASSERT_TRUE(ProjectPinholeT(aa.data(), cam.Center().data(), intr.data(), p.data(), uv));
      const Eigen::Vector2d px = *cam.Project(p);
      // Both are ~500 px: 1e-12 relative.
      const double diff_px = (Eigen::Vector2d(uv[0], uv[1]) - px).norm();
      worst_px = std::max(worst_px, diff_px);
      EXPECT_LT(diff_px, 1e-12 * px.norm());
    }
    const Eigen::Vector3d behind = 2.0 * cam.Center() - RandomPointInFront(cam, rng, 500, 600);
    double uv[2];
    EXPECT_FALSE(ProjectPinholeT(aa.data(), cam.Center().data(), intr.data(), behind.data(), uv));
  }
  std::cout << "ProjectPinholeT<double> vs Pinhole::Project: worst |diff| = " << worst_px
            << " px\n";
}

TEST(PinholeTest, TemplateWithJetMatchesProjectAndJacobian) {
  using Jet = ceres::Jet<double, 3>;
  KokcCameraOptions o;
  o.distortion = true;
  for (uint64_t seed = 1; seed <= kCamerasPerModel; ++seed) {
    const Pinhole cam = RandomKokcCamera(seed, o);
    const Eigen::Vector3d aa = CameraFromWorldAngleAxis(cam.params().attitude);
    const auto intr = Intrinsics(cam.params());
    Jet aa_j[3], c_j[3], intr_j[5];
    for (int k = 0; k < 3; ++k) aa_j[k] = Jet(aa(k));
    for (int k = 0; k < 3; ++k) c_j[k] = Jet(cam.Center()(k));
    for (int k = 0; k < 5; ++k) intr_j[k] = Jet(intr[k]);
    std::mt19937_64 rng(seed + 1000);
    for (int i = 0; i < 20; ++i) {
      const Eigen::Vector3d p = RandomPointInFront(cam, rng, kRangeMinM, kRangeMaxM);
      Jet p_j[3], uv[2];
      for (int k = 0; k < 3; ++k) p_j[k] = Jet(p(k), k);  // differentiate w.r.t. the point
      ASSERT_TRUE(ProjectPinholeT(aa_j, c_j, intr_j, p_j, uv));
      const Eigen::Vector2d px = *cam.Project(p);
      EXPECT_LT((Eigen::Vector2d(uv[0].a, uv[1].a) - px).norm(), 1e-12 * px.norm());
      Eigen::Matrix<double, 2, 3> j_auto;
      j_auto.row(0) = uv[0].v.transpose();
      j_auto.row(1) = uv[1].v.transpose();
      const Eigen::Matrix<double, 2, 3> j = cam.ProjectionJacobian(p);
      EXPECT_LT((j_auto - j).norm(), 1e-9 * j.norm()) << "seed " << seed;
    }
  }
}

TEST(PinholeTest, UndistortInvertsTheRadialModel) {
  KokcCameraOptions o;
  o.distortion = true;
  o.min_focal_px = o.max_focal_px = 2000.0;  // widest field: largest distortion
  for (uint64_t seed = 1; seed <= kCamerasPerModel; ++seed) {
    const Pinhole cam = RandomKokcCamera(seed, o);
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(-0.5, 639.5), v(-0.5, 479.5);
    for (int i = 0; i < kPointsPerCamera; ++i) {
      const Eigen::Vector2d px(u(rng), v(rng));
      const Eigen::Vector2d xn = cam.Undistort(px);
      const double r2 = xn.squaredNorm();
      const double radial = 1.0 + cam.params().k1 * r2 + cam.params().k2 * r2 * r2;
      const Eigen::Vector2d back =
          cam.params().focal_px * xn * radial + cam.params().principal_point_px;
      EXPECT_LT((back - px).norm(), 1e-9);  // 1e-12 in normalised units × 2000 px
      // UndistortPixel is that normalised point in pixels of the linear model.
      const Eigen::Vector2d lin = cam.params().focal_px * xn + cam.params().principal_point_px;
      EXPECT_LT((cam.UndistortPixel(px) - lin).norm(), 1e-9);
    }
  }
}

TEST(PinholeTest, ProjectionMatrixIsNormalisedWithOriginInFront) {
  for (uint64_t seed = 1; seed <= kCamerasPerModel; ++seed) {
    const Pinhole cam = RandomKokcCamera(seed);
    EXPECT_EQ(cam.ProjectionMatrix()(2, 3), 1.0);
  }
}

// ----------------------------------------------------------- DLT specifics

// Tolerance helpers: relative to the size of what is compared.
double RelErr(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).norm() / std::max(1.0, b.norm());
}

TEST(DltTest, FromPinholeDecomposesToTheSameKRC) {
  for (uint64_t seed = 1; seed <= kCamerasPerModel; ++seed) {
    const Pinhole cam = RandomKokcCamera(seed);
    const Dlt dlt = Dlt::FromPinhole(cam);
    EXPECT_EQ(dlt.matrix()(2, 3), 1.0);
    const Dlt::Decomposition d = dlt.Decompose();
    Eigen::Matrix3d k_true = Eigen::Matrix3d::Identity();
    k_true(0, 0) = k_true(1, 1) = cam.params().focal_px;
    k_true.block<2, 1>(0, 2) = cam.params().principal_point_px;
    EXPECT_LT(RelErr(d.K, k_true), 1e-9) << d.K;
    EXPECT_LT(RelErr(d.camera_from_world, cam.world_from_camera().transpose()), 1e-9);
    EXPECT_NEAR(d.camera_from_world.determinant(), 1.0, 1e-12);
    EXPECT_LT(RelErr(d.center_enu_m, cam.Center()), 1e-9);

    const Dlt::PinholeConversion conv = dlt.ToPinhole();
    EXPECT_NEAR(conv.params.focal_px, cam.params().focal_px, 1e-9 * cam.params().focal_px);
    EXPECT_LT((conv.params.principal_point_px - cam.params().principal_point_px).norm(), 1e-8);
    EXPECT_LT(RelErr(conv.params.position_enu_m, cam.Center()), 1e-9);
    EXPECT_NEAR(conv.params.attitude.yaw_deg, cam.params().attitude.yaw_deg, 1e-9);
    EXPECT_NEAR(conv.params.attitude.pitch_deg, cam.params().attitude.pitch_deg, 1e-9);
    EXPECT_NEAR(conv.params.attitude.roll_deg, cam.params().attitude.roll_deg, 1e-9);
    EXPECT_NEAR(conv.skew_px, 0.0, 1e-8);
    EXPECT_NEAR(conv.aspect, 1.0, 1e-12);
    // And back again.
    const Dlt again = Dlt::FromPinhole(Pinhole(conv.params));
    EXPECT_LT(RelErr(again.matrix(), dlt.matrix()), 1e-9);
  }
}

TEST(DltTest, AttitudeOfAHandBuiltCameraComesBackThroughTheDecomposition) {
  // P = s K [R | -R C] from the axes in words (not from WorldFromCamera),
  // with a negative scale and skew-free K: ToPinhole must give back the
  // yaw, pitch and roll the axes were built from.
  for (const KnownAttitude& k : kKnownAttitudes) {
    const Axes a = AxesFromWords(k.yaw, k.pitch, k.roll);
    Eigen::Matrix3d kk = Eigen::Matrix3d::Identity();
    kk(0, 0) = kk(1, 1) = 8330.0;
    kk(0, 2) = 318.0;
    kk(1, 2) = 243.0;
    const Eigen::Vector3d c(-71.8, 2.1, 0.9);
    const Eigen::Matrix3d r = a.CameraFromWorld();
    Eigen::Matrix<double, 3, 4> p;
    p.leftCols<3>() = kk * r;
    p.col(3) = -kk * r * c;
    const Dlt dlt(-3.7 * p);
    const Dlt::PinholeConversion conv = dlt.ToPinhole();
    const std::string what = fmt::format("yaw {} pitch {} roll {}", k.yaw, k.pitch, k.roll);
    EXPECT_NEAR(conv.params.attitude.yaw_deg, k.yaw, 1e-9) << what;
    EXPECT_NEAR(conv.params.attitude.pitch_deg, k.pitch, 1e-9) << what;
    EXPECT_NEAR(conv.params.attitude.roll_deg, k.roll, 1e-9) << what;
    EXPECT_LT((conv.params.position_enu_m - c).norm(), 1e-7) << what;
    EXPECT_NEAR(conv.params.focal_px, 8330.0, 1e-6) << what;
    // The converted pinhole looks along the same axis: a point on it lands
    // on the principal point.
    const auto px = Pinhole(conv.params).Project(c + 3000.0 * a.forward);
    ASSERT_TRUE(px.has_value()) << what;
    EXPECT_LT((*px - Eigen::Vector2d(318.0, 243.0)).norm(), 1e-6) << what;
  }
}

TEST(DltTest, GeneralDltDecomposesToItsKRCWhateverTheSign) {
  int flipped = 0;
  for (uint64_t seed = 1; seed <= 2 * kCamerasPerModel; ++seed) {
    const auto truth = RandomGeneralDlt(seed);
    const Dlt dlt(truth.matrix);
    // c34 = 1 flips the sign of P when the origin is behind the camera or the
    // input scale was negative; the decomposition must not care.
    if (dlt.matrix().leftCols<3>().determinant() < 0.0) ++flipped;
    const Dlt::Decomposition d = dlt.Decompose();
    EXPECT_LT(RelErr(d.K, truth.K), 1e-9) << "seed " << seed << "\n" << d.K << "\n" << truth.K;
    EXPECT_LT(RelErr(d.camera_from_world, truth.camera_from_world), 1e-9) << "seed " << seed;
    EXPECT_NEAR(d.camera_from_world.determinant(), 1.0, 1e-12);
    EXPECT_LT(RelErr(d.center_enu_m, truth.center_enu_m), 1e-9);
    EXPECT_NEAR(d.skew(), truth.K(0, 1), 1e-7);
    EXPECT_NEAR(d.aspect(), truth.K(1, 1) / truth.K(0, 0), 1e-12);
    const Dlt::PinholeConversion conv = dlt.ToPinhole();
    EXPECT_NEAR(conv.skew_px, truth.K(0, 1), 1e-7);
    EXPECT_NEAR(conv.params.focal_px, 0.5 * (truth.K(0, 0) + truth.K(1, 1)), 1e-6);
  }
  // Both signs really occurred.
  EXPECT_GT(flipped, 0);
  EXPECT_LT(flipped, 2 * kCamerasPerModel);
}

TEST(DltTest, ParametersRoundTrip) {
  for (uint64_t seed = 1; seed <= kCamerasPerModel; ++seed) {
    const Dlt dlt(RandomGeneralDlt(seed).matrix);
    const Eigen::Matrix<double, 11, 1> c = dlt.Parameters();
    EXPECT_EQ(c(3), dlt.matrix()(0, 3));
    EXPECT_EQ(c(10), dlt.matrix()(2, 2));
    const Dlt back = Dlt::FromParameters(c);
    EXPECT_EQ(back.matrix(), dlt.matrix());
  }
}

TEST(DltTest, ScaleOfTheInputDoesNotMatter) {
  const auto truth = RandomGeneralDlt(3);
  const Dlt a(truth.matrix);
  const Dlt b(-7.5 * truth.matrix);
  EXPECT_LT(RelErr(a.matrix(), b.matrix()), 1e-15);
}

TEST(DltTest, NormalisationImpossibleThrows) {
  // A camera whose principal plane contains the world origin: c34 = 0.
  PinholeParams p;
  p.position_enu_m = Eigen::Vector3d(70.0, 0.0, 0.0);
  p.attitude = {0.0, 0.0, 0.0};  // looks north; the origin is due west, depth 0
  p.focal_px = 8330.0;
  p.principal_point_px = Eigen::Vector2d(320, 240);
  const Pinhole cam(p);
  EXPECT_EQ(cam.ProjectionMatrix()(2, 3), 0.0);  // left unscaled
  try {
    Dlt::FromPinhole(cam);
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("c34"), std::string::npos) << e.what();
  }
  // Nearly on the plane (1e-12 m of depth) is as bad.
  Eigen::Matrix<double, 3, 4> m = cam.ProjectionMatrix();
  m(2, 3) = 1e-12;
  EXPECT_THROW(Dlt{m}, std::invalid_argument);
  // A singular left block is not a finite camera.
  Eigen::Matrix<double, 3, 4> singular = Eigen::Matrix<double, 3, 4>::Ones();
  EXPECT_THROW(Dlt{singular}, std::invalid_argument);
  Eigen::Matrix<double, 3, 4> nan = RandomGeneralDlt(1).matrix;
  nan(1, 1) = std::nan("");
  EXPECT_THROW(Dlt{nan}, std::invalid_argument);
}

// The master-box matrix the dissertation prints (eq. 22). It is not a
// physical camera for the KOKC geometry; we only require that it decomposes
// into finite numbers and behaves as a projective camera near its centre.
TEST(DltTest, DissertationMasterMatrixDecomposes) {
  Eigen::Matrix<double, 3, 4> p;
  p << -14.8128, 0.0591, 1.2353, 185.0823,  //
      -22.6011, 0.0576, 0.7885, 267.0465,   //
      -0.0730, 0.0001, -0.0136, 1.0;
  const Dlt dlt(p);
  EXPECT_EQ(dlt.matrix(), p);
  const Dlt::Decomposition d = dlt.Decompose();
  EXPECT_TRUE(d.K.allFinite());
  EXPECT_TRUE(d.camera_from_world.allFinite());
  EXPECT_TRUE(d.center_enu_m.allFinite());
  EXPECT_GT(d.K(0, 0), 0.0);
  EXPECT_GT(d.K(1, 1), 0.0);
  EXPECT_NEAR(d.camera_from_world.determinant(), 1.0, 1e-12);
  // K R ∝ M recomposes (up to sign and scale).
  const Eigen::Matrix3d m = p.leftCols<3>();
  const Eigen::Matrix3d kr = d.K * d.camera_from_world;
  const double s = m.norm() / kr.norm() * (m.determinant() > 0 ? 1.0 : -1.0);
  EXPECT_LT(RelErr(s * kr, m), 1e-12);
  const Dlt::PinholeConversion conv = dlt.ToPinhole();
  EXPECT_TRUE(std::isfinite(conv.skew_px) && std::isfinite(conv.aspect));
  std::cout << "eq. 22 master DLT: centre ENU = " << d.center_enu_m.transpose()
            << " m, fx = " << d.K(0, 0) << ", fy = " << d.K(1, 1) << ", skew = " << conv.skew_px
            << " px, aspect = " << conv.aspect << ", pp = (" << d.K(0, 2) << ", " << d.K(1, 2)
            << "), yaw/pitch/roll = " << conv.params.attitude.yaw_deg << "/"
            << conv.params.attitude.pitch_deg << "/" << conv.params.attitude.roll_deg << " deg\n";
  // Near the centre: points on the back-projected rays of image pixels, a few
  // metres out, project back onto those pixels, and their mirror images
  // through the centre are behind the camera.
  std::mt19937_64 rng(22);
  std::uniform_real_distribution<double> u(0.0, 639.0), v(0.0, 479.0), t(0.5, 20.0);
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector2d px(u(rng), v(rng));
    const Ray ray = dlt.BackProject(px);
    EXPECT_LT((ray.origin_enu_m - d.center_enu_m).norm(), 1e-9 * (1.0 + d.center_enu_m.norm()));
    const double t_m = t(rng);
    const auto back = dlt.Project(ray.origin_enu_m + t_m * ray.direction_enu);
    ASSERT_TRUE(back.has_value());
    EXPECT_LT((*back - px).norm(), 1e-6) << px.transpose();
    EXPECT_FALSE(dlt.Project(ray.origin_enu_m - t_m * ray.direction_enu).has_value());
  }
}

}  // namespace
}  // namespace deptrack::camera

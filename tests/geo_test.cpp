// Geodesy: LLA ↔ ECEF ↔ ENU against GeographicLib itself, the runway frame's
// conventions and round trips, the dissertation's Table 2 and §4.4 figures,
// and the `deptrack geo` command's height options.

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <GeographicLib/Ellipsoid.hpp>
#include <GeographicLib/Geocentric.hpp>
#include <GeographicLib/Geodesic.hpp>
#include <GeographicLib/LocalCartesian.hpp>
#include <array>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <string>

#include "deptrack/core/error.hpp"
#include "deptrack/geo/geodesy.hpp"
#include "deptrack/site/site.hpp"
#include "support/support.hpp"

namespace deptrack::geo {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

Lla RandomLla(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> lat(-89.0, 89.0), lon(-180.0, 180.0), h(-500.0, 9000.0);
  return {lat(rng), lon(rng), h(rng)};
}

// A point near `origin`: up to `radius_m` away horizontally, height within
// [-100, 3000] m of it, built with GeographicLib's own geodesic.
Lla RandomNear(const Lla& origin, double radius_m, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> az(-180.0, 180.0), dist(0.0, radius_m), dh(-100.0, 3000.0);
  Lla p;
  GeographicLib::Geodesic::WGS84().Direct(origin.lat_deg, origin.lon_deg, az(rng), dist(rng),
                                          p.lat_deg, p.lon_deg);
  p.h_ellipsoid_m = origin.h_ellipsoid_m + dh(rng);
  return p;
}

TEST(Units, ParsesEverySpellingAndRejectsOthersNamingTheKey) {
  for (const char* s : {"m", "metre", "meter", "metres", "meters", "M"}) {
    EXPECT_EQ(ParseLengthUnit(s, "k"), LengthUnit::kMetre) << s;
  }
  for (const char* s : {"ft", "foot", "feet", "FT"}) {
    EXPECT_EQ(ParseLengthUnit(s, "k"), LengthUnit::kFoot) << s;
  }
  for (const char* s : {"", "yd", "meters2", "fts"}) {
    try {
      ParseLengthUnit(s, "my_key");
      ADD_FAILURE() << "accepted '" << s << "'";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("my_key"), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(ParseHeightDatum("ellipsoid", "k"), HeightDatum::kEllipsoid);
  EXPECT_EQ(ParseHeightDatum("WGS84", "k"), HeightDatum::kEllipsoid);
  EXPECT_EQ(ParseHeightDatum("msl", "k"), HeightDatum::kMsl);
  EXPECT_THROW(ParseHeightDatum("geoid", "k"), InputError);
  EXPECT_THROW(ParseHeightDatum("", "k"), InputError);
  EXPECT_EQ(ParseLengthUnit(ToString(LengthUnit::kFoot), "k"), LengthUnit::kFoot);
  EXPECT_EQ(ParseHeightDatum(ToString(HeightDatum::kMsl), "k"), HeightDatum::kMsl);
}

TEST(Units, FeetAndDatumConversionsInvert) {
  EXPECT_DOUBLE_EQ(ToMetres(1000.0, LengthUnit::kFoot), 304.8);
  EXPECT_DOUBLE_EQ(FromMetres(ToMetres(1263.0, LengthUnit::kFoot), LengthUnit::kFoot), 1263.0);
  // h = H + N: an MSL height sits below the ellipsoidal one where N < 0.
  const Height msl{1263.0, LengthUnit::kFoot, HeightDatum::kMsl};
  EXPECT_DOUBLE_EQ(EllipsoidalHeightM(msl, -27.0), 1263.0 * 0.3048 - 27.0);
  const Height ell{1263.0, LengthUnit::kFoot, HeightDatum::kEllipsoid};
  EXPECT_DOUBLE_EQ(EllipsoidalHeightM(ell, -27.0), 1263.0 * 0.3048);
  const Height back = HeightFromEllipsoidalM(EllipsoidalHeightM(msl, -27.0), LengthUnit::kFoot,
                                             HeightDatum::kMsl, -27.0);
  EXPECT_NEAR(back.value, 1263.0, 1e-9);
}

TEST(Ecef, MatchesGeocentricAndRoundTrips) {
  std::mt19937_64 rng(11);
  const auto& g = GeographicLib::Geocentric::WGS84();
  for (int i = 0; i < 2000; ++i) {
    const Lla p = RandomLla(rng);
    const Eigen::Vector3d x = EcefFromLla(p);
    double gx, gy, gz;
    g.Forward(p.lat_deg, p.lon_deg, p.h_ellipsoid_m, gx, gy, gz);
    EXPECT_NEAR((x - Eigen::Vector3d(gx, gy, gz)).norm(), 0.0, 1e-9);
    const Lla q = LlaFromEcef(x);
    EXPECT_NEAR(q.lat_deg, p.lat_deg, 1e-11);
    EXPECT_NEAR(std::remainder(q.lon_deg - p.lon_deg, 360.0), 0.0, 1e-11);
    EXPECT_NEAR(q.h_ellipsoid_m, p.h_ellipsoid_m, 1e-6);
  }
}

TEST(Ecef, KnownPointsOnTheAxes) {
  // Equator/prime meridian is at (a, 0, 0); the pole at (0, 0, b).
  const auto& g = GeographicLib::Geocentric::WGS84();
  EXPECT_NEAR((EcefFromLla({0, 0, 0}) - Eigen::Vector3d(g.EquatorialRadius(), 0, 0)).norm(), 0,
              1e-9);
  const double b = g.EquatorialRadius() * (1 - g.Flattening());
  EXPECT_NEAR((EcefFromLla({90, 0, 100}) - Eigen::Vector3d(0, 0, b + 100)).norm(), 0, 1e-6);
}

TEST(LocalFrame, MatchesLocalCartesianAndRoundTrips) {
  std::mt19937_64 rng(12);
  for (int o = 0; o < 50; ++o) {
    Lla origin = RandomLla(rng);
    origin.lat_deg = std::clamp(origin.lat_deg, -80.0, 80.0);
    const LocalFrame frame(origin);
    const GeographicLib::LocalCartesian lc(origin.lat_deg, origin.lon_deg, origin.h_ellipsoid_m);
    const Eigen::Matrix3d r = frame.EcefFromEnuRotation();
    EXPECT_NEAR((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 0, 1e-12);
    EXPECT_NEAR(r.determinant(), 1.0, 1e-12);
    for (int i = 0; i < 40; ++i) {
      const Lla p = RandomNear(origin, 20000.0, rng);
      const Eigen::Vector3d e = frame.EnuFromLla(p);
      double x, y, z;
      lc.Forward(p.lat_deg, p.lon_deg, p.h_ellipsoid_m, x, y, z);
      EXPECT_NEAR((e - Eigen::Vector3d(x, y, z)).norm(), 0, 1e-6);
      const Lla q = frame.LlaFromEnu(e);
      EXPECT_NEAR(q.lat_deg, p.lat_deg, 1e-10);
      EXPECT_NEAR(std::remainder(q.lon_deg - p.lon_deg, 360.0), 0, 1e-10);
      EXPECT_NEAR(q.h_ellipsoid_m, p.h_ellipsoid_m, 1e-6);
      const Eigen::Vector3d ecef = frame.EcefFromEnu(e);
      EXPECT_NEAR((ecef - EcefFromLla(p)).norm(), 0, 1e-6);
      EXPECT_NEAR((frame.EnuFromEcef(ecef) - e).norm(), 0, 1e-6);
    }
  }
}

TEST(LocalFrame, AxesPointEastNorthUp) {
  const Lla origin{35.4, -97.6, 360.0};
  const LocalFrame frame(origin);
  // 1e-4 deg north/east/up moves the point along +N/+E/+U only.
  const Eigen::Vector3d n = frame.EnuFromLla({35.4001, -97.6, 360.0});
  const Eigen::Vector3d e = frame.EnuFromLla({35.4, -97.5999, 360.0});
  const Eigen::Vector3d u = frame.EnuFromLla({35.4, -97.6, 370.0});
  EXPECT_GT(n.y(), 11.0);
  EXPECT_NEAR(n.x(), 0.0, 1e-8);
  EXPECT_GT(e.x(), 9.0);
  EXPECT_NEAR(e.y(), 0.0, 1e-4);
  EXPECT_NEAR((u - Eigen::Vector3d(0, 0, 10)).norm(), 0.0, 1e-8);  // ECEF ~6e6 m × eps
}

TEST(LocalFrame, HorizontalDistanceAgreesWithGeodesicForShortBaselines) {
  // Two points at the origin's height within 2 km of it: the ENU horizontal
  // distance equals the geodesic distance (scaled to that height) to well
  // under a millimetre; the tangent plane's error grows as d³/R².
  std::mt19937_64 rng(13);
  const auto& geod = GeographicLib::Geodesic::WGS84();
  for (int i = 0; i < 500; ++i) {
    Lla origin = RandomLla(rng);
    origin.lat_deg = std::clamp(origin.lat_deg, -80.0, 80.0);
    origin.h_ellipsoid_m = 0.0;
    const LocalFrame frame(origin);
    Lla a = RandomNear(origin, 1000.0, rng), b = RandomNear(origin, 1000.0, rng);
    a.h_ellipsoid_m = b.h_ellipsoid_m = 0.0;
    double s12;
    geod.Inverse(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg, s12);
    const Eigen::Vector3d d = frame.EnuFromLla(b) - frame.EnuFromLla(a);
    EXPECT_NEAR(d.head<2>().norm(), s12, 1e-3 + 1e-6 * s12);
    EXPECT_NEAR(SolveGeodesicInverse(a, b).distance_m, s12, 1e-9);
  }
}

// The dissertation's Table 1 points, ellipsoidal heights as config/ ships them.
struct Table1 {
  Lla remote{35.4027227, -97.606510917, 1193.256 * kMetresPerFoot};
  Lla master{35.402724275, -97.6049097167, 1196.113 * kMetresPerFoot};
  Lla waypoint{35.3909211139, -97.6057126333, 1228.015 * kMetresPerFoot};
  Lla center{35.402778, -97.605833, 1198.567 * kMetresPerFoot};
};

// Table 2's origin is not Table 1's "Center" (35.402778, -97.605833 is
// 35°24'10"N 97°36'21"W: rounded to whole arc seconds, ±15 m), so we solve
// for the origin that puts the Master at Table 2's (E, N) and check that the
// Remote and the Waypoint then land on Table 2's East/North too. Table 2's
// Up column cannot be checked: it does not follow from Table 1's heights in
// any unit or datum (Master is 2.454 ft = 0.748 m below Center in Table 1 but
// 0.570 m in Table 2, Remote 1.619 m vs 1.063 m, and the Waypoint is 8.98 m
// above Center in Table 1 but 1.35 m below it in Table 2).
Lla Table2Origin() {
  const Table1 t;
  const Eigen::Vector3d master_enu(74.0564, 1.17266, 0.0);
  Lla origin = t.center;
  for (int i = 0; i < 5; ++i) {  // fixed point: move the origin by the E/N error
    const Eigen::Vector3d err = LocalFrame(origin).EnuFromLla(t.master) - master_enu;
    origin = LocalFrame(origin).LlaFromEnu(Eigen::Vector3d(err.x(), err.y(), 0.0));
    origin.h_ellipsoid_m = t.center.h_ellipsoid_m;
  }
  return origin;
}

TEST(Dissertation, Table2EastNorthFromTable1) {
  const Table1 t;
  const LocalFrame frame(Table2Origin());
  const Eigen::Vector3d master = frame.EnuFromLla(t.master);
  const Eigen::Vector3d remote = frame.EnuFromLla(t.remote);
  const Eigen::Vector3d waypoint = frame.EnuFromLla(t.waypoint);
  EXPECT_NEAR(master.x(), 74.0564, 1e-4);
  EXPECT_NEAR(master.y(), 1.17266, 1e-4);
  // Measured: Remote and Waypoint E agree to 0.05 mm, Waypoint N to 5 mm
  // (-1308.4402 vs -1308.435; their own program's rounding, 1.3 km out).
  EXPECT_NEAR(remote.x(), -71.4028, 1e-3);
  EXPECT_NEAR(remote.y(), 0.99789, 1e-3);
  EXPECT_NEAR(waypoint.x(), 1.11654, 1e-3);
  EXPECT_NEAR(waypoint.y(), -1308.435, 0.01);
  // §4.4: "The total distance between the cameras is 145.46 meters".
  EXPECT_NEAR((master - remote).norm(), 145.46, 0.01);
  double s12;
  GeographicLib::Geodesic::WGS84().Inverse(t.master.lat_deg, t.master.lon_deg, t.remote.lat_deg,
                                           t.remote.lon_deg, s12);
  EXPECT_NEAR((master - remote).head<2>().norm(), s12, 0.01);
}

Lla FromDer(const Lla& der, double az_deg, double along_m, double right_m, double dh_m) {
  Lla a, p;
  const auto& g = GeographicLib::Geodesic::WGS84();
  double az2;
  g.Direct(der.lat_deg, der.lon_deg, az_deg, along_m, a.lat_deg, a.lon_deg, az2);
  g.Direct(a.lat_deg, a.lon_deg, az2 + 90.0, right_m, p.lat_deg, p.lon_deg);
  p.h_ellipsoid_m = der.h_ellipsoid_m + dh_m;
  return p;
}

TEST(ObliqueRunway, AlongCrossAndBearingOfARunwayThatIsNotNorthSouth) {
  // KOKC 17R runs exactly north-south, where swapping or mirroring the
  // components of the along and right vectors goes unseen. A runway on a
  // bearing of 47.3°, built with GeographicLib's geodesic: 3 km from its
  // start to its DER, then points beyond the DER to the right and left.
  const auto& g = GeographicLib::Geodesic::WGS84();
  const Lla start{35.2, -97.4, 380.0};
  Lla der;
  double az_der = 0.0;
  g.Direct(start.lat_deg, start.lon_deg, 47.3, 3000.0, der.lat_deg, der.lon_deg, az_der);
  der.h_ellipsoid_m = 376.0;
  const LocalFrame frame(start);
  const RunwayFrame runway(frame, start, der);
  EXPECT_NEAR(runway.departure_bearing_deg(), az_der, 1e-4);
  // Distances in the DER's tangent plane at its height h: the geodesic's
  // (at the ellipsoid) times (R(az) + h) / R(az), with Euler's radius of
  // curvature 1/R(az) = cos²az/M + sin²az/N.
  const GeographicLib::Ellipsoid ell(GeographicLib::Constants::WGS84_a(),
                                     GeographicLib::Constants::WGS84_f());
  const double m = ell.MeridionalCurvatureRadius(der.lat_deg);
  const double n = ell.TransverseCurvatureRadius(der.lat_deg);
  const auto scale = [&](double az_deg) {
    const double c = std::cos(az_deg * kDeg), sn = std::sin(az_deg * kDeg);
    const double r = 1.0 / (c * c / m + sn * sn / n);
    return (r + der.h_ellipsoid_m) / r;
  };
  EXPECT_NEAR(runway.length_m(), 3000.0 * scale(az_der), 0.01);
  for (const double right : {150.0, -150.0}) {
    const Lla p = FromDer(der, az_der, 800.0, right, 45.0);
    const RunwayCoords r = runway.FromEnu(frame.EnuFromLla(p));
    EXPECT_NEAR(r.along_m, 800.0 * scale(az_der), 0.01) << right;
    EXPECT_NEAR(r.cross_m, right * scale(az_der + 90.0), 0.01) << right;
    EXPECT_NEAR(r.height_m, 45.0, 1e-6) << right;
  }
  // Right of a north-east departure is south-east of the centreline.
  const Eigen::Vector3d right = runway.right_unit_enu();
  EXPECT_GT(right.x(), 0.0);
  EXPECT_LT(right.y(), 0.0);
  EXPECT_NEAR(right.dot(runway.along_unit_enu()), 0.0, 1e-9);
  // Right is along turned 90° clockwise seen from above.
  EXPECT_NEAR(runway.along_unit_enu().cross(right).z(), -1.0, 1e-9);
}

class KokcRunway : public ::testing::Test {
 protected:
  // 17R: start at the 17R threshold, depart south over the 35L end.
  Lla start_{35.40595, -97.6057, 363.754};
  Lla der_{35.379, -97.6057, 357.962};
  LocalFrame frame_{Table1().center};
  RunwayFrame runway_{frame_, start_, der_};
};

TEST_F(KokcRunway, SignConventions) {
  // 500 m beyond the DER, 100 m right (west, for a southbound departure),
  // 30 m up: built with GeographicLib's geodesic, not with our frame. The
  // geodesic measures at the ellipsoid, the runway frame at the DER's height
  // h: longer by (ρ + h) / ρ with ρ the meridional (along, N-S) or
  // transverse (cross, E-W) radius of curvature.
  const double az = runway_.departure_bearing_deg();
  const GeographicLib::Ellipsoid ell(GeographicLib::Constants::WGS84_a(),
                                     GeographicLib::Constants::WGS84_f());
  const double m = ell.MeridionalCurvatureRadius(der_.lat_deg);
  const double n = ell.TransverseCurvatureRadius(der_.lat_deg);
  const double h = der_.h_ellipsoid_m;
  const RunwayCoords r = runway_.FromEnu(frame_.EnuFromLla(FromDer(der_, az, 500, 100, 30)));
  EXPECT_NEAR(r.along_m, 500.0 * (m + h) / m, 0.002);
  EXPECT_NEAR(r.cross_m, 100.0 * (n + h) / n, 0.002);
  EXPECT_NEAR(r.height_m, 30.0, 1e-6);
  const Lla west = FromDer(der_, az, 500, 100, 0);
  EXPECT_LT(west.lon_deg, der_.lon_deg);  // right of south is west
  // Left of the centreline is negative; over the runway along is negative.
  const RunwayCoords left = runway_.FromEnu(frame_.EnuFromLla(FromDer(der_, az, -1000, -40, 0)));
  EXPECT_NEAR(left.along_m, -1000.0 * (m + h) / m, 0.002);
  EXPECT_NEAR(left.cross_m, -40.0 * (n + h) / n, 0.002);
  // The ends themselves.
  const RunwayCoords s = runway_.FromEnu(frame_.EnuFromLla(start_));
  EXPECT_NEAR(s.along_m, -runway_.length_m(), 1e-6);
  EXPECT_NEAR(s.cross_m, 0.0, 1e-6);
  EXPECT_NEAR(s.height_m, start_.h_ellipsoid_m - der_.h_ellipsoid_m, 1e-6);
  const RunwayCoords d = runway_.FromEnu(frame_.EnuFromLla(der_));
  EXPECT_NEAR(std::hypot(d.along_m, d.cross_m, d.height_m), 0.0, 1e-6);
  // Unit vectors: along points south here, right points west.
  EXPECT_NEAR(runway_.along_unit_enu().y(), -1.0, 1e-6);
  EXPECT_NEAR(runway_.right_unit_enu().x(), -1.0, 1e-6);
}

TEST_F(KokcRunway, LengthAndBearingAgreeWithGeodesic) {
  double s12, azi1, azi2;
  GeographicLib::Geodesic::WGS84().Inverse(start_.lat_deg, start_.lon_deg, der_.lat_deg,
                                           der_.lon_deg, s12, azi1, azi2);
  EXPECT_NEAR(std::remainder(runway_.departure_bearing_deg() - azi2, 360.0), 0.0, 1e-5);
  // The tangent plane is at the DER's height, the geodesic at the ellipsoid:
  // scale by (M + h) / M with M the meridional radius (the runway runs N-S).
  const GeographicLib::Ellipsoid ell(GeographicLib::Constants::WGS84_a(),
                                     GeographicLib::Constants::WGS84_f());
  const double m = ell.MeridionalCurvatureRadius(der_.lat_deg);
  EXPECT_NEAR(runway_.length_m(), s12 * (m + der_.h_ellipsoid_m) / m, 0.01);
  EXPECT_NEAR(runway_.length_m() / kMetresPerFoot, 9800, 15);  // published: 9,800 ft
}

TEST_F(KokcRunway, RunwayEnuRoundTripsBothWays) {
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> along(-3000, 12000), cross(-3000, 3000), h(-50, 1500);
  for (int i = 0; i < 1000; ++i) {
    const RunwayCoords r{along(rng), cross(rng), h(rng)};
    const RunwayCoords back = runway_.FromEnu(runway_.EnuFromRunway(r));
    EXPECT_NEAR(back.along_m, r.along_m, 1e-6);
    EXPECT_NEAR(back.cross_m, r.cross_m, 1e-6);
    EXPECT_NEAR(back.height_m, r.height_m, 1e-6);
    const Eigen::Vector3d p(cross(rng), along(rng), h(rng));
    EXPECT_NEAR((runway_.EnuFromRunway(runway_.FromEnu(p)) - p).norm(), 0.0, 1e-6);
  }
}

TEST_F(KokcRunway, AlongAndCrossDoNotChangeWithHeight) {
  const RunwayCoords low{4000, 150, 0}, high{4000, 150, 1200};
  const RunwayCoords a = runway_.FromEnu(runway_.EnuFromRunway(low));
  const RunwayCoords b = runway_.FromEnu(runway_.EnuFromRunway(high));
  EXPECT_NEAR(a.along_m, b.along_m, 1e-6);
  EXPECT_NEAR(a.cross_m, b.cross_m, 1e-6);
  // Same latitude and longitude, 1200 m apart along the normal.
  const Lla la = frame_.LlaFromEnu(runway_.EnuFromRunway(low));
  const Lla lb = frame_.LlaFromEnu(runway_.EnuFromRunway(high));
  EXPECT_NEAR(la.lat_deg, lb.lat_deg, 1e-12);
  EXPECT_NEAR(lb.h_ellipsoid_m - la.h_ellipsoid_m, 1200.0, 1e-6);
}

TEST_F(KokcRunway, HeightFollowsTheCurvedEarthNotTheTangentPlane) {
  // A point 8 km beyond the DER at ENU up = 0 about the DER is ABOVE the
  // curved earth: the tangent plane rises as d²/2ρ (ρ = M + h, meridional
  // radius at the DER's height). Conversely a point at runway height 0 lies
  // that far below the tangent plane. Exact: sqrt(ρ² + d²) - ρ ≈ 5.03 m.
  const double d = 8000.0;
  const GeographicLib::Ellipsoid ell(GeographicLib::Constants::WGS84_a(),
                                     GeographicLib::Constants::WGS84_f());
  const double rho = ell.MeridionalCurvatureRadius(der_.lat_deg) + der_.h_ellipsoid_m;
  const double expected = std::sqrt(rho * rho + d * d) - rho;
  EXPECT_NEAR(expected, 5.03, 0.01);

  const LocalFrame at_der(der_);
  const RunwayFrame runway(at_der, start_, der_);
  const Eigen::Vector3d p_enu = d * runway.along_unit_enu();  // up = 0
  const RunwayCoords r = runway.FromEnu(p_enu);
  EXPECT_NEAR(r.height_m, expected, 0.005);
  EXPECT_NEAR(r.along_m, d, 0.01);
  const Eigen::Vector3d q = runway.EnuFromRunway({d, 0.0, 0.0});
  EXPECT_NEAR(q.z(), -expected, 0.005);
}

// --- §4.4 installation geometry on the shipped KOKC site --------------------

site::Site Kokc() { return site::LoadSite(testing::RepoPath("config/kokc_17r.toml")); }

// Pixel of an ENU point in a zero-roll pinhole with the given optical axis
// (camera x = axis × up, right; y = down), principal point at the centre.
Eigen::Vector2d ProjectZeroRoll(const Eigen::Vector3d& axis, const Eigen::Vector3d& cam,
                                const Eigen::Vector3d& p, double f_px, int w, int h) {
  const Eigen::Vector3d z = axis.normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  const Eigen::Vector3d d = p - cam;
  return {(w - 1) / 2.0 + f_px * d.dot(x) / d.dot(z), (h - 1) / 2.0 + f_px * d.dot(y) / d.dot(z)};
}

TEST(Installation, KokcBaselineToeInAndFieldOfView) {
  const site::Site s = Kokc();
  const site::InstallationGeometry g = site::ComputeInstallationGeometry(s);
  ASSERT_EQ(g.cameras.size(), 2u);
  EXPECT_NEAR(g.baseline_m, 145.46, 0.01);
  EXPECT_LE(g.baseline_horizontal_m, g.baseline_m);
  for (const auto& c : g.cameras) {
    SCOPED_TRACE(c.name);
    // The brief: toed in ≈ 3.2°, ≈ 4.4° horizontal field of view (master).
    EXPECT_NEAR(c.toe_in_deg, 3.2, 0.1);
    EXPECT_NEAR(c.horizontal_fov_deg, 4.4 * 41.67 / s.Camera(c.name).focal_length_mm, 0.01);
    EXPECT_NEAR(c.vertical_fov_deg / c.horizontal_fov_deg, 0.75, 0.001);  // 480/640, small angles
    EXPECT_NEAR(c.axis_enu.norm(), 1.0, 1e-12);
    // The aim point lands on the aim pixel (320, 440).
    const Eigen::Vector2d px =
        ProjectZeroRoll(c.axis_enu, c.position_enu_m, c.aim_enu_m, c.focal_px, 640, 480);
    EXPECT_NEAR(px.x(), 320.0, 1e-6);
    EXPECT_NEAR(px.y(), 440.0, 1e-6);
    // Bearing and depression describe the same axis.
    EXPECT_NEAR(std::atan2(c.axis_enu.x(), c.axis_enu.y()) / kDeg,
                std::remainder(c.axis_bearing_deg, 360.0), 1e-9);
    EXPECT_NEAR(std::asin(c.axis_enu.z()) / kDeg, -c.depression_deg, 1e-9);
  }
  // Master is east of the centreline: left of a southbound departure.
  EXPECT_LT(g.cameras[0].offset_from_centreline_m, 0.0);
  EXPECT_GT(g.cameras[1].offset_from_centreline_m, 0.0);
}

TEST(Installation, DissertationSimplifiedToeInWithTable2Origin) {
  // With Table 2's origin the simplified figure atan(|E_box| / |N_aim|)
  // reproduces §4.4's 3.23944° (master) and 3.123598° (remote).
  site::Site s = Kokc();
  const Lla o = Table2Origin();
  s.points.push_back(
      {"Table 2 origin", o, {o.h_ellipsoid_m, LengthUnit::kMetre, HeightDatum::kEllipsoid}});
  s.origin_point = "Table 2 origin";
  ASSERT_EQ(s.Validate(), "");
  const site::InstallationGeometry g = site::ComputeInstallationGeometry(s);
  EXPECT_NEAR(g.cameras[0].toe_in_dissertation_deg, 3.23944, 2e-4);
  EXPECT_NEAR(g.cameras[1].toe_in_dissertation_deg, 3.123598, 2e-4);
  // The real toe-in does not depend on where the origin is.
  const site::InstallationGeometry g0 = site::ComputeInstallationGeometry(Kokc());
  for (int i = 0; i < 2; ++i) {
    EXPECT_NEAR(g.cameras[i].toe_in_deg, g0.cameras[i].toe_in_deg, 1e-3);
    EXPECT_NEAR(g.cameras[i].depression_deg, g0.cameras[i].depression_deg, 1e-3);
  }
}

TEST(Installation, CentredAimPixelPointsTheAxisAtTheAimPoint) {
  site::Site s = Kokc();
  for (auto& c : s.cameras) c.aim_u_px = c.aim_v_px = -1;
  const site::InstallationGeometry g = site::ComputeInstallationGeometry(s);
  for (const auto& c : g.cameras) {
    const Eigen::Vector3d d = (c.aim_enu_m - c.position_enu_m).normalized();
    EXPECT_NEAR((c.axis_enu - d).norm(), 0.0, 1e-12);
  }
}

// --- `deptrack geo` -----------------------------------------------------------

struct CommandRun {
  int status;
  std::string out;
};
CommandRun RunDeptrack(const std::string& args) {
  const std::string cmd = std::string(DEPTRACK_BINARY) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  CommandRun r{-1, ""};
  if (p == nullptr) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  r.status = pclose(p);
  return r;
}

TEST(GeoCommand, HeightsNeedExplicitUnitAndDatum) {
  const std::string site = "--site " + testing::RepoPath("config/kokc_17r.toml");
  EXPECT_NE(RunDeptrack("geo " + site + " --lla 35.38,-97.6057,1263").status, 0);
  EXPECT_NE(RunDeptrack("geo " + site + " --lla 35.38,-97.6057,1263 --unit ft").status, 0);
  EXPECT_NE(RunDeptrack("geo " + site + " --lla 35.38,-97.6057,1263 --datum msl").status, 0);
  EXPECT_NE(RunDeptrack("geo " + site + " --lla 35.38,-97.6057,1263 --unit yd --datum msl").status,
            0);
  // The DER itself, given as the file does: runway coordinates are zero.
  const CommandRun ok =
      RunDeptrack("geo " + site + " --lla 35.379,-97.6057,1263 --unit ft --datum msl");
  EXPECT_EQ(ok.status, 0) << ok.out;
  EXPECT_NE(ok.out.find("along_m 0.000  cross_m 0.000  height_m 0.000"), std::string::npos)
      << ok.out;
  const CommandRun rev = RunDeptrack("geo " + site + " --enu=0,0,0 --unit ft --datum ellipsoid");
  EXPECT_EQ(rev.status, 0) << rev.out;
  EXPECT_NE(rev.out.find("height 1198.567 ft ellipsoid"), std::string::npos) << rev.out;
  const CommandRun report = RunDeptrack("geo " + site);
  EXPECT_EQ(report.status, 0) << report.out;
  EXPECT_NE(report.out.find("Baseline master - remote: 145.46"), std::string::npos) << report.out;
  EXPECT_EQ(RunDeptrack("geo " + site + " --origin Nowhere").status >> 8, 78);
}

}  // namespace
}  // namespace deptrack::geo

// Site file loader: values as written, the effective-value round trip, and
// every bad input named by file and key.

#include "deptrack/site/site.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <string>

#include "deptrack/core/error.hpp"
#include "support/support.hpp"

namespace deptrack::site {
namespace {

// A small valid site; tests break one line of it at a time.
const std::string kBase = R"(# test site
[site]
name = "Test strip"
geoid_separation_m = -27.5
origin = "Mid"

[[point]]
name = "Mid"
lat_deg = 35.40
lon_deg = -97.60
height = 1200.0
height_unit = "ft"
height_datum = "ellipsoid"

[[point]]
name = "Box A"
lat_deg = 35.40
lon_deg = -97.599
height = 365.5
height_unit = "m"
height_datum = "ellipsoid"

[[point]]
name = "Box B"
lat_deg = 35.40
lon_deg = -97.601
height = 1280
height_unit = "ft"
height_datum = "msl"

[[point]]
name = "North end"
lat_deg = 35.41
lon_deg = -97.60
height = 1282
height_unit = "ft"
height_datum = "msl"

[[point]]
name = "South end"
lat_deg = 35.38
lon_deg = -97.60
height = 1263
height_unit = "feet"
height_datum = "MSL"

[runway]
name = "18"
start = "North end"
departure_end = "South end"

[[camera]]
name = "a"
point = "Box A"
aim_point = "South end"
image_width = 640
image_height = 480
pixel_pitch_um = 5.0
focal_length_mm = 41.67

[[camera]]
name = "b"
point = "Box B"
aim_point = "South end"
mount_height_m = 1.5
image_width = 640
image_height = 480
pixel_pitch_um = 5.0
focal_length_mm = 43.66
pixel_noise_px = 0.25
aim_u_px = 320
aim_v_px = 440.5
)";

// kBase with the first occurrence of `from` replaced by `to`.
std::string With(const std::string& from, const std::string& to, std::string text = kBase) {
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << "test bug: '" << from << "' not in the base site";
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

// The message of the ConfigError that loading `text` as `file` throws.
// 1-based line of the first occurrence of `needle` in `text`.
int LineOf(const std::string& text, const std::string& needle) {
  const size_t at = text.find(needle);
  return at == std::string::npos
             ? 0
             : 1 + static_cast<int>(
                       std::count(text.begin(), text.begin() + static_cast<long>(at), '\n'));
}

std::string ErrorOf(const std::string& text, const std::string& file = "kokc.toml") {
  try {
    SiteFromToml(text, file);
  } catch (const ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("wrong exception type: ") + e.what();
  }
  return "no error";
}

// Expects the error to name the file and every one of `parts`.
void ExpectError(const std::string& text, std::initializer_list<std::string> parts) {
  const std::string msg = ErrorOf(text);
  EXPECT_EQ(msg.rfind("kokc.toml", 0), 0u) << msg;
  for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << p << " not in: " << msg;
}

TEST(Site, LoadsValuesAsWrittenWithUnitsAndDatums) {
  const Site s = SiteFromToml(kBase, "test.toml");
  EXPECT_EQ(s.name, "Test strip");
  EXPECT_EQ(s.source, "test.toml");
  EXPECT_TRUE(s.geoid_separation_given);
  EXPECT_DOUBLE_EQ(s.geoid_separation_m, -27.5);
  ASSERT_EQ(s.points.size(), 5u);
  EXPECT_DOUBLE_EQ(s.Point("Mid").lla.h_ellipsoid_m, 1200.0 * 0.3048);
  EXPECT_DOUBLE_EQ(s.Point("Box A").lla.h_ellipsoid_m, 365.5);
  EXPECT_DOUBLE_EQ(s.Point("Box B").lla.h_ellipsoid_m, 1280 * 0.3048 - 27.5);
  EXPECT_EQ(s.Point("South end").height.unit, geo::LengthUnit::kFoot);
  EXPECT_EQ(s.Point("South end").height.datum, geo::HeightDatum::kMsl);
  EXPECT_DOUBLE_EQ(s.Point("South end").height.value, 1263);
  EXPECT_EQ(s.runway_start, "North end");
  ASSERT_EQ(s.cameras.size(), 2u);
  const CameraInstall& a = s.Camera("a");
  EXPECT_EQ(a.aim_point, "South end");
  EXPECT_EQ(a.mount_height_m, 0.0);  // defaults
  EXPECT_EQ(a.pixel_noise_px, 0.5);
  EXPECT_EQ(a.aim_u_px, -1);
  const CameraInstall& b = s.Camera("b");
  EXPECT_EQ(b.mount_height_m, 1.5);
  EXPECT_EQ(b.pixel_noise_px, 0.25);
  EXPECT_EQ(b.aim_v_px, 440.5);
  EXPECT_NEAR(b.focal_px(), 8732.0, 1e-9);
  EXPECT_EQ(s.Validate(), "");
  EXPECT_THROW(s.Point("Nowhere"), InputError);
  EXPECT_THROW(s.Camera("c"), InputError);
}

TEST(Site, DescribeReadsBackToTheSameSite) {
  const Site s = SiteFromToml(kBase, "test.toml");
  const std::string text = Describe(s);
  const Site t = SiteFromToml(text, "described.toml");
  const std::string again = Describe(t);  // differs only in the source named on line 1
  EXPECT_EQ(again.substr(again.find('\n')), text.substr(text.find('\n')));
  ASSERT_EQ(t.points.size(), s.points.size());
  for (size_t i = 0; i < s.points.size(); ++i) {
    EXPECT_EQ(t.points[i].name, s.points[i].name);
    EXPECT_EQ(t.points[i].lla.lat_deg, s.points[i].lla.lat_deg);
    EXPECT_EQ(t.points[i].lla.h_ellipsoid_m, s.points[i].lla.h_ellipsoid_m);
  }
  ASSERT_EQ(t.cameras.size(), 2u);
  EXPECT_EQ(t.cameras[1].focal_length_mm, 43.66);
  EXPECT_EQ(t.cameras[1].aim_v_px, 440.5);
  // Defaults are written out explicitly.
  EXPECT_NE(text.find("pixel_noise_px = 0.5"), std::string::npos) << text;
}

TEST(Site, UnknownKeysNameFileTableAndKey) {
  ExpectError(With("pixel_noise_px = 0.25", "focal_mm = 40"), {"[[camera]] #2", "'focal_mm'"});
  ExpectError(With("origin = \"Mid\"", "origin = \"Mid\"\ngeoid = 3"), {"[site]", "'geoid'"});
  ExpectError(With("height_datum = \"ellipsoid\"", "height_datum = \"ellipsoid\"\nh = 3"),
              {"[[point]] #1 'Mid'", "'h'"});
  ExpectError(With("name = \"18\"", "name = \"18\"\nlength_m = 3000"), {"[runway]", "'length_m'"});
  ExpectError(kBase + "\n[lens]\nfocal = 3\n", {"top-level", "'lens'"});
  // The line of the offending key is given.
  const std::string text = With("pixel_noise_px = 0.25", "focal_mm = 40");
  const std::string where = "kokc.toml:" + std::to_string(LineOf(text, "focal_mm")) + ":";
  EXPECT_EQ(ErrorOf(text).rfind(where, 0), 0u) << ErrorOf(text);
}

TEST(Site, HeightUnitAndDatumAreRequired) {
  ExpectError(With("height_unit = \"m\"\n", ""), {"[[point]] #2 'Box A'", "'height_unit'"});
  ExpectError(With("height_datum = \"msl\"\n", ""), {"[[point]] #3 'Box B'", "'height_datum'"});
  ExpectError(With("height_unit = \"m\"", "height_unit = \"yards\""),
              {"'Box A'", "height_unit", "yards"});
  ExpectError(With("height_datum = \"msl\"", "height_datum = \"geoid\""),
              {"'Box B'", "height_datum", "geoid"});
  ExpectError(With("height = 365.5\n", ""), {"'Box A'", "'height'"});
}

TEST(Site, MslWithoutGeoidSeparationIsAnError) {
  ExpectError(With("geoid_separation_m = -27.5\n", ""), {"'Box B'", "geoid_separation_m"});
  // Without MSL points the separation is not needed.
  std::string ell = With("geoid_separation_m = -27.5\n", "");
  for (int i = 0; i < 2; ++i) ell = With("height_datum = \"msl\"", "height_datum = \"wgs84\"", ell);
  ell = With("height_datum = \"MSL\"", "height_datum = \"ellipsoid\"", ell);
  EXPECT_EQ(ErrorOf(ell), "no error");
  ExpectError(With("geoid_separation_m = -27.5", "geoid_separation_m = -270"),
              {"geoid_separation_m"});
}

TEST(Site, UnknownPointReferencesAreErrors) {
  ExpectError(With("origin = \"Mid\"", "origin = \"Middle\""), {"[site] origin", "'Middle'"});
  ExpectError(With("start = \"North end\"", "start = \"N end\""), {"[runway] start", "'N end'"});
  ExpectError(With("departure_end = \"South end\"", "departure_end = \"S\""),
              {"[runway] departure_end", "'S'"});
  ExpectError(With("point = \"Box A\"", "point = \"Box C\""), {"[[camera]] 'a'", "'Box C'"});
  ExpectError(With("aim_point = \"South end\"", "aim_point = \"Waypoint\""),
              {"[[camera]] 'a'", "aim_point", "'Waypoint'"});
  ExpectError(With("name = \"Box B\"", "name = \"Box A\""), {"'Box A'", "twice"});
  ExpectError(With("name = \"b\"", "name = \"a\""), {"[[camera]]", "'a'", "twice"});
}

TEST(Site, WrongTypesAreNamed) {
  ExpectError(With("lat_deg = 35.40\nlon_deg = -97.599", "lat_deg = \"35.40\"\nlon_deg = -97.599"),
              {"'Box A'", "'lat_deg'", "must be a number", "string"});
  ExpectError(With("image_width = 640", "image_width = 640.5"),
              {"[[camera]] #1 'a'", "'image_width'", "integer"});
  ExpectError(With("name = \"Test strip\"", "name = 3"), {"[site]", "'name'", "string"});
  ExpectError(With("focal_length_mm = 41.67", "focal_length_mm = true"),
              {"'a'", "'focal_length_mm'", "boolean"});
  ExpectError(With("# test site", "runway = 3",
                   With("[runway]\nname = \"18\"\nstart = \"North end\"\n"
                        "departure_end = \"South end\"\n",
                        "")),
              {"'runway'", "table", "integer"});
  // [point] instead of [[point]].
  ExpectError("[site]\nname = \"x\"\norigin = \"a\"\n[point]\nname = \"a\"\n",
              {"'point'", "[[point]]"});
}

TEST(Site, MissingRequiredKeysAndTables) {
  ExpectError(With("focal_length_mm = 41.67\n", ""), {"[[camera]] #1 'a'", "'focal_length_mm'"});
  ExpectError(With("pixel_pitch_um = 5.0\nfocal_length_mm = 43.66", "focal_length_mm = 43.66"),
              {"[[camera]] #2 'b'", "'pixel_pitch_um'"});
  ExpectError(With("origin = \"Mid\"\n", ""), {"[site]", "'origin'"});
  ExpectError(
      With("[runway]\nname = \"18\"\nstart = \"North end\"\ndeparture_end = \"South end\"\n", ""),
      {"[runway]"});
  ExpectError(With("lon_deg = -97.60\nheight = 1200.0", "height = 1200.0"), {"'Mid'", "'lon_deg'"});
}

TEST(Site, OutOfRangeValuesAreNamed) {
  ExpectError(With("lat_deg = 35.40", "lat_deg = 135.40"), {"'Mid'", "lat_deg"});
  ExpectError(With("focal_length_mm = 41.67", "focal_length_mm = -41.67"),
              {"'a'", "focal_length_mm"});
  ExpectError(With("aim_v_px = 440.5", "aim_v_px = 480"), {"'b'", "aim_v_px"});
  ExpectError(With("image_height = 480", "image_height = 0"), {"'a'", "image_"});
  ExpectError(With("departure_end = \"South end\"", "departure_end = \"North end\""),
              {"[runway]", "apart"});
}

// Expects the error to start with "kokc.toml:<line of needle>:<column>:" and
// to name every one of `parts`.
void ExpectErrorAt(const std::string& text, const std::string& needle,
                   std::initializer_list<std::string> parts) {
  const std::string msg = ErrorOf(text);
  const std::string where = "kokc.toml:" + std::to_string(LineOf(text, needle)) + ":";
  EXPECT_EQ(msg.rfind(where, 0), 0u) << "expected " << where << " in: " << msg;
  // A column follows the line.
  EXPECT_TRUE(msg.size() > where.size() &&
              std::isdigit(static_cast<unsigned char>(msg[where.size()])))
      << msg;
  for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << p << " not in: " << msg;
}

// --- Valid ranges (README "Valid ranges") ------------------------------------

TEST(SiteRanges, AbsurdHeightIsRejectedAtItsLineInEitherUnit) {
  // 1e300 ft would give an infinite baseline; it never gets that far.
  std::string text = With("height = 1280\n", "height = 1e300\n");
  ExpectErrorAt(text, "1e300", {"'Box B'", "key 'height'", "1e+300 ft", "-500", "10000 m"});
  ExpectErrorAt(With("height = 365.5", "height = 10000.5"), "10000.5",
                {"'Box A'", "key 'height'", "m"});
  ExpectErrorAt(With("height = 365.5", "height = -600"), "-600", {"'Box A'", "key 'height'"});
  // The range is in metres: 32800 ft (9997 m) is a survey point, 32900 ft is not.
  EXPECT_EQ(ErrorOf(With("height = 1200.0", "height = 32800")), "no error");
  ExpectErrorAt(With("height = 1200.0", "height = 32900"), "32900", {"'Mid'", "key 'height'"});
}

TEST(SiteRanges, NanAndInfinityLiteralsAreRejectedNamingTheKey) {
  // TOML has nan and inf literals; no key of a site takes one.
  ExpectErrorAt(With("lat_deg = 35.41", "lat_deg = nan"), "= nan",
                {"'North end'", "key 'lat_deg'", "finite"});
  ExpectErrorAt(With("height = 1263", "height = inf"), "= inf",
                {"'South end'", "key 'height'", "finite"});
  ExpectErrorAt(With("focal_length_mm = 43.66", "focal_length_mm = -inf"), "-inf",
                {"[[camera]] #2 'b'", "key 'focal_length_mm'", "finite"});
  ExpectErrorAt(With("geoid_separation_m = -27.5", "geoid_separation_m = +nan"), "+nan",
                {"[site]", "geoid_separation_m", "finite"});
  ExpectErrorAt(With("aim_v_px = 440.5", "aim_v_px = nan"), "= nan", {"'b'", "aim_v_px"});
}

TEST(SiteRanges, CoordinatesAndGeoidSeparation) {
  ExpectErrorAt(With("lat_deg = 35.40\nlon_deg = -97.599", "lat_deg = 90.5\nlon_deg = -97.599"),
                "90.5", {"'Box A'", "key 'lat_deg'", "[-90, 90]"});
  ExpectErrorAt(With("lon_deg = -97.599", "lon_deg = -180.25"), "-180.25",
                {"'Box A'", "key 'lon_deg'", "[-180, 180]"});
  ExpectErrorAt(With("geoid_separation_m = -27.5", "geoid_separation_m = 150.5"), "150.5",
                {"[site]", "geoid_separation_m", "120"});
}

TEST(SiteRanges, ImageSizeAndLens) {
  ExpectErrorAt(With("image_width = 640", "image_width = 100000"), "100000",
                {"[[camera]] 'a'", "key 'image_width'", "[16, 16384]"});
  ExpectErrorAt(With("image_height = 480", "image_height = 8"), "image_height = 8\n",
                {"'a'", "key 'image_height'", "[16, 16384]"});
  // Beyond an int: refused by the reader, still at its line.
  ExpectErrorAt(With("image_height = 480", "image_height = 100000000000"), "100000000000",
                {"'a'", "'image_height'", "out of range"});
  ExpectErrorAt(With("pixel_pitch_um = 5.0", "pixel_pitch_um = 0.01"), "0.01",
                {"'a'", "key 'pixel_pitch_um'"});
  ExpectErrorAt(With("focal_length_mm = 41.67", "focal_length_mm = 1e6"), "1e6",
                {"'a'", "key 'focal_length_mm'", "[1, 2000] mm"});
  ExpectErrorAt(With("pixel_noise_px = 0.25", "pixel_noise_px = 0"), "pixel_noise_px = 0",
                {"'b'", "key 'pixel_noise_px'"});
  ExpectErrorAt(With("mount_height_m = 1.5", "mount_height_m = 1e5"), "1e5",
                {"'b'", "key 'mount_height_m'"});
  // The aim pixel lies inside the image.
  ExpectErrorAt(With("aim_u_px = 320", "aim_u_px = 640"), "aim_u_px = 640",
                {"'b'", "key 'aim_u_px'", "[-0.5, 639.5]"});
}

TEST(SiteRanges, RunwayEndsMustBeAPlausibleRunwayApart) {
  // A departure end at the antipode of the start (35.41 N 97.60 W).
  std::string text = With("lat_deg = 35.38\nlon_deg = -97.60", "lat_deg = -35.41\nlon_deg = 82.40");
  const std::string msg = ErrorOf(text);
  const std::string where =
      "kokc.toml:" + std::to_string(LineOf(text, "departure_end = \"South end\"")) + ":";
  EXPECT_EQ(msg.rfind(where, 0), 0u) << msg;
  EXPECT_NE(msg.find("[runway]"), std::string::npos) << msg;
  EXPECT_NE(msg.find("apart"), std::string::npos) << msg;
  EXPECT_NE(msg.find("6000 m"), std::string::npos) << msg;
  // Too long (11 km) and the same point twice.
  ExpectError(With("lat_deg = 35.38\nlon_deg = -97.60", "lat_deg = 35.31\nlon_deg = -97.60"),
              {"[runway]", "apart"});
  ExpectError(With("departure_end = \"South end\"", "departure_end = \"North end\""),
              {"[runway]", "0.0 m apart"});
  // Ends 3.3 km apart whose heights differ by 1 km: a unit or datum slip.
  ExpectError(With("height = 1263\n", "height = 4600\n"), {"[runway]", "slope"});
}

TEST(SiteRanges, PointsLieNearTheOriginAndTheBaselineIsPlausible) {
  // A camera box typed with the wrong longitude sign, 177 degrees away.
  ExpectErrorAt(With("lon_deg = -97.599", "lon_deg = 97.599"), "lat_deg = 35.40\nlon_deg = 97.599",
                {"[[point]] 'Box A'", "km from the origin 'Mid'"});
  // Both cameras on one box at the same height: no baseline.
  const std::string stacked = With("point = \"Box B\"", "point = \"Box A\"");
  ExpectErrorAt(With("mount_height_m = 1.5", "mount_height_m = 0.0", stacked),
                "point = \"Box A\"\naim_point = \"South end\"\nmount_height_m",
                {"[[camera]] 'a' and 'b'", "baseline", "0.000 m"});
  // One above the other, 1.5 m apart, is a (short) baseline.
  EXPECT_EQ(ErrorOf(stacked), "no error");
}

TEST(SiteRanges, ValidateAppliesTheSameRangesToASiteBuiltInMemory) {
  Site s = SiteFromToml(kBase, "test.toml");
  s.points[1].height.value = 1e300;
  EXPECT_NE(s.Validate().find("'height'"), std::string::npos) << s.Validate();
  s = SiteFromToml(kBase, "test.toml");
  s.cameras[0].image_width = 100000;
  EXPECT_NE(s.Validate().find("image_width"), std::string::npos) << s.Validate();
  s = SiteFromToml(kBase, "test.toml");
  s.geoid_separation_m = std::nan("");
  EXPECT_NE(s.Validate().find("geoid_separation_m"), std::string::npos) << s.Validate();
  s = SiteFromToml(kBase, "test.toml");
  s.points[4].lla = {-35.41, 82.40, 0.0};  // the DER at the start's antipode
  EXPECT_NE(s.Validate().find("apart"), std::string::npos) << s.Validate();
  EXPECT_THROW(ComputeInstallationGeometry(s), ConfigError);
}

TEST(Site, SyntaxErrorsGiveFileAndLine) {
  const std::string text = With("height = 365.5", "height = 365.5.5");
  const std::string msg = ErrorOf(text);
  const std::string where = "kokc.toml:" + std::to_string(LineOf(text, "365.5.5")) + ":";
  EXPECT_EQ(msg.rfind(where, 0), 0u) << msg;
  EXPECT_NE(msg.find("TOML"), std::string::npos) << msg;
}

TEST(Site, ValidateCatchesProgrammaticChanges) {
  Site s = SiteFromToml(kBase, "test.toml");
  EXPECT_EQ(s.Validate(), "");
  s.cameras[0].pixel_pitch_um = 0;
  EXPECT_NE(s.Validate().find("pixel_pitch_um"), std::string::npos) << s.Validate();
  EXPECT_EQ(s.Validate().rfind("test.toml", 0), 0u);
  EXPECT_THROW(ComputeInstallationGeometry(s), ConfigError);
}

TEST(Site, LoadSiteReadsFilesAndNamesMissingOnes) {
  const testing::TempDir dir;
  const std::string path = dir.Write("site.toml", kBase);
  EXPECT_EQ(LoadSite(path).source, path);
  try {
    LoadSite(path + ".missing");
    ADD_FAILURE() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("site.toml.missing"), std::string::npos) << e.what();
  }
  const std::string bad = dir.Write("bad.toml", With("focal_length_mm = 41.67", "focal_mm = 4"));
  try {
    LoadSite(bad);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {  // ConfigError is an InputError
    EXPECT_NE(std::string(e.what()).find("bad.toml"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("focal_mm"), std::string::npos) << e.what();
  }
}

TEST(Site, GeometryWithoutAimPointLooksDownTheRunway) {
  const Site s = SiteFromToml(With("aim_point = \"South end\"\n", ""), "test.toml");
  const InstallationGeometry g = ComputeInstallationGeometry(s);
  const geo::RunwayFrame runway = s.Runway();
  EXPECT_NEAR((g.cameras[0].axis_enu - runway.along_unit_enu()).norm(), 0.0, 1e-12);
  EXPECT_NEAR(g.cameras[0].toe_in_deg, 0.0, 1e-9);
  // Mounted 1.5 m above its box, camera b sits 1.5 m higher in ENU.
  const Eigen::Vector3d box_b = s.Frame().EnuFromLla(s.Point("Box B").lla);
  EXPECT_NEAR(g.cameras[1].position_enu_m.z() - box_b.z(), 1.5, 1e-6);
}

}  // namespace
}  // namespace deptrack::site

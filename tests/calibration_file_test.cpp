// Calibration file: bit-exact save → load, and a clear InputError naming the
// file and key for every kind of malformed file.
#include "deptrack/camera/calibration_file.hpp"

#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <random>
#include <string>

#include "deptrack/core/error.hpp"
#include "support/camera_harness.hpp"
#include "support/support.hpp"

namespace deptrack::camera {
namespace {

constexpr const char* kSource = "calib/master.toml";

// Bitwise equality, so -0.0 ≠ 0.0 and the last ulp counts.
bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

#define EXPECT_SAME_BITS(a, b) \
  EXPECT_TRUE(SameBits((a), (b))) << #a << " = " << (a) << " vs " << (b)

CameraCalibration RandomCalibration(uint64_t seed) {
  std::mt19937_64 rng(seed);
  // Full 53-bit mantissas: a decimal writer that loses a digit shows up.
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const camera::Pinhole cam = deptrack::testing::RandomKokcCamera(seed, {.distortion = true});
  CameraCalibration cal;
  cal.name = "master \"box\" \\ ünïcode\ttab";
  cal.image = {640, 480};
  cal.frame_origin = {35.402724275 + unit(rng) * 1e-6, -97.6049097167 - unit(rng) * 1e-6,
                      364.5769 + unit(rng)};
  cal.preferred = seed % 2 ? ModelKind::kDlt : ModelKind::kPinhole;
  cal.pinhole = cam.params();
  cal.dlt = Dlt::FromPinhole(cam).matrix();
  cal.sigma = {{"east_m", unit(rng)}, {"yaw_deg", unit(rng) * 1e-3},
               {"focal_px", 12.5},    {"k2", unit(rng) * 1e-9},
               {"c11", unit(rng)},    {"c33", 1e-300}};
  cal.fit = {static_cast<int>(rng() % 10000),
             static_cast<int>(rng() % 100),
             unit(rng),
             unit(rng),
             10 * unit(rng),
             unit(rng) - 0.5,
             unit(rng) * 1e-3,
             "degenerate: points nearly collinear\n(single straight departure)"};
  cal.provenance = {"2013-07-26T18:02:11.123456789Z",
                    "deptrack 0.1.0 calibrate",
                    "dlt-linear+pinhole-ceres(huber 2px)",
                    {"flights/0726a.csv", "truth/0726 a.gps", "C:\\data\\x.csv"}};
  return cal;
}

void ExpectSame(const CameraCalibration& a, const CameraCalibration& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.image.width, b.image.width);
  EXPECT_EQ(a.image.height, b.image.height);
  EXPECT_SAME_BITS(a.frame_origin.lat_deg, b.frame_origin.lat_deg);
  EXPECT_SAME_BITS(a.frame_origin.lon_deg, b.frame_origin.lon_deg);
  EXPECT_SAME_BITS(a.frame_origin.h_ellipsoid_m, b.frame_origin.h_ellipsoid_m);
  EXPECT_EQ(a.preferred, b.preferred);
  ASSERT_EQ(a.pinhole.has_value(), b.pinhole.has_value());
  if (a.pinhole) {
    for (int i = 0; i < 3; ++i)
      EXPECT_SAME_BITS(a.pinhole->position_enu_m(i), b.pinhole->position_enu_m(i));
    EXPECT_SAME_BITS(a.pinhole->attitude.yaw_deg, b.pinhole->attitude.yaw_deg);
    EXPECT_SAME_BITS(a.pinhole->attitude.pitch_deg, b.pinhole->attitude.pitch_deg);
    EXPECT_SAME_BITS(a.pinhole->attitude.roll_deg, b.pinhole->attitude.roll_deg);
    EXPECT_SAME_BITS(a.pinhole->focal_px, b.pinhole->focal_px);
    EXPECT_SAME_BITS(a.pinhole->principal_point_px.x(), b.pinhole->principal_point_px.x());
    EXPECT_SAME_BITS(a.pinhole->principal_point_px.y(), b.pinhole->principal_point_px.y());
    EXPECT_SAME_BITS(a.pinhole->k1, b.pinhole->k1);
    EXPECT_SAME_BITS(a.pinhole->k2, b.pinhole->k2);
  }
  ASSERT_EQ(a.dlt.has_value(), b.dlt.has_value());
  if (a.dlt) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) EXPECT_SAME_BITS((*a.dlt)(r, c), (*b.dlt)(r, c));
    }
  }
  ASSERT_EQ(a.sigma.size(), b.sigma.size());
  for (const auto& [k, v] : a.sigma) {
    ASSERT_TRUE(b.sigma.count(k)) << k;
    EXPECT_SAME_BITS(v, b.sigma.at(k));
  }
  EXPECT_EQ(a.fit.n_points, b.fit.n_points);
  EXPECT_EQ(a.fit.n_outliers, b.fit.n_outliers);
  EXPECT_SAME_BITS(a.fit.rms_px, b.fit.rms_px);
  EXPECT_SAME_BITS(a.fit.median_px, b.fit.median_px);
  EXPECT_SAME_BITS(a.fit.max_px, b.fit.max_px);
  EXPECT_SAME_BITS(a.fit.clock_offset_s, b.fit.clock_offset_s);
  EXPECT_SAME_BITS(a.fit.clock_offset_sigma_s, b.fit.clock_offset_sigma_s);
  EXPECT_EQ(a.fit.diagnosis, b.fit.diagnosis);
  EXPECT_EQ(a.provenance.created_utc, b.provenance.created_utc);
  EXPECT_EQ(a.provenance.tool, b.provenance.tool);
  EXPECT_EQ(a.provenance.method, b.provenance.method);
  EXPECT_EQ(a.provenance.inputs, b.provenance.inputs);
}

TEST(CalibrationFileTest, SaveLoadRoundTripIsBitExact) {
  const deptrack::testing::TempDir dir;
  for (uint64_t seed = 1; seed <= 50; ++seed) {
    const CameraCalibration cal = RandomCalibration(seed);
    const std::string path = (dir.path() / ("cal" + std::to_string(seed) + ".toml")).string();
    SaveCalibration(path, cal);
    EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
    const CameraCalibration back = LoadCalibration(path);
    ExpectSame(cal, back);
    // Writing what was read gives the same text.
    EXPECT_EQ(CalibrationToToml(back), deptrack::testing::ReadFile(path));
  }
}

TEST(CalibrationFileTest, AwkwardDoublesRoundTrip) {
  CameraCalibration cal = RandomCalibration(2);
  const double awkward[] = {-0.0,
                            0.1,
                            1.0 / 3.0,
                            100.0,
                            -1e22,
                            1e-300,
                            std::numeric_limits<double>::denorm_min(),
                            std::numeric_limits<double>::max(),
                            -std::numeric_limits<double>::min(),
                            std::nextafter(1.0, 2.0)};
  for (const double v : awkward) {
    cal.pinhole->k1 = v;  // any finite number
    // The clock offset has a valid range (±1 day): the awkward values in it.
    const bool offset_valid = std::abs(v) <= 86400.0;
    if (offset_valid) cal.fit.clock_offset_s = v;
    const CameraCalibration back = CalibrationFromToml(CalibrationToToml(cal), kSource);
    EXPECT_SAME_BITS(back.pinhole->k1, v);
    if (offset_valid) {
      EXPECT_SAME_BITS(back.fit.clock_offset_s, v);
    }
  }
}

TEST(CalibrationFileTest, OptionalTablesMayBeAbsentAndIntegersReadAsReals) {
  const std::string text = R"(
[camera]
name = "remote"
image_width = 640
image_height = 480
preferred_model = "pinhole"

[frame]
origin_lat_deg = 35
origin_lon_deg = -97.6
origin_h_ellipsoid_m = 364

[pinhole]
east_m = -71
north_m = 1
up_m = -1
yaw_deg = 183
pitch_deg = 0
roll_deg = 0
focal_px = 8330
cx_px = 320
cy_px = 240
k1 = 0
k2 = 0

[provenance]
created_utc = "2013-07-26T18:02:11Z"
tool = "hand"
method = "survey"
inputs = []
)";
  const CameraCalibration cal = CalibrationFromToml(text, kSource);
  EXPECT_FALSE(cal.dlt.has_value());
  EXPECT_TRUE(cal.sigma.empty());
  EXPECT_EQ(cal.fit.n_points, 0);
  EXPECT_EQ(cal.pinhole->focal_px, 8330.0);
  EXPECT_EQ(cal.frame_origin.lat_deg, 35.0);
  const auto cam = cal.MakeCamera();
  const Pinhole direct(*cal.pinhole);
  const Eigen::Vector3d p(0.0, -1500.0, 30.0);
  EXPECT_EQ(*cam->Project(p), *direct.Project(p));
}

TEST(CalibrationFileTest, MakeCameraBuildsThePreferredModel) {
  CameraCalibration cal = RandomCalibration(4);
  std::mt19937_64 rng(4);
  cal.preferred = ModelKind::kPinhole;
  const Pinhole pinhole(*cal.pinhole);
  const Eigen::Vector3d p = deptrack::testing::RandomPointInFront(pinhole, rng, 500, 5000);
  EXPECT_EQ(*cal.MakeCamera()->Project(p), *pinhole.Project(p));
  cal.preferred = ModelKind::kDlt;
  EXPECT_EQ(*cal.MakeCamera()->Project(p), *Dlt(*cal.dlt).Project(p));
  cal.dlt.reset();
  EXPECT_THROW(cal.MakeCamera(), InputError);
  cal.preferred = ModelKind::kPinhole;
  cal.pinhole.reset();
  EXPECT_THROW(cal.MakeCamera(), InputError);
}

// ---------------------------------------------------------------- malformed

// The valid text of RandomCalibration(seed), to be damaged.
std::string ValidText() { return CalibrationToToml(RandomCalibration(6)); }

// Replaces the line that starts with `prefix` by `line` ("" deletes it).
std::string ReplaceLine(const std::string& text, const std::string& prefix,
                        const std::string& line) {
  const size_t at = text.find("\n" + prefix);
  EXPECT_NE(at, std::string::npos) << prefix;
  if (at == std::string::npos) return text;
  const size_t end = text.find('\n', at + 1);
  return text.substr(0, at + 1) + line + (line.empty() ? "" : "\n") + text.substr(end + 1);
}

// Removes a whole table: its header up to the next blank line.
std::string RemoveTable(const std::string& text, const std::string& header) {
  const size_t at = text.find(header);
  EXPECT_NE(at, std::string::npos) << header;
  if (at == std::string::npos) return text;
  const size_t end = text.find("\n\n", at);
  return text.substr(0, at) + (end == std::string::npos ? "" : text.substr(end + 2));
}

struct Malformed {
  std::string what;
  std::string text;
  std::string must_name;  // the key (or table) the message must name
};

std::vector<Malformed> MalformedCases() {
  const std::string v = ValidText();
  return {
      {"unknown key", ReplaceLine(v, "focal_px", "focal_mm = 41.7"), "pinhole.focal_mm"},
      {"unknown table", v + "\n[lens]\nmodel = \"x\"\n", "lens"},
      {"unknown sigma name", ReplaceLine(v, "c11 =", "c34 = 0.1"), "sigma.c34"},
      {"missing key", ReplaceLine(v, "cy_px", ""), "pinhole.cy_px"},
      {"missing fit key", ReplaceLine(v, "diagnosis", ""), "fit.diagnosis"},
      {"missing camera table", RemoveTable(v, "[camera]"), "[camera]"},
      {"missing provenance table", RemoveTable(v, "[provenance]"), "[provenance]"},
      {"string for number", ReplaceLine(v, "focal_px", "focal_px = \"8330\""), "pinhole.focal_px"},
      {"float for integer", ReplaceLine(v, "image_width", "image_width = 640.0"),
       "camera.image_width"},
      {"number for string", ReplaceLine(v, "name", "name = 5"), "camera.name"},
      {"scalar for row", ReplaceLine(v, "row1", "row1 = 3.0"), "dlt.row1"},
      {"short row", ReplaceLine(v, "row2", "row2 = [1.0, 2.0, 3.0]"), "dlt.row2"},
      {"string in row", ReplaceLine(v, "row1", "row1 = [1.0, 2.0, \"x\", 4.0]"), "dlt.row1[2]"},
      {"number for table", "frame = 3\n" + RemoveTable(v, "[frame]"), "frame"},
      {"inputs not array", ReplaceLine(v, "inputs", "inputs = \"a.csv\""), "provenance.inputs"},
      {"input not string", ReplaceLine(v, "inputs", "inputs = [\"a.csv\", 3]"),
       "provenance.inputs[1]"},
      {"nan", ReplaceLine(v, "k1", "k1 = nan"), "pinhole.k1"},
      {"inf", ReplaceLine(v, "rms_px", "rms_px = inf"), "fit.rms_px"},
      {"inf in row", ReplaceLine(v, "row3", "row3 = [0.1, -inf, 0.2, 1.0]"), "dlt.row3[1]"},
      {"nan sigma", ReplaceLine(v, "c33 =", "c33 = nan"), "sigma.c33"},
      {"c34 not 1", ReplaceLine(v, "row3", "row3 = [0.1, 0.2, 0.3, 1.0000000000000002]"),
       "dlt.row3"},
      {"c34 is 2", ReplaceLine(v, "row3", "row3 = [0.1, 0.2, 0.3, 2.0]"), "dlt.row3"},
      {"singular dlt",
       ReplaceLine(ReplaceLine(ReplaceLine(v, "row1", "row1 = [1.0, 1.0, 1.0, 1.0]"), "row2",
                               "row2 = [1.0, 1.0, 1.0, 1.0]"),
                   "row3", "row3 = [1.0, 1.0, 1.0, 1.0]"),
       "dlt"},
      {"preferred model absent", RemoveTable(v, "[pinhole]"), "camera.preferred_model"},
      {"preferred model unknown", ReplaceLine(v, "preferred_model", "preferred_model = \"opencv\""),
       "camera.preferred_model"},
      {"negative focal", ReplaceLine(v, "focal_px =", "focal_px = -8330.0"), "pinhole.focal_px"},
      {"latitude out of range", ReplaceLine(v, "origin_lat_deg", "origin_lat_deg = 91.0"),
       "frame.origin_lat_deg"},
      {"zero height", ReplaceLine(v, "image_height", "image_height = 0"), "camera.image_height"},
      // Valid ranges (README "Valid ranges").
      {"huge image", ReplaceLine(v, "image_width", "image_width = 100000"), "camera.image_width"},
      {"tiny image", ReplaceLine(v, "image_height", "image_height = 8"), "camera.image_height"},
      {"origin height 1e300",
       ReplaceLine(v, "origin_h_ellipsoid_m", "origin_h_ellipsoid_m = 1e300"),
       "frame.origin_h_ellipsoid_m"},
      {"camera 1000 km away", ReplaceLine(v, "north_m", "north_m = 1e6"), "pinhole.north_m"},
      {"pitch beyond vertical", ReplaceLine(v, "pitch_deg", "pitch_deg = 95.0"),
       "pinhole.pitch_deg"},
      {"absurd focal", ReplaceLine(v, "focal_px =", "focal_px = 1e9"), "pinhole.focal_px"},
      {"principal point outside", ReplaceLine(v, "cx_px", "cx_px = 640.0"), "pinhole.cx_px"},
      {"principal point above", ReplaceLine(v, "cy_px", "cy_px = -3.0"), "pinhole.cy_px"},
      {"clock offset 1e18 s", ReplaceLine(v, "clock_offset_s", "clock_offset_s = 1e18"),
       "fit.clock_offset_s"},
      {"clock offset nan", ReplaceLine(v, "clock_offset_s", "clock_offset_s = nan"),
       "fit.clock_offset_s"},
      {"negative count", ReplaceLine(v, "n_points", "n_points = -1"), "fit.n_points"},
      {"negative sigma", ReplaceLine(v, "east_m = 0", "east_m = -0.5"), "sigma.east_m"},
      {"bad date", ReplaceLine(v, "created_utc", "created_utc = \"yesterday\""),
       "provenance.created_utc"},
      {"time of day only", ReplaceLine(v, "created_utc", "created_utc = \"18:02:11\""),
       "provenance.created_utc"},
      {"syntax error", ReplaceLine(v, "tool", "tool = \"unterminated"), kSource},
  };
}

TEST(CalibrationFileTest, EveryMalformedFileNamesFileAndKey) {
  for (const Malformed& c : MalformedCases()) {
    SCOPED_TRACE(c.what);
    try {
      CalibrationFromToml(c.text, kSource);
      ADD_FAILURE() << "accepted: " << c.what << "\n" << c.text;
    } catch (const InputError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(kSource), std::string::npos) << msg;
      EXPECT_NE(msg.find(c.must_name), std::string::npos)
          << "expected '" << c.must_name << "' in: " << msg;
      // Every key-level problem carries the line it is on.
      const size_t at = msg.find(std::string(kSource) + ":");
      const bool has_line =
          at != std::string::npos && at + std::strlen(kSource) + 1 < msg.size() &&
          std::isdigit(static_cast<unsigned char>(msg[at + std::strlen(kSource) + 1]));
      EXPECT_TRUE(has_line || c.must_name.front() == '[') << msg;
    }
  }
}

TEST(CalibrationFileTest, LoadNamesTheFileOnDisk) {
  const deptrack::testing::TempDir dir;
  const std::string path = dir.Write("bad.toml", ReplaceLine(ValidText(), "k2", "k2 = \"big\""));
  try {
    LoadCalibration(path);
    FAIL() << "accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("pinhole.k2"), std::string::npos) << e.what();
  }
  const std::string missing = (dir.path() / "absent.toml").string();
  try {
    LoadCalibration(missing);
    FAIL() << "accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
  }
}

TEST(CalibrationFileTest, SaveRefusesACalibrationItCouldNotReadBack) {
  const deptrack::testing::TempDir dir;
  const std::string path = (dir.path() / "nan.toml").string();
  CameraCalibration cal = RandomCalibration(8);
  cal.pinhole->k1 = std::numeric_limits<double>::quiet_NaN();
  try {
    SaveCalibration(path, cal);
    FAIL() << "saved a NaN";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("pinhole.k1"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(path));
  cal = RandomCalibration(8);
  (*cal.dlt)(2, 3) = 2.0;  // not normalised
  EXPECT_THROW(SaveCalibration(path, cal), InputError);
  cal = RandomCalibration(8);
  cal.provenance.created_utc.clear();
  EXPECT_THROW(SaveCalibration(path, cal), InputError);
}

// A calibration with a full [covariance] over three parameters and the
// clock offset, consistent with its [sigma].
CameraCalibration WithCovariance() {
  CameraCalibration cal = RandomCalibration(4);
  cal.preferred = ModelKind::kPinhole;
  Eigen::Matrix4d a;
  a << 0.3, 0.0, 0.0, 0.0, 0.1, 2e-3, 0.0, 0.0, -0.05, 1e-4, 1.5, 0.0, 0.0, 0.0, 0.0, 1e-3;
  const Eigen::Matrix4d c = a * a.transpose();
  cal.covariance.parameters = {"east_m", "yaw_deg", "focal_px", "clock_offset_s"};
  cal.covariance.matrix = c;
  cal.sigma = {{"east_m", std::sqrt(c(0, 0))},
               {"yaw_deg", std::sqrt(c(1, 1))},
               {"focal_px", std::sqrt(c(2, 2))}};
  cal.fit.clock_offset_sigma_s = std::sqrt(c(3, 3));
  return cal;
}

TEST(CalibrationFileTest, CovarianceRoundTripsBitExactAndFeedsTheModelCovariance) {
  const CameraCalibration cal = WithCovariance();
  const CameraCalibration back = CalibrationFromToml(CalibrationToToml(cal), "c.toml");
  ExpectSame(cal, back);
  ASSERT_EQ(back.covariance.parameters, cal.covariance.parameters);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c)
      EXPECT_SAME_BITS(back.covariance.matrix(r, c), cal.covariance.matrix(r, c));
  bool full = false;
  const Eigen::MatrixXd m = back.ModelCovarianceWithClock(&full);
  EXPECT_TRUE(full);
  ASSERT_EQ(m.rows(), 12);
  // east_m (0), yaw_deg (3), focal_px (6), clock (11).
  EXPECT_DOUBLE_EQ(m(0, 3), cal.covariance.matrix(0, 1));
  EXPECT_DOUBLE_EQ(m(3, 6), cal.covariance.matrix(1, 2));
  EXPECT_DOUBLE_EQ(m(11, 11), cal.covariance.matrix(3, 3));
  EXPECT_EQ(m(1, 1), 0.0);  // north_m: no σ anywhere
}

TEST(CalibrationFileTest, WithoutCovarianceTheSigmaDiagonalIsUsed) {
  CameraCalibration cal = WithCovariance();
  cal.covariance = {};
  const CameraCalibration back = CalibrationFromToml(CalibrationToToml(cal), "c.toml");
  EXPECT_TRUE(back.covariance.empty());
  bool full = true;
  const Eigen::MatrixXd m = back.ModelCovarianceWithClock(&full);
  EXPECT_FALSE(full);
  EXPECT_DOUBLE_EQ(m(0, 0), cal.sigma.at("east_m") * cal.sigma.at("east_m"));
  EXPECT_DOUBLE_EQ(m(3, 3), cal.sigma.at("yaw_deg") * cal.sigma.at("yaw_deg"));
  EXPECT_DOUBLE_EQ(m(11, 11), cal.fit.clock_offset_sigma_s * cal.fit.clock_offset_sigma_s);
  EXPECT_EQ(m(0, 3), 0.0);
}

TEST(CalibrationFileTest, BadCovarianceIsRefusedNamingTheKey) {
  const std::string v = CalibrationToToml(WithCovariance());
  const auto replace = [&](const std::string& from, const std::string& to) {
    std::string t = v;
    const size_t at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return at == std::string::npos ? t : t.replace(at, from.size(), to);
  };
  const size_t m0 = v.find("matrix = [\n  [") + std::strlen("matrix = [\n  [");
  const std::string first = v.substr(m0, v.find(',', m0) - m0);
  const struct {
    const char* what;
    std::string text;
    const char* must_name;
  } cases[] = {
      {"unknown name", replace("\"focal_px\", \"clock", "\"zoom\", \"clock"),
       "covariance.parameters"},
      {"duplicate name", replace("\"focal_px\", \"clock", "\"east_m\", \"clock"),
       "covariance.parameters"},
      {"too few rows", replace("matrix = [\n", "matrix = [\n  [1.0, 0.0, 0.0, 0.0],\n"),
       "covariance.matrix"},
      {"not a number", replace("matrix = [\n  [" + first, "matrix = [\n  [\"x\""),
       "covariance.matrix[0][0]"},
      {"sigma disagrees", replace("matrix = [\n  [" + first, "matrix = [\n  [0.5"),
       "covariance.matrix"},
      {"not symmetric",
       replace("matrix = [\n  [" + first + ", ", "matrix = [\n  [" + first + ", 0.5, "),
       "covariance.matrix"},
      {"missing matrix", replace("matrix = [", "matrixx = ["), "covariance.matrixx"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.what);
    try {
      CalibrationFromToml(c.text, kSource);
      ADD_FAILURE() << "accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(kSource), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.must_name), std::string::npos) << e.what();
    }
  }
  // Not positive semi-definite: correlation beyond ±1 between east and yaw.
  CameraCalibration cal = WithCovariance();
  const double s01 = std::sqrt(cal.covariance.matrix(0, 0) * cal.covariance.matrix(1, 1));
  cal.covariance.matrix(0, 1) = cal.covariance.matrix(1, 0) = 1.5 * s01;
  try {
    CalibrationToToml(cal);
    FAIL() << "wrote a non-PSD covariance";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("positive semi-definite"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace deptrack::camera

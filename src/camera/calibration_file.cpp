// The camera calibration file (TOML): reading with toml++, writing by hand so
// the key order is fixed and every double is written in its shortest
// round-trip form (save → load is bit-exact).
//
// ---------------------------------------------------------------- layout
// One file per camera. Every key shown is required in its table; [pinhole]
// and [dlt] are each optional but the one named by preferred_model must be
// there; [sigma] and [fit] are optional tables. Unknown tables or keys,
// wrong types and non-finite numbers are errors naming the file, line and
// key. Integers are accepted where a real number is expected.
//
//   [camera]
//   name = "master"               # non-empty
//   image_width = 640             # pixels, integer 16 ... 16384
//   image_height = 480            # pixels, integer 16 ... 16384
//   preferred_model = "pinhole"   # "pinhole" or "dlt": the model triangulation uses
//
//   [frame]                       # origin of the local ENU frame both models live in
//   origin_lat_deg = 35.40272     # WGS-84 degrees, [-90, 90]
//   origin_lon_deg = -97.60571    # WGS-84 degrees, [-180, 180]
//   origin_h_ellipsoid_m = 363.9  # metres above the WGS-84 ellipsoid (not MSL), -650 ... 10150
//
//   [pinhole]                     # physical model (camera.hpp has the equations)
//   east_m = 74.06                # camera centre, ENU metres, each within ±50 km
//   north_m = 1.17
//   up_m = -0.57
//   yaw_deg = 183.2               # optical axis azimuth, clockwise from true north, ±360
//   pitch_deg = 0.3               # optical axis elevation above the horizontal, ±90
//   roll_deg = 0.0                # about the optical axis, clockwise seen from behind, ±360
//   focal_px = 8330.0             # 10 ... 4e6
//   cx_px = 319.5                 # principal point, inside the image [-0.5, width - 0.5];
//                                 # (0,0) is the top-left pixel's centre
//   cy_px = 239.5
//   k1 = 0.0                      # radial distortion on normalised coordinates
//   k2 = 0.0
//
//   [dlt]                         # 11-parameter DLT, ENU metres → pixels
//   row1 = [c11, c12, c13, c14]
//   row2 = [c21, c22, c23, c24]
//   row3 = [c31, c32, c33, 1.0]   # c34 must be exactly 1
//
//   [sigma]                       # one-sigma uncertainties, same units as the
//   focal_px = 12.5               # parameters; names: east_m north_m up_m yaw_deg
//   c11 = 0.002                   # pitch_deg roll_deg focal_px cx_px cy_px k1 k2
//                                 # c11..c14 c21..c24 c31..c33; values >= 0
//
//   [fit]                         # statistics of the fit (absent: not fitted)
//   n_points = 412                # observations used, integer >= 0
//   n_outliers = 3                # observations flagged and excluded, integer >= 0
//   rms_px = 0.41                 # reprojection residual over inliers, >= 0
//   median_px = 0.33
//   max_px = 1.52
//   clock_offset_s = 0.034        # video stamp + offset = GPS time, within ±86400 s
//   clock_offset_sigma_s = 0.002  # 0 when the offset was not estimated, 0 ... 86400
//
//   [covariance]                  # optional: full covariance of the fitted parameters
//   parameters = ["east_m", ...]  # [sigma] names and "clock_offset_s", each once
//   matrix = [[...], ...]         # n rows of n numbers, symmetric, positive semi-definite,
//                                 # sqrt of its diagonal equal to [sigma] (rel. 1e-6)
//   diagnosis = "well conditioned: 3 flights, turns span 12 deg"
//
//   [provenance]
//   created_utc = "2013-07-26T18:02:11.000000000Z"   # ISO 8601 UTC with date
//   tool = "deptrack 0.1.0 calibrate"
//   method = "dlt-linear+pinhole-ceres(huber 2px)"
//   inputs = ["flights/0726a.csv", "truth/0726a.gps"]
// ---------------------------------------------------------------------

#include "deptrack/camera/calibration_file.hpp"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "core/toml_names.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/core/time.hpp"

namespace deptrack::camera {
namespace {

constexpr std::array<std::string_view, 11> kPinholeKeys = {
    "east_m",   "north_m", "up_m",  "yaw_deg", "pitch_deg", "roll_deg",
    "focal_px", "cx_px",   "cy_px", "k1",      "k2"};
// The pinhole's parameters in kPinholeKeys order.
std::array<double, 11> PinholeValues(const PinholeParams& p) {
  return {p.position_enu_m.x(),
          p.position_enu_m.y(),
          p.position_enu_m.z(),
          p.attitude.yaw_deg,
          p.attitude.pitch_deg,
          p.attitude.roll_deg,
          p.focal_px,
          p.principal_point_px.x(),
          p.principal_point_px.y(),
          p.k1,
          p.k2};
}

constexpr std::array<std::string_view, 11> kDltNames = {"c11", "c12", "c13", "c14", "c21", "c22",
                                                        "c23", "c24", "c31", "c32", "c33"};

bool IsSigmaName(std::string_view name) {
  return std::find(kPinholeKeys.begin(), kPinholeKeys.end(), name) != kPinholeKeys.end() ||
         std::find(kDltNames.begin(), kDltNames.end(), name) != kDltNames.end();
}

// Relative tolerances of the [covariance] checks: symmetry, positive
// semi-definiteness (smallest eigenvalue over the largest) and agreement of
// its diagonal with [sigma].
constexpr double kCovSymmetryTol = 1e-9;
constexpr double kCovPsdTol = 1e-9;
constexpr double kCovSigmaTol = 1e-6;

std::string ModelName(ModelKind k) { return k == ModelKind::kPinhole ? "pinhole" : "dlt"; }

// Valid ranges (README "Valid ranges"): the site file's image sizes, a
// frame origin at a survey point's height (-500 m ... 10 km, either datum,
// with |N| <= 120 m), a camera within 50 km of its origin, a focal length
// that 1 mm ... 2 m lenses on 0.5 ... 100 um pixels give, the principal
// point inside the image, clock offsets within a day.
constexpr int kImageMinPx = 16;
constexpr int kImageMaxPx = 16384;
constexpr double kOriginHeightMinM = -650.0;
constexpr double kOriginHeightMaxM = 10150.0;
constexpr double kMaxPositionM = 50000.0;
constexpr double kFocalMinPx = 10.0;
constexpr double kFocalMaxPx = 4e6;
constexpr double kMaxYawRollDeg = 360.0;
constexpr double kMaxPitchDeg = 90.0;
constexpr double kMaxClockOffsetS = 86400.0;

// A problem with one key of a calibration, before it is tied to a file.
struct Problem {
  std::string key;  // dotted: "pinhole.focal_px"
  std::string message;
};

// The rules every calibration obeys, in memory and on disk. Returns the
// first broken one.
std::optional<Problem> Check(const CameraCalibration& cal) {
  auto finite = [](double v) { return std::isfinite(v); };
  if (cal.name.empty()) return Problem{"camera.name", "must not be empty"};
  for (const auto& [key, v] : {std::pair<const char*, int>{"camera.image_width", cal.image.width},
                               {"camera.image_height", cal.image.height}}) {
    if (v < kImageMinPx || v > kImageMaxPx) {
      return Problem{key,
                     fmt::format("= {} must be in [{}, {}] pixels", v, kImageMinPx, kImageMaxPx)};
    }
  }
  const geo::Lla& o = cal.frame_origin;
  if (!finite(o.lat_deg) || std::abs(o.lat_deg) > 90.0) {
    return Problem{"frame.origin_lat_deg", "must be a latitude in [-90, 90] degrees"};
  }
  if (!finite(o.lon_deg) || std::abs(o.lon_deg) > 180.0) {
    return Problem{"frame.origin_lon_deg", "must be a longitude in [-180, 180] degrees"};
  }
  if (!(o.h_ellipsoid_m >= kOriginHeightMinM && o.h_ellipsoid_m <= kOriginHeightMaxM)) {
    return Problem{"frame.origin_h_ellipsoid_m",
                   fmt::format("= {} must be in [{}, {}] metres above the ellipsoid",
                               o.h_ellipsoid_m, kOriginHeightMinM, kOriginHeightMaxM)};
  }
  if (cal.pinhole) {
    const PinholeParams& p = *cal.pinhole;
    const std::array<double, 11> v = PinholeValues(p);
    for (size_t i = 0; i < v.size(); ++i) {
      if (!finite(v[i]))
        return Problem{"pinhole." + std::string(kPinholeKeys[i]), "must be finite"};
    }
    for (int i = 0; i < 3; ++i) {
      if (!(std::abs(v[static_cast<size_t>(i)]) <= kMaxPositionM)) {
        return Problem{"pinhole." + std::string(kPinholeKeys[static_cast<size_t>(i)]),
                       fmt::format("= {} must be within ±{} m of the frame origin",
                                   v[static_cast<size_t>(i)], kMaxPositionM)};
      }
    }
    if (!(std::abs(p.attitude.yaw_deg) <= kMaxYawRollDeg)) {
      return Problem{"pinhole.yaw_deg",
                     fmt::format("= {} must be in [-360, 360] degrees", p.attitude.yaw_deg)};
    }
    if (!(std::abs(p.attitude.pitch_deg) <= kMaxPitchDeg)) {
      return Problem{"pinhole.pitch_deg",
                     fmt::format("= {} must be in [-90, 90] degrees", p.attitude.pitch_deg)};
    }
    if (!(std::abs(p.attitude.roll_deg) <= kMaxYawRollDeg)) {
      return Problem{"pinhole.roll_deg",
                     fmt::format("= {} must be in [-360, 360] degrees", p.attitude.roll_deg)};
    }
    if (!(p.focal_px >= kFocalMinPx && p.focal_px <= kFocalMaxPx)) {
      return Problem{"pinhole.focal_px", fmt::format("= {} must be in [{}, {}] pixels", p.focal_px,
                                                     kFocalMinPx, kFocalMaxPx)};
    }
    // The principal point lies inside the image (pixel centres 0 ... W-1,
    // so the image spans -0.5 ... W-0.5).
    if (!(p.principal_point_px.x() >= -0.5 && p.principal_point_px.x() <= cal.image.width - 0.5)) {
      return Problem{"pinhole.cx_px",
                     fmt::format("= {} must lie inside the image, [-0.5, {}] pixels",
                                 p.principal_point_px.x(), cal.image.width - 0.5)};
    }
    if (!(p.principal_point_px.y() >= -0.5 && p.principal_point_px.y() <= cal.image.height - 0.5)) {
      return Problem{"pinhole.cy_px",
                     fmt::format("= {} must lie inside the image, [-0.5, {}] pixels",
                                 p.principal_point_px.y(), cal.image.height - 0.5)};
    }
  }
  if (cal.dlt) {
    const Eigen::Matrix<double, 3, 4>& m = *cal.dlt;
    for (int r = 0; r < 3; ++r) {
      if (!m.row(r).allFinite()) {
        return Problem{fmt::format("dlt.row{}", r + 1), "must hold finite numbers"};
      }
    }
    if (m(2, 3) != 1.0) {
      return Problem{"dlt.row3", fmt::format("last element (c34) must be exactly 1 (the "
                                             "normalisation c34 = 1), not {}",
                                             m(2, 3))};
    }
    try {
      Dlt{m};
    } catch (const std::invalid_argument& e) {
      return Problem{"dlt", e.what()};
    }
  }
  if (cal.preferred == ModelKind::kPinhole && !cal.pinhole) {
    return Problem{"camera.preferred_model", "is \"pinhole\" but there is no [pinhole] table"};
  }
  if (cal.preferred == ModelKind::kDlt && !cal.dlt) {
    return Problem{"camera.preferred_model", "is \"dlt\" but there is no [dlt] table"};
  }
  for (const auto& [name, value] : cal.sigma) {
    if (!IsSigmaName(name)) {
      return Problem{"sigma." + name,
                     "is not a parameter name (east_m north_m up_m yaw_deg pitch_deg roll_deg "
                     "focal_px cx_px cy_px k1 k2 c11..c14 c21..c24 c31..c33)"};
    }
    if (!finite(value) || value < 0.0) {
      return Problem{"sigma." + name, "must be a finite number >= 0"};
    }
  }
  if (const ParameterCovariance& c = cal.covariance; !c.empty()) {
    const auto n = static_cast<Eigen::Index>(c.parameters.size());
    for (size_t i = 0; i < c.parameters.size(); ++i) {
      const std::string& name = c.parameters[i];
      if (!IsCovarianceParameterName(name)) {
        return Problem{"covariance.parameters",
                       fmt::format("[{}] = \"{}\" is not a parameter name (east_m north_m up_m "
                                   "yaw_deg pitch_deg roll_deg focal_px cx_px cy_px k1 k2 "
                                   "c11..c14 c21..c24 c31..c33 clock_offset_s)",
                                   i, name)};
      }
      for (size_t j = 0; j < i; ++j) {
        if (c.parameters[j] == name) {
          return Problem{"covariance.parameters", fmt::format("names \"{}\" twice", name)};
        }
      }
    }
    if (c.matrix.rows() != n || c.matrix.cols() != n) {
      return Problem{"covariance.matrix",
                     fmt::format("must be {} rows of {} numbers (one per parameter), not {}x{}", n,
                                 n, c.matrix.rows(), c.matrix.cols())};
    }
    if (!c.matrix.allFinite()) return Problem{"covariance.matrix", "must be finite"};
    for (Eigen::Index i = 0; i < n; ++i) {
      if (c.matrix(i, i) < 0.0) {
        return Problem{"covariance.matrix",
                       fmt::format("has a negative variance {} for {}", c.matrix(i, i),
                                   c.parameters[static_cast<size_t>(i)])};
      }
      for (Eigen::Index j = 0; j < i; ++j) {
        const double scale = std::sqrt(c.matrix(i, i) * c.matrix(j, j));
        if (std::abs(c.matrix(i, j) - c.matrix(j, i)) > kCovSymmetryTol * scale + 1e-300) {
          return Problem{"covariance.matrix",
                         fmt::format("is not symmetric: row {} column {} is {} but row {} column "
                                     "{} is {}",
                                     i + 1, j + 1, c.matrix(i, j), j + 1, i + 1, c.matrix(j, i))};
        }
      }
    }
    // Positive semi-definite, judged on the correlation matrix so that
    // parameters of very different units weigh alike.
    Eigen::VectorXd d = c.matrix.diagonal().cwiseSqrt();
    for (Eigen::Index i = 0; i < n; ++i) d(i) = d(i) > 0 ? 1.0 / d(i) : 0.0;
    const Eigen::MatrixXd corr = d.asDiagonal() * c.matrix * d.asDiagonal();
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (corr + corr.transpose()));
    if (n > 0 && es.eigenvalues()(0) < -kCovPsdTol * std::max(1.0, es.eigenvalues()(n - 1))) {
      return Problem{"covariance.matrix",
                     fmt::format("is not positive semi-definite (its correlation matrix has the "
                                 "eigenvalue {:.3g})",
                                 es.eigenvalues()(0))};
    }
    for (Eigen::Index i = 0; i < n; ++i) {
      const std::string& name = c.parameters[static_cast<size_t>(i)];
      double expected = -1.0;
      if (name == "clock_offset_s") {
        expected = cal.fit.clock_offset_sigma_s;
      } else if (const auto it = cal.sigma.find(name); it != cal.sigma.end()) {
        expected = it->second;
      }
      const double got = std::sqrt(c.matrix(i, i));
      if (expected >= 0.0 && std::abs(got - expected) > kCovSigmaTol * std::max(got, expected)) {
        return Problem{
            "covariance.matrix",
            fmt::format("gives σ {} = {} but {} says {}", name, got,
                        name == "clock_offset_s" ? "fit.clock_offset_sigma_s" : "sigma." + name,
                        expected)};
      }
    }
  }
  const FitStatistics& f = cal.fit;
  if (f.n_points < 0) return Problem{"fit.n_points", "must be >= 0"};
  if (f.n_outliers < 0) return Problem{"fit.n_outliers", "must be >= 0"};
  const std::array<std::pair<const char*, double>, 4> nonneg = {
      {{"fit.rms_px", f.rms_px},
       {"fit.median_px", f.median_px},
       {"fit.max_px", f.max_px},
       {"fit.clock_offset_sigma_s", f.clock_offset_sigma_s}}};
  for (const auto& [key, value] : nonneg) {
    if (!finite(value) || value < 0.0) return Problem{key, "must be a finite number >= 0"};
  }
  if (!(std::abs(f.clock_offset_s) <= kMaxClockOffsetS)) {
    return Problem{"fit.clock_offset_s", fmt::format("= {} must be within ±{} s (a day)",
                                                     f.clock_offset_s, kMaxClockOffsetS)};
  }
  if (!(f.clock_offset_sigma_s <= kMaxClockOffsetS)) {
    return Problem{
        "fit.clock_offset_sigma_s",
        fmt::format("= {} must be at most {} s", f.clock_offset_sigma_s, kMaxClockOffsetS)};
  }
  const auto created = ParseUtc(cal.provenance.created_utc);
  if (!created || created->base != TimeBase::kUnixEpoch) {
    return Problem{"provenance.created_utc",
                   fmt::format("must be an ISO 8601 UTC date and time such as "
                               "\"2013-07-26T18:02:11Z\", not \"{}\"",
                               cal.provenance.created_utc)};
  }
  return std::nullopt;
}

// ------------------------------------------------------------- reading

// "file:line:column" when the node knows its place.
std::string Where(const std::string& file, const toml::source_region& src) {
  return src.begin.line > 0 ? fmt::format("{}:{}:{}", file, src.begin.line, src.begin.column)
                            : file;
}

// Reads the keys of one table of the file; every failure names file, line
// and dotted key.
class TableReader {
 public:
  TableReader(const toml::table& table, std::string file, std::string table_name,
              std::initializer_list<std::string_view> allowed)
      : table_(table), file_(std::move(file)), name_(std::move(table_name)) {
    for (auto&& [key, node] : table_) {
      if (std::find(allowed.begin(), allowed.end(), key.str()) == allowed.end()) {
        std::string list;
        for (auto a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
        Fail(key.source(), Dotted(key.str()), fmt::format("is unknown (known keys: {})", list));
      }
    }
  }

  bool Has(std::string_view key) const { return table_.contains(key); }

  std::string String(std::string_view key) const {
    const toml::node& n = Required(key);
    if (!n.is_string()) WrongType(key, n, "a string");
    return n.as_string()->get();
  }
  double Number(std::string_view key) const { return NumberNode(key, Required(key)); }
  int Int(std::string_view key) const {
    const toml::node& n = Required(key);
    if (!n.is_integer()) WrongType(key, n, "an integer");
    const int64_t v = n.as_integer()->get();
    if (v < 0 || v > 1'000'000'000) {
      Fail(n.source(), Dotted(key), fmt::format("= {} is out of range [0, 1e9]", v));
    }
    return static_cast<int>(v);
  }
  // An array of exactly `n` numbers.
  std::vector<double> Numbers(std::string_view key, size_t n) const {
    const toml::node& node = Required(key);
    const toml::array* a = node.as_array();
    if (a == nullptr) WrongType(key, node, fmt::format("an array of {} numbers", n));
    if (a->size() != n) {
      Fail(node.source(), Dotted(key),
           fmt::format("must hold exactly {} numbers, not {}", n, a->size()));
    }
    std::vector<double> out;
    for (size_t i = 0; i < n; ++i) {
      out.push_back(NumberNode(fmt::format("{}[{}]", key, i), *a->get(i)));
    }
    return out;
  }
  std::vector<std::string> Strings(std::string_view key) const {
    const toml::node& node = Required(key);
    const toml::array* a = node.as_array();
    if (a == nullptr) WrongType(key, node, "an array of strings");
    std::vector<std::string> out;
    for (size_t i = 0; i < a->size(); ++i) {
      const toml::node& e = *a->get(i);
      if (!e.is_string()) WrongType(fmt::format("{}[{}]", key, i), e, "a string");
      out.push_back(e.as_string()->get());
    }
    return out;
  }

  [[noreturn]] void Fail(const toml::source_region& src, const std::string& dotted_key,
                         const std::string& message) const {
    throw InputError(fmt::format("{}: key '{}' {}", Where(file_, src), dotted_key, message));
  }

 private:
  std::string Dotted(std::string_view key) const { return name_ + "." + std::string(key); }
  const toml::node& Required(std::string_view key) const {
    const toml::node* n = table_.get(key);
    if (n == nullptr) Fail(table_.source(), Dotted(key), "is missing (required)");
    return *n;
  }
  double NumberNode(std::string_view key, const toml::node& n) const {
    if (!n.is_number()) WrongType(key, n, "a number");
    const double v = n.value<double>().value();
    if (!std::isfinite(v))
      Fail(n.source(), Dotted(key), fmt::format("must be a finite number, not {}", v));
    return v;
  }
  [[noreturn]] void WrongType(std::string_view key, const toml::node& n,
                              std::string_view expected) const {
    Fail(n.source(), Dotted(key), fmt::format("must be {}, not {}", expected, TomlTypeName(n)));
  }

  const toml::table& table_;
  std::string file_;
  std::string name_;
};

const toml::table* Table(const toml::table& root, std::string_view name, bool required,
                         const std::string& file) {
  const toml::node* n = root.get(name);
  if (n == nullptr) {
    if (!required) return nullptr;
    throw InputError(fmt::format("{}: table [{}] is missing (required)", file, name));
  }
  if (!n->is_table()) {
    throw InputError(fmt::format("{}: key '{}' must be a table, not {}", Where(file, n->source()),
                                 name, TomlTypeName(*n)));
  }
  return n->as_table();
}

// ------------------------------------------------------------- writing

// Shortest decimal that reads back as the same double, always TOML-float
// shaped ("100.0", "1e-300", "-0.0").
std::string Float(double v) {
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";  // 'n': inf/nan never get here
  return s;
}

// A TOML basic string.
std::string Quote(std::string_view s) {
  std::string out = "\"";
  for (const char c : s) {
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\t':
        out += "\\t";
        break;
      case '\r':
        out += "\\r";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
          out += fmt::format("\\u{:04X}", static_cast<unsigned char>(c));
        } else {
          out += c;
        }
    }
  }
  return out + "\"";
}

}  // namespace

std::unique_ptr<Camera> CameraCalibration::MakeCamera() const {
  if (preferred == ModelKind::kPinhole) {
    if (!pinhole) {
      throw InputError(
          fmt::format("calibration '{}': preferred model is pinhole but it has none", name));
    }
    if (!(pinhole->focal_px > 0.0) || !std::isfinite(pinhole->focal_px)) {
      throw InputError(fmt::format("calibration '{}': pinhole focal_px must be > 0", name));
    }
    return std::make_unique<Pinhole>(*pinhole);
  }
  if (!dlt) {
    throw InputError(fmt::format("calibration '{}': preferred model is dlt but it has none", name));
  }
  try {
    return std::make_unique<Dlt>(*dlt);
  } catch (const std::invalid_argument& e) {
    throw InputError(fmt::format("calibration '{}': dlt: {}", name, e.what()));
  }
}

int ParameterCovariance::Index(std::string_view name) const {
  for (size_t i = 0; i < parameters.size(); ++i)
    if (parameters[i] == name) return static_cast<int>(i);
  return -1;
}

bool IsCovarianceParameterName(std::string_view name) {
  return IsSigmaName(name) || name == "clock_offset_s";
}

std::vector<std::string> CameraCalibration::ModelParameterNames() const {
  const auto& keys = preferred == ModelKind::kPinhole ? kPinholeKeys : kDltNames;
  return {keys.begin(), keys.end()};
}

std::vector<double> CameraCalibration::ModelParameterValues() const {
  if (preferred == ModelKind::kPinhole) {
    if (!pinhole) throw InputError(fmt::format("calibration '{}' has no pinhole", name));
    const auto v = PinholeValues(*pinhole);
    return {v.begin(), v.end()};
  }
  if (!dlt) throw InputError(fmt::format("calibration '{}' has no DLT", name));
  const Eigen::Matrix<double, 11, 1> c = Dlt(*dlt).Parameters();
  return {c.data(), c.data() + 11};
}

std::unique_ptr<Camera> CameraCalibration::MakeCameraWith(const std::vector<double>& v) const {
  if (v.size() != 11) {
    throw InputError(
        fmt::format("calibration '{}': {} parameter values, 11 expected", name, v.size()));
  }
  if (preferred == ModelKind::kPinhole) {
    PinholeParams p;
    p.position_enu_m = Eigen::Vector3d(v[0], v[1], v[2]);
    p.attitude = {v[3], v[4], v[5]};
    p.focal_px = v[6];
    p.principal_point_px = Eigen::Vector2d(v[7], v[8]);
    p.k1 = v[9];
    p.k2 = v[10];
    if (!(p.focal_px > 0)) {
      throw InputError(fmt::format("calibration '{}': pinhole focal_px must be > 0", name));
    }
    return std::make_unique<Pinhole>(p);
  }
  Eigen::Matrix<double, 11, 1> c;
  for (int i = 0; i < 11; ++i) c(i) = v[static_cast<size_t>(i)];
  try {
    return std::make_unique<Dlt>(Dlt::FromParameters(c));
  } catch (const std::invalid_argument& e) {
    throw InputError(fmt::format("calibration '{}': dlt: {}", name, e.what()));
  }
}

Eigen::MatrixXd CameraCalibration::ModelCovarianceWithClock(bool* from_full) const {
  std::vector<std::string> names = ModelParameterNames();
  names.push_back("clock_offset_s");
  const auto n = static_cast<Eigen::Index>(names.size());
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(n, n);
  std::vector<int> idx(names.size(), -1);
  bool full = !covariance.empty();
  for (size_t i = 0; i < names.size(); ++i) {
    idx[i] = covariance.Index(names[i]);
    double s = 0.0;
    if (names[i] == "clock_offset_s") {
      s = fit.clock_offset_sigma_s;
    } else if (const auto it = sigma.find(names[i]); it != sigma.end()) {
      s = it->second;
    }
    // A parameter [sigma] knows that [covariance] lacks: the file's
    // covariance is not of this model.
    if (idx[i] < 0 && s > 0) full = false;
    out(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(i)) = s * s;
  }
  if (full) {
    for (size_t i = 0; i < names.size(); ++i) {
      for (size_t j = 0; j < names.size(); ++j) {
        if (idx[i] < 0 || idx[j] < 0) continue;
        out(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) =
            covariance.matrix(idx[i], idx[j]);
      }
    }
  }
  if (from_full) *from_full = full;
  return out;
}

CameraCalibration CalibrationFromToml(const std::string& text, const std::string& source_name) {
  toml::table root;
  try {
    root = toml::parse(text, source_name);
  } catch (const toml::parse_error& e) {
    throw InputError(fmt::format("{}:{}:{}: not valid TOML: {}", source_name, e.source().begin.line,
                                 e.source().begin.column, e.description()));
  }
  for (auto&& [key, node] : root) {
    static constexpr std::array<std::string_view, 8> kTables = {
        "camera", "frame", "pinhole", "dlt", "sigma", "covariance", "fit", "provenance"};
    if (std::find(kTables.begin(), kTables.end(), key.str()) == kTables.end()) {
      throw InputError(fmt::format(
          "{}: key '{}' is unknown (known tables: camera, frame, pinhole, dlt, sigma, covariance, "
          "fit, provenance)",
          Where(source_name, key.source()), key.str()));
    }
  }

  CameraCalibration cal;
  {
    const TableReader t(*Table(root, "camera", true, source_name), source_name, "camera",
                        {"name", "image_width", "image_height", "preferred_model"});
    cal.name = t.String("name");
    cal.image.width = t.Int("image_width");
    cal.image.height = t.Int("image_height");
    const std::string model = t.String("preferred_model");
    if (model == "pinhole") {
      cal.preferred = ModelKind::kPinhole;
    } else if (model == "dlt") {
      cal.preferred = ModelKind::kDlt;
    } else {
      t.Fail(root["camera"]["preferred_model"].node()->source(), "camera.preferred_model",
             fmt::format("must be \"pinhole\" or \"dlt\", not \"{}\"", model));
    }
  }
  {
    const TableReader t(*Table(root, "frame", true, source_name), source_name, "frame",
                        {"origin_lat_deg", "origin_lon_deg", "origin_h_ellipsoid_m"});
    cal.frame_origin.lat_deg = t.Number("origin_lat_deg");
    cal.frame_origin.lon_deg = t.Number("origin_lon_deg");
    cal.frame_origin.h_ellipsoid_m = t.Number("origin_h_ellipsoid_m");
  }
  if (const toml::table* tab = Table(root, "pinhole", false, source_name)) {
    const TableReader t(*tab, source_name, "pinhole",
                        {"east_m", "north_m", "up_m", "yaw_deg", "pitch_deg", "roll_deg",
                         "focal_px", "cx_px", "cy_px", "k1", "k2"});
    PinholeParams p;
    p.position_enu_m = Eigen::Vector3d(t.Number("east_m"), t.Number("north_m"), t.Number("up_m"));
    p.attitude = {t.Number("yaw_deg"), t.Number("pitch_deg"), t.Number("roll_deg")};
    p.focal_px = t.Number("focal_px");
    p.principal_point_px = Eigen::Vector2d(t.Number("cx_px"), t.Number("cy_px"));
    p.k1 = t.Number("k1");
    p.k2 = t.Number("k2");
    cal.pinhole = p;
  }
  if (const toml::table* tab = Table(root, "dlt", false, source_name)) {
    const TableReader t(*tab, source_name, "dlt", {"row1", "row2", "row3"});
    Eigen::Matrix<double, 3, 4> m;
    for (int r = 0; r < 3; ++r) {
      const std::vector<double> row = t.Numbers(fmt::format("row{}", r + 1), 4);
      for (int c = 0; c < 4; ++c) m(r, c) = row[static_cast<size_t>(c)];
    }
    cal.dlt = m;
  }
  if (const toml::table* tab = Table(root, "sigma", false, source_name)) {
    for (auto&& [key, node] : *tab) {
      const std::string name(key.str());
      const std::string where = Where(source_name, node.source());
      if (!IsSigmaName(name)) {
        throw InputError(fmt::format(
            "{}: key 'sigma.{}' is unknown (known: east_m north_m up_m yaw_deg pitch_deg roll_deg "
            "focal_px cx_px cy_px k1 k2 c11..c14 c21..c24 c31..c33)",
            where, name));
      }
      if (!node.is_number()) {
        throw InputError(fmt::format("{}: key 'sigma.{}' must be a number, not {}", where, name,
                                     TomlTypeName(node)));
      }
      cal.sigma[name] = node.value<double>().value();  // Check() rejects < 0 and non-finite
    }
  }
  if (const toml::table* tab = Table(root, "covariance", false, source_name)) {
    const TableReader t(*tab, source_name, "covariance", {"parameters", "matrix"});
    cal.covariance.parameters = t.Strings("parameters");
    const size_t n = cal.covariance.parameters.size();
    if (n == 0) {
      t.Fail(tab->source(), "covariance.parameters", "must name at least one parameter");
    }
    const toml::node* mnode = tab->get("matrix");
    if (mnode == nullptr) t.Fail(tab->source(), "covariance.matrix", "is missing (required)");
    const toml::array* rows = mnode->as_array();
    if (rows == nullptr || rows->size() != n) {
      t.Fail(mnode->source(), "covariance.matrix",
             fmt::format("must be an array of {} rows (one per parameter)", n));
    }
    cal.covariance.matrix.resize(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(n));
    for (size_t r = 0; r < n; ++r) {
      const toml::node& rn = *rows->get(r);
      const toml::array* row = rn.as_array();
      if (row == nullptr || row->size() != n) {
        t.Fail(rn.source(), fmt::format("covariance.matrix[{}]", r),
               fmt::format("must be an array of {} numbers", n));
      }
      for (size_t c = 0; c < n; ++c) {
        const toml::node& e = *row->get(c);
        const std::optional<double> v = e.is_number() ? e.value<double>() : std::nullopt;
        if (!v || !std::isfinite(*v)) {
          t.Fail(e.source(), fmt::format("covariance.matrix[{}][{}]", r, c),
                 "must be a finite number");
        }
        cal.covariance.matrix(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = *v;
      }
    }
  }
  if (const toml::table* tab = Table(root, "fit", false, source_name)) {
    const TableReader t(*tab, source_name, "fit",
                        {"n_points", "n_outliers", "rms_px", "median_px", "max_px",
                         "clock_offset_s", "clock_offset_sigma_s", "diagnosis"});
    cal.fit.n_points = t.Int("n_points");
    cal.fit.n_outliers = t.Int("n_outliers");
    cal.fit.rms_px = t.Number("rms_px");
    cal.fit.median_px = t.Number("median_px");
    cal.fit.max_px = t.Number("max_px");
    cal.fit.clock_offset_s = t.Number("clock_offset_s");
    cal.fit.clock_offset_sigma_s = t.Number("clock_offset_sigma_s");
    cal.fit.diagnosis = t.String("diagnosis");
  }
  {
    const TableReader t(*Table(root, "provenance", true, source_name), source_name, "provenance",
                        {"created_utc", "tool", "method", "inputs"});
    cal.provenance.created_utc = t.String("created_utc");
    cal.provenance.tool = t.String("tool");
    cal.provenance.method = t.String("method");
    cal.provenance.inputs = t.Strings("inputs");
  }

  if (const auto problem = Check(cal)) {
    // Point at the line of the offending key (or its table) when it exists.
    const toml::node* n = root.at_path(problem->key).node();
    if (n == nullptr) n = root.at_path(problem->key.substr(0, problem->key.find('.'))).node();
    const std::string where = n != nullptr ? Where(source_name, n->source()) : source_name;
    throw InputError(fmt::format("{}: key '{}' {}", where, problem->key, problem->message));
  }
  return cal;
}

std::string CalibrationToToml(const CameraCalibration& cal) {
  if (const auto problem = Check(cal)) {
    throw InputError(fmt::format("calibration '{}' cannot be written: key '{}' {}", cal.name,
                                 problem->key, problem->message));
  }
  std::ostringstream out;
  out << "# deptrack camera calibration (format: README.md, \"Calibration file\")\n\n";
  out << "[camera]\n";
  out << "name = " << Quote(cal.name) << "\n";
  out << "image_width = " << cal.image.width << "\n";
  out << "image_height = " << cal.image.height << "\n";
  out << "preferred_model = " << Quote(ModelName(cal.preferred)) << "\n\n";
  out << "[frame]\n";
  out << "origin_lat_deg = " << Float(cal.frame_origin.lat_deg) << "\n";
  out << "origin_lon_deg = " << Float(cal.frame_origin.lon_deg) << "\n";
  out << "origin_h_ellipsoid_m = " << Float(cal.frame_origin.h_ellipsoid_m) << "\n";
  if (cal.pinhole) {
    const PinholeParams& p = *cal.pinhole;
    out << "\n[pinhole]\n";
    out << "east_m = " << Float(p.position_enu_m.x()) << "\n";
    out << "north_m = " << Float(p.position_enu_m.y()) << "\n";
    out << "up_m = " << Float(p.position_enu_m.z()) << "\n";
    out << "yaw_deg = " << Float(p.attitude.yaw_deg) << "\n";
    out << "pitch_deg = " << Float(p.attitude.pitch_deg) << "\n";
    out << "roll_deg = " << Float(p.attitude.roll_deg) << "\n";
    out << "focal_px = " << Float(p.focal_px) << "\n";
    out << "cx_px = " << Float(p.principal_point_px.x()) << "\n";
    out << "cy_px = " << Float(p.principal_point_px.y()) << "\n";
    out << "k1 = " << Float(p.k1) << "\n";
    out << "k2 = " << Float(p.k2) << "\n";
  }
  if (cal.dlt) {
    out << "\n[dlt]\n";
    for (int r = 0; r < 3; ++r) {
      out << "row" << r + 1 << " = [";
      for (int c = 0; c < 4; ++c) out << (c ? ", " : "") << Float((*cal.dlt)(r, c));
      out << "]\n";
    }
  }
  if (!cal.sigma.empty()) {
    out << "\n[sigma]\n";
    for (const auto& [name, value] : cal.sigma) out << name << " = " << Float(value) << "\n";
  }
  if (!cal.covariance.empty()) {
    out << "\n[covariance]                  # full covariance, units of the named parameters\n";
    out << "parameters = [";
    for (size_t i = 0; i < cal.covariance.parameters.size(); ++i)
      out << (i ? ", " : "") << Quote(cal.covariance.parameters[i]);
    out << "]\n";
    out << "matrix = [\n";
    for (Eigen::Index r = 0; r < cal.covariance.matrix.rows(); ++r) {
      out << "  [";
      for (Eigen::Index c = 0; c < cal.covariance.matrix.cols(); ++c)
        out << (c ? ", " : "") << Float(cal.covariance.matrix(r, c));
      out << "],\n";
    }
    out << "]\n";
  }
  out << "\n[fit]\n";
  out << "n_points = " << cal.fit.n_points << "\n";
  out << "n_outliers = " << cal.fit.n_outliers << "\n";
  out << "rms_px = " << Float(cal.fit.rms_px) << "\n";
  out << "median_px = " << Float(cal.fit.median_px) << "\n";
  out << "max_px = " << Float(cal.fit.max_px) << "\n";
  out << "clock_offset_s = " << Float(cal.fit.clock_offset_s) << "\n";
  out << "clock_offset_sigma_s = " << Float(cal.fit.clock_offset_sigma_s) << "\n";
  out << "diagnosis = " << Quote(cal.fit.diagnosis) << "\n";
  out << "\n[provenance]\n";
  out << "created_utc = " << Quote(cal.provenance.created_utc) << "\n";
  out << "tool = " << Quote(cal.provenance.tool) << "\n";
  out << "method = " << Quote(cal.provenance.method) << "\n";
  out << "inputs = [";
  for (size_t i = 0; i < cal.provenance.inputs.size(); ++i) {
    out << (i ? ", " : "") << Quote(cal.provenance.inputs[i]);
  }
  out << "]\n";
  return out.str();
}

CameraCalibration LoadCalibration(const std::string& path) {
  return CalibrationFromToml(files::ReadTextFile(path, "calibration file", files::kMaxConfigBytes),
                             path);
}

void SaveCalibration(const std::string& path, const CameraCalibration& cal) {
  std::string text;
  try {
    text = CalibrationToToml(cal);
  } catch (const InputError& e) {
    throw InputError(fmt::format("{}: {}", path, e.what()));
  }
  files::WriteFileAtomically(path, text);
}

}  // namespace deptrack::camera

// Site file loader (toml++), Validate, Describe and the §4.4 installation
// geometry. Every message names the file and, where there is one, the line
// and key, so an installer can fix the file without reading code.

#include "deptrack/site/site.hpp"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <numbers>
#include <optional>
#include <set>
#include <sstream>

#include "core/toml_names.hpp"
#include "core/toml_reader.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"

namespace deptrack::site {
namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;

// "file:line:column" when the node knows its place, else "file".
std::string Where(const std::string& file, const toml::source_region& src) {
  return src.begin.line > 0 ? fmt::format("{}:{}:{}", file, src.begin.line, src.begin.column)
                            : file;
}

// Reads the keys of one TOML table, rejecting keys not in `allowed` up front
// (a misspelt key is reported as unknown rather than as a missing one).
class TableReader {
 public:
  TableReader(const toml::table& table, std::string file, std::string context,
              std::initializer_list<std::string_view> allowed)
      : table_(table), file_(std::move(file)), context_(std::move(context)) {
    for (auto&& [key, node] : table_) {
      if (std::find(allowed.begin(), allowed.end(), key.str()) == allowed.end()) {
        std::string list;
        for (auto a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
        Fail(key.source(), fmt::format("unknown key '{}' (known keys: {})", key.str(), list));
      }
    }
  }

  bool Has(std::string_view key) const { return table_.contains(key); }

  std::string String(std::string_view key) const {
    const toml::node& n = Required(key);
    if (!n.is_string()) WrongType(key, n, "a string");
    return n.as_string()->get();
  }
  std::string NonEmptyString(std::string_view key) const {
    std::string s = String(key);
    if (s.empty()) Fail(Required(key).source(), fmt::format("key '{}' must not be empty", key));
    return s;
  }
  std::optional<std::string> OptString(std::string_view key) const {
    return Has(key) ? std::optional(String(key)) : std::nullopt;
  }
  // Integers are accepted where a real number is expected (TOML writes 1282
  // for 1282.0); the value must be finite.
  double Number(std::string_view key) const {
    const toml::node& n = Required(key);
    if (!n.is_number()) WrongType(key, n, "a number");
    const double v = n.value<double>().value();
    if (!std::isfinite(v)) {
      Fail(n.source(), fmt::format("key '{}' must be a finite number, not {}", key, v));
    }
    return v;
  }
  double Number(std::string_view key, double fallback) const {
    return Has(key) ? Number(key) : fallback;
  }
  int Int(std::string_view key) const {
    const toml::node& n = Required(key);
    if (!n.is_integer()) WrongType(key, n, "an integer");
    const int64_t v = n.as_integer()->get();
    if (v < 0 || v > 1'000'000) {
      Fail(n.source(), fmt::format("key '{}' = {} is out of range [0, 1000000]", key, v));
    }
    return static_cast<int>(v);
  }

  [[noreturn]] void Fail(const toml::source_region& src, const std::string& message) const {
    throw ConfigError(fmt::format("{}: {}: {}", Where(file_, src), context_, message));
  }
  const toml::source_region& source() const { return table_.source(); }

 private:
  const toml::node& Required(std::string_view key) const {
    const toml::node* n = table_.get(key);
    if (n == nullptr) Fail(table_.source(), fmt::format("missing required key '{}'", key));
    return *n;
  }
  [[noreturn]] void WrongType(std::string_view key, const toml::node& n,
                              std::string_view expected) const {
    Fail(n.source(), fmt::format("key '{}' must be {}, not {}", key, expected, TomlTypeName(n)));
  }

  const toml::table& table_;
  std::string file_;
  std::string context_;
};

// [[name]] entries: an array of tables. Returns them with their context.
std::vector<const toml::table*> ArrayOfTables(const toml::table& root, std::string_view key,
                                              const std::string& file) {
  std::vector<const toml::table*> out;
  const toml::node* n = root.get(key);
  if (n == nullptr) return out;
  const toml::array* arr = n->as_array();
  if (arr == nullptr || !arr->is_array_of_tables()) {
    throw ConfigError(fmt::format("{}: '{}' must be written as [[{}]] tables, not {}",
                                  Where(file, n->source()), key, key, TomlTypeName(*n)));
  }
  for (const toml::node& e : *arr) out.push_back(e.as_table());
  return out;
}

const toml::table* Table(const toml::table& root, std::string_view key, const std::string& file) {
  const toml::node* n = root.get(key);
  if (n == nullptr) return nullptr;
  if (!n->is_table()) {
    throw ConfigError(fmt::format("{}: '{}' must be a [{}] table, not {}", Where(file, n->source()),
                                  key, key, TomlTypeName(*n)));
  }
  return n->as_table();
}

// "[[point]] #3" or, when the entry has a string name, "[[point]] #3 'Waypoint'".
std::string EntryContext(const toml::table& t, std::string_view kind, int index) {
  if (auto name = t["name"].value<std::string>()) {
    return fmt::format("[[{}]] #{} '{}'", kind, index, *name);
  }
  return fmt::format("[[{}]] #{}", kind, index);
}

// Rethrows the geo parsers' InputError as ConfigError with our location.
template <typename Parse>
auto ParseEnum(const TableReader& r, std::string_view key, Parse parse) {
  const std::string text = r.String(key);
  try {
    return parse(text, key);
  } catch (const InputError& e) {
    r.Fail(r.source(), e.what());
  }
}

// geoid_separation_m is NaN when the file gives none.
SurveyPoint ReadPoint(const toml::table& t, const std::string& file, int index,
                      double geoid_separation_m) {
  TableReader r(t, file, EntryContext(t, "point", index),
                {"name", "lat_deg", "lon_deg", "height", "height_unit", "height_datum"});
  SurveyPoint p;
  p.name = r.NonEmptyString("name");
  p.lla.lat_deg = r.Number("lat_deg");
  p.lla.lon_deg = r.Number("lon_deg");  // ranges: Check(), which names the key's line
  p.height.value = r.Number("height");
  p.height.unit = ParseEnum(r, "height_unit", geo::ParseLengthUnit);
  p.height.datum = ParseEnum(r, "height_datum", geo::ParseHeightDatum);
  if (p.height.datum == geo::HeightDatum::kMsl && std::isnan(geoid_separation_m)) {
    r.Fail(t.source(),
           "height_datum = \"msl\" needs [site] geoid_separation_m (N in h_ellipsoid = H_msl + "
           "N, metres)");
  }
  p.lla.h_ellipsoid_m =
      geo::EllipsoidalHeightM(p.height, std::isnan(geoid_separation_m) ? 0.0 : geoid_separation_m);
  return p;
}

SiteObstacle ReadObstacle(const toml::table& t, const std::string& file, int index) {
  TableReader r(t, file, EntryContext(t, "obstacle", index), {"name", "point", "accuracy_m"});
  SiteObstacle o;
  o.point = r.NonEmptyString("point");
  o.name = r.OptString("name").value_or(o.point);
  o.accuracy_m = r.Number("accuracy_m", o.accuracy_m);
  return o;
}

CameraInstall ReadCamera(const toml::table& t, const std::string& file, int index) {
  TableReader r(t, file, EntryContext(t, "camera", index),
                {"name", "point", "aim_point", "mount_height_m", "image_width", "image_height",
                 "pixel_pitch_um", "focal_length_mm", "pixel_noise_px", "aim_u_px", "aim_v_px"});
  CameraInstall c;
  c.name = r.NonEmptyString("name");
  c.point = r.NonEmptyString("point");
  c.aim_point = r.OptString("aim_point").value_or("");
  c.mount_height_m = r.Number("mount_height_m", c.mount_height_m);
  // The sensor and lens have no silent defaults: a wrong focal length moves
  // every triangulated point.
  c.image_width = r.Int("image_width");
  c.image_height = r.Int("image_height");
  c.pixel_pitch_um = r.Number("pixel_pitch_um");
  c.focal_length_mm = r.Number("focal_length_mm");
  c.pixel_noise_px = r.Number("pixel_noise_px", c.pixel_noise_px);
  c.aim_u_px = r.Number("aim_u_px", c.aim_u_px);
  c.aim_v_px = r.Number("aim_v_px", c.aim_v_px);
  return c;
}

std::string Quote(const std::string& s) {
  std::string out = "\"";
  for (char ch : s) {
    if (ch == '"' || ch == '\\') out += '\\';
    out += ch;
  }
  return out + "\"";
}

double Wrap180(double deg) {
  deg = std::fmod(deg + 180.0, 360.0);
  if (deg < 0) deg += 360.0;
  return deg - 180.0;
}

// A broken rule of a site: the TOML path of the key (or table) it is about,
// so the loader can name its line, and a message naming table and key.
struct Problem {
  std::string path;  // "camera[1].aim_v_px", "runway.departure_end", "point[2]"
  std::string message;
};

// The rules every site obeys, in a file or built in memory (README "Valid
// ranges"). Returns the first broken one.
std::optional<Problem> Check(const Site& s) {
  using namespace limits;
  auto has_point = [&](const std::string& n) {
    return std::any_of(s.points.begin(), s.points.end(),
                       [&](const auto& p) { return p.name == n; });
  };
  if (s.points.empty()) return Problem{"point", "no [[point]] entries"};
  std::set<std::string> names;
  bool any_msl = false;
  for (size_t i = 0; i < s.points.size(); ++i) {
    const SurveyPoint& p = s.points[i];
    const std::string at = fmt::format("point[{}]", i);
    const std::string ctx = fmt::format("[[point]] '{}': ", p.name);
    if (p.name.empty()) return Problem{at, "[[point]] with an empty name"};
    if (!names.insert(p.name).second) {
      return Problem{at + ".name", "[[point]] name '" + p.name + "' is used twice"};
    }
    if (!(std::abs(p.lla.lat_deg) <= kMaxLatDeg)) {
      return Problem{at + ".lat_deg",
                     ctx + fmt::format("key 'lat_deg' = {} must be a latitude in [-90, 90] degrees",
                                       p.lla.lat_deg)};
    }
    if (!(std::abs(p.lla.lon_deg) <= kMaxLonDeg)) {
      return Problem{
          at + ".lon_deg",
          ctx + fmt::format("key 'lon_deg' = {} must be a longitude in [-180, 180] degrees",
                            p.lla.lon_deg)};
    }
    const double h_m = geo::ToMetres(p.height.value, p.height.unit);
    if (!(h_m >= kSurveyHeightMinM && h_m <= kSurveyHeightMaxM)) {
      return Problem{
          at + ".height",
          ctx + fmt::format("key 'height' = {} {} is outside a survey point's range, {} to {} m "
                            "({:.1f} to {:.1f} ft)",
                            p.height.value, geo::ToString(p.height.unit), kSurveyHeightMinM,
                            kSurveyHeightMaxM, kSurveyHeightMinM / geo::kMetresPerFoot,
                            kSurveyHeightMaxM / geo::kMetresPerFoot)};
    }
    if (!std::isfinite(p.lla.h_ellipsoid_m)) {
      return Problem{at + ".height", ctx + "the ellipsoidal height is not finite"};
    }
    any_msl |= p.height.datum == geo::HeightDatum::kMsl;
  }
  if (any_msl && !s.geoid_separation_given) {
    return Problem{"site", "[site] geoid_separation_m is required because some heights are MSL"};
  }
  if (s.geoid_separation_given && !(std::abs(s.geoid_separation_m) <= kMaxGeoidSeparationM)) {
    return Problem{"site.geoid_separation_m",
                   fmt::format("[site] key 'geoid_separation_m' = {} must be within ±{} m (the "
                               "geoid's range on earth)",
                               s.geoid_separation_m, kMaxGeoidSeparationM)};
  }
  if (s.origin_point.empty()) return Problem{"site", "[site] origin is missing"};
  if (!has_point(s.origin_point)) {
    return Problem{"site.origin",
                   "[site] origin: '" + s.origin_point + "' is not a [[point]] name"};
  }
  if (!has_point(s.runway_start)) {
    return Problem{"runway.start",
                   "[runway] start: '" + s.runway_start + "' is not a [[point]] name"};
  }
  if (!has_point(s.runway_departure_end)) {
    return Problem{"runway.departure_end", "[runway] departure_end: '" + s.runway_departure_end +
                                               "' is not a [[point]] name"};
  }
  // The runway: two distinct ends a plausible runway length apart (an end at
  // the antipode, or a point typed with the wrong sign, is caught here).
  const geo::Lla& start = s.Point(s.runway_start).lla;
  const geo::Lla& der = s.Point(s.runway_departure_end).lla;
  const double runway_len = geo::SolveGeodesicInverse(start, der).distance_m;
  if (!(runway_len >= kRunwayMinM && runway_len <= kRunwayMaxM)) {
    return Problem{
        "runway.departure_end",
        fmt::format("[runway]: start '{}' and departure_end '{}' are {:.1f} m apart; a "
                    "runway is {} m to {} m long",
                    s.runway_start, s.runway_departure_end, runway_len, kRunwayMinM, kRunwayMaxM)};
  }
  const double rise_m = std::abs(start.h_ellipsoid_m - der.h_ellipsoid_m);
  if (!(rise_m <= kMaxRunwaySlope * runway_len)) {
    return Problem{"runway.departure_end",
                   fmt::format("[runway]: the heights of start '{}' and departure_end '{}' differ "
                               "by {:.1f} m over {:.1f} m, a slope above {} % (a unit or datum "
                               "slip?)",
                               s.runway_start, s.runway_departure_end, rise_m, runway_len,
                               100 * kMaxRunwaySlope)};
  }
  if (!s.runway_clearway_end.empty()) {
    if (!has_point(s.runway_clearway_end)) {
      return Problem{"runway.clearway_end", "[runway] clearway_end: '" + s.runway_clearway_end +
                                                "' is not a [[point]] name"};
    }
    // Beyond the DER, on the extended centreline, at most a clearway's length.
    const geo::RunwayFrame rw(geo::LocalFrame(der), start, der);
    const geo::RunwayCoords c =
        rw.FromEnu(geo::LocalFrame(der).EnuFromLla(s.Point(s.runway_clearway_end).lla));
    if (!(c.along_m > 0 && c.along_m <= kClearwayMaxM &&
          std::abs(c.cross_m) <= kClearwayMaxM / 4)) {
      return Problem{"runway.clearway_end",
                     fmt::format("[runway] clearway_end '{}' is {:.1f} m along and {:.1f} m "
                                 "across from the DER; a clearway end lies beyond the DER, at "
                                 "most {} m along and {} m across",
                                 s.runway_clearway_end, c.along_m, c.cross_m, kClearwayMaxM,
                                 kClearwayMaxM / 4)};
    }
  }
  for (size_t i = 0; i < s.obstacles.size(); ++i) {
    const SiteObstacle& o = s.obstacles[i];
    const std::string at = fmt::format("obstacle[{}]", i);
    if (!has_point(o.point)) {
      return Problem{at + ".point",
                     "[[obstacle]] point: '" + o.point + "' is not a [[point]] name"};
    }
    if (!(o.accuracy_m >= 0 && o.accuracy_m <= kMaxObstacleAccuracyM)) {
      return Problem{at + ".accuracy_m",
                     fmt::format("[[obstacle]] '{}': key 'accuracy_m' = {} must be in [0, {}] m",
                                 o.name, o.accuracy_m, kMaxObstacleAccuracyM)};
    }
  }
  const geo::Lla& origin = s.Point(s.origin_point).lla;
  for (size_t i = 0; i < s.points.size(); ++i) {
    const double d = geo::SolveGeodesicInverse(origin, s.points[i].lla).distance_m;
    if (!(d <= kMaxPointDistanceM)) {
      return Problem{
          fmt::format("point[{}].lat_deg", i),
          fmt::format("[[point]] '{}' is {:.1f} km from the origin '{}'; every point "
                      "of a site lies within {} km of it",
                      s.points[i].name, d / 1000, s.origin_point, kMaxPointDistanceM / 1000)};
    }
  }
  std::set<std::string> cams;
  for (size_t i = 0; i < s.cameras.size(); ++i) {
    const CameraInstall& c = s.cameras[i];
    const std::string at = fmt::format("camera[{}]", i);
    const std::string ctx = "[[camera]] '" + c.name + "': ";
    auto bad = [&](std::string_view key, const std::string& what) {
      return Problem{at + "." + std::string(key), ctx + fmt::format("key '{}' {}", key, what)};
    };
    if (c.name.empty()) return Problem{at, "[[camera]] with an empty name"};
    if (!cams.insert(c.name).second) {
      return Problem{at + ".name", "[[camera]] name '" + c.name + "' is used twice"};
    }
    if (!has_point(c.point)) {
      return Problem{at + ".point", ctx + "point '" + c.point + "' is not a [[point]] name"};
    }
    if (!c.aim_point.empty()) {
      if (!has_point(c.aim_point)) {
        return Problem{at + ".aim_point",
                       ctx + "aim_point '" + c.aim_point + "' is not a [[point]] name"};
      }
      if (geo::SolveGeodesicInverse(s.Point(c.point).lla, s.Point(c.aim_point).lla).distance_m <
          1.0) {
        return Problem{at + ".aim_point",
                       ctx + "aim_point is less than 1 m from the camera's point"};
      }
    }
    if (!(std::abs(c.mount_height_m) <= kMaxMountHeightM)) {
      return bad("mount_height_m",
                 fmt::format("= {} must be within ±{} m", c.mount_height_m, kMaxMountHeightM));
    }
    for (const auto& [key, v] : {std::pair<std::string_view, int>{"image_width", c.image_width},
                                 {"image_height", c.image_height}}) {
      if (v < kImageMinPx || v > kImageMaxPx) {
        return bad(key,
                   fmt::format("= {} must be in [{}, {}] pixels", v, kImageMinPx, kImageMaxPx));
      }
    }
    if (!(c.pixel_pitch_um >= kPixelPitchMinUm && c.pixel_pitch_um <= kPixelPitchMaxUm)) {
      return bad("pixel_pitch_um",
                 fmt::format("= {} must be in [{}, {}] micrometres", c.pixel_pitch_um,
                             kPixelPitchMinUm, kPixelPitchMaxUm));
    }
    if (!(c.focal_length_mm >= kFocalLengthMinMm && c.focal_length_mm <= kFocalLengthMaxMm)) {
      return bad("focal_length_mm", fmt::format("= {} must be in [{}, {}] mm", c.focal_length_mm,
                                                kFocalLengthMinMm, kFocalLengthMaxMm));
    }
    if (!(c.pixel_noise_px >= kPixelNoiseMinPx && c.pixel_noise_px <= kPixelNoiseMaxPx)) {
      return bad("pixel_noise_px", fmt::format("= {} must be in [{}, {}] pixels", c.pixel_noise_px,
                                               kPixelNoiseMinPx, kPixelNoiseMaxPx));
    }
    const bool u_centre = c.aim_u_px == -1, v_centre = c.aim_v_px == -1;
    if (!u_centre && !(c.aim_u_px >= -0.5 && c.aim_u_px <= c.image_width - 0.5)) {
      return bad("aim_u_px", fmt::format("= {} must be -1 (centre) or in [-0.5, {}]", c.aim_u_px,
                                         c.image_width - 0.5));
    }
    if (!v_centre && !(c.aim_v_px >= -0.5 && c.aim_v_px <= c.image_height - 0.5)) {
      return bad("aim_v_px", fmt::format("= {} must be -1 (centre) or in [-0.5, {}]", c.aim_v_px,
                                         c.image_height - 0.5));
    }
  }
  // The stereo pair (the first two cameras, as the planner and the report
  // take them): lens to lens a plausible baseline.
  if (s.cameras.size() >= 2) {
    const geo::LocalFrame frame(origin);
    auto lens = [&](const CameraInstall& c) {
      geo::Lla l = s.Point(c.point).lla;
      l.h_ellipsoid_m += c.mount_height_m;
      return frame.EnuFromLla(l);
    };
    const double baseline = (lens(s.cameras[1]) - lens(s.cameras[0])).norm();
    if (!(baseline >= kBaselineMinM && baseline <= kBaselineMaxM)) {
      return Problem{"camera[1].point",
                     fmt::format("[[camera]] '{}' and '{}': the stereo baseline (lens to lens) is "
                                 "{:.3f} m; it must be {} m to {} km",
                                 s.cameras[0].name, s.cameras[1].name, baseline, kBaselineMinM,
                                 kBaselineMaxM / 1000)};
    }
  }
  return std::nullopt;
}

}  // namespace

const SurveyPoint& Site::Point(const std::string& point_name) const {
  for (const auto& p : points) {
    if (p.name == point_name) return p;
  }
  throw ConfigError(fmt::format("{}: no [[point]] named '{}'", source, point_name));
}

const CameraInstall& Site::Camera(const std::string& camera_name) const {
  for (const auto& c : cameras) {
    if (c.name == camera_name) return c;
  }
  throw ConfigError(fmt::format("{}: no [[camera]] named '{}'", source, camera_name));
}

geo::LocalFrame Site::Frame() const { return geo::LocalFrame(Point(origin_point).lla); }

geo::RunwayFrame Site::Runway() const {
  return geo::RunwayFrame(Frame(), Point(runway_start).lla, Point(runway_departure_end).lla);
}

std::string Site::Validate() const {
  const auto problem = Check(*this);
  return problem ? (source.empty() ? "site" : source) + ": " + problem->message : "";
}

Site SiteFromToml(const std::string& text, const std::string& source_name) {
  const toml::table root = ParseTomlConfig(text, source_name);
  for (auto&& [key, node] : root) {
    static const std::set<std::string_view> kTop = {"site", "point", "runway", "camera",
                                                    "obstacle"};
    if (!kTop.count(key.str())) {
      throw ConfigError(
          fmt::format("{}: unknown top-level key '{}' (known: [site], [[point]], "
                      "[runway], [[camera]], [[obstacle]])",
                      Where(source_name, key.source()), key.str()));
    }
  }
  Site site;
  site.source = source_name;

  const toml::table* st = Table(root, "site", source_name);
  if (st == nullptr) throw ConfigError(source_name + ": missing [site] table");
  {
    TableReader r(*st, source_name, "[site]", {"name", "geoid_separation_m", "origin"});
    site.name = r.NonEmptyString("name");
    site.origin_point = r.NonEmptyString("origin");
    if (r.Has("geoid_separation_m")) {
      site.geoid_separation_m = r.Number("geoid_separation_m");
      site.geoid_separation_given = true;
    }
  }
  const double n_m = site.geoid_separation_given ? site.geoid_separation_m : std::nan("");
  int index = 0;
  for (const toml::table* t : ArrayOfTables(root, "point", source_name)) {
    site.points.push_back(ReadPoint(*t, source_name, ++index, n_m));
  }
  if (site.points.empty()) throw ConfigError(source_name + ": no [[point]] tables");

  const toml::table* rt = Table(root, "runway", source_name);
  if (rt == nullptr) throw ConfigError(source_name + ": missing [runway] table");
  {
    TableReader r(*rt, source_name, "[runway]", {"name", "start", "departure_end", "clearway_end"});
    site.runway_name = r.NonEmptyString("name");
    site.runway_start = r.NonEmptyString("start");
    site.runway_departure_end = r.NonEmptyString("departure_end");
    site.runway_clearway_end = r.OptString("clearway_end").value_or("");
  }
  index = 0;
  for (const toml::table* t : ArrayOfTables(root, "obstacle", source_name)) {
    site.obstacles.push_back(ReadObstacle(*t, source_name, ++index));
  }
  index = 0;
  for (const toml::table* t : ArrayOfTables(root, "camera", source_name)) {
    site.cameras.push_back(ReadCamera(*t, source_name, ++index));
  }
  if (const auto problem = Check(site)) {
    // At the offending key's line, or its table's when the key is absent.
    const toml::node* n = root.at_path(problem->path).node();
    if (n == nullptr) n = root.at_path(problem->path.substr(0, problem->path.rfind('.'))).node();
    throw ConfigError(
        fmt::format("{}: {}", n ? Where(source_name, n->source()) : source_name, problem->message));
  }
  return site;
}

Site LoadSite(const std::string& path) {
  return SiteFromToml(
      files::ReadTextFile(path, "site file", files::kMaxConfigBytes, files::Kind::kConfig), path);
}

std::string Describe(const Site& site) {
  std::string out = fmt::format("# Effective site configuration (loaded from {}).\n", site.source);
  out += "[site]\n";
  out += fmt::format("name = {}\n", Quote(site.name));
  if (site.geoid_separation_given) {
    out += fmt::format("geoid_separation_m = {}  # h_ellipsoid = H_msl + N\n",
                       site.geoid_separation_m);
  } else {
    out += "# geoid_separation_m not given: every height must be ellipsoidal\n";
  }
  out += fmt::format("origin = {}\n", Quote(site.origin_point));
  for (const auto& p : site.points) {
    out += "\n[[point]]\n";
    out += fmt::format("name = {}\n", Quote(p.name));
    out += fmt::format("lat_deg = {}\nlon_deg = {}\n", p.lla.lat_deg, p.lla.lon_deg);
    out += fmt::format("height = {}\nheight_unit = \"{}\"\nheight_datum = \"{}\"\n", p.height.value,
                       geo::ToString(p.height.unit), geo::ToString(p.height.datum));
    out += fmt::format("# = {:.3f} m above the WGS-84 ellipsoid\n", p.lla.h_ellipsoid_m);
  }
  out += "\n[runway]\n";
  out += fmt::format("name = {}\nstart = {}\ndeparture_end = {}\n", Quote(site.runway_name),
                     Quote(site.runway_start), Quote(site.runway_departure_end));
  if (!site.runway_clearway_end.empty())
    out += fmt::format("clearway_end = {}\n", Quote(site.runway_clearway_end));
  for (const auto& o : site.obstacles) {
    out += fmt::format("\n[[obstacle]]\nname = {}\npoint = {}\naccuracy_m = {}\n", Quote(o.name),
                       Quote(o.point), o.accuracy_m);
  }
  for (const auto& c : site.cameras) {
    out += "\n[[camera]]\n";
    out += fmt::format("name = {}\npoint = {}\n", Quote(c.name), Quote(c.point));
    if (!c.aim_point.empty()) out += fmt::format("aim_point = {}\n", Quote(c.aim_point));
    out += fmt::format("mount_height_m = {}\n", c.mount_height_m);
    out += fmt::format("image_width = {}\nimage_height = {}\n", c.image_width, c.image_height);
    out += fmt::format("pixel_pitch_um = {}\nfocal_length_mm = {}  # = {:.1f} px\n",
                       c.pixel_pitch_um, c.focal_length_mm, c.focal_px());
    out += fmt::format("pixel_noise_px = {}\n", c.pixel_noise_px);
    out += fmt::format("aim_u_px = {}\naim_v_px = {}{}\n", c.aim_u_px, c.aim_v_px,
                       c.aim_u_px == -1 || c.aim_v_px == -1 ? "  # -1 = image centre" : "");
  }
  return out;
}

InstallationGeometry ComputeInstallationGeometry(const Site& site) {
  if (const std::string problem = site.Validate(); !problem.empty()) throw ConfigError(problem);
  const geo::LocalFrame frame = site.Frame();
  const geo::RunwayFrame runway = site.Runway();
  const Eigen::Vector3d along = runway.along_unit_enu();

  InstallationGeometry g;
  for (const auto& c : site.cameras) {
    CameraGeometry cg;
    cg.name = c.name;
    geo::Lla lens = site.Point(c.point).lla;
    lens.h_ellipsoid_m += c.mount_height_m;
    cg.position_enu_m = frame.EnuFromLla(lens);
    cg.focal_px = c.focal_px();
    cg.offset_from_centreline_m = runway.FromEnu(cg.position_enu_m).cross_m;

    // Direction (camera frame: x right, y down, z forward) in which the aim
    // point must be seen so that it lands on the aim pixel. Pixel (0,0) is
    // the centre of the top-left pixel, so the image centre is (W-1)/2.
    const double cx = (c.image_width - 1) / 2.0, cy = (c.image_height - 1) / 2.0;
    const double du = c.aim_u_px == -1 ? 0.0 : c.aim_u_px - cx;
    const double dv = c.aim_v_px == -1 ? 0.0 : c.aim_v_px - cy;
    const Eigen::Vector3d ray_cam = Eigen::Vector3d(du, dv, cg.focal_px).normalized();

    double yaw_rad = std::atan2(along.x(), along.y());
    double pitch_rad = 0.0;
    if (!c.aim_point.empty()) {
      cg.aim_enu_m = frame.EnuFromLla(site.Point(c.aim_point).lla);
      const Eigen::Vector3d d = cg.aim_enu_m - cg.position_enu_m;
      cg.range_to_aim_m = d.norm();
      const Eigen::Vector3d dn = d.normalized();
      // With zero roll, camera y (down) = (sinθ sinψ, sinθ cosψ, -cosθ) and
      // z = (cosθ sinψ, cosθ cosψ, sinθ) for yaw ψ and pitch θ, so the aim
      // ray's up component is r·sin(θ - α) with r = |(ray_y, ray_z)|,
      // α = atan2(ray_y, ray_z); solve for θ, then ψ from its bearing.
      const double r = std::hypot(ray_cam.y(), ray_cam.z());
      const double alpha = std::atan2(ray_cam.y(), ray_cam.z());
      pitch_rad = alpha + std::asin(std::clamp(dn.z() / r, -1.0, 1.0));
      const double forward = ray_cam.y() * std::sin(pitch_rad) + ray_cam.z() * std::cos(pitch_rad);
      yaw_rad = std::atan2(dn.x(), dn.y()) - std::atan2(ray_cam.x(), forward);
      // The dissertation's figure: atan(|E of the box| / |N of the aim point|).
      cg.toe_in_dissertation_deg =
          std::atan(std::abs(cg.position_enu_m.x()) / std::abs(cg.aim_enu_m.y())) * kDegPerRad;
    }
    cg.axis_enu = Eigen::Vector3d(std::cos(pitch_rad) * std::sin(yaw_rad),
                                  std::cos(pitch_rad) * std::cos(yaw_rad), std::sin(pitch_rad));
    cg.axis_bearing_deg = Wrap180(yaw_rad * kDegPerRad);
    if (cg.axis_bearing_deg < 0) cg.axis_bearing_deg += 360.0;
    cg.depression_deg = -pitch_rad * kDegPerRad;

    // Signed horizontal angle from the departure direction to the axis,
    // counter-clockwise seen from above; toward the centreline is
    // counter-clockwise for a camera right of it, clockwise for one left.
    const double ccw_deg = std::atan2(along.x() * cg.axis_enu.y() - along.y() * cg.axis_enu.x(),
                                      along.x() * cg.axis_enu.x() + along.y() * cg.axis_enu.y()) *
                           kDegPerRad;
    cg.toe_in_deg = cg.offset_from_centreline_m >= 0 ? ccw_deg : -ccw_deg;

    const double pitch_mm = c.pixel_pitch_um * 1e-3;
    cg.horizontal_fov_deg =
        2.0 * std::atan(c.image_width * pitch_mm / (2.0 * c.focal_length_mm)) * kDegPerRad;
    cg.vertical_fov_deg =
        2.0 * std::atan(c.image_height * pitch_mm / (2.0 * c.focal_length_mm)) * kDegPerRad;
    g.cameras.push_back(cg);
  }
  if (g.cameras.size() >= 2) {
    const Eigen::Vector3d b = g.cameras[1].position_enu_m - g.cameras[0].position_enu_m;
    g.baseline_m = b.norm();
    g.baseline_horizontal_m = b.head<2>().norm();
  }
  return g;
}

}  // namespace deptrack::site

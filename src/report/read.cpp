// Reading an analysed departure: analysis.json ("deptrack-analysis/1") and
// the profile CSVs. Every error names the file and the key path
// ("criteria.min_gradient", "figures[3].value") or the line and column.
#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/report/report.hpp"
#include "io/csv.hpp"

namespace deptrack::report {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::size_t kMaxAnalysisBytes = 64u << 20;

// A JSON object with the file name and the key path it was reached by.
struct Node {
  const Json& j;
  const std::string& file;
  std::string path;  // "" for the root

  std::string Key(std::string_view key) const {
    return path.empty() ? std::string(key) : path + "." + std::string(key);
  }
  [[noreturn]] void Fail(const std::string& key, const std::string& what) const {
    throw InputError(fmt::format("{}: key '{}': {}", file, key, what));
  }
  const Json* Find(std::string_view key) const {
    const auto it = j.find(key);
    return it == j.end() ? nullptr : &*it;
  }
  const Json& Required(std::string_view key) const {
    const Json* v = Find(key);
    if (v == nullptr) Fail(Key(key), "missing");
    return *v;
  }
  Node Object(std::string_view key) const {
    const Json& v = Required(key);
    if (!v.is_object()) Fail(Key(key), "not an object");
    return {v, file, Key(key)};
  }
  std::optional<Node> OptionalObject(std::string_view key) const {
    const Json* v = Find(key);
    if (v == nullptr || v->is_null()) return std::nullopt;
    if (!v->is_object()) Fail(Key(key), "not an object");
    return Node{*v, file, Key(key)};
  }
  const Json& Array(std::string_view key) const {
    const Json& v = Required(key);
    if (!v.is_array()) Fail(Key(key), "not an array");
    return v;
  }
  std::string String(std::string_view key) const {
    const Json& v = Required(key);
    if (!v.is_string()) Fail(Key(key), "not a string");
    return v.get<std::string>();
  }
  // "" when absent or null.
  std::string OptionalString(std::string_view key) const {
    const Json* v = Find(key);
    if (v == nullptr || v->is_null()) return "";
    if (!v->is_string()) Fail(Key(key), "not a string");
    return v->get<std::string>();
  }
  // A number; null is NaN (the analysis writes NaN as null).
  double Number(std::string_view key) const {
    const Json& v = Required(key);
    if (v.is_null()) return kNaN;
    if (!v.is_number()) Fail(Key(key), "not a number");
    return v.get<double>();
  }
  double OptionalNumber(std::string_view key) const {
    return Find(key) == nullptr ? kNaN : Number(key);
  }
  std::vector<std::string> Strings(std::string_view key) const {
    std::vector<std::string> out;
    const Json* v = Find(key);
    if (v == nullptr || v->is_null()) return out;
    if (!v->is_array()) Fail(Key(key), "not an array");
    for (std::size_t i = 0; i < v->size(); ++i) {
      if (!(*v)[i].is_string()) Fail(fmt::format("{}[{}]", Key(key), i), "not a string");
      out.push_back((*v)[i].get<std::string>());
    }
    return out;
  }
};

Node Element(const Node& parent, const Json& array, std::string_view key, std::size_t i) {
  const std::string path = fmt::format("{}[{}]", parent.Key(key), i);
  if (!array[i].is_object()) parent.Fail(path, "not an object");
  return {array[i], parent.file, path};
}

// [[e, n], ...]
std::vector<PointEn> Points(const Node& parent, std::string_view key) {
  const Json& a = parent.Array(key);
  std::vector<PointEn> out;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const Json& p = a[i];
    if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number())
      parent.Fail(fmt::format("{}[{}]", parent.Key(key), i), "not a pair [e_m, n_m] of numbers");
    out.push_back({p[0].get<double>(), p[1].get<double>()});
  }
  return out;
}

std::vector<Figure> Figures(const Node& parent) {
  const Json& a = parent.Array("figures");
  std::vector<Figure> out;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const Node f = Element(parent, a, "figures", i);
    Figure g;
    g.key = f.String("key");
    if (g.key.empty()) f.Fail(f.Key("key"), "empty");
    g.label = f.OptionalString("label");
    if (g.label.empty()) g.label = g.key;
    g.unit = f.OptionalString("unit");
    g.value = f.Number("value");
    g.sigma = f.OptionalNumber("sigma");
    g.limit = f.OptionalNumber("limit");
    g.margin = f.OptionalNumber("margin");
    g.margin_sigma = f.OptionalNumber("margin_sigma");
    g.verdict = f.String("verdict");
    g.note = f.OptionalString("note");
    g.at_along_m = f.OptionalNumber("at_along_m");
    g.at_height_m = f.OptionalNumber("at_height_m");
    g.at_utc = f.OptionalString("at_utc");
    out.push_back(std::move(g));
  }
  return out;
}

void CheckVerdict(const Node& n, std::string_view key, const std::string& v) {
  if (v != "pass" && v != "fail" && v != "undecided" && v != "incomplete")
    n.Fail(n.Key(key), fmt::format("'{}' is not pass, fail, undecided or incomplete", v));
}

Json ParseJson(const std::string& text, const std::string& name) {
  try {
    return Json::parse(text);
  } catch (const Json::parse_error& e) {
    // Byte offset to a line number for the message.
    const std::size_t at = std::min<std::size_t>(e.byte, text.size());
    const auto line = 1 + std::count(text.begin(), text.begin() + static_cast<long>(at), '\n');
    std::string what = e.what();
    if (const auto p = what.find("parse error"); p != std::string::npos) what = what.substr(p);
    throw InputError(fmt::format("{}:{}: not valid JSON: {}", name, line, what));
  }
}

}  // namespace

std::string Departure::Day() const {
  const auto digits = [&](std::size_t from, std::size_t n) {
    for (std::size_t i = from; i < from + n; ++i)
      if (i >= first_utc.size() || first_utc[i] < '0' || first_utc[i] > '9') return false;
    return true;
  };
  if (first_utc.size() >= 10 && digits(0, 4) && first_utc[4] == '-' && digits(5, 2) &&
      first_utc[7] == '-' && digits(8, 2))
    return first_utc.substr(0, 10);
  return "undated";
}

const Figure* Departure::FindFigure(std::string_view key) const {
  for (const Figure& f : figures)
    if (f.key == key) return &f;
  return nullptr;
}

Departure ParseAnalysisJson(const std::string& text, const std::string& name) {
  const Json root = ParseJson(text, name);
  if (!root.is_object()) throw InputError(name + ": not a JSON object");
  const Node r{root, name, ""};
  const std::string format = r.String("format");
  if (format != "deptrack-analysis/1")
    r.Fail("format", fmt::format("'{}' is not deptrack-analysis/1", format));

  Departure d;
  d.id = r.String("id");
  if (d.id.empty()) r.Fail("id", "empty");

  const Node c = r.Object("criteria");
  d.criteria.set = c.OptionalString("set");
  d.criteria.name = c.String("name");
  d.criteria.der_crossing_height_m = c.Number("der_crossing_height_m");
  d.criteria.min_gradient = c.Number("min_gradient");
  d.criteria.gradient_origin_m = c.Number("gradient_origin_m");
  d.criteria.surface_origin_m = c.Number("surface_origin_m");
  d.criteria.surface_gradient = c.Number("surface_gradient");
  d.criteria.surface_name = c.OptionalString("surface_name");
  d.criteria.min_turn_height_m = c.Number("min_turn_height_m");
  d.criteria.area_half_width_m = c.OptionalNumber("area_half_width_m");
  d.criteria.area_splay_deg = c.OptionalNumber("area_splay_deg");

  const Node rw = r.Object("runway");
  d.runway = rw.String("name");
  d.site = rw.OptionalString("site");

  const Node g = r.Object("geometry");
  d.runway_enu_m = Points(g, "runway_enu_m");
  if (d.runway_enu_m.size() != 2) g.Fail(g.Key("runway_enu_m"), "needs two points (start, DER)");
  d.climb_area_enu_m = Points(g, "climb_area_enu_m");
  if (g.Find("obstacles") != nullptr) {
    const Json& obs = g.Array("obstacles");
    for (std::size_t i = 0; i < obs.size(); ++i) {
      const Node o = Element(g, obs, "obstacles", i);
      d.obstacles.push_back({o.String("name"), o.Number("e_m"), o.Number("n_m"),
                             o.OptionalNumber("along_m"), o.OptionalNumber("cross_m"),
                             o.Number("height_m")});
    }
  }

  const Node t = r.Object("track");
  d.first_utc = t.String("first_utc");
  d.last_utc = t.OptionalString("last_utc");

  d.aircraft_size_m = kNaN;
  if (const auto a = r.OptionalObject("aircraft")) {
    d.aircraft_type = a->OptionalString("type");
    d.aircraft_size_m = a->OptionalNumber("size_m");
  }

  d.figures = Figures(r);
  d.failed = r.Strings("failed");
  d.undecided = r.Strings("undecided");
  d.verdict = r.String("verdict");
  CheckVerdict(r, "verdict", d.verdict);

  if (const auto tr = r.OptionalObject("truth")) {
    TruthResult truth;
    truth.verdict = tr->String("verdict");
    CheckVerdict(*tr, "verdict", truth.verdict);
    truth.figures = Figures(*tr);
    d.truth = std::move(truth);
  }
  return d;
}

std::vector<ProfileSample> ParseProfileCsv(const std::string& text, const std::string& name) {
  const auto lines = io::csv::SplitLines(text);
  std::size_t first = 0;
  while (first < lines.size() && io::csv::IsBlankOrComment(lines[first])) ++first;
  if (first == lines.size()) throw InputError(name + ": empty (no header line)");
  const auto header = io::csv::Split(lines[first]);
  const auto column = [&](std::string_view col, bool required) {
    const int i = io::csv::Column(header, col);
    if (i < 0 && required)
      throw InputError(
          fmt::format("{}:{}: header has no column '{}'", name, first + 1, std::string(col)));
    return i;
  };
  struct Num {
    const char* name;
    double ProfileSample::*field;
    bool required;
  };
  const Num nums[] = {
      {"e_m", &ProfileSample::e_m, true},
      {"n_m", &ProfileSample::n_m, true},
      {"along_m", &ProfileSample::along_m, true},
      {"cross_m", &ProfileSample::cross_m, true},
      {"height_m", &ProfileSample::height_m, true},
      {"track_distance_m", &ProfileSample::track_distance_m, true},
      {"sigma_along_m", &ProfileSample::sigma_along_m, false},
      {"sigma_cross_m", &ProfileSample::sigma_cross_m, false},
      {"sigma_height_m", &ProfileSample::sigma_height_m, true},
      {"ground_speed_mps", &ProfileSample::ground_speed_mps, false},
      {"climb_rate_mps", &ProfileSample::climb_rate_mps, false},
      {"track_deg", &ProfileSample::track_deg, false},
  };
  std::vector<int> idx;
  for (const Num& n : nums) idx.push_back(column(n.name, n.required));
  const int utc = column("utc", true);
  const int segment = column("segment", false);

  std::vector<ProfileSample> out;
  for (std::size_t l = first + 1; l < lines.size(); ++l) {
    if (io::csv::IsBlankOrComment(lines[l])) continue;
    const auto cells = io::csv::Split(lines[l]);
    if (cells.size() != header.size())
      throw InputError(fmt::format("{}:{}: {} cells, the header has {}", name, l + 1, cells.size(),
                                   header.size()));
    ProfileSample s;
    for (std::size_t k = 0; k < std::size(nums); ++k) {
      if (idx[k] < 0) {
        s.*nums[k].field = kNaN;
        continue;
      }
      const std::string_view cell = io::csv::Trim(cells[static_cast<std::size_t>(idx[k])]);
      if (cell.empty() || cell == "nan" || cell == "NaN") {
        s.*nums[k].field = kNaN;
        continue;
      }
      const auto v = io::csv::ParseDouble(cell);
      if (!v)
        throw InputError(fmt::format("{}:{}: column '{}': '{}' is not a number", name, l + 1,
                                     nums[k].name, std::string(cell)));
      s.*nums[k].field = *v;
    }
    s.utc = std::string(cells[static_cast<std::size_t>(utc)]);
    if (segment >= 0) s.segment = std::string(cells[static_cast<std::size_t>(segment)]);
    out.push_back(std::move(s));
  }
  if (out.empty()) throw InputError(name + ": no rows after the header");
  return out;
}

Departure ReadDeparture(const std::string& folder) {
  const std::string json_path = (fs::path(folder) / "analysis.json").string();
  const std::string profile_path = (fs::path(folder) / "profile.csv").string();
  const std::string truth_path = (fs::path(folder) / "truth_profile.csv").string();
  Departure d = ParseAnalysisJson(
      files::ReadTextFile(json_path, "analysis JSON", kMaxAnalysisBytes), json_path);
  d.folder = folder;
  d.profile = ParseProfileCsv(
      files::ReadTextFile(profile_path, "profile CSV", files::kMaxTableBytes), profile_path);
  std::error_code ec;
  if (fs::exists(truth_path, ec))
    d.truth_profile = ParseProfileCsv(
        files::ReadTextFile(truth_path, "truth profile CSV", files::kMaxTableBytes), truth_path);
  return d;
}

std::vector<std::string> FindDepartureFolders(const std::string& path) {
  std::error_code ec;
  const auto st = fs::status(path, ec);
  if (ec || !fs::exists(st)) throw InputError(path + ": no such file or folder");
  if (!fs::is_directory(st))
    throw InputError(path + ": not a folder (give an analysed departure's folder or its parent)");
  if (fs::exists(fs::path(path) / "analysis.json")) return {path};
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(path, ec)) {
    // Hidden folders are unfinished writes (files::AtomicDirectory) or not ours.
    if (e.path().filename().string().front() == '.') continue;
    if (e.is_directory(ec) && fs::exists(e.path() / "analysis.json", ec))
      out.push_back(e.path().string());
  }
  if (ec) throw InputError(fmt::format("{}: cannot list ({})", path, ec.message()));
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace deptrack::report

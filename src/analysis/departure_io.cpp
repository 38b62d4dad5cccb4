#include "deptrack/analysis/departure_io.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <toml++/toml.h>

#include <cmath>
#include <filesystem>

#include "core/toml_reader.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/core/json.hpp"
#include "deptrack/core/markup.hpp"
#include "deptrack/site/site.hpp"
#include "io/cells.hpp"
#include "io/csv.hpp"

namespace deptrack::analysis {
namespace fs = std::filesystem;
namespace csv = io::csv;
using nlohmann::ordered_json;

namespace {

using json::Number;
// Rounded for files people read: 1e-3 of the unit is below every σ here.
ordered_json Round(double v, int digits = 3) {
  if (!std::isfinite(v)) return nullptr;
  const double s = std::pow(10.0, digits);
  return std::round(v * s) / s;
}

}  // namespace

io::ReadResult<FusedTrack> ReadFusedTrack(const std::string& path, bool include_monocular) {
  return ParseFusedTrack(files::ReadTextFile(path, "fused track CSV", files::kMaxTableBytes), path,
                         include_monocular);
}

io::ReadResult<FusedTrack> ParseFusedTrack(const std::string& text, const std::string& path,
                                           bool include_monocular) {
  namespace cells = io::cells;
  const auto lines = cells::TextLines(text);
  io::ReadResult<FusedTrack> result;
  size_t first = 0;
  while (first < lines.size() && csv::IsBlankOrComment(lines[first])) ++first;
  if (first == lines.size()) throw InputError(path + ": empty file (no header, no rows)");
  const auto header = csv::Split(lines[first]);
  const auto col = [&](std::string_view n) { return csv::Column(header, n); };
  const int c_t = col("utc"), c_status = col("status"), c_segment = col("segment"),
            c_size = col("size_m");
  const int c_p[3] = {col("e_m"), col("n_m"), col("u_m")};
  const int c_v[3] = {col("ve_mps"), col("vn_mps"), col("vu_mps")};
  const int c_s[3] = {col("sigma_e_m"), col("sigma_n_m"), col("sigma_u_m")};
  const int c_c[3] = {col("cov_en_m2"), col("cov_eu_m2"), col("cov_nu_m2")};
  const int c_sv[3] = {col("sigma_ve_mps"), col("sigma_vn_mps"), col("sigma_vu_mps")};
  for (int c :
       {c_t, c_status, c_p[0], c_p[1], c_p[2], c_v[0], c_v[1], c_v[2], c_s[0], c_s[1], c_s[2]}) {
    if (c < 0)
      throw InputError(fmt::format(
          "{}:{}: not a fused track (smoothed.csv or filtered.csv: need utc, e_m, n_m, u_m, "
          "sigma_e_m, sigma_n_m, sigma_u_m, ve_mps, vn_mps, vu_mps, status)",
          path, first + 1));
  }
  const bool has_cov = c_c[0] >= 0 && c_c[1] >= 0 && c_c[2] >= 0;
  const bool has_sv = c_sv[0] >= 0 && c_sv[1] >= 0 && c_sv[2] >= 0;
  if (!has_sv)
    result.warnings.push_back(path +
                              ": no velocity σ columns (an older file): velocity σ derived from "
                              "the position σ over the state spacing");
  std::optional<TimeBase> base;
  const double big = io::kMaxAbsEnuM;
  for (size_t i = first + 1; i < lines.size(); ++i) {
    if (csv::IsBlankOrComment(lines[i])) continue;
    const int line_no = static_cast<int>(i + 1);
    const auto row = csv::Split(lines[i]);
    ++result.value.rows;
    auto reject = [&](std::string msg) {
      result.rejected.push_back({path, line_no, std::move(msg)});
    };
    if (row.size() != header.size()) {
      reject(fmt::format("{} columns, header has {}", row.size(), header.size()));
      continue;
    }
    const std::string_view status = row[static_cast<size_t>(c_status)];
    const bool mono = status == "filtered_mono" || status == "smoothed_mono";
    if (mono) ++result.value.monocular_rows;
    if (status != "filtered" && status != "smoothed" && !(mono && include_monocular)) continue;
    std::string error;
    const auto t = cells::Time(row, c_t, "utc", &error);
    if (!t) {
      reject(error);
      continue;
    }
    TrackState s;
    s.t = t->t;
    bool ok = true;
    const auto number = [&](int c, std::string_view name, double lo, double hi,
                            std::string_view unit) {
      if (!ok) return 0.0;
      const auto v = cells::Number(row, c, name, lo, hi, unit, &error);
      ok = v.has_value();
      return v.value_or(0.0);
    };
    static constexpr std::string_view kP[3] = {"e_m", "n_m", "u_m"};
    static constexpr std::string_view kV[3] = {"ve_mps", "vn_mps", "vu_mps"};
    static constexpr std::string_view kS[3] = {"sigma_e_m", "sigma_n_m", "sigma_u_m"};
    static constexpr std::string_view kC[3] = {"cov_en_m2", "cov_eu_m2", "cov_nu_m2"};
    static constexpr std::string_view kSv[3] = {"sigma_ve_mps", "sigma_vn_mps", "sigma_vu_mps"};
    Eigen::Vector3d sigma;
    for (int k = 0; k < 3; ++k) {
      s.p_enu_m[k] = number(c_p[k], kP[k], -big, big, "m");
      s.v_enu_mps[k] = number(c_v[k], kV[k], -1000, 1000, "m/s");
      sigma[k] = number(c_s[k], kS[k], 0, big, "m");
      s.p_cov_m2(k, k) = sigma[k] * sigma[k];
      if (has_sv) {
        const double sv = number(c_sv[k], kSv[k], 0, 1000, "m/s");
        s.v_cov(k, k) = sv * sv;
      }
    }
    if (has_cov) {
      const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
      for (int k = 0; k < 3; ++k) {
        const auto [a, b] = pairs[k];
        const double c = number(c_c[k], kC[k], -big * big, big * big, "m²");
        s.p_cov_m2(a, b) = s.p_cov_m2(b, a) = c;
      }
    }
    if (c_segment >= 0 && ok) {
      const auto seg = cells::Integer(row, c_segment, "segment", 0, 1e9, &error);
      ok = seg.has_value();
      s.segment = static_cast<int>(seg.value_or(0));
    }
    if (!ok) {
      reject(error);
      continue;
    }
    if (c_size >= 0 && !row[static_cast<size_t>(c_size)].empty()) {
      if (const auto v = csv::ParseDouble(row[static_cast<size_t>(c_size)]);
          v && *v > 0 && *v < 1000)
        result.value.size_m = *v;
    }
    if (!base) base = t->base;
    if (*base != t->base) {
      reject("mixes a bare time of day with full dates");
      continue;
    }
    if (!result.value.states.empty() && s.t <= result.value.states.back().t) {
      reject("its time is not after the row before's");
      continue;
    }
    result.value.states.push_back(s);
  }
  auto& st = result.value.states;
  if (!has_sv) {
    // σ of a velocity from two positions dt apart: √2 σp / dt.
    for (size_t i = 0; i < st.size(); ++i) {
      const size_t j = i + 1 < st.size() ? i + 1 : (i > 0 ? i - 1 : i);
      const double dt = std::abs(ToSeconds(st[j].t - st[i].t));
      if (dt <= 0) continue;
      st[i].v_cov = st[i].p_cov_m2 * (2.0 / (dt * dt));
    }
  }
  result.value.base = base.value_or(TimeBase::kUnixEpoch);
  return result;
}

std::vector<TrackState> TruthStates(const io::TruthTrack& truth, const geo::LocalFrame& frame) {
  const auto& s = truth.samples;
  if (s.size() < 2)
    throw InputError(fmt::format("a truth track needs at least two samples, it has {}", s.size()));
  std::vector<TrackState> out(s.size());
  for (size_t i = 0; i < s.size(); ++i) {
    out[i].t = s[i].t;
    out[i].p_enu_m = frame.EnuFromLla(s[i].lla);
  }
  for (size_t i = 0; i < s.size(); ++i) {
    const size_t a = i > 0 ? i - 1 : i, b = i + 1 < s.size() ? i + 1 : i;
    const double dt = ToSeconds(out[b].t - out[a].t);
    if (dt > 0) out[i].v_enu_mps = (out[b].p_enu_m - out[a].p_enu_m) / dt;
  }
  return out;
}

AnalysisOptions AnalysisOptionsFromToml(const std::string& text, const std::string& source_name) {
  const toml::table doc = ParseTomlConfig(text, source_name);
  for (auto&& [key, node] : doc) {
    if (key.str() != "analysis")
      throw ConfigError(fmt::format("{}: unknown table '{}' (known: [analysis])",
                                    Where(source_name, key.source()), key.str()));
  }
  AnalysisOptions o;
  const toml::table* t = doc["analysis"].as_table();
  if (t == nullptr) return o;
  TomlOptionReader r(*t, source_name, "analysis");
  r.ReadEnum(
      "criteria", o.criteria,
      EnumNames<CriteriaSet>{{"terps", CriteriaSet::kTerps}, {"pans-ops", CriteriaSet::kPansOps}});
  r.ReadNumber("decision_sigma", o.decision_sigma);
  r.ReadNumber("turn_heading_change_deg", o.turn_heading_change_deg);
  r.ReadBool("include_monocular", o.include_monocular);
  r.Allow("segments_nm");
  if (const toml::node* n = t->get("segments_nm")) {
    const auto bad = [&](const toml::node& at) {
      r.Fail(at.source(),
             "key 'segments_nm' must be an array of [from, to] pairs of numbers, NM (e.g. [[0, "
             "1], [1, 2]])");
    };
    const toml::array* arr = n->as_array();
    if (arr == nullptr) bad(*n);
    o.segments_nm.clear();
    for (const toml::node& e : *arr) {
      const toml::array* pair = e.as_array();
      if (pair == nullptr || pair->size() != 2 || !(*pair)[0].is_number() ||
          !(*pair)[1].is_number())
        bad(e);
      o.segments_nm.emplace_back((*pair)[0].value<double>().value(),
                                 (*pair)[1].value<double>().value());
    }
  }
  r.RejectUnknown();
  if (const std::string problem = o.Validate(); !problem.empty()) r.Fail(t->source(), problem);
  return o;
}

AnalysisOptions LoadAnalysisOptions(const std::string& path) {
  return AnalysisOptionsFromToml(files::ReadTextFile(path, "analysis options file",
                                                     files::kMaxConfigBytes, files::Kind::kConfig),
                                 path);
}

namespace {

ordered_json FiguresJson(const DepartureAnalysis& a, TimeBase base) {
  ordered_json figs = ordered_json::array();
  for (const Figure& f : a.figures) {
    figs.push_back({{"key", f.key},
                    {"label", f.label},
                    {"unit", f.unit},
                    {"value", Round(f.value)},
                    {"sigma", Round(f.sigma)},
                    {"limit", Round(f.limit)},
                    {"margin", Round(f.margin)},
                    {"margin_sigma", Round(f.margin_sigma)},
                    {"verdict", ToString(f.verdict)},
                    {"note", f.note},
                    {"at_along_m", Round(f.at_along_m)},
                    {"at_height_m", Round(f.at_height_m)},
                    {"at_utc", f.has_time ? ordered_json(FormatUtc(f.at_t, base)) : nullptr}});
  }
  return figs;
}

// fail > undecided > incomplete (a criterion the track cannot decide) > pass.
std::string OverallVerdict(const DepartureAnalysis& a) {
  if (!a.failed.empty()) return "fail";
  if (!a.undecided.empty()) return "undecided";
  return a.not_decidable.empty() ? "pass" : "incomplete";
}

ordered_json ResultJson(const DepartureAnalysis& a) {
  return {{"figures", FiguresJson(a, a.profile.base)},
          {"failed", a.failed},
          {"undecided", a.undecided},
          {"not_decidable", a.not_decidable},
          {"verdict", OverallVerdict(a)}};
}

// The initial climb area as a polygon in the site's ENU frame: from the DER
// (±half width) to where the splay reaches at `length_m` along.
std::vector<Eigen::Vector3d> ClimbAreaEnu(const Criteria& c, const RunwayGeometry& g,
                                          double length_m) {
  const double far_half = c.area_half_width_m + length_m * std::tan(c.area_splay_deg * M_PI / 180);
  const auto at = [&](double along, double cross) {
    return g.runway.EnuFromRunway({along, cross, 0.0});
  };
  return {at(0, -c.area_half_width_m), at(length_m, -far_half), at(length_m, far_half),
          at(0, c.area_half_width_m), at(0, -c.area_half_width_m)};
}

double AreaLength(const Profile& p) {
  double far = 0;
  for (const auto& q : p.points) far = std::max(far, q.along_m);
  return std::max(far, kMPerNm);
}

}  // namespace

nlohmann::ordered_json AnalysisJson(const DepartureAnalysis& a, const RunwayGeometry& g,
                                    const DepartureInfo& info) {
  const Criteria& c = a.criteria;
  const Profile& p = a.profile;
  ordered_json j;
  j["format"] = "deptrack-analysis/1";
  j["id"] = info.id;
  j["criteria"] = {{"set", ToString(c.set)},
                   {"name", c.name},
                   {"der_crossing_height_m", c.der_crossing_height_m},
                   {"min_gradient", c.min_gradient},
                   {"gradient_origin_m", c.gradient_origin_m},
                   {"surface_origin_m", c.surface_origin_m},
                   {"surface_gradient", c.surface_gradient},
                   {"surface_name", c.surface_name},
                   {"min_turn_height_m", c.min_turn_height_m},
                   {"area_half_width_m", c.area_half_width_m},
                   {"area_splay_deg", c.area_splay_deg}};
  ordered_json segs = ordered_json::array();
  for (const auto& [from, to] : a.options.segments_nm) segs.push_back({from, to});
  j["options"] = {{"criteria", ToString(a.options.criteria)},
                  {"segments_nm", segs},
                  {"decision_sigma", a.options.decision_sigma},
                  {"turn_heading_change_deg", a.options.turn_heading_change_deg},
                  {"include_monocular", a.options.include_monocular}};
  const geo::Lla& der = g.runway.departure_end();
  j["runway"] = {{"name", info.runway_name},
                 {"site", info.site_name},
                 {"length_m", Round(g.runway.length_m())},
                 {"elevation_offset_m", Round(g.elevation_offset_m)},
                 {"departure_bearing_deg", Round(g.runway.departure_bearing_deg(), 4)},
                 {"der",
                  {{"lat_deg", der.lat_deg},
                   {"lon_deg", der.lon_deg},
                   {"h_ellipsoid_m", Round(der.h_ellipsoid_m)}}}};
  const auto en = [&](const Eigen::Vector3d& v) {
    return ordered_json::array({Round(v.x()), Round(v.y())});
  };
  ordered_json area = ordered_json::array();
  for (const auto& v : ClimbAreaEnu(c, g, AreaLength(p))) area.push_back(en(v));
  ordered_json obstacles = ordered_json::array();
  for (const Obstacle& o : g.obstacles) {
    const Eigen::Vector3d e = g.frame.EnuFromLla(o.top);
    const geo::RunwayCoords rc = g.runway.FromEnu(e);
    obstacles.push_back({{"name", o.name},
                         {"e_m", Round(e.x())},
                         {"n_m", Round(e.y())},
                         {"along_m", Round(rc.along_m)},
                         {"cross_m", Round(rc.cross_m)},
                         {"height_m", Round(rc.height_m - g.elevation_offset_m)}});
  }
  j["geometry"] = {{"runway_enu_m",
                    {en(g.runway.EnuFromRunway({-g.runway.length_m(), 0, 0})),
                     en(g.runway.EnuFromRunway({0, 0, 0}))}},
                   {"climb_area_enu_m", area},
                   {"obstacles", obstacles}};
  double top = 0, far = 0;
  for (const auto& q : p.points) {
    top = std::max(top, q.height_m);
    far = std::max(far, q.track_distance_m);
  }
  j["track"] = {{"first_utc", FormatUtc(p.points.front().t, p.base)},
                {"last_utc", FormatUtc(p.points.back().t, p.base)},
                {"states", p.points.size()},
                {"starts_after_der", p.starts_after_der},
                {"max_height_ft", Round(top * kFtPerM, 1)},
                {"max_track_distance_nm", Round(far / kMPerNm, 3)}};
  j["aircraft"] = info.size_m > 0 || !info.aircraft.empty()
                      ? ordered_json{{"size_m", Number(info.size_m > 0 ? info.size_m : kNaN)},
                                     {"type", info.aircraft}}
                      : ordered_json(nullptr);
  const ordered_json result = ResultJson(a);
  for (const auto& [k, v] : result.items()) j[k] = v;
  return j;
}

std::string ProfileCsv(const Profile& p, const RunwayGeometry& g) {
  std::string out =
      "utc,e_m,n_m,along_m,cross_m,height_m,track_distance_m,sigma_along_m,sigma_cross_m,"
      "sigma_height_m,ground_speed_mps,sigma_ground_speed_mps,climb_rate_mps,"
      "sigma_climb_rate_mps,track_deg,sigma_track_deg,lat_deg,lon_deg,h_ellipsoid_m,segment\n";
  for (const ProfilePoint& q : p.points) {
    const Eigen::Vector3d e = g.frame.EnuFromLla({q.lat_deg, q.lon_deg, q.h_ellipsoid_m});
    out += fmt::format(
        "{},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},{:.3f},"
        "{:.3f},{:.3f},{:.3f},{:.9f},{:.9f},{:.3f},{}\n",
        FormatUtc(q.t, p.base), e.x(), e.y(), q.along_m, q.cross_m, q.height_m, q.track_distance_m,
        q.sigma_along_m, q.sigma_cross_m, q.sigma_height_m, q.ground_speed_mps,
        q.sigma_ground_speed_mps, q.climb_rate_mps, q.sigma_climb_rate_mps, q.track_deg,
        q.sigma_track_deg, q.lat_deg, q.lon_deg, q.h_ellipsoid_m, q.segment);
  }
  return out;
}

std::string AdsbCsv(const Profile& p, const RunwayGeometry& g, const std::string& id) {
  // The column names of ADS-B track analysis libraries (traffic's
  // Flight.data): altitudes in feet, speeds in knots, rates in ft/min.
  // `altitude` is the geometric height above MSL (h − N), not a barometric
  // one; `geoaltitude` the height above the WGS-84 ellipsoid.
  std::string out =
      "flight_id,timestamp,latitude,longitude,altitude,geoaltitude,groundspeed,track,"
      "vertical_rate,sigma_altitude_ft,sigma_horizontal_m\n";
  constexpr double kKtPerMps = 3600.0 / kMPerNm;
  for (const ProfilePoint& q : p.points) {
    // In [0, 360) as printed: 359.97 would print as 360.0.
    double track = std::round(q.track_deg * 10) / 10;
    if (track >= 360.0) track -= 360.0;
    out +=
        fmt::format("{},{},{:.7f},{:.7f},{:.1f},{:.1f},{:.1f},{:.1f},{:.0f},{:.1f},{:.2f}\n", id,
                    FormatUtc(q.t, p.base), q.lat_deg, q.lon_deg,
                    (q.h_ellipsoid_m - g.geoid_separation_m) * kFtPerM, q.h_ellipsoid_m * kFtPerM,
                    q.ground_speed_mps * kKtPerMps, track, q.climb_rate_mps * kFtPerM * 60.0,
                    q.sigma_height_m * kFtPerM, std::hypot(q.sigma_along_m, q.sigma_cross_m));
  }
  return out;
}

std::string GeoJson(const Profile& p, const RunwayGeometry& g, const DepartureInfo& info) {
  // RFC 7946: [longitude, latitude, height]; heights here above MSL.
  const auto pos = [&](const geo::Lla& l) {
    return ordered_json::array({Round(l.lon_deg, 8), Round(l.lat_deg, 8),
                                Round(l.h_ellipsoid_m - g.geoid_separation_m, 2)});
  };
  ordered_json line = ordered_json::array();
  for (const ProfilePoint& q : p.points)
    line.push_back(pos({q.lat_deg, q.lon_deg, q.h_ellipsoid_m}));
  ordered_json features = ordered_json::array();
  features.push_back({{"type", "Feature"},
                      {"geometry", {{"type", "LineString"}, {"coordinates", line}}},
                      {"properties",
                       {{"kind", "track"},
                        {"id", info.id},
                        {"first_utc", FormatUtc(p.points.front().t, p.base)},
                        {"last_utc", FormatUtc(p.points.back().t, p.base)},
                        {"heights", "MSL, metres"}}}});
  features.push_back({{"type", "Feature"},
                      {"geometry",
                       {{"type", "LineString"},
                        {"coordinates", {pos(g.runway.start()), pos(g.runway.departure_end())}}}},
                      {"properties", {{"kind", "runway"}, {"name", info.runway_name}}}});
  for (const Obstacle& o : g.obstacles) {
    features.push_back({{"type", "Feature"},
                        {"geometry", {{"type", "Point"}, {"coordinates", pos(o.top)}}},
                        {"properties", {{"kind", "obstacle"}, {"name", o.name}}}});
  }
  return ordered_json{{"type", "FeatureCollection"}, {"features", features}}.dump(1) + "\n";
}

std::string Kml(const Profile& p, const RunwayGeometry& g, const DepartureInfo& info) {
  std::string coords;
  for (const ProfilePoint& q : p.points)
    coords += fmt::format("{:.8f},{:.8f},{:.2f} ", q.lon_deg, q.lat_deg,
                          q.h_ellipsoid_m - g.geoid_separation_m);
  const auto& s = g.runway.start();
  const auto& d = g.runway.departure_end();
  std::string out = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  out += "<kml xmlns=\"http://www.opengis.net/kml/2.2\"><Document>\n";
  out += fmt::format("<name>{}</name>\n", EscapeMarkup(info.id));
  out += fmt::format(
      "<Placemark><name>{}</name><LineString><extrude>1</extrude><altitudeMode>absolute</"
      "altitudeMode><coordinates>{}</coordinates></LineString></Placemark>\n",
      EscapeMarkup(info.id), coords);
  out += fmt::format(
      "<Placemark><name>runway {}</name><LineString><altitudeMode>clampToGround</"
      "altitudeMode><coordinates>{:.8f},{:.8f},0 {:.8f},{:.8f},0</coordinates></LineString></"
      "Placemark>\n",
      EscapeMarkup(info.runway_name), s.lon_deg, s.lat_deg, d.lon_deg, d.lat_deg);
  for (const Obstacle& o : g.obstacles) {
    out += fmt::format(
        "<Placemark><name>{}</name><Point><altitudeMode>absolute</altitudeMode><coordinates>{:.8f},"
        "{:.8f},{:.2f}</coordinates></Point></Placemark>\n",
        EscapeMarkup(o.name), o.top.lon_deg, o.top.lat_deg,
        o.top.h_ellipsoid_m - g.geoid_separation_m);
  }
  out += "</Document></kml>\n";
  return out;
}

FolderAnalysis AnalyzeDepartureFolder(const std::string& folder, const AnalysisOptions& options,
                                      const site::Site* site, const io::TruthTrack* truth) {
  const fs::path dir(folder);
  if (!fs::is_directory(dir)) throw InputError(folder + ": not a departure folder");
  std::optional<site::Site> own;
  if (site == nullptr) {
    const fs::path s = dir / "site.toml";
    if (!fs::exists(s))
      throw InputError(folder +
                       ": has no site.toml (recorded before it was kept): give the site file");
    own = site::LoadSite(s.string());
    site = &*own;
  }
  FolderAnalysis out{{}, RunwayGeometryFromSite(*site), {}, {}, std::nullopt, {}};
  out.info.runway_name = site->runway_name;
  out.info.site_name = site->name;
  out.info.id = dir.filename().string();
  if (out.info.id.empty()) out.info.id = dir.parent_path().filename().string();
  const fs::path meta = dir / "departure.json";
  if (fs::exists(meta)) {
    try {
      const auto j = nlohmann::json::parse(
          files::ReadTextFile(meta.string(), "departure metadata", files::kMaxConfigBytes));
      if (j.contains("aircraft") && j["aircraft"].is_string()) out.info.aircraft = j["aircraft"];
    } catch (const nlohmann::json::exception& e) {
      out.warnings.push_back(fmt::format("{}: not read ({})", meta.string(), e.what()));
    }
  }
  fs::path track = dir / "smoothed.csv";
  if (!fs::exists(track)) track = dir / "filtered.csv";
  if (!fs::exists(track))
    throw InputError(folder + ": no smoothed.csv or filtered.csv (not a departure folder?)");
  auto read = ReadFusedTrack(track.string(), options.include_monocular);
  for (const auto& d : read.rejected) out.warnings.push_back(d.str());
  for (const auto& w : read.warnings) out.warnings.push_back(w);
  out.info.size_m = read.value.size_m;
  if (read.value.states.size() < 2)
    throw InputError(fmt::format(
        "{}: {} usable states ({} rows, {} only one camera saw{}): a departure needs at least two",
        track.string(), read.value.states.size(), read.value.rows, read.value.monocular_rows,
        options.include_monocular ? "" : ", left out"));
  try {
    const Profile profile = MakeProfile(read.value.states, read.value.base, out.geometry);
    out.analysis = Analyze(profile, out.geometry, options);
  } catch (const ConfigError&) {
    throw;
  } catch (const InputError& e) {
    throw InputError(track.string() + ": " + e.what());
  }
  out.json = AnalysisJson(out.analysis, out.geometry, out.info);
  if (truth != nullptr) {
    // The truth over the tracked span only: a figure over more of the
    // flight (the largest offset, a gradient to 2 NM) would not compare.
    io::TruthTrack span{truth->base, {}};
    const TimeNs t0 = read.value.states.front().t, t1 = read.value.states.back().t;
    for (const auto& s : truth->samples)
      if (s.t >= t0 && s.t <= t1) span.samples.push_back(s);
    if (span.samples.size() < 2)
      throw InputError(fmt::format("the truth has {} samples within the track's {} to {}",
                                   span.samples.size(), FormatUtc(t0, read.value.base),
                                   FormatUtc(t1, read.value.base)));
    const Profile tp =
        MakeProfile(TruthStates(span, out.geometry.frame), truth->base, out.geometry);
    out.truth = Analyze(tp, out.geometry, options);
    out.json["truth"] = ResultJson(*out.truth);
  }
  return out;
}

void WriteAnalysisOutputs(const FolderAnalysis& a, const std::string& out_dir) {
  files::EnsureWritableDirectory(out_dir, "analysis folder");
  const auto path = [&](std::string_view n) { return (fs::path(out_dir) / n).string(); };
  files::WriteFileAtomically(path("analysis.json"), a.json.dump(1) + "\n");
  files::WriteFileAtomically(path("profile.csv"), ProfileCsv(a.analysis.profile, a.geometry));
  files::WriteFileAtomically(path("adsb.csv"), AdsbCsv(a.analysis.profile, a.geometry, a.info.id));
  files::WriteFileAtomically(path("track.geojson"),
                             GeoJson(a.analysis.profile, a.geometry, a.info));
  files::WriteFileAtomically(path("track.kml"), Kml(a.analysis.profile, a.geometry, a.info));
  if (a.truth)
    files::WriteFileAtomically(path("truth_profile.csv"), ProfileCsv(a.truth->profile, a.geometry));
}

}  // namespace deptrack::analysis

#include "deptrack/io/dissertation_csv.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>

#include "io/cells.hpp"
#include "io/csv.hpp"

namespace deptrack::io {
namespace {

std::string StampText(TimeNs t, TimeBase base) {
  std::string s = FormatUtc(t, base);
  // Drop trailing zeros of the fraction (and the point) for messages.
  const size_t dot = s.rfind('.');
  if (dot != std::string::npos) {
    const bool z = !s.empty() && s.back() == 'Z';
    if (z) s.pop_back();
    while (s.size() > dot + 1 && s.back() == '0') s.pop_back();
    if (s.size() == dot + 1) s.pop_back();
    if (z) s.push_back('Z');
  }
  return s;
}

TimeBase GuessBase(TimeNs t) { return t < kNsPerDay ? TimeBase::kTimeOfDay : TimeBase::kUnixEpoch; }

std::string NormaliseName(std::string_view name) {
  std::string out;
  for (const char c : csv::Trim(name)) {
    if (c == ' ' || c == '-')
      out.push_back('_');
    else
      out.push_back(static_cast<char>(std::tolower(static_cast<unsigned char>(c))));
  }
  return out;
}

enum class Role {
  kRemoteX,
  kRemoteY,
  kRemoteArea,
  kMasterX,
  kMasterY,
  kMasterArea,
  kUtc,
  kXEcef,
  kYEcef,
  kZEcef,
  kLat,
  kLon,
  kHEllM,
  kHEllFt,
  kHMslM,
  kHMslFt,
  kSkip
};

std::optional<Role> RoleOf(const std::string& n) {
  struct Alias {
    const char* name;
    Role role;
  };
  static constexpr std::array<Alias, 36> kAliases = {{
      {"remote_x", Role::kRemoteX},
      {"remote_x_px", Role::kRemoteX},
      {"remote_y", Role::kRemoteY},
      {"remote_y_px", Role::kRemoteY},
      {"remote_area", Role::kRemoteArea},
      {"remote_area_px", Role::kRemoteArea},
      {"master_x", Role::kMasterX},
      {"master_x_px", Role::kMasterX},
      {"master_y", Role::kMasterY},
      {"master_y_px", Role::kMasterY},
      {"master_area", Role::kMasterArea},
      {"master_area_px", Role::kMasterArea},
      {"utc", Role::kUtc},
      {"time", Role::kUtc},
      {"utc_time", Role::kUtc},
      {"x_ecef_m", Role::kXEcef},
      {"ecef_x_m", Role::kXEcef},
      {"ecef_x", Role::kXEcef},
      {"y_ecef_m", Role::kYEcef},
      {"ecef_y_m", Role::kYEcef},
      {"ecef_y", Role::kYEcef},
      {"z_ecef_m", Role::kZEcef},
      {"ecef_z_m", Role::kZEcef},
      {"ecef_z", Role::kZEcef},
      {"lat_deg", Role::kLat},
      {"latitude_deg", Role::kLat},
      {"lon_deg", Role::kLon},
      {"longitude_deg", Role::kLon},
      {"h_ellipsoid_m", Role::kHEllM},
      {"h_ellipsoid_ft", Role::kHEllFt},
      {"h_msl_m", Role::kHMslM},
      {"h_msl_ft", Role::kHMslFt},
      {"-", Role::kSkip},
      {"skip", Role::kSkip},
      {"", Role::kSkip},
      {"_", Role::kSkip},
  }};
  for (const auto& a : kAliases)
    if (n == a.name) return a.role;
  return std::nullopt;
}

}  // namespace

std::string StampSpread::Describe() const {
  if (seconds == 0)
    return fmt::format("--row-rate {:g}: no repeated time stamps, nothing spread", row_rate);
  std::string s = fmt::format(
      "spread {} repeated stamps at {:g} rows/s over {} seconds (row j of a stamp → "
      "stamp + j/{:g} s)",
      rows_spread, row_rate, seconds, row_rate);
  if (end_aligned > 0)
    s += fmt::format(
        "; {} seconds with fewer rows that begin a run (the first stamp, or the "
        "first after a missing second) were aligned to the end of the second",
        end_aligned);
  if (short_seconds > 0)
    s += fmt::format(
        "; {} other seconds had fewer than {:g} rows (placed from the start of the "
        "second: up to {:g} s off)",
        short_seconds, row_rate, 1.0 - 1.0 / row_rate);
  if (rows_dropped > 0)
    s += fmt::format("; {} rows did not fit their second and were rejected (listed)", rows_dropped);
  return s;
}

std::vector<size_t> SpreadRepeatedStamps(std::vector<TimeNs>& t, const std::vector<int>& lines,
                                         double row_rate, const std::string& path,
                                         std::vector<Diagnostic>& rejected, StampSpread* spread) {
  StampSpread local;
  StampSpread& st = spread ? *spread : local;
  st = {};
  st.row_rate = row_rate;
  std::vector<size_t> order(t.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return t[a] < t[b]; });
  const std::vector<TimeNs> t0 = t;  // the file's stamps; t receives the spread ones
  std::vector<size_t> keep;
  keep.reserve(order.size());
  size_t g = 0;
  while (g < order.size()) {
    size_t end = g + 1;
    while (end < order.size() && t0[order[end]] == t0[order[g]]) ++end;
    const size_t k = end - g;
    const TimeNs stamp = t0[order[g]];
    keep.push_back(order[g]);
    if (k > 1 && row_rate <= 0.0) {
      for (size_t j = g + 1; j < end; ++j) {
        rejected.push_back(
            {path, lines[order[j]],
             fmt::format("duplicate time stamp (same as line {}); if the file holds several rows "
                         "per second under one stamp, give --row-rate (rows per second) to "
                         "spread them",
                         lines[order[g]])});
      }
    } else if (row_rate > 0.0) {
      // The next stamp of the file (or stamp + 1 s, whichever is earlier)
      // bounds the spread rows.
      TimeNs limit = stamp + kNsPerSecond;
      if (end < order.size()) limit = std::min(limit, t0[order[end]]);
      const double slots = std::ceil(static_cast<double>(limit - stamp) * 1e-9 * row_rate - 1e-9);
      // A whole second with fewer rows than it holds that begins a run (the
      // file's first stamp, or the first after a missing second) was most
      // likely entered part-way: its rows are the second's last ones.
      const bool whole = stamp % kNsPerSecond == 0;
      const bool starts_run = g == 0 || t0[order[g - 1]] != stamp - kNsPerSecond;
      const size_t offset =
          whole && starts_run && static_cast<double>(k) < slots && limit == stamp + kNsPerSecond
              ? static_cast<size_t>(slots) - k
              : 0;
      if (k > 1 || offset > 0) {
        ++st.seconds;
        if (static_cast<double>(k) < slots) ++(offset > 0 ? st.end_aligned : st.short_seconds);
        for (size_t j = 0; j < k; ++j) {
          const size_t i = order[g + j];
          const TimeNs tj = stamp + FromSeconds(static_cast<double>(offset + j) / row_rate);
          if (tj >= limit) {
            ++st.rows_dropped;
            rejected.push_back(
                {path, lines[i],
                 fmt::format("row {} of {} stamped {}: at --row-rate {:g} the stamp holds {:g} "
                             "rows before {}; row skipped",
                             j + 1, k, StampText(stamp, GuessBase(stamp)), row_rate, slots,
                             end < order.size() && t0[order[end]] == limit
                                 ? fmt::format("the next stamp (line {})", lines[order[end]])
                                 : std::string("the next second"))});
            continue;
          }
          ++st.rows_spread;
          t[i] = tj;
          if (j > 0) keep.push_back(i);
        }
      }
    }
    g = end;
  }
  return keep;
}

std::vector<std::string> SplitColumnNames(const std::string& list) {
  std::vector<std::string> out;
  for (const auto c : csv::Split(list)) out.emplace_back(c);
  return out;
}

std::optional<CombinedLayout> CombinedLayoutFromNames(const std::vector<std::string>& names,
                                                      bool allow_unknown, std::string* error) {
  CombinedLayout l;
  std::array<int, static_cast<size_t>(Role::kSkip)> col{};
  col.fill(-1);
  for (size_t c = 0; c < names.size(); ++c) {
    const std::string n = NormaliseName(names[c]);
    const auto role = RoleOf(n);
    if (!role) {
      if (allow_unknown) continue;
      *error = fmt::format(
          "column {}: unknown name '{}' (use remote_x, remote_y, remote_area, master_x, "
          "master_y, master_area, utc, x_ecef_m, y_ecef_m, z_ecef_m, lat_deg, lon_deg, "
          "h_ellipsoid_m, h_ellipsoid_ft, h_msl_m, h_msl_ft, or - to skip)",
          c + 1, names[c]);
      return std::nullopt;
    }
    if (*role == Role::kSkip) continue;
    int& slot = col[static_cast<size_t>(*role)];
    if (slot >= 0) {
      *error = fmt::format("columns {} and {} are both '{}'", slot + 1, c + 1, n);
      return std::nullopt;
    }
    slot = static_cast<int>(c);
  }
  auto at = [&](Role r) { return col[static_cast<size_t>(r)]; };
  l.remote_x = at(Role::kRemoteX);
  l.remote_y = at(Role::kRemoteY);
  l.remote_area = at(Role::kRemoteArea);
  l.master_x = at(Role::kMasterX);
  l.master_y = at(Role::kMasterY);
  l.master_area = at(Role::kMasterArea);
  l.utc = at(Role::kUtc);
  l.x_ecef = at(Role::kXEcef);
  l.y_ecef = at(Role::kYEcef);
  l.z_ecef = at(Role::kZEcef);
  l.lat = at(Role::kLat);
  l.lon = at(Role::kLon);
  struct HeightRole {
    Role role;
    const char* name;
    geo::LengthUnit unit;
    geo::HeightDatum datum;
  };
  static constexpr std::array<HeightRole, 4> kHeights = {
      {{Role::kHEllM, "h_ellipsoid_m", geo::LengthUnit::kMetre, geo::HeightDatum::kEllipsoid},
       {Role::kHEllFt, "h_ellipsoid_ft", geo::LengthUnit::kFoot, geo::HeightDatum::kEllipsoid},
       {Role::kHMslM, "h_msl_m", geo::LengthUnit::kMetre, geo::HeightDatum::kMsl},
       {Role::kHMslFt, "h_msl_ft", geo::LengthUnit::kFoot, geo::HeightDatum::kMsl}}};
  for (const auto& h : kHeights) {
    if (at(h.role) < 0) continue;
    if (l.height >= 0) {
      *error = "more than one height column";
      return std::nullopt;
    }
    l.height = at(h.role);
    l.height_name = h.name;
    l.height_unit = h.unit;
    l.height_datum = h.datum;
  }
  if (l.utc < 0) {
    *error = "no utc column";
    return std::nullopt;
  }
  const bool remote = l.remote_x >= 0 && l.remote_y >= 0 && l.remote_area >= 0;
  const bool master = l.master_x >= 0 && l.master_y >= 0 && l.master_area >= 0;
  const bool remote_any = l.remote_x >= 0 || l.remote_y >= 0 || l.remote_area >= 0;
  const bool master_any = l.master_x >= 0 || l.master_y >= 0 || l.master_area >= 0;
  if ((remote_any && !remote) || (master_any && !master) || !(remote || master)) {
    *error =
        "the pixel columns must be a camera's x, y and area, all three (remote_x, remote_y, "
        "remote_area and/or master_x, master_y, master_area)";
    return std::nullopt;
  }
  const bool ecef = l.x_ecef >= 0 || l.y_ecef >= 0 || l.z_ecef >= 0;
  const bool lla = l.lat >= 0 || l.lon >= 0 || l.height >= 0;
  if (ecef == lla || (ecef && (l.x_ecef < 0 || l.y_ecef < 0 || l.z_ecef < 0)) ||
      (lla && (l.lat < 0 || l.lon < 0 || l.height < 0))) {
    *error =
        "the truth columns must be either x_ecef_m, y_ecef_m, z_ecef_m or lat_deg, lon_deg and "
        "one height column naming its unit and datum (h_ellipsoid_m, h_ellipsoid_ft, h_msl_m, "
        "h_msl_ft)";
    return std::nullopt;
  }
  return l;
}

ReadResult<CombinedFlight> ReadCombinedCsv(const std::string& path,
                                           const CombinedOptions& options) {
  return ParseCombinedCsv(
      files::ReadTextFile(path, "combined calibration CSV", files::kMaxTableBytes), path, options);
}

ReadResult<CombinedFlight> ParseCombinedCsv(const std::string& text, const std::string& path,
                                            const CombinedOptions& options) {
  if (!(options.row_rate >= 0.0 && options.row_rate <= kMaxRowRate))
    throw InputError(fmt::format("{}: row rate {} is outside [0, {:g}] rows/s", path,
                                 options.row_rate, kMaxRowRate));
  const auto& geoid = options.geoid_separation_m;
  if (geoid && !(std::abs(*geoid) <= kMaxAbsGeoidSeparationM)) {
    throw InputError(fmt::format("{}: geoid separation {} m is outside ±{:g} m", path, *geoid,
                                 kMaxAbsGeoidSeparationM));
  }
  const auto lines = cells::TextLines(text);
  size_t first = 0;
  while (first < lines.size() && csv::IsBlankOrComment(lines[first])) ++first;
  if (first == lines.size()) throw InputError(path + ": empty file (no header, no rows)");
  const auto first_row = csv::Split(lines[first]);
  const bool has_header = !first_row.empty() && !csv::ParseDouble(first_row[0]);
  std::vector<std::string> names = options.columns;
  std::string where = "--columns";
  if (names.empty() && has_header) {
    for (const auto c : first_row) names.emplace_back(c);
    where = fmt::format("line {}: header", first + 1);
  } else if (names.empty()) {
    names = SplitColumnNames(kDefaultCombinedColumns);
    where = "default columns";
  }
  std::string error;
  const auto layout = CombinedLayoutFromNames(names, has_header && options.columns.empty(), &error);
  if (!layout) {
    if (where.rfind("line ", 0) == 0)
      throw InputError(fmt::format("{}:{}: {}", path, where.substr(5), error));
    throw InputError(fmt::format("{}: {}: {}", path, where, error));
  }
  const CombinedLayout& l = *layout;
  if (!l.ecef() && l.height_datum == geo::HeightDatum::kMsl && !geoid) {
    throw InputError(
        fmt::format("{}: column '{}' holds MSL heights but no geoid separation is configured (site "
                    "geoid_separation_m or --geoid-separation)",
                    path, l.height_name));
  }
  const bool has_remote = l.remote_x >= 0, has_master = l.master_x >= 0;
  const std::array<int, 6> px_cols = {l.remote_x, l.remote_y, l.remote_area,
                                      l.master_x, l.master_y, l.master_area};
  int needed = std::max({l.utc, l.x_ecef, l.y_ecef, l.z_ecef, l.lat, l.lon, l.height});
  for (const int c : px_cols) needed = std::max(needed, c);

  struct Row {
    TimeNs t = 0;
    std::array<double, 6> px{};
    geo::Lla lla;
  };
  ReadResult<CombinedFlight> result;
  std::vector<Row> rows;
  std::vector<int> row_lines;
  cells::TimeBaseGuard guard;
  for (size_t i = has_header ? first + 1 : first; i < lines.size(); ++i) {
    if (csv::IsBlankOrComment(lines[i])) continue;
    const int line_no = static_cast<int>(i + 1);
    const auto row = csv::Split(lines[i]);
    ++result.value.data_rows;
    auto reject = [&](std::string msg) {
      result.rejected.push_back({path, line_no, std::move(msg)});
    };
    if (static_cast<int>(row.size()) <= needed) {
      reject(fmt::format("{} columns, the layout needs {}", row.size(), needed + 1));
      continue;
    }
    const auto t = cells::Time(row, l.utc, "utc", &error);
    if (!t) {
      reject(error);
      continue;
    }
    if (auto err = guard.Check(t->base)) {
      reject(*err);
      continue;
    }
    Row r;
    r.t = t->t;
    static constexpr std::array<const char*, 6> kNames = {"remote_x", "remote_y", "remote_area",
                                                          "master_x", "master_y", "master_area"};
    bool ok = true;
    for (size_t k = 0; k < 6 && ok; ++k) {
      if (px_cols[k] < 0) continue;
      const bool is_area = k % 3 == 2;
      const auto x = cells::Number(row, px_cols[k], kNames[k], is_area ? 0.0 : -kMaxAbsPixel,
                                   is_area ? kMaxAreaPx : kMaxAbsPixel, "px", &error);
      ok = x.has_value();
      if (ok) r.px[k] = *x;
    }
    if (!ok) {
      reject(error);
      continue;
    }
    std::string height_where;
    if (l.ecef()) {
      const auto x =
          cells::Number(row, l.x_ecef, "x_ecef_m", -kMaxEcefRadiusM, kMaxEcefRadiusM, "m", &error);
      const auto y = x ? cells::Number(row, l.y_ecef, "y_ecef_m", -kMaxEcefRadiusM, kMaxEcefRadiusM,
                                       "m", &error)
                       : std::nullopt;
      const auto z = y ? cells::Number(row, l.z_ecef, "z_ecef_m", -kMaxEcefRadiusM, kMaxEcefRadiusM,
                                       "m", &error)
                       : std::nullopt;
      if (!z) {
        reject(error);
        continue;
      }
      const Eigen::Vector3d p(*x, *y, *z);
      height_where = fmt::format("columns {}, {}, {} (x_ecef_m, y_ecef_m, z_ecef_m)", l.x_ecef + 1,
                                 l.y_ecef + 1, l.z_ecef + 1);
      if (!(p.norm() >= kMinEcefRadiusM && p.norm() <= kMaxEcefRadiusM)) {
        reject(
            fmt::format("{}: the point is {:.0f} m from the earth's centre; not near the surface",
                        height_where, p.norm()));
        continue;
      }
      r.lla = geo::LlaFromEcef(p);
    } else {
      const auto lat = cells::Number(row, l.lat, "lat_deg", -90.0, 90.0, "deg", &error);
      const auto lon =
          lat ? cells::Number(row, l.lon, "lon_deg", -180.0, 180.0, "deg", &error) : std::nullopt;
      const auto h =
          lon ? cells::Number(row, l.height, l.height_name, -1e9, 1e9, "", &error) : std::nullopt;
      if (!h) {
        reject(error);
        continue;
      }
      const geo::Height hh{*h, l.height_unit, l.height_datum};
      r.lla = {*lat, *lon, geo::EllipsoidalHeightM(hh, geoid.value_or(0.0))};
      height_where = cells::ColumnName(l.height, l.height_name);
    }
    if (!(r.lla.h_ellipsoid_m >= kMinHeightM && r.lla.h_ellipsoid_m <= kMaxHeightM)) {
      reject(fmt::format(
          "{}: ellipsoidal height {:.1f} m is outside the plausible range [{:g}, {:g}] m",
          height_where, r.lla.h_ellipsoid_m, kMinHeightM, kMaxHeightM));
      continue;
    }
    rows.push_back(r);
    row_lines.push_back(line_no);
  }
  if (result.value.data_rows == 0) throw InputError(path + ": no data rows");
  SpreadRowStamps(rows, row_lines, options.row_rate, path, result.rejected, &result.warnings);

  const TimeBase b = guard.base.value_or(TimeBase::kTimeOfDay);
  CombinedFlight& f = result.value;
  f.tracks.master.camera = "master";
  f.tracks.remote.camera = "remote";
  f.tracks.master.base = f.tracks.remote.base = f.truth.base = b;
  auto make = [](TimeNs t, double x, double y, double area) {
    Observation2d o;
    o.t = t;
    o.px = {x, y};
    o.area_px = area;
    // (320, 240, 0) is how the LabVIEW tracker wrote "nothing detected".
    o.state = area <= 0.0 ? DetectionState::kNone : DetectionState::kDetected;
    return o;
  };
  for (const Row& r : rows) {
    if (has_remote) f.tracks.remote.obs.push_back(make(r.t, r.px[0], r.px[1], r.px[2]));
    if (has_master) f.tracks.master.obs.push_back(make(r.t, r.px[3], r.px[4], r.px[5]));
    f.truth.samples.push_back({r.t, r.lla});
  }
  return result;
}

}  // namespace deptrack::io

#include "deptrack/io/tracks.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>

#include "deptrack/io/dissertation_csv.hpp"
#include "io/cells.hpp"
#include "io/csv.hpp"

namespace deptrack::io {
namespace {

std::string StateName(DetectionState s) {
  switch (s) {
    case DetectionState::kDetected:
      return "detected";
    case DetectionState::kCoasting:
      return "coasting";
    case DetectionState::kNone:
      return "none";
  }
  return "none";
}

std::optional<DetectionState> ParseState(std::string_view s) {
  if (s == "detected" || s.empty()) return DetectionState::kDetected;
  if (s == "coasting") return DetectionState::kCoasting;
  if (s == "none") return DetectionState::kNone;
  return std::nullopt;
}

// Rows are ordered (and duplicates found) by time; 2-D observations of
// several hypotheses of one camera may share a stamp, so theirs is (time,
// hypothesis).
std::pair<TimeNs, int> SortKey(const TruthSample& s) { return {s.t, 0}; }
std::pair<TimeNs, int> SortKey(const Observation2d& o) { return {o.t, o.track}; }

// Shared by the readers: sorts by time and turns repeated stamps into
// diagnostics (the first row with a stamp wins).
template <typename Row>
void SortAndDropDuplicates(std::vector<Row>& rows, std::vector<int>& lines, const std::string& path,
                           std::vector<Diagnostic>& rejected) {
  std::vector<size_t> order(rows.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return SortKey(rows[a]) < SortKey(rows[b]); });
  std::vector<Row> sorted;
  std::vector<int> sorted_lines;
  sorted.reserve(rows.size());
  for (size_t k = 0; k < order.size(); ++k) {
    const size_t i = order[k];
    if (!sorted.empty() && SortKey(rows[i]) == SortKey(sorted.back())) {
      rejected.push_back(
          {path, lines[i],
           fmt::format("duplicate time stamp (same as line {})", sorted_lines.back())});
      continue;
    }
    sorted.push_back(rows[i]);
    sorted_lines.push_back(lines[i]);
  }
  rows = std::move(sorted);
  lines = std::move(sorted_lines);
}

using cells::TimeBaseGuard;

// The checks every row of a headed CSV gets before its own columns: enough
// cells, a parseable UTC cell, the same time base as the first row. Rejects
// the row (through `reject`) and returns nullopt when one fails.
template <typename Reject>
std::optional<ParsedTime> ParseTimeCell(const std::vector<std::string_view>& row, int col,
                                        std::string_view name, Reject& reject) {
  std::string error;
  auto t = cells::Time(row, col, name, &error);
  if (!t) reject(error);
  return t;
}

template <typename Reject>
std::optional<ParsedTime> RowTime(const std::vector<std::string_view>& row, int needed,
                                  size_t header_size, int c_utc, TimeBaseGuard& guard,
                                  Reject& reject) {
  if (static_cast<int>(row.size()) <= needed) {
    reject(fmt::format("{} columns, header has {}", row.size(), header_size));
    return std::nullopt;
  }
  const auto t = ParseTimeCell(row, c_utc, "utc", reject);
  if (!t) return std::nullopt;
  if (auto err = guard.Check(t->base)) {
    reject(*err);
    return std::nullopt;
  }
  return t;
}

}  // namespace

ReadResult<Track2d> ReadTrack2dCsv(const std::string& path, const std::string& camera) {
  return ParseTrack2dCsv(files::ReadTextFile(path, "2-D track CSV", files::kMaxTableBytes), path,
                         camera);
}

ReadResult<Track2d> ParseTrack2dCsv(const std::string& text, const std::string& path,
                                    const std::string& camera) {
  const auto lines = cells::TextLines(text);
  ReadResult<Track2d> result;
  result.value.camera = camera;
  size_t first = 0;
  while (first < lines.size() && csv::IsBlankOrComment(lines[first])) ++first;
  if (first == lines.size()) throw InputError(path + ": empty file (no header, no rows)");
  const auto header = csv::Split(lines[first]);
  const int c_utc = csv::Column(header, "utc"), c_frame = csv::Column(header, "frame"),
            c_u = csv::Column(header, "u_px"), c_v = csv::Column(header, "v_px"),
            c_area = csv::Column(header, "area_px"), c_state = csv::Column(header, "state"),
            c_sigma = csv::Column(header, "sigma_px"), c_track = csv::Column(header, "track"),
            c_fused = csv::Column(header, "fused");
  const std::array<int, 4> c_box{csv::Column(header, "bbox_x"), csv::Column(header, "bbox_y"),
                                 csv::Column(header, "bbox_w"), csv::Column(header, "bbox_h")};
  const bool has_box = c_box[0] >= 0 && c_box[1] >= 0 && c_box[2] >= 0 && c_box[3] >= 0;
  for (const auto& [col, name] : std::array<std::pair<int, const char*>, 4>{
           {{c_utc, "utc"}, {c_u, "u_px"}, {c_v, "v_px"}, {c_area, "area_px"}}}) {
    if (col < 0)
      throw InputError(
          fmt::format("{}:{}: header lacks the column '{}' (need utc,frame,u_px,v_px,"
                      "area_px[,state])",
                      path, first + 1, name));
  }
  const int needed = std::max(
      {c_utc, c_frame, c_u, c_v, c_area, c_state, c_sigma, c_box[0], c_box[1], c_box[2], c_box[3]});
  TimeBaseGuard guard;
  std::vector<Observation2d> rows;
  std::vector<int> row_lines;
  for (size_t i = first + 1; i < lines.size(); ++i) {
    if (csv::IsBlankOrComment(lines[i])) continue;
    const int line_no = static_cast<int>(i + 1);
    const auto row = csv::Split(lines[i]);
    auto reject = [&](std::string msg) {
      result.rejected.push_back({path, line_no, std::move(msg)});
    };
    const auto t = RowTime(row, needed, header.size(), c_utc, guard, reject);
    if (!t) continue;
    Observation2d o;
    o.t = t->t;
    std::string error;
    const auto u = cells::Number(row, c_u, "u_px", -kMaxAbsPixel, kMaxAbsPixel, "px", &error);
    const auto v = u ? cells::Number(row, c_v, "v_px", -kMaxAbsPixel, kMaxAbsPixel, "px", &error)
                     : std::nullopt;
    const auto area =
        v ? cells::Number(row, c_area, "area_px", 0.0, kMaxAreaPx, "px", &error) : std::nullopt;
    if (!area) {
      reject(error);
      continue;
    }
    o.px = {*u, *v};
    o.area_px = *area;
    // -1 is how the writer says "frame not known".
    if (c_frame >= 0 && !row[c_frame].empty() && row[c_frame] != "-1") {
      const auto f = cells::Integer(row, c_frame, "frame", 0, kMaxFrameIndex, &error);
      if (!f) {
        reject(error);
        continue;
      }
      o.frame = *f;
    }
    if (has_box && !(row[c_box[0]].empty() && row[c_box[1]].empty() && row[c_box[2]].empty() &&
                     row[c_box[3]].empty())) {
      static constexpr std::array<const char*, 4> kBoxNames = {"bbox_x", "bbox_y", "bbox_w",
                                                               "bbox_h"};
      std::array<int, 4> b{};
      bool ok = true;
      for (size_t k = 0; k < 4 && ok; ++k) {
        const double lo = k < 2 ? -kMaxAbsPixel : 0.0;
        const auto x = cells::Integer(row, c_box[k], kBoxNames[k], lo, kMaxAbsPixel, &error);
        ok = x.has_value();
        if (ok) b[k] = static_cast<int>(*x);
      }
      if (!ok) {
        reject(error + " (bbox_x, bbox_y, bbox_w, bbox_h: integers, all four or none)");
        continue;
      }
      o.bbox = {b[0], b[1], b[2], b[3]};
    }
    if (c_state >= 0) {
      const auto s = ParseState(row[c_state]);
      if (!s) {
        reject(fmt::format("{}: '{}' is not detected, coasting or none",
                           cells::ColumnName(c_state, "state"), row[c_state]));
        continue;
      }
      o.state = *s;
    }
    // The tracker's measured centroid noise; optional, empty = not known.
    if (c_sigma >= 0 && !row[c_sigma].empty()) {
      const auto sigma = cells::Number(row, c_sigma, "sigma_px", 0.0, kMaxAbsPixel, "px", &error);
      if (!sigma) {
        reject(error);
        continue;
      }
      o.sigma_px = *sigma;
    }
    // The hypothesis (track) id, and whether the fusion took it as the
    // departure's; optional, empty = not known.
    if (c_track >= 0 && c_track < static_cast<int>(row.size()) && !row[c_track].empty()) {
      const auto id = cells::Number(row, c_track, "track", 0.0, 1e9, "", &error);
      if (!id || *id != std::floor(*id)) {
        reject(id ? fmt::format("column 'track': {} is not a whole number", *id) : error);
        continue;
      }
      o.track = static_cast<int>(*id);
    }
    if (c_fused >= 0 && c_fused < static_cast<int>(row.size()) && !row[c_fused].empty()) {
      if (row[c_fused] != "0" && row[c_fused] != "1") {
        reject(fmt::format("column 'fused': '{}' is not 0 or 1", row[c_fused]));
        continue;
      }
      o.fused = row[c_fused] == "1" ? 1 : 0;
    }
    rows.push_back(o);
    row_lines.push_back(line_no);
  }
  SortAndDropDuplicates(rows, row_lines, path, result.rejected);
  result.value.obs = std::move(rows);
  result.value.base = guard.base.value_or(TimeBase::kUnixEpoch);
  return result;
}

void WriteTrack2dCsv(const std::string& path, const Track2d& track) {
  files::AtomicFile file(path);
  std::ostream& out = file.out();
  out << "utc,frame,u_px,v_px,area_px,bbox_x,bbox_y,bbox_w,bbox_h,state,sigma_px,track,fused\n";
  for (const auto& o : track.obs) {
    out << fmt::format("{},{},{:.4f},{:.4f},{:.1f},", FormatUtc(o.t, track.base), o.frame, o.px.x(),
                       o.px.y(), o.area_px);
    if (o.bbox.empty())
      out << ",,,,";
    else
      out << fmt::format("{},{},{},{},", o.bbox.x, o.bbox.y, o.bbox.width, o.bbox.height);
    out << StateName(o.state) << ",";
    if (o.sigma_px > 0) out << fmt::format("{:.4f}", o.sigma_px);
    out << ",";
    if (o.track >= 0) out << o.track;
    out << ",";
    if (o.fused >= 0) out << o.fused;
    out << "\n";
  }
  file.Commit();
}

ReadResult<DissertationTracks> ReadDissertationCsv(const std::string& path,
                                                   const DissertationLayout& layout) {
  return ParseDissertationCsv(files::ReadTextFile(path, "dissertation CSV", files::kMaxTableBytes),
                              path, layout);
}

ReadResult<DissertationTracks> ParseDissertationCsv(const std::string& text,
                                                    const std::string& path,
                                                    const DissertationLayout& layout) {
  const std::array<int, 7> columns = {layout.remote_x, layout.remote_y, layout.remote_area,
                                      layout.master_x, layout.master_y, layout.master_area,
                                      layout.utc};
  for (const int c : columns) {
    if (c < 0 || c > 1000)
      throw InputError(fmt::format("{}: column index {} of the layout is not in 0..1000", path, c));
  }
  const auto lines = cells::TextLines(text);
  ReadResult<DissertationTracks> result;
  result.value.master.camera = "master";
  result.value.remote.camera = "remote";
  const int needed = *std::max_element(columns.begin(), columns.end());
  TimeBaseGuard guard;
  std::vector<Observation2d> master, remote;
  std::vector<int> master_lines, remote_lines;
  bool header_skipped = false;
  int data_rows = 0;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (csv::IsBlankOrComment(lines[i])) continue;
    const int line_no = static_cast<int>(i + 1);
    const auto row = csv::Split(lines[i]);
    // A first non-blank line whose first cell is not a number is a header.
    if (!header_skipped) {
      header_skipped = true;
      if (layout.has_header || (!row.empty() && !csv::ParseDouble(row[0]))) continue;
    }
    ++data_rows;
    auto reject = [&](std::string msg) {
      result.rejected.push_back({path, line_no, std::move(msg)});
    };
    if (static_cast<int>(row.size()) <= needed) {
      reject(fmt::format("{} columns, the layout needs {} (remote x,y,area, master x,y,area, UTC)",
                         row.size(), needed + 1));
      continue;
    }
    const auto t = ParseTimeCell(row, layout.utc, "UTC", reject);
    if (!t) continue;
    if (auto err = guard.Check(t->base)) {
      reject(*err);
      continue;
    }
    static constexpr std::array<const char*, 6> kNames = {"remote x", "remote y", "remote area",
                                                          "master x", "master y", "master area"};
    std::array<double, 6> v{};
    std::string error;
    bool ok = true;
    for (size_t k = 0; k < v.size() && ok; ++k) {
      const bool is_area = k % 3 == 2;
      const auto x = cells::Number(row, columns[k], kNames[k], is_area ? 0.0 : -kMaxAbsPixel,
                                   is_area ? kMaxAreaPx : kMaxAbsPixel, "px", &error);
      ok = x.has_value();
      if (ok) v[k] = *x;
    }
    if (!ok) {
      reject(error);
      continue;
    }
    auto make = [&](double x, double y, double area) {
      Observation2d o;
      o.t = t->t;
      o.px = {x, y};
      o.area_px = area;
      // (320, 240, 0) is how the LabVIEW tracker wrote "nothing detected".
      o.state = area <= 0.0 ? DetectionState::kNone : DetectionState::kDetected;
      return o;
    };
    remote.push_back(make(v[0], v[1], v[2]));
    remote_lines.push_back(line_no);
    master.push_back(make(v[3], v[4], v[5]));
    master_lines.push_back(line_no);
  }
  if (data_rows == 0) throw InputError(path + ": no data rows");
  std::vector<Diagnostic> dup_remote;  // the same lines as the master's; report once
  SpreadRowStamps(master, master_lines, layout.row_rate, path, result.rejected, &result.warnings);
  SpreadRowStamps(remote, remote_lines, layout.row_rate, path, dup_remote, nullptr);
  const TimeBase base = guard.base.value_or(TimeBase::kTimeOfDay);
  result.value.master.obs = std::move(master);
  result.value.master.base = base;
  result.value.remote.obs = std::move(remote);
  result.value.remote.base = base;
  return result;
}

ReadResult<TruthTrack> ReadTruthCsv(const std::string& path,
                                    std::optional<double> geoid_separation_m) {
  return ParseTruthCsv(files::ReadTextFile(path, "GPS truth CSV", files::kMaxTableBytes), path,
                       geoid_separation_m);
}

ReadResult<TruthTrack> ParseTruthCsv(const std::string& text, const std::string& path,
                                     std::optional<double> geoid_separation_m) {
  if (geoid_separation_m && !(std::abs(*geoid_separation_m) <= kMaxAbsGeoidSeparationM)) {
    throw InputError(fmt::format("{}: geoid separation {} m is outside ±{:g} m", path,
                                 *geoid_separation_m, kMaxAbsGeoidSeparationM));
  }
  const auto lines = cells::TextLines(text);
  ReadResult<TruthTrack> result;
  size_t first = 0;
  while (first < lines.size() && csv::IsBlankOrComment(lines[first])) ++first;
  if (first == lines.size()) throw InputError(path + ": empty file (no header, no rows)");
  const auto header = csv::Split(lines[first]);
  const int header_line = static_cast<int>(first + 1);
  int c_utc = csv::Column(header, "utc");
  if (c_utc < 0) c_utc = csv::Column(header, "time");
  if (c_utc < 0)
    throw InputError(fmt::format("{}:{}: header lacks a 'utc' column", path, header_line));

  // Position columns: geodetic with an explicit height column, or ECEF.
  const int c_lat = csv::Column(header, "lat_deg"), c_lon = csv::Column(header, "lon_deg");
  const int c_x = csv::Column(header, "x_ecef_m"), c_y = csv::Column(header, "y_ecef_m"),
            c_z = csv::Column(header, "z_ecef_m");
  struct HeightColumn {
    const char* name;
    geo::LengthUnit unit;
    geo::HeightDatum datum;
  };
  static constexpr std::array<HeightColumn, 4> kHeights = {
      {{"h_ellipsoid_m", geo::LengthUnit::kMetre, geo::HeightDatum::kEllipsoid},
       {"h_ellipsoid_ft", geo::LengthUnit::kFoot, geo::HeightDatum::kEllipsoid},
       {"h_msl_m", geo::LengthUnit::kMetre, geo::HeightDatum::kMsl},
       {"h_msl_ft", geo::LengthUnit::kFoot, geo::HeightDatum::kMsl}}};
  int c_h = -1;
  HeightColumn height{};
  for (const auto& h : kHeights) {
    const int c = csv::Column(header, h.name);
    if (c >= 0) {
      if (c_h >= 0)
        throw InputError(fmt::format("{}:{}: more than one height column", path, header_line));
      c_h = c;
      height = h;
    }
  }
  const bool geodetic = c_lat >= 0 && c_lon >= 0;
  const bool ecef = c_x >= 0 && c_y >= 0 && c_z >= 0;
  if (geodetic == ecef) {
    throw InputError(fmt::format(
        "{}:{}: header must name either lat_deg,lon_deg and one of h_ellipsoid_m, h_ellipsoid_ft, "
        "h_msl_m, h_msl_ft, or x_ecef_m,y_ecef_m,z_ecef_m",
        path, header_line));
  }
  if (geodetic && c_h < 0) {
    throw InputError(fmt::format(
        "{}:{}: no height column: name its unit and datum (h_ellipsoid_m, h_ellipsoid_ft, "
        "h_msl_m or h_msl_ft)",
        path, header_line));
  }
  if (geodetic && height.datum == geo::HeightDatum::kMsl && !geoid_separation_m) {
    throw InputError(
        fmt::format("{}:{}: column '{}' holds MSL heights but no geoid separation is "
                    "configured (site geoid_separation_m or --geoid-separation)",
                    path, header_line, height.name));
  }
  const int needed =
      geodetic ? std::max({c_utc, c_lat, c_lon, c_h}) : std::max({c_utc, c_x, c_y, c_z});
  TimeBaseGuard guard;
  std::vector<TruthSample> rows;
  std::vector<int> row_lines;
  for (size_t i = first + 1; i < lines.size(); ++i) {
    if (csv::IsBlankOrComment(lines[i])) continue;
    const int line_no = static_cast<int>(i + 1);
    const auto row = csv::Split(lines[i]);
    auto reject = [&](std::string msg) {
      result.rejected.push_back({path, line_no, std::move(msg)});
    };
    const auto t = RowTime(row, needed, header.size(), c_utc, guard, reject);
    if (!t) continue;
    TruthSample s;
    s.t = t->t;
    std::string error;
    std::string height_where;  // the column(s) a bad height is blamed on
    if (geodetic) {
      const auto lat = cells::Number(row, c_lat, "lat_deg", -90.0, 90.0, "deg", &error);
      const auto lon =
          lat ? cells::Number(row, c_lon, "lon_deg", -180.0, 180.0, "deg", &error) : std::nullopt;
      // The height range is checked after conversion to ellipsoidal metres;
      // this bound only keeps the conversion finite.
      const auto h =
          lon ? cells::Number(row, c_h, height.name, -1e9, 1e9, "", &error) : std::nullopt;
      if (!h) {
        reject(error);
        continue;
      }
      const geo::Height hh{*h, height.unit, height.datum};
      s.lla = {*lat, *lon, geo::EllipsoidalHeightM(hh, geoid_separation_m.value_or(0.0))};
      height_where = cells::ColumnName(c_h, height.name);
    } else {
      const auto x =
          cells::Number(row, c_x, "x_ecef_m", -kMaxEcefRadiusM, kMaxEcefRadiusM, "m", &error);
      const auto y =
          x ? cells::Number(row, c_y, "y_ecef_m", -kMaxEcefRadiusM, kMaxEcefRadiusM, "m", &error)
            : std::nullopt;
      const auto z =
          y ? cells::Number(row, c_z, "z_ecef_m", -kMaxEcefRadiusM, kMaxEcefRadiusM, "m", &error)
            : std::nullopt;
      if (!z) {
        reject(error);
        continue;
      }
      const Eigen::Vector3d p(*x, *y, *z);
      if (!(p.norm() >= kMinEcefRadiusM && p.norm() <= kMaxEcefRadiusM)) {
        reject(fmt::format(
            "columns {}, {}, {} (x_ecef_m, y_ecef_m, z_ecef_m): the point is {:.0f} m from the "
            "earth's centre; not near the surface",
            c_x + 1, c_y + 1, c_z + 1, p.norm()));
        continue;
      }
      s.lla = geo::LlaFromEcef(p);
      height_where = fmt::format("columns {}, {}, {} (x_ecef_m, y_ecef_m, z_ecef_m)", c_x + 1,
                                 c_y + 1, c_z + 1);
    }
    if (!(s.lla.h_ellipsoid_m >= kMinHeightM && s.lla.h_ellipsoid_m <= kMaxHeightM)) {
      reject(fmt::format(
          "{}: ellipsoidal height {:.1f} m is outside the plausible range [{:g}, {:g}] m",
          height_where, s.lla.h_ellipsoid_m, kMinHeightM, kMaxHeightM));
      continue;
    }
    rows.push_back(s);
    row_lines.push_back(line_no);
  }
  SortAndDropDuplicates(rows, row_lines, path, result.rejected);
  result.value.samples = std::move(rows);
  result.value.base = guard.base.value_or(TimeBase::kUnixEpoch);
  return result;
}

void WriteTruthCsv(const std::string& path, const TruthTrack& truth) {
  files::AtomicFile file(path);
  std::ostream& out = file.out();
  out << "utc,lat_deg,lon_deg,h_ellipsoid_m\n";
  for (const auto& s : truth.samples) {
    out << fmt::format("{},{:.10f},{:.10f},{:.4f}\n", FormatUtc(s.t, truth.base), s.lla.lat_deg,
                       s.lla.lon_deg, s.lla.h_ellipsoid_m);
  }
  file.Commit();
}

std::optional<Eigen::Vector3d> InterpolateTruthEnu(const TruthTrack& truth,
                                                   const geo::LocalFrame& frame, TimeNs t,
                                                   TimeNs max_gap) {
  const auto& s = truth.samples;
  if (s.empty() || t < s.front().t || t > s.back().t) return std::nullopt;
  const auto it = std::lower_bound(s.begin(), s.end(), t,
                                   [](const TruthSample& a, TimeNs x) { return a.t < x; });
  if (it->t == t) return frame.EnuFromLla(it->lla);
  const auto& b = *it;
  const auto& a = *(it - 1);
  if (b.t - a.t > max_gap) return std::nullopt;
  const double w = static_cast<double>(t - a.t) / static_cast<double>(b.t - a.t);
  const Eigen::Vector3d pa = geo::EcefFromLla(a.lla), pb = geo::EcefFromLla(b.lla);
  return frame.EnuFromEcef(pa + w * (pb - pa));
}

}  // namespace deptrack::io

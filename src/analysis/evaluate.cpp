#include "deptrack/analysis/evaluate.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <string_view>

#include "io/cells.hpp"
#include "io/csv.hpp"

namespace deptrack::analysis {
namespace csv = io::csv;
namespace {

struct Accumulator {
  std::vector<double> values;
  void Add(double v) { values.push_back(v); }
  ErrorStats Stats() const {
    ErrorStats s;
    s.n = static_cast<int>(values.size());
    if (s.n == 0) return s;
    double sum = 0, sum2 = 0;
    for (double v : values) {
      sum += v;
      sum2 += v * v;
      s.max_abs = std::max(s.max_abs, std::abs(v));
    }
    s.mean = sum / s.n;
    s.rms = std::sqrt(sum2 / s.n);
    s.sd = s.n > 1 ? std::sqrt(std::max(0.0, (sum2 - s.n * s.mean * s.mean) / (s.n - 1))) : 0.0;
    return s;
  }
};

struct Accumulators {
  Accumulator along, cross, height, horizontal, vertical;
  void Add(const geo::RunwayCoords& d, const Eigen::Vector3d& e_enu) {
    along.Add(d.along_m);
    cross.Add(d.cross_m);
    height.Add(d.height_m);
    horizontal.Add(e_enu.head<2>().norm());
    vertical.Add(e_enu.z());
  }
};

}  // namespace

io::ReadResult<PointTrack> ReadPointsCsv(const std::string& path, bool include_monocular) {
  return ParsePointsCsv(files::ReadTextFile(path, "points CSV", files::kMaxTableBytes), path,
                        include_monocular);
}

io::ReadResult<PointTrack> ParsePointsCsv(const std::string& text, const std::string& path,
                                          bool include_monocular) {
  namespace cells = io::cells;
  const auto lines = cells::TextLines(text);
  io::ReadResult<PointTrack> result;
  size_t first = 0;
  while (first < lines.size() && csv::IsBlankOrComment(lines[first])) ++first;
  if (first == lines.size()) throw InputError(path + ": empty file (no header, no rows)");
  const auto header = csv::Split(lines[first]);
  const int c_t = csv::Column(header, "utc"), c_e = csv::Column(header, "e_m"),
            c_n = csv::Column(header, "n_m"), c_u = csv::Column(header, "u_m"),
            c_se = csv::Column(header, "sigma_e_m"), c_sn = csv::Column(header, "sigma_n_m"),
            c_su = csv::Column(header, "sigma_u_m"), c_status = csv::Column(header, "status");
  if (c_t < 0 || c_e < 0 || c_n < 0 || c_u < 0 || c_status < 0)
    throw InputError(
        fmt::format("{}:{}: not a points file (need utc,e_m,n_m,u_m,...,status)", path, first + 1));
  const bool has_sigma = c_se >= 0 && c_sn >= 0 && c_su >= 0;
  std::optional<TimeBase> base;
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
    // Raw points are usable when "ok"; fused tracks mark theirs "filtered"
    // or "smoothed" ("..._mono" where one camera only saw the aircraft).
    // Everything else is a failure the writer already flagged.
    const std::string_view status = row[c_status];
    const bool mono = status == "filtered_mono" || status == "smoothed_mono";
    if (mono) ++result.value.monocular_rows;
    if (status != "ok" && status != "filtered" && status != "smoothed" &&
        !(mono && include_monocular))
      continue;
    std::string error;
    const auto t = cells::Time(row, c_t, "utc", &error);
    const auto e =
        t ? cells::Number(row, c_e, "e_m", -io::kMaxAbsEnuM, io::kMaxAbsEnuM, "m", &error)
          : std::nullopt;
    const auto n =
        e ? cells::Number(row, c_n, "n_m", -io::kMaxAbsEnuM, io::kMaxAbsEnuM, "m", &error)
          : std::nullopt;
    const auto u =
        n ? cells::Number(row, c_u, "u_m", -io::kMaxAbsEnuM, io::kMaxAbsEnuM, "m", &error)
          : std::nullopt;
    if (!u) {
      reject(error);
      continue;
    }
    if (!base) base = t->base;
    if (*base != t->base) {
      reject("mixes a bare time of day with full dates");
      continue;
    }
    TrackPoint p;
    p.t = t->t;
    p.p_enu_m = {*e, *n, *u};
    p.status = std::string(row[c_status]);
    // All three sigma cells empty: not given (a point without covariance).
    if (has_sigma && !(row[c_se].empty() && row[c_sn].empty() && row[c_su].empty())) {
      const auto se = cells::Number(row, c_se, "sigma_e_m", 0.0, io::kMaxAbsEnuM, "m", &error);
      const auto sn = se ? cells::Number(row, c_sn, "sigma_n_m", 0.0, io::kMaxAbsEnuM, "m", &error)
                         : std::nullopt;
      const auto su = sn ? cells::Number(row, c_su, "sigma_u_m", 0.0, io::kMaxAbsEnuM, "m", &error)
                         : std::nullopt;
      if (!su) {
        reject(error + " (sigma_e_m, sigma_n_m, sigma_u_m: all three or none)");
        continue;
      }
      p.sigma_enu_m = {*se, *sn, *su};
    }
    result.value.points.push_back(p);
  }
  result.value.base = base.value_or(TimeBase::kUnixEpoch);
  return result;
}

Evaluation Evaluate(const PointTrack& track, const io::TruthTrack& truth,
                    const geo::LocalFrame& frame, const geo::RunwayFrame& runway,
                    const std::vector<double>& range_edges_m, double max_range_m) {
  if (!track.points.empty() && !truth.samples.empty() && track.base != truth.base)
    throw InputError("track and truth use different time bases (time of day vs full date)");
  Evaluation ev;
  Accumulators all;
  std::vector<Accumulators> bins(range_edges_m.size() > 1 ? range_edges_m.size() - 1 : 0);
  int with_sigma = 0, inside = 0;
  std::array<int, 3> inside_axis = {0, 0, 0};
  bool first = true;
  for (const auto& p : track.points) {
    const auto truth_enu = io::InterpolateTruthEnu(truth, frame, p.t);
    if (!truth_enu) {
      ++ev.n_without_truth;
      continue;
    }
    ++ev.n_points;
    const double range = truth_enu->head<2>().norm();
    if (range > max_range_m) {
      ++ev.n_beyond_range;
      continue;
    }
    const Eigen::Vector3d e_enu = p.p_enu_m - *truth_enu;
    const auto est = runway.FromEnu(p.p_enu_m);
    const auto tru = runway.FromEnu(*truth_enu);
    const geo::RunwayCoords d{est.along_m - tru.along_m, est.cross_m - tru.cross_m,
                              est.height_m - tru.height_m};
    all.Add(d, e_enu);
    if (first) ev.first_range_m = range;
    first = false;
    ev.last_range_m = range;
    for (size_t b = 0; b < bins.size(); ++b) {
      if (range >= range_edges_m[b] && range < range_edges_m[b + 1]) bins[b].Add(d, e_enu);
    }
    if (p.sigma_enu_m.minCoeff() > 0) {
      ++with_sigma;
      if ((e_enu.array().abs() <= 3.0 * p.sigma_enu_m.array()).all()) ++inside;
      for (int a = 0; a < 3; ++a) inside_axis[a] += std::abs(e_enu(a)) <= 3.0 * p.sigma_enu_m(a);
    }
  }
  ev.along = all.along.Stats();
  ev.cross = all.cross.Stats();
  ev.height = all.height.Stats();
  ev.horizontal = all.horizontal.Stats();
  ev.vertical = all.vertical.Stats();
  for (size_t b = 0; b < bins.size(); ++b) {
    BinStats s;
    s.range_min_m = range_edges_m[b];
    s.range_max_m = range_edges_m[b + 1];
    s.along = bins[b].along.Stats();
    s.cross = bins[b].cross.Stats();
    s.height = bins[b].height.Stats();
    s.horizontal = bins[b].horizontal.Stats();
    s.vertical = bins[b].vertical.Stats();
    if (s.along.n > 0) ev.bins.push_back(s);
  }
  ev.within_3sigma = with_sigma > 0 ? static_cast<double>(inside) / with_sigma : -1.0;
  for (int a = 0; a < 3; ++a) {
    ev.within_3sigma_enu(a) =
        with_sigma > 0 ? static_cast<double>(inside_axis[static_cast<size_t>(a)]) / with_sigma
                       : -1.0;
  }
  return ev;
}

std::string FormatEvaluation(const Evaluation& e) {
  std::string out;
  out += fmt::format("points compared with truth: {} ({} outside the truth track", e.n_points,
                     e.n_without_truth);
  if (e.n_beyond_range > 0) out += fmt::format(", {} beyond the range limit", e.n_beyond_range);
  out += ")\n";
  out += fmt::format("range covered: {:.0f} m to {:.0f} m from the origin\n", e.first_range_m,
                     e.last_range_m);
  out += fmt::format(
      "overall: horizontal SD {:.2f} m, RMS {:.2f} m; vertical SD {:.2f} m, RMS {:.2f} m\n",
      e.horizontal.sd, e.horizontal.rms, e.vertical.sd, e.vertical.rms);
  out += fmt::format(
      "         along-track mean {:+.2f} SD {:.2f} m; cross-track mean {:+.2f} SD {:.2f} m; "
      "height mean {:+.2f} SD {:.2f} m\n",
      e.along.mean, e.along.sd, e.cross.mean, e.cross.sd, e.height.mean, e.height.sd);
  if (e.within_3sigma >= 0)
    out += fmt::format(
        "errors inside the reported 3σ on every axis: {:.1f} % (E {:.1f} %, N {:.1f} %, U "
        "{:.1f} %)\n",
        100.0 * e.within_3sigma, 100.0 * e.within_3sigma_enu(0), 100.0 * e.within_3sigma_enu(1),
        100.0 * e.within_3sigma_enu(2));
  out +=
      "\n| range (km) | n | along SD (m) | cross SD (m) | height SD (m) | horiz RMS (m) | vert "
      "RMS (m) |\n|---|---|---|---|---|---|---|\n";
  for (const auto& b : e.bins) {
    out += fmt::format("| {:.1f}–{:.1f} | {} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} |\n",
                       b.range_min_m / 1000, b.range_max_m / 1000, b.along.n, b.along.sd,
                       b.cross.sd, b.height.sd, b.horizontal.rms, b.vertical.rms);
  }
  return out;
}

}  // namespace deptrack::analysis

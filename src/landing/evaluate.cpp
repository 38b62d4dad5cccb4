// Monte Carlo scoring of the landing-aid algorithms (see the header).
#include "deptrack/landing/evaluate.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <thread>

#include "deptrack/core/json.hpp"

namespace deptrack::landing {

const std::array<Category, 4>& Categories() {
  static const std::array<Category, 4> k = {{{"CAT I", 200.0, 56.1, 13.45},
                                             {"CAT II", 100.0, 17.06, 5.58},
                                             {"CAT IIIa", 50.0, 13.45, 1.97},
                                             {"CAT IIIb&c", 0.0, 13.45, 1.97}}};
  return k;
}

std::optional<ReportRow> ReportTable(Algorithm a, double w2) {
  using A4 = std::array<double, 4>;
  const bool far = w2 > 0.5;
  switch (a) {
    case Algorithm::kI:
      return far ? ReportRow{A4{0.97, 0.53, 3.73, 0.44}, std::nullopt, "4.3"}
                 : ReportRow{A4{0.54, 0.22, 1.49, 0.85}, std::nullopt, "4.2"};
    case Algorithm::kII:
      return far ? ReportRow{A4{1.21, 0.19, 3.52, 0.62}, A4{16.11, 15.50, 10.72, 9.01}, "4.6"}
                 : ReportRow{A4{0.70, 0.22, 2.30, 0.55}, A4{1.21, 0.40, 5.82, 10.11}, "4.5"};
    case Algorithm::kIII:
      return ReportRow{A4{0.61, 0.45, 0.51, 0.35}, std::nullopt, "5.2"};
    case Algorithm::kIV:
      return ReportRow{A4{1.32, 0.69, 0.99, 0.34}, A4{5.77, 2.82, 1.74, 0.77}, "5.4"};
    case Algorithm::kV:
      return ReportRow{A4{0.02, 0.004, 0.003, 0.0}, A4{0.76, 0.04, 0.01, 0.003}, "6.1"};
    case Algorithm::kVI:
      return ReportRow{A4{0.02, 0.01, 0.01, 0.02}, A4{0.24, 0.33, 0.34, 0.28}, "6.2"};
    case Algorithm::kVII:
      return ReportRow{A4{0.60, 0.25, 0.85, 1.36}, A4{11.29, 10.10, 2.54, 0.86}, "6.3"};
  }
  return std::nullopt;
}

std::array<bool, 4> ReportMeets(Algorithm a, double w2) {
  switch (a) {
    // Table 7.2 is for w2 = 0; with w2 = 1, Table 4.6 meets no category.
    case Algorithm::kII:
      if (w2 > 0.5) return {false, false, false, false};
      return {true, true, false, false};
    case Algorithm::kVII:
      return {true, false, false, false};
    default:
      return {true, true, true, true};
  }
}

EstimatorOptions FilterOptionsFor(const Scenario& s) {
  EstimatorOptions eo = s.estimator;
  if (s.filters_match_sensors) {
    eo.pixel_sigma_px = s.sensors.pixel_sigma_px;
    eo.quantised = s.sensors.quantise;
    eo.altimeter_sigma_ft = s.sensors.altimeter_sigma_ft;
    eo.gps_sigma_ft = s.sensors.gps_sigma_ft;
    eo.gps_bias_sigma_ft = std::max(1.0, s.sensors.gps_bias_max_ft / std::sqrt(3.0));
    eo.accel_psd = s.approach.accel_psd;
    eo.angular_accel_psd = s.approach.angular_accel_psd;
  }
  return eo;
}

RunResult RunApproach(Algorithm a, const Scenario& s, std::uint64_t seed, bool keep_track) {
  ApproachOptions ap = s.approach;
  if (a == Algorithm::kVII) ap.yaw_deg = s.vii_yaw_deg;
  const std::vector<Light> layout = BuildLayout(s.lighting);
  const Approach approach = SimulateApproach(ap, s.sensors, layout, s.camera, seed);
  const EstimatorOptions eo = FilterOptionsFor(s);
  RunResult out;
  if (approach.frames.empty()) return out;
  const TrueState& t0 = *approach.frames.front().truth;
  InitialGuess init;
  // Height error positive = the filter starts higher: z smaller.
  init.pos = t0.pos +
             Eigen::Vector3d(s.initial_error_ft(0), s.initial_error_ft(1), -s.initial_error_ft(2));
  init.vel = Eigen::Vector3d::Zero();
  init.psi = 0.0;
  init.theta = 0.0;
  std::unique_ptr<Estimator> est = MakeEstimator(a, layout, s.camera, eo, init);
  std::array<bool, 4> done{};
  const auto& cats = Categories();
  for (size_t k = 0; k < approach.frames.size(); ++k) {
    const Frame& f = approach.frames[k];
    const Estimate e = est->Step(f);
    ++out.frames;
    if (!e.image_used) {
      ++out.frames_without_update;
      if (out.first_note.empty() && !e.note.empty())
        out.first_note = fmt::format("t = {:.1f} s: {}", f.t_s, e.note);
    }
    if (keep_track) {
      out.track.push_back(e);
      out.truth.push_back(*f.truth);
    }
    const double h = f.truth->height_ft();
    const bool last = k + 1 == approach.frames.size();
    for (size_t c = 0; c < cats.size(); ++c) {
      if (done[c]) continue;
      const bool reached = cats[c].decision_height_ft > 0 ? h <= cats[c].decision_height_ft : last;
      if (!reached) continue;
      done[c] = true;
      CategoryError& ce = out.at[c];
      ce.valid = e.pos.allFinite() && e.pos_cov.allFinite();
      ce.height_ft = h;
      ce.lateral_ft = e.pos.y() - f.truth->pos.y();
      ce.vertical_ft = -e.pos.z() - h;
      ce.lateral_sigma_ft = std::sqrt(std::max(0.0, e.pos_cov(1, 1)));
      ce.vertical_sigma_ft = std::sqrt(std::max(0.0, e.pos_cov(2, 2)));
    }
  }
  return out;
}

namespace {

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const size_t i = static_cast<size_t>(std::floor(pos));
  const size_t j = std::min(i + 1, v.size() - 1);
  return v[i] + (pos - static_cast<double>(i)) * (v[j] - v[i]);
}

}  // namespace

Summary MonteCarlo(Algorithm a, const Scenario& s, int runs, std::uint64_t first_seed,
                   int threads) {
  std::vector<RunResult> results(static_cast<size_t>(std::max(0, runs)));
  threads = std::max(1, std::min(threads, runs));
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&, t] {
      for (int i = t; i < runs; i += threads) {
        results[static_cast<size_t>(i)] =
            RunApproach(a, s, first_seed + static_cast<std::uint64_t>(i));
      }
    });
  }
  for (std::thread& th : pool) th.join();
  Summary m;
  m.algorithm = a;
  m.w2 = s.estimator.w2;
  m.iterated = s.estimator.iterated && static_cast<int>(a) >= 5;
  m.runs = runs;
  long frames = 0, idle = 0;
  for (const RunResult& r : results) {
    frames += r.frames;
    idle += r.frames_without_update;
  }
  m.frames_without_update = frames > 0 ? static_cast<double>(idle) / frames : 0.0;
  const auto& cats = Categories();
  for (size_t c = 0; c < cats.size(); ++c) {
    std::vector<double> lat, vert;
    int lat_in = 0, vert_in = 0;
    for (const RunResult& r : results) {
      const CategoryError& e = r.at[c];
      if (!e.valid) continue;
      lat.push_back(std::abs(e.lateral_ft));
      vert.push_back(std::abs(e.vertical_ft));
      lat_in += std::abs(e.lateral_ft) <= 3.0 * e.lateral_sigma_ft;
      vert_in += std::abs(e.vertical_ft) <= 3.0 * e.vertical_sigma_ft;
    }
    CategoryStats& st = m.at[c];
    st.runs = static_cast<int>(lat.size());
    if (lat.empty()) continue;
    st.lateral_median = Quantile(lat, 0.5);
    st.lateral_p95 = Quantile(lat, 0.95);
    st.vertical_median = Quantile(vert, 0.5);
    st.vertical_p95 = Quantile(vert, 0.95);
    st.lateral_cover = static_cast<double>(lat_in) / lat.size();
    st.vertical_cover = static_cast<double>(vert_in) / vert.size();
    st.meets = st.runs == runs && st.lateral_p95 <= cats[c].lateral_ft &&
               (!EstimatesHeight(a) || st.vertical_p95 <= cats[c].vertical_ft);
  }
  return m;
}

namespace {

std::string Label(const Summary& m) {
  std::string name = AlgorithmName(m.algorithm);
  if (m.algorithm == Algorithm::kI || m.algorithm == Algorithm::kII)
    name += fmt::format(" (w1 = 1, w2 = {:g})", m.w2);
  if (m.iterated) name += " (IEKF)";
  return name;
}

}  // namespace

std::string FormatSummary(const Summary& m, const Scenario& /*scenario*/) {
  std::string out;
  const std::optional<ReportRow> rep = ReportTable(m.algorithm, m.w2);
  out += fmt::format("Algorithm {}: {} approaches; |error| ft at each decision height", Label(m),
                     m.runs);
  if (rep) out += fmt::format(" (report: Table {})", rep->table);
  out += "\n";
  out +=
      fmt::format("  {:<11} {:>6}  {:>7} {:>7} {:>6} {:>7}  {:>7} {:>7} {:>6} {:>7}  {:>13}  {}\n",
                  "category", "DH ft", "lat med", "lat p95", "in 3σ", "report", "vrt med",
                  "vrt p95", "in 3σ", "report", "need lat/vrt", "meets");
  const auto& cats = Categories();
  for (size_t c = 0; c < cats.size(); ++c) {
    const CategoryStats& st = m.at[c];
    const std::string dh = cats[c].decision_height_ft > 0
                               ? fmt::format("{:g}", cats[c].decision_height_ft)
                               : std::string("last");
    const std::string rep_lat = rep ? fmt::format("{:.3g}", rep->lateral[c]) : "-";
    std::string vert_med = "-", vert_p95 = "-", vert_cov = "-", rep_vert = "-";
    if (EstimatesHeight(m.algorithm)) {
      vert_med = fmt::format("{:.3f}", st.vertical_median);
      vert_p95 = fmt::format("{:.3f}", st.vertical_p95);
      vert_cov = fmt::format("{:.0f}%", 100.0 * st.vertical_cover);
      if (rep && rep->vertical) rep_vert = fmt::format("{:.3g}", (*rep->vertical)[c]);
    } else {
      vert_med = "altim.";
    }
    if (st.runs == 0) {
      out += fmt::format("  {:<11} {:>6}  no run gave an estimate\n", cats[c].name, dh);
      continue;
    }
    out += fmt::format(
        "  {:<11} {:>6}  {:>7.3f} {:>7.3f} {:>5.0f}% {:>7}  {:>7} {:>7} {:>6} {:>7}  "
        "{:>6.2f}/{:<6.2f}  {}\n",
        cats[c].name, dh, st.lateral_median, st.lateral_p95, 100.0 * st.lateral_cover, rep_lat,
        vert_med, vert_p95, vert_cov, rep_vert, cats[c].lateral_ft, cats[c].vertical_ft,
        st.meets ? "yes" : "no");
  }
  if (m.frames_without_update > 0) {
    out += fmt::format("  frames whose image did not update the estimate: {:.1f}%\n",
                       100.0 * m.frames_without_update);
  }
  return out;
}

std::string FormatCategoryTable(const std::vector<Summary>& all) {
  std::string out =
      "Categories met (p95 of |error| within Table 3.2), measured / report (Table 7.2):\n";
  out += fmt::format("  {:<22}", "algorithm");
  for (const Category& c : Categories()) out += fmt::format(" {:>11}", c.name);
  out += "\n";
  for (const Summary& m : all) {
    out += fmt::format("  {:<22}", Label(m));
    const std::array<bool, 4> rep = ReportMeets(m.algorithm, m.w2);
    for (size_t c = 0; c < 4; ++c) {
      out += fmt::format(
          " {:>11}", fmt::format("{} / {}", m.at[c].meets ? "yes" : "no", rep[c] ? "yes" : "no"));
    }
    out += "\n";
  }
  return out;
}

std::string SummaryJson(const std::vector<Summary>& all, const Scenario& s) {
  using nlohmann::ordered_json;
  ordered_json doc;
  doc["format"] = "deptrack-landing-sim/1";
  doc["scenario"] = {{"pixel_sigma_px", s.sensors.pixel_sigma_px},
                     {"missing_fraction", s.sensors.missing_fraction},
                     {"quantise", s.sensors.quantise},
                     {"iterated", s.estimator.iterated},
                     {"accel_psd", s.approach.accel_psd},
                     {"angular_accel_psd", s.approach.angular_accel_psd}};
  ordered_json algorithms = ordered_json::array();
  for (const Summary& m : all) {
    const bool height = EstimatesHeight(m.algorithm);
    ordered_json cats = ordered_json::array();
    for (size_t c = 0; c < m.at.size(); ++c) {
      const CategoryStats& st = m.at[c];
      const auto vertical = [&](double v) { return height ? json::Number(v) : ordered_json(); };
      cats.push_back({{"name", Categories()[c].name},
                      {"runs", st.runs},
                      {"lateral_median_ft", json::Number(st.lateral_median)},
                      {"lateral_p95_ft", json::Number(st.lateral_p95)},
                      {"lateral_in_3sigma", json::Number(st.lateral_cover)},
                      {"vertical_median_ft", vertical(st.vertical_median)},
                      {"vertical_p95_ft", vertical(st.vertical_p95)},
                      {"vertical_in_3sigma", vertical(st.vertical_cover)},
                      {"meets", st.meets}});
    }
    algorithms.push_back({{"algorithm", AlgorithmName(m.algorithm)},
                          {"w2", m.w2},
                          {"iterated", m.iterated},
                          {"runs", m.runs},
                          {"categories", std::move(cats)}});
  }
  doc["algorithms"] = std::move(algorithms);
  return doc.dump(2) + "\n";
}

}  // namespace deptrack::landing

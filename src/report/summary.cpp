// The report's tables (summary.csv, summary.json), the HTML page, and the
// whole report written into one folder.
#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/core/json.hpp"
#include "deptrack/core/markup.hpp"
#include "deptrack/report/report.hpp"

namespace deptrack::report {
namespace {

namespace fs = std::filesystem;

std::string CsvCell(std::string_view s) {
  if (s.find_first_of(",\"\r\n") == std::string_view::npos) return std::string(s);
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

// Shortest text that reads back as the same double; "" for NaN.
std::string Number(double v) { return std::isfinite(v) ? fmt::format("{}", v) : ""; }

std::string Aircraft(const Departure& d) { return d.aircraft_type; }

// For people: value ± sigma with 3 significant digits.
std::string Shown(double v, int digits = 3) {
  return std::isfinite(v) ? fmt::format("{:.{}g}", v, digits) : "–";
}

std::string Rel(const fs::path& file, const fs::path& dir) {
  return fs::relative(file, dir).generic_string();
}

// Folder names for the departures: SafeName(id), made unique.
std::vector<std::string> FolderNames(const std::vector<Departure>& departures) {
  std::vector<std::string> names;
  std::set<std::string> used = {"index.html", "summary.csv", "summary.json"};
  for (const auto& d : departures) {
    std::string base = SafeName(d.id), name = base;
    for (int k = 2; used.count(name) > 0; ++k) name = fmt::format("{}_{}", base, k);
    used.insert(name);
    names.push_back(name);
  }
  return names;
}

constexpr const char* kStyle = R"(
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222;max-width:1400px}
h1{font-size:1.5em}h2{margin-top:2em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.5em 0}
td,th{border:1px solid #ccc;padding:.2em .5em;text-align:left;font-size:.9em}
th{background:#f2f2f2}td.num{text-align:right;font-variant-numeric:tabular-nums}
.pass{color:#176b2c;font-weight:600}.fail{color:#b3261e;font-weight:600}
.undecided,.not-decidable{color:#9a6700;font-weight:600}.info{color:#555}
img{max-width:100%;height:auto;border:1px solid #ddd;display:block;margin:.5em 0}
.plots{display:grid;grid-template-columns:1fr 1fr;gap:1em}
)";

// Counts the page's images once everything has loaded (for tests and for a
// person wondering why a plot is missing).
constexpr const char* kScript = R"(
window.addEventListener('load', function () {
  var loaded = 0, broken = 0;
  for (var i = 0; i < document.images.length; i++) {
    var im = document.images[i];
    if (im.complete && im.naturalWidth > 0) loaded++; else broken++;
  }
  document.body.setAttribute('data-images-loaded', String(loaded));
  document.body.setAttribute('data-images-broken', String(broken));
});
)";

std::string VerdictSpan(const std::string& v) {
  return fmt::format("<span class=\"{}\">{}</span>", EscapeMarkup(SafeName(v)), EscapeMarkup(v));
}

std::string Image(const std::string& png, const std::string& svg, const std::string& alt,
                  int& images) {
  ++images;
  return fmt::format(
      "<figure><a href=\"{1}\"><img src=\"{0}\" alt=\"{2}\" loading=\"eager\"></a>"
      "<figcaption>{2} (<a href=\"{1}\">SVG</a>)</figcaption></figure>\n",
      EscapeMarkup(png), EscapeMarkup(svg), EscapeMarkup(alt));
}

std::string FigureTable(const Departure& d) {
  std::ostringstream h;
  const bool truth = d.truth.has_value();
  h << "<table><tr><th>figure</th><th>value</th><th>σ</th><th>limit</th><th>margin</th>"
       "<th>unit</th><th>verdict</th>"
    << (truth ? "<th>truth value</th><th>truth verdict</th>" : "") << "<th>note</th></tr>\n";
  for (const Figure& f : d.figures) {
    h << "<tr><td title=\"" << EscapeMarkup(f.key) << "\">" << EscapeMarkup(f.label) << "</td>"
      << "<td class=\"num\">" << Shown(f.value, 4) << "</td><td class=\"num\">" << Shown(f.sigma)
      << "</td><td class=\"num\">" << Shown(f.limit, 4) << "</td><td class=\"num\">"
      << Shown(f.margin) << "</td><td>" << EscapeMarkup(f.unit) << "</td><td>"
      << VerdictSpan(f.verdict) << "</td>";
    if (truth) {
      const Figure* t = nullptr;
      for (const Figure& g : d.truth->figures)
        if (g.key == f.key) t = &g;
      h << "<td class=\"num\">" << (t ? Shown(t->value, 4) : "–") << "</td><td>"
        << (t ? VerdictSpan(t->verdict) : "–") << "</td>";
    }
    h << "<td>" << EscapeMarkup(f.note) << "</td></tr>\n";
  }
  h << "</table>\n";
  return h.str();
}

}  // namespace

std::string SafeName(std::string_view s) {
  std::string out;
  for (const char c : s) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '_' || c == '-';
    out += ok ? c : '_';
  }
  if (out.empty() || out.front() == '.') out.insert(out.begin(), '_');
  return out;
}

std::vector<std::string> FigureKeys(const std::vector<Departure>& departures) {
  std::set<std::string> keys;
  for (const auto& d : departures)
    for (const auto& f : d.figures) keys.insert(f.key);
  return {keys.begin(), keys.end()};
}

std::string SummaryCsv(const std::vector<Departure>& departures) {
  const auto keys = FigureKeys(departures);
  std::ostringstream out;
  out << "id,first_utc,runway,aircraft,verdict";
  for (const auto& k : keys)
    out << ',' << CsvCell(k + "_value") << ',' << CsvCell(k + "_sigma") << ','
        << CsvCell(k + "_margin") << ',' << CsvCell(k + "_verdict");
  out << '\n';
  for (const auto& d : departures) {
    out << CsvCell(d.id) << ',' << CsvCell(d.first_utc) << ',' << CsvCell(d.runway) << ','
        << CsvCell(Aircraft(d)) << ',' << CsvCell(d.verdict);
    for (const auto& k : keys) {
      const Figure* f = d.FindFigure(k);
      if (f == nullptr) {
        out << ",,,,";
        continue;
      }
      out << ',' << Number(f->value) << ',' << Number(f->sigma) << ',' << Number(f->margin) << ','
          << CsvCell(f->verdict);
    }
    out << '\n';
  }
  return out.str();
}

nlohmann::ordered_json SummaryJson(const std::vector<Departure>& departures) {
  nlohmann::ordered_json j;
  j["format"] = "deptrack-report-summary/1";
  j["columns"] = FigureKeys(departures);
  j["departures"] = nlohmann::ordered_json::array();
  for (const auto& d : departures) {
    nlohmann::ordered_json row;
    row["id"] = d.id;
    row["first_utc"] = d.first_utc;
    row["day"] = d.Day();
    row["runway"] = d.runway;
    row["aircraft"] = Aircraft(d);
    row["verdict"] = d.verdict;
    row["failed"] = d.failed;
    row["undecided"] = d.undecided;
    nlohmann::ordered_json figs = nlohmann::ordered_json::object();
    for (const auto& f : d.figures)
      figs[f.key] = {{"value", json::Number(f.value)},
                     {"sigma", json::Number(f.sigma)},
                     {"margin", json::Number(f.margin)},
                     {"verdict", f.verdict}};
    row["figures"] = std::move(figs);
    j["departures"].push_back(std::move(row));
  }
  return j;
}

ReportResult WriteReport(const std::vector<Departure>& departures, const ReportOptions& options) {
  const fs::path out = options.out_dir;
  files::EnsureWritableDirectory(options.out_dir, "--out");
  ReportResult result;
  const auto names = FolderNames(departures);

  // Per departure.
  std::vector<std::pair<PlotFiles, PlotFiles>> plots;  // plan, profile
  for (std::size_t i = 0; i < departures.size(); ++i) {
    const std::string dir = (out / names[i]).string();
    plots.emplace_back(PlotPlan(departures[i], dir, options.plot),
                       PlotProfile(departures[i], dir, options.plot));
    for (const auto* f : {&plots.back().first, &plots.back().second})
      result.files.insert(result.files.end(), {f->png, f->svg});
  }

  // Over all: by day, by margin.
  std::map<std::string, std::vector<const Departure*>> by_day;
  for (const auto& d : departures) by_day[d.Day()].push_back(&d);
  std::vector<std::pair<std::string, PlotFiles>> day_plots, margin_plots;
  for (const auto& [day, list] : by_day) {
    day_plots.emplace_back(day, PlotDayProfiles(day, list, options.out_dir, options.plot));
    result.files.insert(result.files.end(),
                        {day_plots.back().second.png, day_plots.back().second.svg});
  }
  std::vector<const Departure*> all;
  for (const auto& d : departures) all.push_back(&d);
  for (const auto& key : FigureKeys(departures)) {
    bool any = false;
    for (const auto& d : departures)
      if (const Figure* f = d.FindFigure(key); f != nullptr && std::isfinite(f->margin)) any = true;
    if (!any) continue;  // an "info" figure has no margin
    margin_plots.emplace_back(key, PlotMarginHistogram(key, all, options.out_dir, options.plot));
    result.files.insert(result.files.end(),
                        {margin_plots.back().second.png, margin_plots.back().second.svg});
  }

  const std::string csv = (out / "summary.csv").string();
  const std::string json = (out / "summary.json").string();
  files::WriteFileAtomically(csv, SummaryCsv(departures));
  files::WriteFileAtomically(json, SummaryJson(departures).dump(2) + "\n");
  result.files.insert(result.files.end(), {csv, json});

  // The page.
  int images = 0;
  std::ostringstream h;
  int n_pass = 0, n_fail = 0, n_undecided = 0, n_incomplete = 0;
  for (const auto& d : departures)
    (d.verdict == "pass"         ? n_pass
     : d.verdict == "fail"       ? n_fail
     : d.verdict == "incomplete" ? n_incomplete
                                 : n_undecided)++;
  h << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
       "<title>deptrack departure report</title>\n<style>"
    << kStyle << "</style>\n<script>" << kScript << "</script></head>\n<body>\n";
  h << "<h1>Departure report</h1>\n<p>" << departures.size() << " departures: " << n_pass
    << " pass, " << n_fail << " fail, " << n_undecided << " undecided, " << n_incomplete
    << " incomplete (a criterion the track cannot decide). Tables: <a "
       "href=\"summary.csv\">summary.csv</a>, "
       "<a href=\"summary.json\">summary.json</a>.</p>\n";

  h << "<h2>Departures</h2>\n<table><tr><th>id</th><th>first UTC</th><th>runway</th>"
       "<th>aircraft</th><th>criteria</th><th>verdict</th><th>failed</th><th>undecided</th></tr>\n";
  for (std::size_t i = 0; i < departures.size(); ++i) {
    const Departure& d = departures[i];
    const auto join = [](const std::vector<std::string>& v) {
      std::string s;
      for (const auto& k : v) s += (s.empty() ? "" : ", ") + EscapeMarkup(k);
      return s;
    };
    h << "<tr><td><a href=\"#dep-" << EscapeMarkup(names[i]) << "\">" << EscapeMarkup(d.id)
      << "</a></td><td>" << EscapeMarkup(d.first_utc) << "</td><td>" << EscapeMarkup(d.runway)
      << "</td><td>" << EscapeMarkup(Aircraft(d)) << "</td><td>" << EscapeMarkup(d.criteria.name)
      << "</td><td>" << VerdictSpan(d.verdict) << "</td><td>" << join(d.failed) << "</td><td>"
      << join(d.undecided) << "</td></tr>\n";
  }
  h << "</table>\n";

  if (!day_plots.empty()) h << "<h2>Profiles by day</h2>\n<div class=\"plots\">\n";
  for (const auto& [day, f] : day_plots)
    h << Image(Rel(f.png, out), Rel(f.svg, out), "Profiles of " + day, images);
  if (!day_plots.empty()) h << "</div>\n";
  if (!margin_plots.empty()) h << "<h2>Margins over all departures</h2>\n<div class=\"plots\">\n";
  for (const auto& [key, f] : margin_plots)
    h << Image(Rel(f.png, out), Rel(f.svg, out), "Margin of " + key, images);
  if (!margin_plots.empty()) h << "</div>\n";

  for (std::size_t i = 0; i < departures.size(); ++i) {
    const Departure& d = departures[i];
    h << "<h2 id=\"dep-" << EscapeMarkup(names[i]) << "\">" << EscapeMarkup(d.id) << " — "
      << VerdictSpan(d.verdict) << "</h2>\n<p>" << EscapeMarkup(d.first_utc) << " to "
      << EscapeMarkup(d.last_utc) << ", runway " << EscapeMarkup(d.runway)
      << (d.site.empty() ? "" : " at " + EscapeMarkup(d.site))
      << (d.aircraft_type.empty() ? "" : ", " + EscapeMarkup(d.aircraft_type))
      << (std::isfinite(d.aircraft_size_m) ? fmt::format(" ({:.0f} m)", d.aircraft_size_m) : "")
      << "; criteria " << EscapeMarkup(d.criteria.name);
    if (d.truth) h << "; truth verdict " << VerdictSpan(d.truth->verdict);
    h << "; from <code>" << EscapeMarkup(d.folder) << "</code>.</p>\n";
    h << FigureTable(d) << "<div class=\"plots\">\n";
    h << Image(Rel(plots[i].first.png, out), Rel(plots[i].first.svg, out), "Plan view of " + d.id,
               images);
    h << Image(Rel(plots[i].second.png, out), Rel(plots[i].second.svg, out), "Profile of " + d.id,
               images);
    h << "</div>\n";
  }
  h << "</body></html>\n";
  result.index_html = (out / "index.html").string();
  files::WriteFileAtomically(result.index_html, h.str());
  result.files.push_back(result.index_html);
  result.images = images;
  return result;
}

}  // namespace deptrack::report

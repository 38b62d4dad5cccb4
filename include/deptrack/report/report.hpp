#pragma once
// `deptrack report`: plots and an HTML page from analysed departures (the
// folders `deptrack analyze` writes: analysis.json, profile.csv and, with a
// truth track, truth_profile.csv).
//
// Reading: ReadDeparture parses one folder; every problem is an InputError
// naming the file and the key (analysis.json) or line and column (CSV).
// Plots: PLplot (cairo devices), each written as PNG and SVG through
// files::AtomicFile. PLplot keeps global state, so every plot holds one
// process-wide mutex and draws on a stream of its own: the plot functions
// may be called from any thread, they run one at a time.
// Everything else is free functions on const values (thread-compatible).
//
// Units: SI in the data (metres, m/m); the plots show what analysts read:
// track distance in NM, heights in ft above the DER.

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace deptrack::report {

// One figure of merit of analysis.json ("figures"); null numbers are NaN.
struct Figure {
  std::string key;    // e.g. "gradient_0_1nm", "obstacle_tower_vertical"
  std::string label;  // for people
  std::string unit;   // of value, sigma, limit and margin
  double value = 0, sigma = 0, limit = 0, margin = 0, margin_sigma = 0;
  std::string verdict;  // "pass" | "fail" | "undecided" | "not-decidable" | "info"
  std::string note;
  double at_along_m = 0, at_height_m = 0;  // where it was decided (runway frame), NaN if nowhere
  std::string at_utc;                      // ISO 8601, "" when null
};

// The criteria the departure was judged by ("criteria"); NaN when null.
struct Criteria {
  std::string set;   // "terps" | "pans-ops"
  std::string name;  // e.g. "TERPS (FAA Order 8260.3)"
  double der_crossing_height_m = 0;
  double min_gradient = 0;       // m/m, from gradient_origin_m at the DER
  double gradient_origin_m = 0;  // height of the min-gradient line at the DER, m
  double surface_origin_m = 0;   // height of the obstacle surface at the DER, m
  double surface_gradient = 0;   // m/m (40:1 → 0.025)
  std::string surface_name;      // e.g. "40:1 OCS"
  double min_turn_height_m = 0;  // above the DER
  double area_half_width_m = 0;  // at the DER
  double area_splay_deg = 0;
};

struct PointEn {
  double e_m = 0, n_m = 0;  // local ENU (site frame)
};

struct Obstacle {
  std::string name;
  double e_m = 0, n_m = 0, along_m = 0, cross_m = 0;
  double height_m = 0;  // top, above the DER
};

// One row of profile.csv / truth_profile.csv (runway frame, SI). Empty
// cells are NaN.
struct ProfileSample {
  std::string utc;
  double e_m = 0, n_m = 0, along_m = 0, cross_m = 0;
  double height_m = 0;          // above the DER elevation
  double track_distance_m = 0;  // from the DER along the track, negative before it
  double sigma_along_m = 0, sigma_cross_m = 0, sigma_height_m = 0;
  double ground_speed_mps = 0, climb_rate_mps = 0, track_deg = 0;
  std::string segment;
};

// The truth track's analysis ("truth" of analysis.json).
struct TruthResult {
  std::string verdict;
  std::vector<Figure> figures;
};

// One analysed departure. Thread-compatible value.
struct Departure {
  std::string folder;  // where it was read from
  std::string id;
  std::string first_utc, last_utc;  // ISO 8601 as in the file
  std::string runway, site;
  std::string aircraft_type;                   // "" when unknown
  double aircraft_size_m = 0;                  // NaN when unknown
  std::string verdict;                         // "pass" | "fail" | "undecided"
  std::vector<std::string> failed, undecided;  // figure keys
  Criteria criteria;
  std::vector<PointEn> runway_enu_m;      // start, DER
  std::vector<PointEn> climb_area_enu_m;  // closed polygon
  std::vector<Obstacle> obstacles;
  std::vector<Figure> figures;
  std::optional<TruthResult> truth;
  std::vector<ProfileSample> profile;
  std::vector<ProfileSample> truth_profile;  // empty without truth_profile.csv

  // "YYYY-MM-DD" of first_utc, "undated" when it carries no date.
  std::string Day() const;
  const Figure* FindFigure(std::string_view key) const;  // nullptr when absent
};

// Reads analysis.json and profile.csv (and truth_profile.csv when present)
// of `folder`. Throws InputError naming the file and the key, or the line
// and column, that cannot be used.
Departure ReadDeparture(const std::string& folder);
// The same from text (tests, fuzzing); `name` is used in messages.
Departure ParseAnalysisJson(const std::string& text, const std::string& name);
std::vector<ProfileSample> ParseProfileCsv(const std::string& text, const std::string& name);

// The analysed-departure folders `path` names: itself when it holds an
// analysis.json, else its subfolders that do (sorted by name; not deeper).
// Throws InputError when `path` is missing or not a folder.
std::vector<std::string> FindDepartureFolders(const std::string& path);

struct PlotOptions {
  int width_px = 1280;  // PNG size; the SVG has the same size in points
  int height_px = 860;
};

struct PlotFiles {
  std::string png, svg;  // full paths written
};

// Plan view (E-N, metres, equal scales): runway, initial climb area,
// obstacles, track and truth. Writes <out_dir>/plan.png and plan.svg.
PlotFiles PlotPlan(const Departure& d, const std::string& out_dir, const PlotOptions& o = {});
// Vertical profile (track distance NM vs height ft): ±3σ band, obstacle
// surface, min-gradient line, DER, min turn height, obstacles and truth.
// Writes <out_dir>/profile.png and profile.svg.
PlotFiles PlotProfile(const Departure& d, const std::string& out_dir, const PlotOptions& o = {});
// All profiles of one day in one plot: <out_dir>/profiles_<day>.png/svg.
PlotFiles PlotDayProfiles(const std::string& day, const std::vector<const Departure*>& departures,
                          const std::string& out_dir, const PlotOptions& o = {});
// Histogram of figure `key`'s margin over the departures that have it
// finite: <out_dir>/margin_<key>.png/svg (key made file-safe).
PlotFiles PlotMarginHistogram(const std::string& key,
                              const std::vector<const Departure*>& departures,
                              const std::string& out_dir, const PlotOptions& o = {});

// Every figure key of the departures, sorted (the summary's column set).
std::vector<std::string> FigureKeys(const std::vector<Departure>& departures);
// One row per departure: id, first_utc, runway, aircraft, verdict, then for
// each key of FigureKeys <key>_value, <key>_sigma, <key>_margin,
// <key>_verdict (empty cells where a departure lacks the figure or a number
// is null). RFC 4180 quoting.
std::string SummaryCsv(const std::vector<Departure>& departures);
// The same as JSON: {"format": "deptrack-report-summary/1", "columns": [...],
// "departures": [{id, first_utc, day, runway, aircraft, verdict, failed,
// undecided, figures: {key: {value, sigma, margin, verdict}}}]}.
nlohmann::ordered_json SummaryJson(const std::vector<Departure>& departures);

// A name safe as a file or folder name and in a URL: [A-Za-z0-9._-], others
// as '_'; never empty, never starting with '.'.
std::string SafeName(std::string_view s);

struct ReportOptions {
  std::string out_dir;  // created when missing
  PlotOptions plot;
};

struct ReportResult {
  std::string index_html;          // full path
  std::vector<std::string> files;  // every file written, index.html last
  int images = 0;                  // <img> elements on the page
};

// The whole report of `departures` into options.out_dir: per departure
// <out>/<SafeName(id)>/plan.* and profile.*, summary.csv, summary.json,
// profiles_<day>.*, margin_<key>.* and index.html (which embeds the PNGs,
// links the SVGs, and after loading sets data-images-loaded and
// data-images-broken on <body>). Throws InputError when a file cannot be
// written.
ReportResult WriteReport(const std::vector<Departure>& departures, const ReportOptions& options);

}  // namespace deptrack::report

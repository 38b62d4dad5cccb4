// `deptrack analyze`: departure folders (of `deptrack run` or `replay`)
// held against the departure design criteria, each figure with its σ; the
// results, the runway-frame profile and the track for ADS-B tools and maps
// written per departure.
#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <filesystem>

#include "app/command.hpp"
#include "deptrack/analysis/departure_io.hpp"
#include "deptrack/archive/catalogue.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::app {
namespace {
namespace fs = std::filesystem;

struct Options {
  std::vector<std::string> paths;
  std::string site, config, criteria, truth, out = "analysis", db, box = "local";
  bool include_monocular = false;
};

bool IsDepartureFolder(const fs::path& p) {
  return fs::is_directory(p) && (fs::exists(p / "smoothed.csv") || fs::exists(p / "filtered.csv"));
}

// The departure folders a path names: itself, or the departure folders in it.
std::vector<fs::path> Departures(const std::string& path) {
  const fs::path p(path);
  if (!fs::exists(p)) throw InputError(path + ": no such file or folder");
  if (IsDepartureFolder(p)) return {p};
  std::vector<fs::path> out;
  if (fs::is_directory(p)) {
    for (const auto& e : fs::directory_iterator(p))
      if (IsDepartureFolder(e.path())) out.push_back(e.path());
  }
  if (out.empty())
    throw InputError(path + ": neither a departure folder (smoothed.csv) nor a folder of them");
  std::sort(out.begin(), out.end());
  return out;
}

std::string Cell(double v, int digits) {
  return std::isfinite(v) ? fmt::format("{:.{}f}", v, digits) : std::string("—");
}

void Print(const analysis::FolderAnalysis& a) {
  const auto& r = a.analysis;
  fmt::print("{} ({}, {} states): {}\n", a.info.id, r.criteria.name, r.profile.points.size(),
             a.json.value("verdict", ""));
  fmt::print("  {:<58} {:>10} {:>8} {:>10} {:>10} {:>8}  {:<13} {}\n", "figure", "value", "σ",
             "limit", "margin", "σ", "verdict", "unit");
  for (const auto& f : r.figures) {
    fmt::print("  {:<58} {:>10} {:>8} {:>10} {:>10} {:>8}  {:<13} {}{}\n", f.label,
               Cell(f.value, 1), Cell(f.sigma, 1), Cell(f.limit, 1), Cell(f.margin, 1),
               Cell(f.margin_sigma, 1), analysis::ToString(f.verdict), f.unit,
               f.note.empty() ? "" : "  (" + f.note + ")");
  }
  if (a.truth) {
    fmt::print("  the truth track, analysed the same way:\n");
    for (const auto& f : a.truth->figures) {
      const auto* mine = r.Find(f.key);
      const double diff = mine ? mine->value - f.value : analysis::kNaN;
      fmt::print("  {:<58} {:>10} {:>8}  tracked − truth {:>8} = {:>5} σ  {}\n", f.label,
                 Cell(f.value, 1), "", Cell(diff, 1),
                 mine && mine->sigma > 0 ? Cell(std::abs(diff) / mine->sigma, 1) : "—",
                 analysis::ToString(f.verdict));
    }
  }
}

int Run(const Options& o) {
  analysis::AnalysisOptions options;
  if (!o.config.empty()) options = analysis::LoadAnalysisOptions(o.config);
  if (!o.criteria.empty()) {
    const auto c = analysis::ParseCriteriaSet(o.criteria);
    if (!c) throw ConfigError("--criteria '" + o.criteria + "': expected terps or pans-ops");
    options.criteria = *c;
  }
  options.include_monocular |= o.include_monocular;
  std::optional<site::Site> site;
  if (!o.site.empty()) site = site::LoadSite(o.site);
  std::optional<io::TruthTrack> truth;
  std::vector<fs::path> folders;
  for (const auto& p : o.paths) {
    const auto found = Departures(p);
    folders.insert(folders.end(), found.begin(), found.end());
  }
  if (!o.truth.empty()) {
    if (folders.size() != 1) throw ConfigError("--truth: give exactly one departure folder");
    std::optional<double> n;
    if (site && site->geoid_separation_given) n = site->geoid_separation_m;
    auto r = io::ReadTruthCsv(o.truth, n);
    for (const auto& d : r.rejected) spdlog::warn("{}", d.str());
    truth = std::move(r.value);
  }
  std::unique_ptr<archive::Catalogue> catalogue;
  if (!o.db.empty()) catalogue = archive::OpenCatalogue(o.db);
  int failed = 0;
  for (const auto& dir : folders) {
    try {
      const auto a = analysis::AnalyzeDepartureFolder(
          dir.string(), options, site ? &*site : nullptr, truth ? &*truth : nullptr);
      for (const auto& w : a.warnings) spdlog::warn("{}", w);
      const std::string out = (fs::path(o.out) / a.info.id).string();
      analysis::WriteAnalysisOutputs(a, out);
      Print(a);
      fmt::print("  wrote {}/ (analysis.json, profile.csv, adsb.csv, track.geojson, track.kml)\n",
                 out);
      if (catalogue) {
        catalogue->Store(nullptr, {archive::RecordFromAnalysis(a, o.box, dir.filename().string())});
        fmt::print("  catalogued in {} as {}/{}\n", catalogue->url(), o.box,
                   dir.filename().string());
      }
    } catch (const ConfigError&) {
      throw;
    } catch (const InputError& e) {
      spdlog::error("{}", e.what());
      ++failed;
    }
  }
  if (failed > 0) {
    spdlog::error("{} of {} departures could not be analysed", failed, folders.size());
    return kExitDataErr;
  }
  return kExitOk;
}

const bool kRegistered = RegisterCommand(
    "analyze", "Hold departures against the TERPS or PANS-OPS design criteria", [](CLI::App& sub) {
      auto o = std::make_shared<Options>();
      sub.add_option("departures", o->paths,
                     "departure folders (of run or replay), or folders holding them")
          ->required();
      sub.add_option("--site", o->site, "site file (default: each departure's own site.toml)")
          ->check(CLI::ExistingFile);
      sub.add_option("--config", o->config, "analysis options, TOML with [analysis]")
          ->check(CLI::ExistingFile);
      sub.add_option("--criteria", o->criteria, "terps or pans-ops (overrides the config)");
      sub.add_option("--truth", o->truth,
                     "GPS truth CSV of the departure, analysed the same way for comparison")
          ->check(CLI::ExistingFile);
      sub.add_flag("--include-monocular", o->include_monocular,
                   "also use states only one camera supported (their range σ is not bounded)");
      sub.add_option("--out", o->out, "results go to OUT/<departure>/")->capture_default_str();
      sub.add_option("--db", o->db,
                     "also store each departure in this catalogue (see `deptrack archive`)");
      sub.add_option("--box", o->box, "box name the departures are catalogued under")
          ->capture_default_str();
      return [o] { return Run(*o); };
    });

}  // namespace
}  // namespace deptrack::app

// `deptrack archive ingest|query|status`: the departure archive, a catalogue
// of analysed departures (archive/catalogue.hpp): SQLite by default,
// PostgreSQL + PostGIS with --db postgresql://...
#include <fmt/core.h>

#include <memory>
#include <optional>

#include "app/command.hpp"
#include "deptrack/analysis/departure_io.hpp"
#include "deptrack/archive/catalogue.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/site/site.hpp"

namespace deptrack::app {
namespace {

struct ArchiveArgs {
  std::string db = "departures.sqlite";
  // ingest
  std::vector<std::string> paths;
  std::string site, analysis, box, temp_dir;
  // query
  std::string day, from, to, runway, aircraft, failed, verdict;
  int limit = 0;
  bool json = false;
};

void AddDb(CLI::App* sub, ArchiveArgs& a) {
  sub->add_option("--db", a.db,
                  "Catalogue: a file (SQLite; or sqlite:PATH) or postgresql://USER@HOST/DB")
      ->capture_default_str();
}

int RunIngest(const ArchiveArgs& a) {
  archive::IngestOptions o;
  // All configuration first: a bad file stops before anything is stored.
  std::optional<site::Site> site;
  if (!a.site.empty()) site = site::LoadSite(a.site);
  if (!a.analysis.empty()) o.analysis = analysis::LoadAnalysisOptions(a.analysis);
  if (const std::string why = o.analysis.Validate(); !why.empty())
    throw ConfigError(fmt::format("{}: {}", a.analysis.empty() ? "analysis" : a.analysis, why));
  o.site = site ? &*site : nullptr;
  o.box = a.box;
  o.temp_dir = a.temp_dir;
  const auto catalogue = archive::OpenCatalogue(a.db, true);
  int rc = kExitOk;
  nlohmann::ordered_json all = nlohmann::ordered_json::array();
  for (const std::string& path : a.paths) {
    archive::IngestResult r;
    try {
      r = archive::Ingest(*catalogue, path, o);
    } catch (const ConfigError&) {
      throw;
    } catch (const InputError& e) {
      // One unreadable input does not stop the others.
      fmt::print(stderr, "deptrack: {}\n", e.what());
      if (a.json) all.push_back({{"path", path}, {"error", e.what()}});
      rc = kExitDataErr;
      continue;
    }
    if (!r.skipped.empty()) rc = kExitDataErr;
    if (a.json) {
      all.push_back(archive::ToJson(r));
      continue;
    }
    if (r.already_ingested) {
      fmt::print("{}: already ingested (sha256 {}), nothing changed\n", path, r.sha256);
      continue;
    }
    fmt::print("{}: {} departure(s) of box {} stored in {}, {} skipped\n", path, r.stored.size(),
               r.box, catalogue->url(), r.skipped.size());
    for (const auto& s : r.skipped) fmt::print("  skipped {}: {}\n", s.folder, s.reason);
    for (const auto& w : r.warnings) fmt::print("  warning: {}\n", w);
  }
  if (a.json) fmt::print("{}\n", all.dump(2));
  return rc;
}

int RunQuery(const ArchiveArgs& a) {
  archive::Query q;
  if (!a.day.empty()) {
    if (!a.from.empty() || !a.to.empty()) throw ConfigError("--day and --from/--to: give one");
    q.day_from = q.day_to = a.day;
  } else {
    q.day_from = a.from;
    q.day_to = a.to;
  }
  q.runway = a.runway;
  q.aircraft = a.aircraft;
  q.failed = a.failed;
  q.verdict = a.verdict;
  q.limit = a.limit;
  if (const std::string why = q.Validate(); !why.empty()) throw ConfigError(why);
  const auto catalogue = archive::OpenCatalogue(a.db, false);
  const auto rows = catalogue->Find(q);
  if (!a.json) {
    fmt::print("{}", archive::FormatTable(rows));
    return kExitOk;
  }
  nlohmann::ordered_json j = nlohmann::ordered_json::array();
  for (const auto& r : rows) j.push_back(archive::ToJson(r, catalogue->Figures(r.id)));
  fmt::print("{}\n", j.dump(2));
  return kExitOk;
}

int RunStatus(const ArchiveArgs& a) {
  const auto catalogue = archive::OpenCatalogue(a.db, false);
  const auto s = catalogue->Status();
  if (a.json) {
    fmt::print("{}\n", archive::ToJson(s).dump(2));
    return kExitOk;
  }
  fmt::print("catalogue: {} ({}, schema {}{})\n", s.url, s.backend, s.schema_version,
             s.postgis_version.empty() ? "" : ", PostGIS " + s.postgis_version);
  fmt::print("archives: {}\n", s.archives);
  fmt::print("departures: {} (fail {}, undecided {}, incomplete {}, pass {}), {} figures\n",
             s.departures, s.fail, s.undecided, s.incomplete, s.pass, s.figures);
  fmt::print("days: {} .. {}\n", s.first_day.empty() ? "-" : s.first_day,
             s.last_day.empty() ? "-" : s.last_day);
  fmt::print("last ingest: {}\n", s.last_ingested_utc.empty() ? "never" : s.last_ingested_utc);
  return kExitOk;
}

const bool kRegistered = RegisterCommand(
    "archive", "The departure archive: ingest analysed departures, query them, status",
    [](CLI::App& sub) {
      auto a = std::make_shared<ArchiveArgs>();
      sub.require_subcommand(1);
      CLI::App* ingest = sub.add_subcommand(
          "ingest",
          "Analyse and store outbox archives (zip), departure folders, or folders of them");
      ingest->add_option("paths", a->paths, "Archives (.zip) or folders")->required();
      AddDb(ingest, *a);
      ingest->add_option("--site", a->site, "Site file for departures without their own site.toml");
      ingest->add_option("--analysis", a->analysis, "Analysis options ([analysis] of a TOML file)");
      ingest->add_option("--box", a->box,
                         "The box that recorded departure folders given directly (a zip's "
                         "manifest names its own)");
      ingest->add_option("--temp-dir", a->temp_dir, "Where zips are unpacked (default $TMPDIR)");
      ingest->add_flag("--json", a->json, "Results as JSON");

      CLI::App* query = sub.add_subcommand("query", "Departures in the catalogue, filtered");
      AddDb(query, *a);
      query->add_option("--day", a->day, "One UTC day, YYYY-MM-DD");
      query->add_option("--from", a->from, "First UTC day, YYYY-MM-DD");
      query->add_option("--to", a->to, "Last UTC day, YYYY-MM-DD");
      query->add_option("--runway", a->runway, "Runway name (exact)");
      query->add_option("--aircraft", a->aircraft, "Aircraft (case-insensitive substring)");
      query->add_option("--failed", a->failed, "A criterion (figure key) that failed");
      query->add_option("--verdict", a->verdict, "fail, undecided, incomplete or pass")
          ->check(CLI::IsMember({"fail", "undecided", "incomplete", "pass"}));
      query->add_option("--limit", a->limit, "At most this many, newest first (0: all)")
          ->check(CLI::NonNegativeNumber);
      query->add_flag("--json", a->json, "As JSON, with every figure");

      CLI::App* status = sub.add_subcommand("status", "What the catalogue holds");
      AddDb(status, *a);
      status->add_flag("--json", a->json, "As JSON");

      return [a, ingest, query] {
        if (ingest->parsed()) return RunIngest(*a);
        if (query->parsed()) return RunQuery(*a);
        return RunStatus(*a);
      };
    });

}  // namespace
}  // namespace deptrack::app

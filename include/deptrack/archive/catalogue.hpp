#pragma once
// The departure archive: a queryable catalogue of analysed departures.
// SQLite on one box (the default, `departures.sqlite`), the same schema on
// PostgreSQL + PostGIS for a central archive. Opened by URL:
//   PATH or sqlite:PATH                          SQLite (WAL, synchronous=FULL)
//   postgresql://USER:PASS@HOST:PORT/DB[?...]    PostgreSQL (postgres:// too)
// The URL is shown only redacted (password replaced by "***").
//
// Schema (version kSchemaVersion, recorded in catalogue_meta; created when
// absent; a newer version is refused):
//   archives    sha256 (PK), file_name, box, ingested_utc, departures,
//               skipped
//   departures  id (PK: box + '/' + departure folder name), archive_sha256
//               (NULL for a folder ingested directly), box, folder, site,
//               runway, criteria, first_utc (ISO 8601 UTC), day (UTC date
//               "YYYY-MM-DD", "" when the track has times of day only),
//               aircraft, verdict (analysis.json's: "fail" | "undecided" |
//               "incomplete" (a criterion the track cannot decide) | "pass"), failed
//               and undecided (comma-separated figure keys), track_points,
//               analysis_json (analysis.json's full text), ingested_utc,
//               track: the track in WGS-84 (lon, lat degrees; ellipsoidal
//               height, m): PostgreSQL geometry(LineStringZ, 4326) with a
//               GiST index; SQLite the same line as GeoJSON text. NULL when
//               the profile has fewer than two points.
//   figures     departure_id, key (PK together), label, unit, value, sigma,
//               limit_value, margin, margin_sigma (NULL for NaN), verdict,
//               note; the unit is that of value, sigma, limit and margin.
//
// Thread-compatible: one Catalogue per thread (each holds one connection).

#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "deptrack/analysis/departure.hpp"

namespace deptrack::site {
struct Site;
}
namespace deptrack::analysis {
struct FolderAnalysis;
}

namespace deptrack::archive {

inline constexpr int kSchemaVersion = 1;

// A catalogue that cannot be reached or written (server down, disk full,
// a failed statement): a runtime failure, not bad input (exit 1). Messages
// never hold the password.
class CatalogueError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// One criterion's figure, as stored. NaN is stored as NULL.
struct FigureRow {
  std::string key, label, unit;
  double value = analysis::kNaN, sigma = analysis::kNaN, limit = analysis::kNaN;
  double margin = analysis::kNaN, margin_sigma = analysis::kNaN;
  std::string verdict;  // analysis::ToString(Verdict)
  std::string note;
};

// One point of the stored track, WGS-84.
struct TrackPoint {
  double lon_deg = 0, lat_deg = 0, h_ellipsoid_m = 0;
};

// A departure to store.
struct DepartureRecord {
  std::string id;      // box + '/' + folder
  std::string box;     // the box that recorded it (the archive's manifest)
  std::string folder;  // the departure folder's name, "20130726T115955.816Z-001"
  std::string site, runway, criteria;
  std::string first_utc;  // ISO 8601, or a time of day for tracks without a date
  std::string day;        // "YYYY-MM-DD" (UTC), "" when unknown
  std::string aircraft;   // "" when unknown
  std::string verdict;    // "fail", "undecided", "incomplete", "pass"
  std::vector<std::string> failed, undecided;  // figure keys
  std::string analysis_json;                   // analysis.json's text
  std::vector<TrackPoint> track;
  std::vector<FigureRow> figures;
};

struct ArchiveRecord {
  std::string sha256;     // of the zip's bytes, lowercase hex
  std::string file_name;  // the zip's name (no folder)
  std::string box;
  std::string ingested_utc;
  int departures = 0;  // stored from it
  int skipped = 0;     // that could not be analysed (an archive with skips is retried)
};

// What a query returns (the departure's columns without its JSON and track).
struct DepartureRow {
  std::string id, archive_sha256, box, folder, site, runway, criteria, first_utc, day, aircraft,
      verdict, failed, undecided, ingested_utc;
  int track_points = 0;
};

// Filters, all optional and combined with AND. Days compare as text
// ("YYYY-MM-DD"), inclusive.
struct Query {
  std::string day_from, day_to;  // one day: both the same
  std::string runway;            // exact
  std::string aircraft;          // case-insensitive substring
  std::string failed;            // a figure key that failed
  std::string verdict;           // "fail", "undecided", "incomplete", "pass"
  int limit = 0;                 // 0: all; newest first
  // Returns "" when valid, else a message naming the option.
  std::string Validate() const;
};

struct CatalogueStatus {
  std::string url;      // redacted
  std::string backend;  // "sqlite" | "postgresql"
  int schema_version = 0;
  std::string postgis_version;  // PostgreSQL only
  std::int64_t archives = 0, departures = 0, figures = 0;
  std::int64_t pass = 0, fail = 0, undecided = 0, incomplete = 0;
  std::string first_day, last_day;
  std::string last_ingested_utc;
};

class Catalogue {
 public:
  virtual ~Catalogue() = default;
  Catalogue(const Catalogue&) = delete;
  Catalogue& operator=(const Catalogue&) = delete;

  virtual std::string_view backend() const = 0;  // "sqlite" | "postgresql"
  virtual const std::string& url() const = 0;    // redacted

  // The archive of this SHA-256 when it was ingested.
  virtual std::optional<ArchiveRecord> FindArchive(const std::string& sha256) = 0;
  // In ONE transaction: the archive's row (when given) and every departure
  // (inserted, or updated when its id is there, its figures replaced).
  // Returns false, changing nothing, when the archive is already there
  // with no skipped departure (an archive whose departures were skipped is
  // stored again, e.g. after the missing --site was given).
  virtual bool Store(const ArchiveRecord* archive, const std::vector<DepartureRecord>& d) = 0;

  virtual std::vector<DepartureRow> Find(const Query& q) = 0;
  virtual std::vector<FigureRow> Figures(const std::string& departure_id) = 0;
  // The stored track as GeoJSON (a LineString with [lon, lat, h]), or
  // nullopt when the departure or its track is missing.
  virtual std::optional<std::string> TrackGeoJson(const std::string& departure_id) = 0;
  virtual std::optional<std::string> AnalysisJson(const std::string& departure_id) = 0;
  virtual CatalogueStatus Status() = 0;

 protected:
  Catalogue() = default;
};

// Opens (create: and creates the file and the schema when absent) the
// catalogue at `url`. Throws ConfigError for a URL it cannot use or a
// schema newer than this deptrack's, InputError when !create and there is
// no catalogue, CatalogueError when the database cannot be reached.
std::unique_ptr<Catalogue> OpenCatalogue(const std::string& url, bool create = true);

// The URL as shown: the password (user:PASS@ and ?password=PASS) replaced
// by "***".
std::string RedactCatalogueUrl(const std::string& url);

// A departure folder's analysis as a record: id box + '/' + folder.
DepartureRecord RecordFromAnalysis(const analysis::FolderAnalysis& a, const std::string& box,
                                   const std::string& folder);

// ---------------------------------------------------------------------------
// Ingest.

struct IngestOptions {
  analysis::AnalysisOptions analysis;
  // The site for departures without their own site.toml (nullptr: theirs).
  const site::Site* site = nullptr;
  // The box of departure folders given directly (a zip's manifest names
  // its own); "" takes it from a manifest.json beside them.
  std::string box;
  // Where a zip is unpacked (a fresh folder under it, removed afterwards);
  // "" = $TMPDIR or /tmp.
  std::string temp_dir;
  // Bounds of one zip: what it unpacks to, bytes, and its entries.
  std::uint64_t max_unpacked_bytes = 4ull << 30;  // 4 GiB
  std::uint64_t max_entries = 100000;
  // How a departure folder becomes a record; empty: the departure analysis
  // (analysis::AnalyzeDepartureFolder with `analysis` and `site`, then
  // RecordFromAnalysis). Throws to skip the departure, with its message.
  std::function<DepartureRecord(const std::string& folder_path, const std::string& box,
                                const std::string& folder_name)>
      analyse;
};

struct SkippedDeparture {
  std::string folder;
  std::string reason;
};

struct IngestResult {
  std::string path;
  std::string sha256;  // of a zip; "" for folders
  std::string box;
  bool already_ingested = false;
  std::vector<std::string> stored;  // departure ids
  std::vector<SkippedDeparture> skipped;
  std::vector<std::string> warnings;  // the analyses' rejected lines, named
};

// Ingests an outbox archive (zip), one departure folder, or a folder of
// departure folders. A departure that cannot be analysed is skipped with
// its reason; the rest are stored in one transaction. Throws InputError
// naming the file for a zip that cannot be read (damaged, not a deptrack
// archive, an entry named with '..' or an absolute path, over the bounds)
// or a folder without departures; CatalogueError when storing fails.
IngestResult Ingest(Catalogue& catalogue, const std::string& path, const IngestOptions& options);

// ---------------------------------------------------------------------------
// Output.

// A table for people: one line per departure.
std::string FormatTable(const std::vector<DepartureRow>& rows);
// {"id": ..., ..., "failed": [keys], "undecided": [keys], "figures": [...]}
nlohmann::ordered_json ToJson(const DepartureRow& row, const std::vector<FigureRow>& figures);
nlohmann::ordered_json ToJson(const CatalogueStatus& s);
nlohmann::ordered_json ToJson(const IngestResult& r);

}  // namespace deptrack::archive

// The catalogue's schema and queries, written once for both backends; the
// differences (the track's column, the spatial index, how a writer takes
// its lock) are in Dialect.
#include "deptrack/archive/catalogue.hpp"

#include <fmt/format.h>

#include <cmath>
#include <cstdlib>

#include "archive/connection.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/json.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/video/live_source.hpp"

namespace deptrack::archive {
namespace {

using detail::Connection;
using detail::Param;
using detail::Row;
using detail::Transaction;

struct Dialect {
  std::string name;          // "sqlite" | "postgresql"
  std::string track_column;  // its type
  std::string track_insert;  // the value inserted from a GeoJSON text parameter ({} = $N)
  std::string track_select;  // the track read back as GeoJSON
  bool postgis = false;
};

Dialect SqliteDialect() { return {"sqlite", "TEXT", "{}", "track", false}; }
Dialect PostgresDialect() {
  return {"postgresql", "geometry(LineStringZ, 4326)", "ST_SetSRID(ST_GeomFromGeoJSON({}), 4326)",
          "ST_AsGeoJSON(track, 9)", true};
}

std::string Join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ",") + x;
  return s;
}

std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out;
  std::size_t pos = 0;
  while (pos <= s.size() && !s.empty()) {
    const std::size_t comma = s.find(',', pos);
    out.push_back(s.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos));
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  return out;
}

std::string TrackGeoJsonText(const std::vector<TrackPoint>& track) {
  std::string s = R"({"type":"LineString","coordinates":[)";
  for (std::size_t i = 0; i < track.size(); ++i)
    s += fmt::format("{}[{:.9f},{:.9f},{:.3f}]", i == 0 ? "" : ",", track[i].lon_deg,
                     track[i].lat_deg, track[i].h_ellipsoid_m);
  return s + "]}";
}

std::string Text(const Row& r, std::size_t i) { return r.at(i).value_or(""); }
std::int64_t Int(const Row& r, std::size_t i) { return r.at(i) ? std::atoll(r.at(i)->c_str()) : 0; }
double Real(const Row& r, std::size_t i) {
  return r.at(i) ? std::strtod(r.at(i)->c_str(), nullptr) : analysis::kNaN;
}

bool IsDay(const std::string& d) {
  if (d.size() != 10 || d[4] != '-' || d[7] != '-') return false;
  for (std::size_t i : {0, 1, 2, 3, 5, 6, 8, 9})
    if (d[i] < '0' || d[i] > '9') return false;
  return ParseUtc(d + "T00:00:00Z").has_value();
}

// For LIKE ... ESCAPE '!': the user's text matched literally.
std::string LikeLiteral(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '%' || c == '_' || c == '!') out += '!';
    out += c;
  }
  return out;
}

constexpr const char* kDepartureColumns =
    "id, COALESCE(archive_sha256, ''), box, folder, site, runway, criteria, first_utc, day, "
    "aircraft, verdict, failed, undecided, ingested_utc, track_points";

DepartureRow RowOf(const Row& r) {
  DepartureRow d;
  d.id = Text(r, 0);
  d.archive_sha256 = Text(r, 1);
  d.box = Text(r, 2);
  d.folder = Text(r, 3);
  d.site = Text(r, 4);
  d.runway = Text(r, 5);
  d.criteria = Text(r, 6);
  d.first_utc = Text(r, 7);
  d.day = Text(r, 8);
  d.aircraft = Text(r, 9);
  d.verdict = Text(r, 10);
  d.failed = Text(r, 11);
  d.undecided = Text(r, 12);
  d.ingested_utc = Text(r, 13);
  d.track_points = static_cast<int>(Int(r, 14));
  return d;
}

std::string Schema(const Dialect& d) {
  std::string s = fmt::format(R"(
CREATE TABLE IF NOT EXISTS archives(
  sha256 TEXT PRIMARY KEY, file_name TEXT NOT NULL, box TEXT NOT NULL,
  ingested_utc TEXT NOT NULL, departures INTEGER NOT NULL, skipped INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS departures(
  id TEXT PRIMARY KEY, archive_sha256 TEXT REFERENCES archives(sha256),
  box TEXT NOT NULL, folder TEXT NOT NULL, site TEXT NOT NULL, runway TEXT NOT NULL,
  criteria TEXT NOT NULL, first_utc TEXT NOT NULL, day TEXT NOT NULL, aircraft TEXT NOT NULL,
  verdict TEXT NOT NULL, failed TEXT NOT NULL, undecided TEXT NOT NULL,
  track_points INTEGER NOT NULL, analysis_json TEXT NOT NULL, ingested_utc TEXT NOT NULL,
  track {});
CREATE INDEX IF NOT EXISTS departures_day ON departures(day);
CREATE INDEX IF NOT EXISTS departures_runway ON departures(runway);
CREATE INDEX IF NOT EXISTS departures_verdict ON departures(verdict);
CREATE INDEX IF NOT EXISTS departures_archive ON departures(archive_sha256);
CREATE TABLE IF NOT EXISTS figures(
  departure_id TEXT NOT NULL REFERENCES departures(id) ON DELETE CASCADE,
  key TEXT NOT NULL, label TEXT NOT NULL, unit TEXT NOT NULL,
  value DOUBLE PRECISION, sigma DOUBLE PRECISION, limit_value DOUBLE PRECISION,
  margin DOUBLE PRECISION, margin_sigma DOUBLE PRECISION,
  verdict TEXT NOT NULL, note TEXT NOT NULL,
  PRIMARY KEY(departure_id, key));
CREATE INDEX IF NOT EXISTS figures_key_verdict ON figures(key, verdict);
)",
                              d.track_column);
  if (d.postgis)
    s += "CREATE INDEX IF NOT EXISTS departures_track ON departures USING GIST(track);\n";
  return s;
}

class SqlCatalogue final : public Catalogue {
 public:
  SqlCatalogue(std::unique_ptr<Connection> c, Dialect d, std::string shown)
      : c_(std::move(c)), d_(std::move(d)), url_(std::move(shown)) {}

  std::string_view backend() const override { return d_.name; }
  const std::string& url() const override { return url_; }

  // Creates the schema when absent (create), refuses a newer one.
  void Prepare(bool create) {
    Transaction t(*c_);
    if (d_.postgis) {
      // Two ingests creating the schema at once: one after the other.
      c_->Run("SELECT pg_advisory_xact_lock(7335311)");
    }
    const bool has_meta =
        !c_->Run(d_.postgis ? "SELECT 1 FROM information_schema.tables WHERE table_schema = "
                              "current_schema() AND table_name = 'catalogue_meta'"
                            : "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = "
                              "'catalogue_meta'")
             .rows.empty();
    int version = 0;
    if (has_meta) {
      const auto r = c_->Run("SELECT value FROM catalogue_meta WHERE key = 'schema_version'");
      if (!r.rows.empty()) version = static_cast<int>(Int(r.rows[0], 0));
    }
    if (version > kSchemaVersion)
      throw ConfigError(fmt::format(
          "{}: the catalogue has schema version {}, newer than this deptrack's ({}): use a newer "
          "deptrack",
          url_, version, kSchemaVersion));
    if (version == kSchemaVersion) {
      t.Commit();
      return;
    }
    if (!create)
      throw InputError(fmt::format("{}: no catalogue there (nothing was ingested yet)", url_));
    if (d_.postgis) {
      try {
        c_->Exec("CREATE EXTENSION IF NOT EXISTS postgis");
      } catch (const CatalogueError& e) {
        throw CatalogueError(fmt::format(
            "{} -- the catalogue needs PostGIS in this database (as a superuser: CREATE "
            "EXTENSION postgis; Debian: postgresql-15-postgis-3)",
            e.what()));
      }
    }
    c_->Exec(
        "CREATE TABLE IF NOT EXISTS catalogue_meta(key TEXT PRIMARY KEY, value TEXT NOT NULL)");
    c_->Exec(Schema(d_));
    c_->Run(
        "INSERT INTO catalogue_meta(key, value) VALUES('schema_version', $1) ON CONFLICT(key) DO "
        "UPDATE SET value = excluded.value",
        {std::to_string(kSchemaVersion)});
    c_->Run(
        "INSERT INTO catalogue_meta(key, value) VALUES('created_utc', $1) ON CONFLICT(key) DO "
        "NOTHING",
        {FormatUtc(NowUtc(), TimeBase::kUnixEpoch)});
    t.Commit();
  }

  std::optional<ArchiveRecord> FindArchive(const std::string& sha256) override {
    const auto r = c_->Run(
        "SELECT sha256, file_name, box, ingested_utc, departures, skipped FROM archives WHERE "
        "sha256 = $1",
        {sha256});
    if (r.rows.empty()) return std::nullopt;
    const Row& x = r.rows[0];
    return ArchiveRecord{Text(x, 0),
                         Text(x, 1),
                         Text(x, 2),
                         Text(x, 3),
                         static_cast<int>(Int(x, 4)),
                         static_cast<int>(Int(x, 5))};
  }

  bool Store(const ArchiveRecord* archive, const std::vector<DepartureRecord>& deps) override {
    Transaction t(*c_);
    const std::string now = FormatUtc(NowUtc(), TimeBase::kUnixEpoch);
    if (archive != nullptr) {
      // Race-safe: of two ingests of one archive, the second finds the row
      // (PostgreSQL waits for the first's commit) and changes nothing.
      const auto r = c_->Run(
          "INSERT INTO archives(sha256, file_name, box, ingested_utc, departures, skipped) "
          "VALUES($1, $2, $3, $4, $5, $6) ON CONFLICT(sha256) DO UPDATE SET file_name = "
          "excluded.file_name, box = excluded.box, ingested_utc = excluded.ingested_utc, "
          "departures = excluded.departures, skipped = excluded.skipped WHERE archives.skipped > "
          "0",
          {archive->sha256, archive->file_name, archive->box,
           archive->ingested_utc.empty() ? now : archive->ingested_utc,
           static_cast<std::int64_t>(archive->departures),
           static_cast<std::int64_t>(archive->skipped)});
      if (r.changes == 0) return false;  // rolled back: nothing changed
    }
    const std::string insert = fmt::format(
        "INSERT INTO departures(id, archive_sha256, box, folder, site, runway, criteria, "
        "first_utc, day, aircraft, verdict, failed, undecided, track_points, analysis_json, "
        "ingested_utc, track) VALUES($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, "
        "$15, $16, {}) ON CONFLICT(id) DO UPDATE SET archive_sha256 = excluded.archive_sha256, box "
        "= excluded.box, folder = excluded.folder, site = excluded.site, runway = "
        "excluded.runway, criteria = excluded.criteria, first_utc = excluded.first_utc, day = "
        "excluded.day, aircraft = excluded.aircraft, verdict = excluded.verdict, failed = "
        "excluded.failed, undecided = excluded.undecided, track_points = excluded.track_points, "
        "analysis_json = excluded.analysis_json, ingested_utc = excluded.ingested_utc, track = "
        "excluded.track",
        fmt::format(fmt::runtime(d_.track_insert), "$17"));
    for (const DepartureRecord& d : deps) {
      if (d.id.empty()) throw InputError("a departure without an id cannot be stored");
      const Param track = d.track.size() >= 2 ? Param(TrackGeoJsonText(d.track)) : Param();
      c_->Run(insert, {d.id, archive != nullptr ? Param(archive->sha256) : Param(), d.box, d.folder,
                       d.site, d.runway, d.criteria, d.first_utc, d.day, d.aircraft, d.verdict,
                       Join(d.failed), Join(d.undecided), static_cast<std::int64_t>(d.track.size()),
                       d.analysis_json, now, track});
      c_->Run("DELETE FROM figures WHERE departure_id = $1", {d.id});
      for (const FigureRow& f : d.figures)
        c_->Run(
            "INSERT INTO figures(departure_id, key, label, unit, value, sigma, limit_value, "
            "margin, margin_sigma, verdict, note) VALUES($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, "
            "$11) ON CONFLICT(departure_id, key) DO UPDATE SET label = excluded.label",
            {d.id, f.key, f.label, f.unit, f.value, f.sigma, f.limit, f.margin, f.margin_sigma,
             f.verdict, f.note});
    }
    t.Commit();
    return true;
  }

  std::vector<DepartureRow> Find(const Query& q) override {
    if (const std::string why = q.Validate(); !why.empty()) throw ConfigError(why);
    std::string where;
    std::vector<Param> params;
    const auto add = [&](const std::string& cond, std::string value) {
      params.emplace_back(std::move(value));
      where += (where.empty() ? " WHERE " : " AND ") +
               fmt::format(fmt::runtime(cond), "$" + std::to_string(params.size()));
    };
    if (!q.day_from.empty()) add("day >= {}", q.day_from);
    if (!q.day_to.empty()) add("day <= {}", q.day_to);
    if (!q.runway.empty()) add("runway = {}", q.runway);
    if (!q.aircraft.empty())
      add("lower(aircraft) LIKE '%' || lower({}) || '%' ESCAPE '!'", LikeLiteral(q.aircraft));
    if (!q.verdict.empty()) add("verdict = {}", q.verdict);
    if (!q.failed.empty())
      add("EXISTS (SELECT 1 FROM figures f WHERE f.departure_id = departures.id AND f.key = {} "
          "AND f.verdict = 'fail')",
          q.failed);
    std::string sql = fmt::format("SELECT {} FROM departures{} ORDER BY first_utc DESC, id",
                                  kDepartureColumns, where);
    if (q.limit > 0) sql += " LIMIT " + std::to_string(q.limit);
    std::vector<DepartureRow> out;
    for (const Row& r : c_->Run(sql, params).rows) out.push_back(RowOf(r));
    return out;
  }

  std::vector<FigureRow> Figures(const std::string& id) override {
    std::vector<FigureRow> out;
    const auto r = c_->Run(
        "SELECT key, label, unit, value, sigma, limit_value, margin, margin_sigma, verdict, note "
        "FROM figures WHERE departure_id = $1 ORDER BY key",
        {id});
    for (const Row& x : r.rows)
      out.push_back({Text(x, 0), Text(x, 1), Text(x, 2), Real(x, 3), Real(x, 4), Real(x, 5),
                     Real(x, 6), Real(x, 7), Text(x, 8), Text(x, 9)});
    return out;
  }

  std::optional<std::string> TrackGeoJson(const std::string& id) override {
    const auto r =
        c_->Run(fmt::format("SELECT {} FROM departures WHERE id = $1", d_.track_select), {id});
    if (r.rows.empty()) return std::nullopt;
    return r.rows[0].at(0);
  }

  std::optional<std::string> AnalysisJson(const std::string& id) override {
    const auto r = c_->Run("SELECT analysis_json FROM departures WHERE id = $1", {id});
    if (r.rows.empty()) return std::nullopt;
    return r.rows[0].at(0);
  }

  CatalogueStatus Status() override {
    CatalogueStatus s;
    s.url = url_;
    s.backend = d_.name;
    const auto one = [&](const std::string& sql) { return c_->Run(sql).rows.at(0); };
    s.schema_version =
        static_cast<int>(Int(one("SELECT COALESCE(MAX(value), '0') FROM catalogue_meta WHERE key = "
                                 "'schema_version'"),
                             0));
    if (d_.postgis) s.postgis_version = Text(one("SELECT PostGIS_Lib_Version()"), 0);
    s.archives = Int(one("SELECT COUNT(*) FROM archives"), 0);
    s.figures = Int(one("SELECT COUNT(*) FROM figures"), 0);
    const Row d = one(
        "SELECT COUNT(*), COALESCE(SUM(CASE WHEN verdict = 'pass' THEN 1 ELSE 0 END), 0), "
        "COALESCE(SUM(CASE WHEN verdict = 'fail' THEN 1 ELSE 0 END), 0), COALESCE(SUM(CASE WHEN "
        "verdict = 'undecided' THEN 1 ELSE 0 END), 0), COALESCE(SUM(CASE WHEN verdict = "
        "'incomplete' THEN 1 ELSE 0 END), 0), COALESCE(MIN(NULLIF(day, '')), ''), "
        "COALESCE(MAX(NULLIF(day, '')), ''), COALESCE(MAX(ingested_utc), '') FROM departures");
    s.departures = Int(d, 0);
    s.pass = Int(d, 1);
    s.fail = Int(d, 2);
    s.undecided = Int(d, 3);
    s.incomplete = Int(d, 4);
    s.first_day = Text(d, 5);
    s.last_day = Text(d, 6);
    s.last_ingested_utc = Text(d, 7);
    return s;
  }

 private:
  std::unique_ptr<Connection> c_;
  Dialect d_;
  std::string url_;
};

bool StartsWith(const std::string& s, std::string_view p) { return s.rfind(p, 0) == 0; }

using json::Number;

}  // namespace

std::string Query::Validate() const {
  if (!day_from.empty() && !IsDay(day_from))
    return fmt::format("--from/--day '{}': expected a date YYYY-MM-DD", day_from);
  if (!day_to.empty() && !IsDay(day_to))
    return fmt::format("--to/--day '{}': expected a date YYYY-MM-DD", day_to);
  if (!day_from.empty() && !day_to.empty() && day_to < day_from)
    return fmt::format("--to {} is before --from {}", day_to, day_from);
  if (!verdict.empty() && verdict != "pass" && verdict != "fail" && verdict != "undecided" &&
      verdict != "incomplete")
    return fmt::format("--verdict '{}': expected pass, fail, undecided or incomplete", verdict);
  if (limit < 0) return "--limit must be >= 0";
  return "";
}

std::string RedactCatalogueUrl(const std::string& url) {
  std::string s = video::RedactUrl(url);
  // libpq also takes the password as a query parameter.
  for (std::size_t pos = 0; (pos = s.find("password=", pos)) != std::string::npos;) {
    if (pos > 0 && s[pos - 1] != '?' && s[pos - 1] != '&' && s[pos - 1] != ' ') {
      pos += 9;
      continue;
    }
    const std::size_t start = pos + 9;
    std::size_t end = s.find_first_of("& ", start);
    if (end == std::string::npos) end = s.size();
    s.replace(start, end - start, "***");
    pos = start + 3;
  }
  return s;
}

std::unique_ptr<Catalogue> OpenCatalogue(const std::string& url, bool create) {
  const std::string shown = RedactCatalogueUrl(url);
  std::unique_ptr<SqlCatalogue> c;
  if (StartsWith(url, "postgresql://") || StartsWith(url, "postgres://")) {
    c = std::make_unique<SqlCatalogue>(detail::OpenPostgres(url, shown), PostgresDialect(), shown);
  } else if (url.find("://") != std::string::npos) {
    throw ConfigError(
        fmt::format("--db {}: expected a file (or sqlite:PATH) or a postgresql:// URL", shown));
  } else {
    const std::string path = StartsWith(url, "sqlite:") ? url.substr(7) : url;
    c = std::make_unique<SqlCatalogue>(detail::OpenSqlite(path, create, shown), SqliteDialect(),
                                       shown);
  }
  c->Prepare(create);
  return c;
}

std::string FormatTable(const std::vector<DepartureRow>& rows) {
  std::size_t w_id = 2, w_runway = 6, w_aircraft = 8, w_criteria = 8, w_verdict = 7;
  for (const auto& r : rows) {
    w_id = std::max(w_id, r.id.size());
    w_runway = std::max(w_runway, r.runway.size());
    w_aircraft = std::max(w_aircraft, r.aircraft.size());
    w_criteria = std::max(w_criteria, r.criteria.size());
    w_verdict = std::max(w_verdict, r.verdict.size());
  }
  std::string s = fmt::format("{:<{}}  {:<10}  {:<12}  {:<{}}  {:<{}}  {:<{}}  {:<{}}  {}\n", "id",
                              w_id, "day", "first (UTC)", "runway", w_runway, "aircraft",
                              w_aircraft, "criteria", w_criteria, "verdict", w_verdict, "failed");
  for (const auto& r : rows) {
    // The time of day of the first state, to the second.
    std::string time = r.first_utc;
    if (const auto t = time.find('T'); t != std::string::npos) time = time.substr(t + 1);
    time = time.substr(0, 8);
    s += fmt::format("{:<{}}  {:<10}  {:<12}  {:<{}}  {:<{}}  {:<{}}  {:<{}}  {}\n", r.id, w_id,
                     r.day.empty() ? "-" : r.day, time, r.runway, w_runway,
                     r.aircraft.empty() ? "-" : r.aircraft, w_aircraft, r.criteria, w_criteria,
                     r.verdict, w_verdict, r.failed.empty() ? "-" : r.failed);
  }
  s += fmt::format("{} departure(s)\n", rows.size());
  return s;
}

nlohmann::ordered_json ToJson(const DepartureRow& r, const std::vector<FigureRow>& figures) {
  nlohmann::ordered_json j;
  j["id"] = r.id;
  j["box"] = r.box;
  j["folder"] = r.folder;
  j["archive_sha256"] = r.archive_sha256.empty() ? nlohmann::ordered_json(nullptr)
                                                 : nlohmann::ordered_json(r.archive_sha256);
  j["site"] = r.site;
  j["runway"] = r.runway;
  j["criteria"] = r.criteria;
  j["first_utc"] = r.first_utc;
  j["day"] = r.day;
  j["aircraft"] = r.aircraft;
  j["verdict"] = r.verdict;
  j["failed"] = Split(r.failed);
  j["undecided"] = Split(r.undecided);
  j["track_points"] = r.track_points;
  j["ingested_utc"] = r.ingested_utc;
  auto& fj = j["figures"] = nlohmann::ordered_json::array();
  for (const auto& f : figures)
    fj.push_back({{"key", f.key},
                  {"label", f.label},
                  {"unit", f.unit},
                  {"value", Number(f.value)},
                  {"sigma", Number(f.sigma)},
                  {"limit", Number(f.limit)},
                  {"margin", Number(f.margin)},
                  {"margin_sigma", Number(f.margin_sigma)},
                  {"verdict", f.verdict},
                  {"note", f.note}});
  return j;
}

nlohmann::ordered_json ToJson(const CatalogueStatus& s) {
  nlohmann::ordered_json j;
  j["url"] = s.url;
  j["backend"] = s.backend;
  j["schema_version"] = s.schema_version;
  if (!s.postgis_version.empty()) j["postgis_version"] = s.postgis_version;
  j["archives"] = s.archives;
  j["departures"] = s.departures;
  j["figures"] = s.figures;
  j["verdicts"] = {
      {"pass", s.pass}, {"fail", s.fail}, {"undecided", s.undecided}, {"incomplete", s.incomplete}};
  j["first_day"] = s.first_day;
  j["last_day"] = s.last_day;
  j["last_ingested_utc"] = s.last_ingested_utc;
  return j;
}

nlohmann::ordered_json ToJson(const IngestResult& r) {
  nlohmann::ordered_json j;
  j["path"] = r.path;
  j["sha256"] = r.sha256;
  j["box"] = r.box;
  j["already_ingested"] = r.already_ingested;
  j["stored"] = r.stored;
  auto& sj = j["skipped"] = nlohmann::ordered_json::array();
  for (const auto& s : r.skipped) sj.push_back({{"folder", s.folder}, {"reason", s.reason}});
  j["warnings"] = r.warnings;
  return j;
}

}  // namespace deptrack::archive

// The departure archive (archive/catalogue.hpp) on both backends: SQLite in
// a file, and a real PostgreSQL 15 + PostGIS started by the test
// (servers/postgres_server.hpp, once for the suite; each test gets a fresh
// database from a template that has PostGIS). Ingest runs the real
// departure analysis over departure folders whose smoothed.csv the fusion's
// own CSV writer makes from a synthetic climb-out at the KOKC site.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <libpq-fe.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <zip.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>

#include "deptrack/archive/catalogue.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/hash.hpp"
#include "deptrack/core/time.hpp"
#include "deptrack/fusion/output.hpp"
#include "deptrack/site/site.hpp"
#include "servers/postgres_server.hpp"
#include "support/process.hpp"
#include "support/support.hpp"

namespace deptrack::archive {
namespace {

namespace fs = std::filesystem;
using testing::PostgresServer;
using testing::TempDir;

// ---------------------------------------------------------------------------
// Departures.

std::string SitePath() { return testing::RepoPath("config/kokc_17r.toml"); }

// A climb-out along the runway's centreline: on the runway from along_start,
// lifting off at along_liftoff and climbing at `gradient` (m/m), 70 m/s,
// 10 Hz, one-sigma 2 m in each axis. With a gradient of 0.1 it passes the
// criteria; with 0.01 it stays below the obstacle surface.
std::string SmoothedCsv(const site::Site& s, const std::string& first_utc, double gradient,
                        int states = 700) {
  const geo::LocalFrame frame = s.Frame();
  const geo::RunwayFrame runway = s.Runway();
  const TimeNs t0 = ParseUtc(first_utc)->t;
  constexpr double kSpeed = 70.0, kDt = 0.1, kAlongStart = -600.0, kAlongLiftoff = -400.0;
  const auto position = [&](int i) {
    const double along = kAlongStart + kSpeed * kDt * i;
    return runway.EnuFromRunway({along, 0.0, std::max(0.0, (along - kAlongLiftoff) * gradient)});
  };
  std::vector<fusion::FusedState> out;
  for (int i = 0; i < states; ++i) {
    fusion::FusedState st;
    st.t = t0 + static_cast<TimeNs>(i) * 100'000'000;
    st.p_enu_m = position(i);
    st.v_enu_mps = (position(i + 1) - position(i)) / kDt;
    st.p_cov_m2 = Eigen::Matrix3d::Identity() * 4.0;
    st.v_cov = Eigen::Matrix3d::Identity() * 1.0;
    st.n_updates = 2;
    st.cameras = "master+remote";
    out.push_back(st);
  }
  return fusion::FusedCsv(out, frame, runway, TimeBase::kUnixEpoch, "smoothed");
}

// A departure folder's files as the recorder writes them (those the
// analysis reads).
std::map<std::string, std::string> DepartureFiles(const std::string& name, double gradient,
                                                  const std::string& aircraft = "B738",
                                                  bool with_site = true, int states = 700) {
  const site::Site s = site::LoadSite(SitePath());
  const std::string first =
      fmt::format("{}-{}-{}T{}:{}:{}Z", name.substr(0, 4), name.substr(4, 2), name.substr(6, 2),
                  name.substr(9, 2), name.substr(11, 2), name.substr(13, 6));
  std::map<std::string, std::string> f;
  f["smoothed.csv"] = SmoothedCsv(s, first, gradient, states);
  nlohmann::ordered_json j;
  j["format"] = "deptrack-departure/1";
  j["number"] = 1;
  j["first_state_utc"] = first;
  j["aircraft"] = aircraft;
  f["departure.json"] = j.dump(2);
  if (with_site) f["site.toml"] = testing::ReadFile(SitePath());
  return f;
}

using Folders = std::map<std::string, std::map<std::string, std::string>>;

void WriteFolder(const fs::path& dir, const std::map<std::string, std::string>& files) {
  fs::create_directories(dir);
  for (const auto& [name, content] : files) std::ofstream(dir / name, std::ios::binary) << content;
}

// A zip as the outbox writes one: each departure's files under its name and
// manifest.json (format deptrack-archive/1, box, every file's size and
// SHA-256). `extra` entries are added as given (names unchecked).
void WriteZip(const std::string& path, const std::string& box, const Folders& departures,
              const std::map<std::string, std::string>& extra = {}) {
  nlohmann::ordered_json m;
  m["format"] = "deptrack-archive/1";
  m["box"] = box;
  m["created_utc"] = "2026-12-20T10:00:00Z";
  m["departures"] = nlohmann::ordered_json::array();
  std::map<std::string, std::string> entries = extra;
  for (const auto& [name, files] : departures) {
    nlohmann::ordered_json d;
    d["name"] = name;
    d["files"] = nlohmann::ordered_json::array();
    for (const auto& [f, content] : files) {
      d["files"].push_back(
          {{"name", f}, {"bytes", content.size()}, {"sha256", hash::Sha256Hex(content)}});
      entries[name + "/" + f] = content;
    }
    d["check"] = "ok";
    m["departures"].push_back(d);
  }
  entries["manifest.json"] = m.dump(2);
  int err = 0;
  zip_t* za = zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &err);
  ASSERT_NE(za, nullptr);
  for (const auto& [name, content] : entries) {
    zip_source_t* s = zip_source_buffer(za, content.data(), content.size(), 0);
    ASSERT_GE(zip_file_add(za, name.c_str(), s, ZIP_FL_ENC_UTF_8), 0) << zip_strerror(za);
  }
  ASSERT_EQ(zip_close(za), 0);
}

// A record as an analysis would give it (for the SQL without the analysis).
DepartureRecord Record(const std::string& box, const std::string& folder, const std::string& day,
                       const std::string& runway, const std::string& aircraft,
                       std::vector<std::string> failed, int points = 20) {
  DepartureRecord r;
  r.box = box;
  r.folder = folder;
  r.id = box + "/" + folder;
  r.site = "KOKC";
  r.runway = runway;
  r.criteria = "terps";
  r.first_utc = day + "T12:00:00.000000000Z";
  r.day = day;
  r.aircraft = aircraft;
  r.failed = std::move(failed);
  r.verdict = r.failed.empty() ? "pass" : "fail";
  r.analysis_json = nlohmann::json{{"format", "deptrack-analysis/1"}, {"id", folder}}.dump();
  for (int i = 0; i < points; ++i)
    r.track.push_back({-97.6057, 35.40595 - 0.0005 * i, 360.0 + 5.0 * i});
  for (const std::string key : {"der_crossing_height", "gradient_0_1nm", "ocs_clearance"}) {
    FigureRow f;
    f.key = key;
    f.label = key;
    f.unit = "ft";
    f.value = 100.0;
    f.sigma = 3.0;
    f.limit = 35.0;
    f.margin = 65.0;
    f.margin_sigma = 21.7;
    f.verdict =
        std::find(r.failed.begin(), r.failed.end(), key) != r.failed.end() ? "fail" : "pass";
    r.figures.push_back(f);
  }
  r.figures[2].sigma = analysis::kNaN;  // NULL in the table
  return r;
}

std::vector<std::string> Ids(const std::vector<DepartureRow>& rows) {
  std::vector<std::string> ids;
  for (const auto& r : rows) ids.push_back(r.id);
  std::sort(ids.begin(), ids.end());
  return ids;
}

// ---------------------------------------------------------------------------
// The backends.

std::string ParamName(const ::testing::TestParamInfo<std::string>& p) { return p.param; }

// One PostgreSQL for every test of the program, started when first needed
// and stopped at the end.
class PostgresEnvironment : public ::testing::Environment {
 public:
  static PostgresServer& Server() {
    if (!server_) {
      dir_ = std::make_unique<TempDir>();
      server_ = std::make_unique<PostgresServer>(dir_->path().string());
    }
    return *server_;
  }
  void TearDown() override {
    server_.reset();
    dir_.reset();
  }

 private:
  static inline std::unique_ptr<TempDir> dir_;
  static inline std::unique_ptr<PostgresServer> server_;
};
[[maybe_unused]] ::testing::Environment* const kPostgres =
    ::testing::AddGlobalTestEnvironment(new PostgresEnvironment);

class Backend : public ::testing::TestWithParam<std::string> {
 protected:
  static PostgresServer& Server() { return PostgresEnvironment::Server(); }

  void SetUp() override {
    if (GetParam() == "sqlite") {
      url_ = (dir_.path() / "departures.sqlite").string();
    } else {
      const std::string db = fmt::format("t{}", databases_++);
      Server().Psql(fmt::format("CREATE DATABASE {} TEMPLATE {}", db, Server().options().database),
                    "postgres");
      url_ = Server().url(db);
    }
  }

  // A libpq connection to the test's database (PostgreSQL only).
  std::string PgScalar(const std::string& sql) {
    PGconn* c = PQconnectdb(url_.c_str());
    EXPECT_EQ(PQstatus(c), CONNECTION_OK) << PQerrorMessage(c);
    PGresult* r = PQexec(c, sql.c_str());
    EXPECT_EQ(PQresultStatus(r), PGRES_TUPLES_OK) << PQresultErrorMessage(r) << sql;
    std::string out = PQntuples(r) > 0 ? PQgetvalue(r, 0, 0) : "";
    PQclear(r);
    PQfinish(c);
    return out;
  }

  IngestOptions Options() const {
    IngestOptions o;
    o.temp_dir = dir_.path().string();
    return o;
  }

  TempDir dir_;
  std::string url_;

  static inline int databases_ = 0;
};

TEST_P(Backend, CreatesTheSchemaOnceAndRefusesANewerOne) {
  {
    auto c = OpenCatalogue(url_);
    EXPECT_EQ(c->backend(), GetParam());
    const auto s = c->Status();
    EXPECT_EQ(s.schema_version, kSchemaVersion);
    EXPECT_EQ(s.departures, 0);
    if (GetParam() == "postgresql") {
      EXPECT_FALSE(s.postgis_version.empty());
    }
  }
  // Opened again: the same schema, kept.
  auto c = OpenCatalogue(url_, false);
  ASSERT_TRUE(c->Store(
      nullptr, {Record("box1", "20130726T115955.816Z-001", "2013-07-26", "17R", "B738", {})}));
  c.reset();
  EXPECT_EQ(OpenCatalogue(url_, false)->Status().departures, 1);
  // A catalogue written by a newer deptrack is refused, not changed.
  if (GetParam() == "sqlite") {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(url_.c_str(), &db), SQLITE_OK);
    EXPECT_EQ(
        sqlite3_exec(db, "UPDATE catalogue_meta SET value = '99' WHERE key = 'schema_version'",
                     nullptr, nullptr, nullptr),
        SQLITE_OK);
    sqlite3_close(db);
  } else {
    Server().Psql("UPDATE catalogue_meta SET value = '99' WHERE key = 'schema_version'",
                  url_.substr(url_.rfind('/') + 1));
  }
  try {
    OpenCatalogue(url_);
    FAIL() << "a newer schema was opened";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("schema version 99"), std::string::npos) << e.what();
  }
}

TEST_P(Backend, QueriesByEachFilter) {
  auto c = OpenCatalogue(url_);
  ASSERT_TRUE(c->Store(
      nullptr,
      {Record("box1", "20130726T100000.000Z-001", "2013-07-26", "17R", "Boeing 737-800", {}),
       Record("box1", "20130726T110000.000Z-002", "2013-07-26", "17R", "Cessna 172",
              {"gradient_0_1nm"}),
       Record("box1", "20130727T100000.000Z-001", "2013-07-27", "35L", "B738",
              {"ocs_clearance", "gradient_0_1nm"}),
       Record("box2", "20130728T100000.000Z-001", "2013-07-28", "17R", "100%_jet", {})}));
  Query q;
  EXPECT_EQ(c->Find(q).size(), 4u);
  q.day_from = q.day_to = "2013-07-26";
  EXPECT_EQ(Ids(c->Find(q)), (std::vector<std::string>{"box1/20130726T100000.000Z-001",
                                                       "box1/20130726T110000.000Z-002"}));
  q = {};
  q.day_from = "2013-07-27";
  q.day_to = "2013-07-28";
  EXPECT_EQ(c->Find(q).size(), 2u);
  q = {};
  q.runway = "35L";
  EXPECT_EQ(Ids(c->Find(q)), (std::vector<std::string>{"box1/20130727T100000.000Z-001"}));
  q = {};
  q.aircraft = "cessna";  // case-insensitive substring
  EXPECT_EQ(Ids(c->Find(q)), (std::vector<std::string>{"box1/20130726T110000.000Z-002"}));
  q.aircraft = "0%_";  // LIKE's wildcards taken literally
  EXPECT_EQ(Ids(c->Find(q)), (std::vector<std::string>{"box2/20130728T100000.000Z-001"}));
  q = {};
  q.failed = "gradient_0_1nm";
  EXPECT_EQ(c->Find(q).size(), 2u);
  q.failed = "ocs_clearance";
  EXPECT_EQ(Ids(c->Find(q)), (std::vector<std::string>{"box1/20130727T100000.000Z-001"}));
  q = {};
  q.verdict = "pass";
  EXPECT_EQ(c->Find(q).size(), 2u);
  q.runway = "17R";
  q.day_from = "2013-07-28";
  EXPECT_EQ(Ids(c->Find(q)), (std::vector<std::string>{"box2/20130728T100000.000Z-001"}));
  q = {};
  q.limit = 1;  // newest first
  EXPECT_EQ(Ids(c->Find(q)), (std::vector<std::string>{"box2/20130728T100000.000Z-001"}));
  const CatalogueStatus st = c->Status();
  EXPECT_EQ(st.departures, 4);
  EXPECT_EQ(st.pass, 2);
  EXPECT_EQ(st.fail, 2);
  EXPECT_EQ(st.figures, 12);
  EXPECT_EQ(st.first_day, "2013-07-26");
  EXPECT_EQ(st.last_day, "2013-07-28");
  q = {};
  q.day_from = "2013-13-01";
  EXPECT_THROW(c->Find(q), ConfigError);

  // Figures come back with NaN as NaN; the table and JSON carry them.
  const auto figures = c->Figures("box1/20130727T100000.000Z-001");
  ASSERT_EQ(figures.size(), 3u);
  EXPECT_EQ(figures[0].key, "der_crossing_height");
  EXPECT_DOUBLE_EQ(figures[0].value, 100.0);
  EXPECT_TRUE(std::isnan(figures[2].sigma));
  EXPECT_EQ(figures[2].verdict, "fail");
  const auto rows = c->Find({});
  const std::string table = FormatTable(rows);
  EXPECT_NE(table.find("ocs_clearance,gradient_0_1nm"), std::string::npos) << table;
  EXPECT_NE(table.find("4 departure(s)"), std::string::npos) << table;
  const auto j = ToJson(rows.back(), c->Figures(rows.back().id));
  EXPECT_TRUE(j["figures"][2]["sigma"].is_null());
  EXPECT_EQ(j["track_points"], 20);
  const auto track = nlohmann::json::parse(*c->TrackGeoJson(rows.back().id));
  EXPECT_EQ(track["coordinates"].size(), 20u);
  EXPECT_NEAR(track["coordinates"][19][2].get<double>(), 455.0, 1e-6);
}

TEST_P(Backend, IngestsAZipOnceAndSaysAlreadyIngested) {
  auto c = OpenCatalogue(url_);
  const std::string zip = (dir_.path() / "kokc1_20130726T115955.816Z_2_abcd.zip").string();
  WriteZip(
      zip, "kokc1",
      {{"20130726T115955.816Z-001", DepartureFiles("20130726T115955.816Z-001", 0.1)},
       {"20130726T120512.300Z-002", DepartureFiles("20130726T120512.300Z-002", 0.01, "C172")}});
  const IngestResult r = Ingest(*c, zip, Options());
  EXPECT_FALSE(r.already_ingested);
  EXPECT_EQ(r.box, "kokc1");
  EXPECT_EQ(r.sha256, hash::Sha256HexOfFile(zip));
  ASSERT_EQ(r.stored.size(), 2u) << ToJson(r).dump(2);
  EXPECT_TRUE(r.skipped.empty()) << ToJson(r).dump(2);
  const auto rows = c->Find({});
  ASSERT_EQ(rows.size(), 2u);
  const DepartureRow& steep = rows[1];  // the older one
  EXPECT_EQ(steep.id, "kokc1/20130726T115955.816Z-001");
  EXPECT_EQ(steep.archive_sha256, r.sha256);
  EXPECT_EQ(steep.day, "2013-07-26");
  EXPECT_EQ(steep.runway, "17R");
  EXPECT_EQ(steep.aircraft, "B738");
  EXPECT_EQ(steep.criteria, "terps");
  EXPECT_GT(steep.track_points, 100);
  EXPECT_EQ(steep.verdict, "pass") << steep.failed << " / " << steep.undecided;
  EXPECT_EQ(rows[0].verdict, "fail");  // the shallow climb
  EXPECT_FALSE(c->Figures(steep.id).empty());
  const auto a = nlohmann::json::parse(*c->AnalysisJson(steep.id));
  EXPECT_EQ(a["format"], "deptrack-analysis/1");
  const auto before = c->Status();
  EXPECT_EQ(before.archives, 1);

  // The same zip again: nothing changes.
  const IngestResult again = Ingest(*c, zip, Options());
  EXPECT_TRUE(again.already_ingested);
  EXPECT_TRUE(again.stored.empty());
  const auto after = c->Status();
  EXPECT_EQ(after.departures, 2);
  EXPECT_EQ(after.archives, 1);
  EXPECT_EQ(after.figures, before.figures);
  EXPECT_EQ(after.last_ingested_utc, before.last_ingested_utc);
  // Nothing of the unpacking is left behind.
  for (const auto& e : fs::directory_iterator(dir_.path()))
    EXPECT_EQ(e.path().filename().string().find("deptrack-ingest-"), std::string::npos);
}

TEST_P(Backend, ADepartureFromASecondArchiveIsUpdatedNotDuplicated) {
  auto c = OpenCatalogue(url_);
  const std::string one = (dir_.path() / "a.zip").string(), two = (dir_.path() / "b.zip").string();
  const std::string name = "20130726T115955.816Z-001";
  WriteZip(one, "kokc1", {{name, DepartureFiles(name, 0.1, "B738")}});
  // Sent again (re-zipped after a damaged local archive), identified now.
  WriteZip(two, "kokc1",
           {{name, DepartureFiles(name, 0.1, "B738 N12345")},
            {"20130726T130000.000Z-002", DepartureFiles("20130726T130000.000Z-002", 0.1)}});
  ASSERT_EQ(Ingest(*c, one, Options()).stored.size(), 1u);
  const IngestResult r = Ingest(*c, two, Options());
  ASSERT_EQ(r.stored.size(), 2u);
  const auto rows = c->Find({});
  ASSERT_EQ(rows.size(), 2u);
  Query q;
  q.aircraft = "N12345";
  const auto updated = c->Find(q);
  ASSERT_EQ(updated.size(), 1u);
  EXPECT_EQ(updated[0].id, "kokc1/" + name);
  EXPECT_EQ(updated[0].archive_sha256, hash::Sha256HexOfFile(two));
  EXPECT_EQ(c->Status().archives, 2);
}

TEST_P(Backend, ADepartureThatCannotBeAnalysedIsSkippedWithItsReason) {
  auto c = OpenCatalogue(url_);
  const std::string zip = (dir_.path() / "mixed.zip").string();
  WriteZip(zip, "kokc1",
           {{"20130726T100000.000Z-001", DepartureFiles("20130726T100000.000Z-001", 0.1)},
            // One state only.
            {"20130726T110000.000Z-002",
             DepartureFiles("20130726T110000.000Z-002", 0.1, "B738", true, 1)},
            // Recorded before site.toml was kept, and no --site.
            {"20130726T120000.000Z-003",
             DepartureFiles("20130726T120000.000Z-003", 0.1, "B738", false)}});
  const IngestResult r = Ingest(*c, zip, Options());
  ASSERT_EQ(r.stored, (std::vector<std::string>{"kokc1/20130726T100000.000Z-001"}));
  ASSERT_EQ(r.skipped.size(), 2u);
  EXPECT_EQ(r.skipped[0].folder, "20130726T110000.000Z-002");
  EXPECT_NE(r.skipped[0].reason.find("smoothed.csv"), std::string::npos) << r.skipped[0].reason;
  EXPECT_EQ(r.skipped[1].folder, "20130726T120000.000Z-003");
  EXPECT_NE(r.skipped[1].reason.find("site.toml"), std::string::npos) << r.skipped[1].reason;
  EXPECT_EQ(c->Find({}).size(), 1u);

  // The archive with skips is taken again: with the site given, the one
  // without site.toml goes in; the one-state track is still skipped.
  const site::Site s = site::LoadSite(SitePath());
  IngestOptions o = Options();
  o.site = &s;
  const IngestResult again = Ingest(*c, zip, o);
  EXPECT_FALSE(again.already_ingested);
  EXPECT_EQ(again.stored.size(), 2u);
  EXPECT_EQ(again.skipped.size(), 1u);
  EXPECT_EQ(c->Find({}).size(), 2u);
  EXPECT_EQ(c->Status().archives, 1);

  // A departure whose file differs from the manifest's hash is skipped too.
  const std::string bad = (dir_.path() / "bad-hash.zip").string();
  {
    auto files = DepartureFiles("20130727T100000.000Z-001", 0.1);
    WriteZip(bad, "kokc2", {{"20130727T100000.000Z-001", files}});
    // Rewrite one entry with other bytes, the manifest unchanged.
    int err = 0;
    zip_t* za = zip_open(bad.c_str(), 0, &err);
    ASSERT_NE(za, nullptr);
    static const std::string other = "utc,e_m\n";
    zip_source_t* src = zip_source_buffer(za, other.data(), other.size(), 0);
    const zip_int64_t idx = zip_name_locate(za, "20130727T100000.000Z-001/smoothed.csv", 0);
    ASSERT_GE(idx, 0);
    ASSERT_EQ(zip_file_replace(za, static_cast<zip_uint64_t>(idx), src, 0), 0);
    ASSERT_EQ(zip_close(za), 0);
  }
  const IngestResult hashed = Ingest(*c, bad, Options());
  ASSERT_EQ(hashed.skipped.size(), 1u);
  EXPECT_NE(hashed.skipped[0].reason.find("SHA-256"), std::string::npos)
      << hashed.skipped[0].reason;
}

TEST_P(Backend, ADamagedZipIsAClearErrorNamingTheFile) {
  auto c = OpenCatalogue(url_);
  const std::string zip = (dir_.path() / "cut.zip").string();
  WriteZip(zip, "kokc1",
           {{"20130726T100000.000Z-001", DepartureFiles("20130726T100000.000Z-001", 0.1)}});
  // Cut off half way (a transfer that broke): no central directory.
  fs::resize_file(zip, fs::file_size(zip) / 2);
  try {
    Ingest(*c, zip, Options());
    FAIL() << "a damaged zip was ingested";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(zip), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("zip"), std::string::npos) << e.what();
  }
  // Not a zip at all.
  const std::string text = (dir_.path() / "notes.zip").string();
  std::ofstream(text) << "hello\n";
  EXPECT_THROW(Ingest(*c, text, Options()), InputError);
  // A zip without a manifest is not a deptrack archive.
  const std::string other = (dir_.path() / "other.zip").string();
  {
    int err = 0;
    zip_t* za = zip_open(other.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &err);
    static const std::string body = "x";
    zip_file_add(za, "readme.txt", zip_source_buffer(za, body.data(), body.size(), 0), 0);
    ASSERT_EQ(zip_close(za), 0);
  }
  try {
    Ingest(*c, other, Options());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("manifest.json"), std::string::npos) << e.what();
  }
  EXPECT_EQ(c->Status().departures, 0);
  EXPECT_EQ(c->Status().archives, 0);
}

TEST_P(Backend, AZipWithEntriesOutsideItsFolderIsRefused) {
  auto c = OpenCatalogue(url_);
  const Folders one = {
      {"20130726T100000.000Z-001", DepartureFiles("20130726T100000.000Z-001", 0.1)}};
  const fs::path unpack = dir_.path() / "unpack";
  fs::create_directories(unpack);
  IngestOptions o = Options();
  o.temp_dir = unpack.string();
  for (const std::string evil : {"../evil.txt", "20130726T100000.000Z-001/../../evil.txt",
                                 "/tmp/deptrack-archive-test-evil.txt", "a\\..\\evil.txt"}) {
    const std::string zip = (dir_.path() / "evil.zip").string();
    WriteZip(zip, "kokc1", one, {{evil, "pwned"}});
    try {
      Ingest(*c, zip, o);
      ADD_FAILURE() << evil << " was unpacked";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("refused"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(dir_.path() / "evil.txt"));
    EXPECT_FALSE(fs::exists("/tmp/deptrack-archive-test-evil.txt"));
  }
  // Over the size bound: refused before anything is unpacked.
  const std::string zip = (dir_.path() / "big.zip").string();
  WriteZip(zip, "kokc1", one, {{"padding.bin", std::string(1 << 20, '\0')}});
  o.max_unpacked_bytes = 512 << 10;
  try {
    Ingest(*c, zip, o);
    FAIL() << "a zip over its bound was unpacked";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("more than"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::is_empty(unpack));
  EXPECT_EQ(c->Status().departures, 0);
}

TEST_P(Backend, IngestsAFolderAndAFolderOfDepartures) {
  auto c = OpenCatalogue(url_);
  const fs::path departures = dir_.path() / "departures";
  WriteFolder(departures / "20130726T100000.000Z-001",
              DepartureFiles("20130726T100000.000Z-001", 0.1));
  WriteFolder(departures / "20130726T110000.000Z-002",
              DepartureFiles("20130726T110000.000Z-002", 0.1));
  fs::create_directories(departures / ".20130726T120000.000Z-003.tmp-abc");  // unfinished
  IngestOptions o = Options();
  // Which box: a folder has no manifest.
  EXPECT_THROW(Ingest(*c, departures.string(), o), ConfigError);
  o.box = "kokc1";
  const IngestResult one = Ingest(*c, (departures / "20130726T100000.000Z-001").string(), o);
  EXPECT_EQ(one.stored, (std::vector<std::string>{"kokc1/20130726T100000.000Z-001"}));
  const IngestResult all = Ingest(*c, departures.string(), o);
  EXPECT_EQ(all.stored.size(), 2u);
  EXPECT_EQ(c->Status().departures, 2);  // the first updated, not duplicated
  EXPECT_EQ(c->Status().archives, 0);
  EXPECT_EQ(c->Find({})[0].archive_sha256, "");
  EXPECT_THROW(Ingest(*c, (dir_.path() / "missing").string(), o), InputError);
  fs::create_directories(dir_.path() / "empty");
  EXPECT_THROW(Ingest(*c, (dir_.path() / "empty").string(), o), InputError);
}

TEST_P(Backend, TheCommandLineIngestsQueriesAndReports) {
  const std::string zip = (dir_.path() / "kokc1.zip").string();
  WriteZip(zip, "kokc1",
           {{"20130726T100000.000Z-001", DepartureFiles("20130726T100000.000Z-001", 0.1)},
            {"20130726T110000.000Z-002",
             DepartureFiles("20130726T110000.000Z-002", 0.01, "Cessna 172")}});
  const auto run = [&](std::vector<std::string> args) {
    const std::string log = (dir_.path() / "cli.log").string();
    fs::remove(log);
    args.insert(args.begin(), DEPTRACK_BINARY);
    testing::ChildProcess p(args, log);
    const int status = p.Wait(120);
    return std::make_pair(WIFEXITED(status) ? WEXITSTATUS(status) : -1, testing::ReadFile(log));
  };
  auto [rc, out] = run({"archive", "ingest", zip, "--db", url_});
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("2 departure(s) of box kokc1 stored"), std::string::npos) << out;
  std::tie(rc, out) = run({"archive", "ingest", zip, "--db", url_});
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("already ingested"), std::string::npos) << out;
  std::tie(rc, out) = run({"archive", "query", "--db", url_, "--aircraft", "cessna"});
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("kokc1/20130726T110000.000Z-002"), std::string::npos) << out;
  EXPECT_EQ(out.find("kokc1/20130726T100000.000Z-001"), std::string::npos) << out;
  EXPECT_NE(out.find("1 departure(s)"), std::string::npos) << out;
  std::tie(rc, out) =
      run({"archive", "query", "--db", url_, "--day", "2013-07-26", "--verdict", "pass", "--json"});
  EXPECT_EQ(rc, 0) << out;
  const auto j = nlohmann::json::parse(out);
  ASSERT_EQ(j.size(), 1u) << out;
  EXPECT_EQ(j[0]["id"], "kokc1/20130726T100000.000Z-001");
  EXPECT_FALSE(j[0]["figures"].empty());
  std::tie(rc, out) = run({"archive", "status", "--db", url_});
  EXPECT_EQ(rc, 0) << out;
  EXPECT_NE(out.find("departures: 2"), std::string::npos) << out;
  std::tie(rc, out) = run({"archive", "query", "--db", url_, "--day", "2013-02-30"});
  EXPECT_EQ(rc, 78) << out;
  // A damaged input: exit 65 naming it; the others still go in.
  const std::string cut = (dir_.path() / "cut.zip").string();
  fs::copy_file(zip, cut);
  fs::resize_file(cut, 100);
  std::tie(rc, out) = run({"archive", "ingest", cut, "--db", url_});
  EXPECT_EQ(rc, 65) << out;
  EXPECT_NE(out.find(cut), std::string::npos) << out;
}

INSTANTIATE_TEST_SUITE_P(Backends, Backend, ::testing::Values("sqlite", "postgresql"), ParamName);

// ---------------------------------------------------------------------------
// SQLite and PostgreSQL specifics.

TEST(SqliteCatalogue, NoCatalogueIsAClearErrorAndNotCreatedByAQuery) {
  TempDir dir;
  const std::string path = (dir.path() / "none.sqlite").string();
  EXPECT_THROW(OpenCatalogue(path, false), InputError);
  EXPECT_FALSE(fs::exists(path));
  EXPECT_THROW(OpenCatalogue((dir.path() / "no/such/folder.sqlite").string()), ConfigError);
  const std::string junk = dir.Write("junk.sqlite", std::string(4096, 'x'));
  EXPECT_THROW(OpenCatalogue(junk), InputError);
  EXPECT_THROW(OpenCatalogue("mysql://h/db"), ConfigError);
  // sqlite:PATH is the same file.
  OpenCatalogue("sqlite:" + path)
      ->Store(nullptr, {Record("b", "20130726T100000.000Z-001", "2013-07-26", "17R", "", {})});
  EXPECT_EQ(OpenCatalogue(path, false)->Status().departures, 1);
}

class PostgisCatalogue : public Backend {};

TEST_P(PostgisCatalogue, StoresTheTrackAsALineStringZAndFindsItSpatially) {
  auto c = OpenCatalogue(url_);
  const std::string zip = (dir_.path() / "kokc1.zip").string();
  WriteZip(zip, "kokc1",
           {{"20130726T100000.000Z-001", DepartureFiles("20130726T100000.000Z-001", 0.1)}});
  const IngestResult r = Ingest(*c, zip, Options());
  ASSERT_EQ(r.stored.size(), 1u) << ToJson(r).dump(2);
  const std::string id = r.stored[0];
  const int points = c->Find({})[0].track_points;
  EXPECT_GT(points, 100);
  const std::string where = "FROM departures WHERE id = '" + id + "'";
  EXPECT_EQ(PgScalar("SELECT GeometryType(track) " + where), "LINESTRING");
  EXPECT_EQ(PgScalar("SELECT ST_CoordDim(track) " + where), "3");
  EXPECT_EQ(PgScalar("SELECT ST_SRID(track) " + where), "4326");
  EXPECT_EQ(PgScalar("SELECT ST_IsValid(track) " + where), "t");
  EXPECT_EQ(PgScalar("SELECT ST_NPoints(track) " + where), std::to_string(points));
  EXPECT_EQ(PgScalar("SELECT format_type(atttypid, atttypmod) FROM pg_attribute WHERE attrelid = "
                     "'departures'::regclass AND attname = 'track'"),
            "geometry(LineStringZ,4326)");
  EXPECT_EQ(PgScalar("SELECT COUNT(*) FROM pg_indexes WHERE tablename = 'departures' AND indexdef "
                     "LIKE '%gist%'"),
            "1");
  // Along the extended centreline (lon -97.6057; the DER at lat 35.379,
  // departing south): within 100 m of a point 1 km beyond the DER, and
  // through a box around the DER.
  EXPECT_EQ(PgScalar("SELECT COUNT(*) FROM departures WHERE ST_DWithin(track::geography, "
                     "ST_SetSRID(ST_MakePoint(-97.6057, 35.370), 4326)::geography, 100)"),
            "1");
  EXPECT_EQ(PgScalar("SELECT COUNT(*) FROM departures WHERE ST_Intersects(track, "
                     "ST_MakeEnvelope(-97.607, 35.375, -97.604, 35.382, 4326))"),
            "1");
  // And not somewhere else.
  EXPECT_EQ(PgScalar("SELECT COUNT(*) FROM departures WHERE ST_Intersects(track, "
                     "ST_MakeEnvelope(-97.0, 35.0, -96.9, 35.1, 4326))"),
            "0");
  // The heights are the profile's ellipsoidal ones: climbing.
  EXPECT_GT(
      std::stod(PgScalar("SELECT ST_Z(ST_EndPoint(track)) - ST_Z(ST_StartPoint(track)) " + where)),
      50.0);
}

INSTANTIATE_TEST_SUITE_P(Postgres, PostgisCatalogue, ::testing::Values("postgresql"), ParamName);

TEST(PostgresCatalogue, APasswordLoginWorksAndThePasswordIsNeverShown) {
  TempDir dir;
  testing::PostgresServerOptions o;
  o.password = "pg-Secret-4711";
  o.postgis = true;
  PostgresServer server(dir.path().string(), o);
  const std::string url = server.url();
  ASSERT_NE(url.find(o.password), std::string::npos);
  auto c = OpenCatalogue(url);
  EXPECT_EQ(c->url().find(o.password), std::string::npos) << c->url();
  EXPECT_NE(c->url().find("deptrack:***@127.0.0.1"), std::string::npos) << c->url();
  EXPECT_EQ(ToJson(c->Status()).dump().find(o.password), std::string::npos);
  EXPECT_EQ(RedactCatalogueUrl("postgresql://u@h/db?password=" + o.password + "&sslmode=require")
                .find(o.password),
            std::string::npos);
  // A wrong password is refused, and neither password is in the message.
  std::string wrong = url;
  wrong.replace(wrong.find(o.password), o.password.size(), "Wrong-Pass-0815");
  try {
    OpenCatalogue(wrong);
    FAIL() << "a wrong password was accepted";
  } catch (const CatalogueError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("password authentication failed"), std::string::npos) << m;
    EXPECT_EQ(m.find("Wrong-Pass-0815"), std::string::npos) << m;
    EXPECT_EQ(m.find(o.password), std::string::npos) << m;
  }
  // The command line: the status shows the URL redacted.
  const std::string log = (dir.path() / "cli.log").string();
  testing::ChildProcess p({DEPTRACK_BINARY, "archive", "status", "--db", url}, log);
  EXPECT_EQ(p.Wait(60), 0) << testing::ReadFile(log);
  const std::string out = testing::ReadFile(log);
  EXPECT_NE(out.find("deptrack:***@"), std::string::npos) << out;
  EXPECT_EQ(out.find(o.password), std::string::npos) << out;
  // A server that is not there: a clear error, without the password.
  std::string down = url;
  const std::string port = ":" + std::to_string(server.port()) + "/";
  down.replace(down.find(port), port.size(), ":" + std::to_string(testing::FreeTcpPort()) + "/");
  try {
    OpenCatalogue(down);
    FAIL();
  } catch (const CatalogueError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot connect"), std::string::npos) << e.what();
    EXPECT_EQ(std::string(e.what()).find(o.password), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace deptrack::archive

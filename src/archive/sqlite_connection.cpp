// The catalogue's SQLite connection (WAL, synchronous=FULL, foreign keys on).
#include <fmt/format.h>
#include <sqlite3.h>

#include <cmath>
#include <filesystem>

#include "archive/connection.hpp"
#include "deptrack/archive/catalogue.hpp"
#include "deptrack/core/error.hpp"

namespace deptrack::archive::detail {
namespace {

namespace fs = std::filesystem;

// $N → ?N (the SQL written here holds no '$' in literals).
std::string SqlitePlaceholders(std::string sql) {
  for (char& c : sql)
    if (c == '$') c = '?';
  return sql;
}

class SqliteConnection final : public Connection {
 public:
  SqliteConnection(sqlite3* db, std::string shown) : db_(db), shown_(std::move(shown)) {}
  ~SqliteConnection() override {
    Rollback();
    sqlite3_close(db_);
  }

  void Exec(const std::string& sql) override {
    char* err = nullptr;
    if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
      const std::string m = err != nullptr ? err : sqlite3_errmsg(db_);
      sqlite3_free(err);
      throw CatalogueError(fmt::format("{}: {}", shown_, m));
    }
  }

  Result Run(const std::string& sql, const std::vector<Param>& params) override {
    sqlite3_stmt* s = nullptr;
    const std::string text = SqlitePlaceholders(sql);
    if (sqlite3_prepare_v2(db_, text.c_str(), -1, &s, nullptr) != SQLITE_OK)
      throw CatalogueError(fmt::format("{}: {}: {}", shown_, sqlite3_errmsg(db_), sql));
    struct Finalize {
      sqlite3_stmt* s;
      ~Finalize() { sqlite3_finalize(s); }
    } finalize{s};
    for (std::size_t i = 0; i < params.size(); ++i) {
      const int idx = static_cast<int>(i) + 1;
      const Param& p = params[i];
      if (const auto* t = std::get_if<std::string>(&p))
        sqlite3_bind_text(s, idx, t->c_str(), static_cast<int>(t->size()), SQLITE_TRANSIENT);
      else if (const auto* d = std::get_if<double>(&p); d != nullptr && std::isfinite(*d))
        sqlite3_bind_double(s, idx, *d);
      else if (const auto* n = std::get_if<std::int64_t>(&p))
        sqlite3_bind_int64(s, idx, *n);
      else
        sqlite3_bind_null(s, idx);
    }
    Result r;
    for (;;) {
      const int rc = sqlite3_step(s);
      if (rc == SQLITE_DONE) break;
      if (rc != SQLITE_ROW)
        throw CatalogueError(fmt::format("{}: {}", shown_, sqlite3_errmsg(db_)));
      Row row;
      const int n = sqlite3_column_count(s);
      for (int c = 0; c < n; ++c) {
        switch (sqlite3_column_type(s, c)) {
          case SQLITE_NULL:
            row.emplace_back(std::nullopt);
            break;
          case SQLITE_FLOAT:
            row.emplace_back(fmt::format("{:.17g}", sqlite3_column_double(s, c)));
            break;
          default: {
            const auto* t = reinterpret_cast<const char*>(sqlite3_column_text(s, c));
            row.emplace_back(std::string(t != nullptr ? t : "",
                                         static_cast<std::size_t>(sqlite3_column_bytes(s, c))));
          }
        }
      }
      r.rows.push_back(std::move(row));
    }
    r.changes = sqlite3_changes(db_);
    return r;
  }

  void Begin() override {
    Exec("BEGIN IMMEDIATE");
    open_ = true;
  }
  void Commit() override {
    Exec("COMMIT");
    open_ = false;
  }
  void Rollback() noexcept override {
    if (!open_) return;
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    open_ = false;
  }

 private:
  sqlite3* db_;
  std::string shown_;
  bool open_ = false;
};

}  // namespace

std::unique_ptr<Connection> OpenSqlite(const std::string& path, bool create,
                                       const std::string& shown) {
  std::error_code ec;
  if (path.empty()) throw ConfigError("--db: an empty SQLite path");
  if (fs::is_directory(path, ec))
    throw ConfigError(fmt::format("{}: is a directory, not a catalogue file", shown));
  if (!create && !fs::exists(path, ec))
    throw InputError(fmt::format("{}: no catalogue there (nothing was ingested yet)", shown));
  const std::string parent = fs::path(path).parent_path().string();
  if (!parent.empty() && !fs::is_directory(parent, ec))
    throw ConfigError(fmt::format("{}: its folder {} does not exist", shown, parent));
  sqlite3* db = nullptr;
  const int flags = SQLITE_OPEN_READWRITE | (create ? SQLITE_OPEN_CREATE : 0);
  if (sqlite3_open_v2(path.c_str(), &db, flags, nullptr) != SQLITE_OK) {
    const std::string m = db != nullptr ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    throw CatalogueError(fmt::format("{}: cannot open the catalogue: {}", shown, m));
  }
  sqlite3_busy_timeout(db, 10000);
  auto c = std::make_unique<SqliteConnection>(db, shown);
  // A file that is not SQLite shows here, at the first read.
  try {
    c->Exec("PRAGMA journal_mode=WAL");
  } catch (const CatalogueError& e) {
    throw InputError(fmt::format("{} (is it an SQLite catalogue?)", e.what()));
  }
  c->Exec("PRAGMA synchronous=FULL; PRAGMA foreign_keys=ON");
  return c;
}

}  // namespace deptrack::archive::detail

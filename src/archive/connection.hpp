#pragma once
// The one database connection a catalogue holds, internal to the archive:
// SQLite (sqlite3) or PostgreSQL (libpq) behind the same small interface,
// so that the catalogue's SQL is written once. Statements use $1, $2, ...
// placeholders (SQLite gets them as ?1, ?2, ...). Thread-compatible.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <variant>
#include <vector>

namespace deptrack::archive::detail {

// A bound value: NULL, text, a real (NaN binds NULL) or an integer.
using Param = std::variant<std::monostate, std::string, double, std::int64_t>;
// A result cell as text (reals with 17 significant digits); nullopt: NULL.
using Cell = std::optional<std::string>;
using Row = std::vector<Cell>;

struct Result {
  std::vector<Row> rows;
  std::int64_t changes = 0;  // rows inserted, updated or deleted
};

class Connection {
 public:
  virtual ~Connection() = default;
  // Statements without parameters, several separated by ';'.
  virtual void Exec(const std::string& sql) = 0;
  virtual Result Run(const std::string& sql, const std::vector<Param>& params = {}) = 0;
  // BEGIN (SQLite: IMMEDIATE, so the writer's lock is taken at once).
  virtual void Begin() = 0;
  virtual void Commit() = 0;
  virtual void Rollback() noexcept = 0;  // nothing when no transaction is open
};

// Throws ConfigError / CatalogueError naming `shown` (the redacted URL).
std::unique_ptr<Connection> OpenSqlite(const std::string& path, bool create,
                                       const std::string& shown);
std::unique_ptr<Connection> OpenPostgres(const std::string& url, const std::string& shown);

// Rolls back unless committed.
class Transaction {
 public:
  explicit Transaction(Connection& c) : c_(c) { c_.Begin(); }
  ~Transaction() {
    if (!done_) c_.Rollback();
  }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void Commit() {
    c_.Commit();
    done_ = true;
  }

 private:
  Connection& c_;
  bool done_ = false;
};

}  // namespace deptrack::archive::detail

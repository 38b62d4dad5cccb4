// The catalogue's PostgreSQL connection (libpq). Parameters go as text and
// the server infers their types from the statement; results come as text.
#include <fmt/format.h>
#include <libpq-fe.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdlib>

#include "archive/connection.hpp"
#include "deptrack/archive/catalogue.hpp"
#include "deptrack/core/error.hpp"

namespace deptrack::archive::detail {
namespace {

// libpq's messages end in a newline and may run over lines: one line.
std::string OneLine(const char* m) {
  std::string s = m != nullptr ? m : "";
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  for (char& c : s)
    if (c == '\n' || c == '\t') c = ' ';
  return s;
}

// NOTICEs ("relation already exists, skipping") to the debug log, not stderr.
void Notice(void*, const char* message) { spdlog::debug("postgresql: {}", OneLine(message)); }

class PgConnection final : public Connection {
 public:
  PgConnection(PGconn* c, std::string shown) : c_(c), shown_(std::move(shown)) {}
  ~PgConnection() override {
    Rollback();
    PQfinish(c_);
  }

  void Exec(const std::string& sql) override {
    PGresult* r = PQexec(c_, sql.c_str());
    Check(r, sql);
    PQclear(r);
  }

  Result Run(const std::string& sql, const std::vector<Param>& params) override {
    std::vector<std::string> text(params.size());
    std::vector<const char*> values(params.size(), nullptr);
    for (std::size_t i = 0; i < params.size(); ++i) {
      const Param& p = params[i];
      if (const auto* t = std::get_if<std::string>(&p))
        text[i] = *t;
      else if (const auto* d = std::get_if<double>(&p); d != nullptr && std::isfinite(*d))
        text[i] = fmt::format("{:.17g}", *d);
      else if (const auto* n = std::get_if<std::int64_t>(&p))
        text[i] = std::to_string(*n);
      else
        continue;  // NULL
      values[i] = text[i].c_str();
    }
    PGresult* r = PQexecParams(c_, sql.c_str(), static_cast<int>(params.size()), nullptr,
                               values.data(), nullptr, nullptr, 0);
    Check(r, sql);
    Result out;
    const int rows = PQntuples(r), cols = PQnfields(r);
    out.rows.reserve(static_cast<std::size_t>(rows));
    for (int i = 0; i < rows; ++i) {
      Row row;
      for (int j = 0; j < cols; ++j) {
        if (PQgetisnull(r, i, j))
          row.emplace_back(std::nullopt);
        else
          row.emplace_back(
              std::string(PQgetvalue(r, i, j), static_cast<std::size_t>(PQgetlength(r, i, j))));
      }
      out.rows.push_back(std::move(row));
    }
    const char* changed = PQcmdTuples(r);
    out.changes = changed != nullptr && *changed != '\0' ? std::atoll(changed) : 0;
    PQclear(r);
    return out;
  }

  void Begin() override {
    Exec("BEGIN");
    open_ = true;
  }
  void Commit() override {
    open_ = false;  // a failed COMMIT has ended the transaction too
    Exec("COMMIT");
  }
  void Rollback() noexcept override {
    if (!open_) return;
    open_ = false;
    PQclear(PQexec(c_, "ROLLBACK"));
  }

 private:
  void Check(PGresult* r, const std::string& sql) {
    const ExecStatusType st = r != nullptr ? PQresultStatus(r) : PGRES_FATAL_ERROR;
    if (st == PGRES_COMMAND_OK || st == PGRES_TUPLES_OK) return;
    std::string m = OneLine(r != nullptr ? PQresultErrorMessage(r) : PQerrorMessage(c_));
    if (m.empty()) m = OneLine(PQerrorMessage(c_));
    PQclear(r);
    const std::string first = sql.substr(0, sql.find('\n'));
    throw CatalogueError(fmt::format("{}: {} (in: {})", shown_, m, first.substr(0, 80)));
  }

  PGconn* c_;
  std::string shown_;
  bool open_ = false;
};

}  // namespace

std::unique_ptr<Connection> OpenPostgres(const std::string& url, const std::string& shown) {
  char* err = nullptr;
  PQconninfoOption* parsed = PQconninfoParse(url.c_str(), &err);
  if (parsed == nullptr) {
    // libpq's message may quote the URL: it is not shown.
    PQfreemem(err);
    throw ConfigError(fmt::format("--db {}: not a PostgreSQL connection URL", shown));
  }
  PQconninfoFree(parsed);
  // Connection attempts bounded (a default of none would wait on a silent host).
  const char* keys[] = {"dbname", "connect_timeout", "application_name", nullptr};
  const char* vals[] = {url.c_str(), "10", "deptrack", nullptr};
  PGconn* c = PQconnectdbParams(keys, vals, 1);
  if (c == nullptr) throw CatalogueError(fmt::format("{}: out of memory", shown));
  if (PQstatus(c) != CONNECTION_OK) {
    const std::string m = OneLine(PQerrorMessage(c));
    PQfinish(c);
    throw CatalogueError(fmt::format("{}: cannot connect: {}", shown, m));
  }
  PQsetNoticeProcessor(c, &Notice, nullptr);
  auto conn = std::make_unique<PgConnection>(c, shown);
  conn->Exec("SET client_min_messages = warning");
  return conn;
}

}  // namespace deptrack::archive::detail

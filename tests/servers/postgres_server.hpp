#pragma once
// A real PostgreSQL 15 (Debian's /usr/lib/postgresql/15/bin) for the
// departure archive's tests, started by the tests themselves: a fresh
// cluster (initdb) in a folder of its own under the given workdir, the
// server in the foreground on 127.0.0.1 on a free high port, its unix
// socket in that folder too (nothing of the system's cluster is touched).
// Destroying it stops the server (pg_ctl stop -m fast) and removes the
// folder.
//
// initdb and postgres refuse to run as root: run as root (as the tests
// are), both run as the `postgres` user (Debian's package makes it), the
// cluster's folders owned by it and the workdir given o+x; otherwise as the
// user running the tests.
//
// For speed the cluster runs with fsync=off (a test database, never data
// to keep). Kill() (a server down) leaves PostgreSQL's small SysV
// interlock segment behind until the next start in the folder.
#include <string>

#include "servers/file_servers.hpp"

namespace deptrack::testing {

struct PostgresServerOptions {
  // The cluster's superuser (initdb -U), the one login.
  std::string user = "deptrack";
  // "": every connection trusted. Otherwise TCP connections must give it
  // (scram-sha-256: a wrong or missing password is refused); the unix
  // socket stays trusted for the harness's own psql.
  std::string password;
  // Created after the start, with `CREATE EXTENSION postgis` when postgis.
  std::string database = "deptrack";
  bool postgis = true;
};

class PostgresServer : public LoopbackServer {
 public:
  // Initialises the cluster, starts the server, waits until it answers
  // queries and creates the database. Throws std::runtime_error with the
  // log's tail when it does not come up, or naming the Debian package
  // when a binary (or PostGIS) is missing.
  explicit PostgresServer(const std::string& workdir, PostgresServerOptions options = {});
  ~PostgresServer() override;

  // "postgresql://USER[:PASSWORD]@127.0.0.1:PORT/DATABASE" (default: options' database).
  std::string url(const std::string& database = "") const;
  const PostgresServerOptions& options() const { return options_; }
  std::string data_dir() const { return dir() + "/data"; }
  std::string socket_dir() const { return dir() + "/socket"; }

  // Runs `sql` with psql over the unix socket as the superuser in
  // `database` (default: options' database); its unaligned, tuples-only
  // output. Throws std::runtime_error with psql's output when it fails.
  std::string Psql(const std::string& sql, const std::string& database = "") const;
  // CREATE DATABASE name (and CREATE EXTENSION postgis in it when postgis).
  void CreateDatabase(const std::string& name, bool postgis) const;

 private:
  void Configure() override;
  // Waits (at most timeout_s) until the server answers a query.
  void AwaitReady(double timeout_s) const;

  PostgresServerOptions options_;
  int uid_ = -1, gid_ = -1;  // the postgres user when run as root, else -1
};

}  // namespace deptrack::testing

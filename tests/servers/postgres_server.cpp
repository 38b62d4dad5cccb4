#include "servers/postgres_server.hpp"

#include <fcntl.h>
#include <grp.h>
#include <pwd.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "support/process.hpp"

namespace deptrack::testing {

namespace {

constexpr const char* kBin = "/usr/lib/postgresql/15/bin/";
constexpr const char* kPostgisControl = "/usr/share/postgresql/15/extension/postgis.control";

std::string Bin(const char* tool) { return std::string(kBin) + tool; }

void Require(const std::string& path, const char* package) {
  if (::access(path.c_str(), F_OK) != 0)
    throw std::runtime_error("postgres server: " + path + " missing: apt-get install " + package);
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string Tail(const std::string& text, std::size_t bytes) {
  return text.size() <= bytes ? text : text.substr(text.size() - bytes);
}

// A folder owned by uid/gid (when >= 0) with `mode`.
void MakeFolder(const std::string& path, mode_t mode, int uid, int gid) {
  if (::mkdir(path.c_str(), mode) != 0 && errno != EEXIST)
    throw std::runtime_error("postgres server: mkdir " + path + ": " + std::strerror(errno));
  ::chmod(path.c_str(), mode);
  if (uid >= 0 && ::chown(path.c_str(), static_cast<uid_t>(uid), static_cast<gid_t>(gid)) != 0)
    throw std::runtime_error("postgres server: chown " + path + ": " + std::strerror(errno));
}

// In the child, before the exec: become the postgres user (system calls
// only). Nothing when uid < 0.
std::function<bool()> AsUser(int uid, int gid, std::string cwd) {
  return [uid, gid, cwd = std::move(cwd)]() {
    if (::chdir(cwd.c_str()) != 0) return false;
    if (uid < 0) return true;
    const gid_t g = static_cast<gid_t>(gid);
    return ::setgroups(1, &g) == 0 && ::setgid(g) == 0 && ::setuid(static_cast<uid_t>(uid)) == 0;
  };
}

std::atomic<int> tool_runs{0};

}  // namespace

PostgresServer::PostgresServer(const std::string& workdir, PostgresServerOptions options)
    : LoopbackServer("postgres", workdir), options_(std::move(options)) {
  try {
    for (const char* tool : {"initdb", "postgres", "pg_ctl", "psql"})
      Require(Bin(tool), "postgresql-15");
    if (options_.postgis) Require(kPostgisControl, "postgresql-15-postgis-3");
    if (::geteuid() == 0) {
      const passwd* pg = ::getpwnam("postgres");
      if (pg == nullptr)
        throw std::runtime_error(
            "postgres server: running as root needs the user 'postgres' "
            "(apt-get install postgresql-15 makes it)");
      uid_ = static_cast<int>(pg->pw_uid);
      gid_ = static_cast<int>(pg->pw_gid);
      // The postgres user must get through the workdir to its folders.
      struct stat st {};
      if (::stat(workdir.c_str(), &st) == 0 && (st.st_mode & S_IXOTH) == 0)
        ::chmod(workdir.c_str(), (st.st_mode & 07777) | S_IXOTH);
    }
    MakeFolder(data_dir(), 0700, uid_, gid_);
    MakeFolder(socket_dir(), 0700, uid_, gid_);
    std::vector<std::string> initdb = {Bin("initdb"), "-D",          data_dir(), "-U",
                                       options_.user, "-A",          "trust",    "-E",
                                       "UTF8",        "--no-locale", "--no-sync"};
    if (!options_.password.empty()) {
      const std::string pwfile = dir() + "/pwfile";
      { std::ofstream(pwfile) << options_.password << "\n"; }
      if (uid_ >= 0 &&
          ::chown(pwfile.c_str(), static_cast<uid_t>(uid_), static_cast<gid_t>(gid_)) != 0)
        throw std::runtime_error("postgres server: chown " + pwfile);
      ::chmod(pwfile.c_str(), 0600);
      initdb.insert(initdb.end(), {"--auth-host=scram-sha-256", "--pwfile=" + pwfile});
    }
    const std::string log = dir() + "/initdb.log";
    ChildProcess run(initdb, log, AsUser(uid_, gid_, dir()));
    const int status = run.Wait(120);
    if (status < 0 || !WIFEXITED(status) || WEXITSTATUS(status) != 0)
      throw std::runtime_error("postgres server: initdb failed (status " + std::to_string(status) +
                               "):\n" + Tail(ReadAll(log), 3000));
    in_child_ = AsUser(uid_, gid_, dir());
    StartOnFreePort();
    AwaitReady(30);
    CreateDatabase(options_.database, options_.postgis);
  } catch (...) {
    Kill();
    throw;
  }
}

PostgresServer::~PostgresServer() {
  if (Running()) {
    // A clean stop: no shared memory or socket left behind.
    ChildProcess stop({Bin("pg_ctl"), "stop", "-D", data_dir(), "-m", "fast", "-w", "-t", "20"},
                      dir() + "/pg_ctl.log", AsUser(uid_, gid_, dir()));
    stop.Wait(30);
  }
  Kill();
  std::error_code ec;
  std::filesystem::remove_all(dir(), ec);
}

void PostgresServer::Configure() {
  argv_ = {Bin("postgres"),
           "-D",
           data_dir(),
           "-p",
           std::to_string(port()),
           "-k",
           socket_dir(),
           "-c",
           "listen_addresses=127.0.0.1",
           "-c",
           "fsync=off",
           "-c",
           "full_page_writes=off",
           "-c",
           "synchronous_commit=off",
           "-c",
           "max_connections=40",
           "-c",
           "logging_collector=off"};
}

std::string PostgresServer::url(const std::string& database) const {
  const std::string auth =
      options_.user + (options_.password.empty() ? "" : ":" + options_.password);
  return "postgresql://" + auth + "@127.0.0.1:" + std::to_string(port()) + "/" +
         (database.empty() ? options_.database : database);
}

std::string PostgresServer::Psql(const std::string& sql, const std::string& database) const {
  const std::string out = dir() + "/psql-" + std::to_string(tool_runs++) + ".out";
  ChildProcess psql({Bin("psql"), "-X", "-q", "-A", "-t", "-v", "ON_ERROR_STOP=1", "-h",
                     socket_dir(), "-p", std::to_string(port()), "-U", options_.user, "-d",
                     database.empty() ? options_.database : database, "-c", sql},
                    out, AsUser(uid_, gid_, dir()));
  const int status = psql.Wait(60);
  const std::string text = ReadAll(out);
  ::unlink(out.c_str());
  if (status < 0 || !WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw std::runtime_error("postgres server: psql -c \"" + sql + "\" failed (status " +
                             std::to_string(status) + "):\n" + Tail(text, 2000));
  return text;
}

void PostgresServer::CreateDatabase(const std::string& name, bool postgis) const {
  Psql("CREATE DATABASE \"" + name + "\"", "postgres");
  if (postgis) Psql("CREATE EXTENSION postgis", name);
}

void PostgresServer::AwaitReady(double timeout_s) const {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  for (;;) {
    try {
      Psql("SELECT 1", "postgres");
      return;
    } catch (const std::runtime_error& e) {
      // "the database system is starting up": again, for a while.
      if (std::chrono::steady_clock::now() >= until)
        throw std::runtime_error(std::string(e.what()) + "\n" + LogTail());
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

}  // namespace deptrack::testing

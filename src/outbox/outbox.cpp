#include "deptrack/outbox/outbox.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <filesystem>
#include <random>
#include <set>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "outbox/archive.hpp"

namespace deptrack::outbox {
namespace {

namespace fs = std::filesystem;
using ordered_json = nlohmann::ordered_json;

constexpr int kSchema = 1;
constexpr const char* kSideJpegPrefix = "side_";

// A prepared statement; binds by position from 1.
class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) : db_(db) {
    if (sqlite3_prepare_v2(db, sql, -1, &s_, nullptr) != SQLITE_OK)
      throw InputError(fmt::format("outbox state: {}: {}", sql, sqlite3_errmsg(db)));
  }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  Stmt& Bind(int i, const std::string& v) {
    sqlite3_bind_text(s_, i, v.c_str(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& Bind(int i, std::int64_t v) {
    sqlite3_bind_int64(s_, i, v);
    return *this;
  }
  // True while there is a row.
  bool Step() {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw InputError(fmt::format("outbox state: {}", sqlite3_errmsg(db_)));
  }
  void Run() {
    while (Step()) {
    }
  }
  std::string Text(int col) const {
    const auto* t = sqlite3_column_text(s_, col);
    return t != nullptr ? reinterpret_cast<const char*>(t) : "";
  }
  std::int64_t Int(int col) const { return sqlite3_column_int64(s_, col); }

 private:
  sqlite3* db_;
  sqlite3_stmt* s_ = nullptr;
};

void Exec(sqlite3* db, const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string m = err != nullptr ? err : "error";
    sqlite3_free(err);
    throw InputError(fmt::format("outbox state: {}: {}", sql, m));
  }
}

// A transaction: committed by Commit(), rolled back otherwise.
class Transaction {
 public:
  explicit Transaction(sqlite3* db) : db_(db) { Exec(db_, "BEGIN IMMEDIATE"); }
  ~Transaction() {
    if (!done_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  void Commit() {
    Exec(db_, "COMMIT");
    done_ = true;
  }

 private:
  sqlite3* db_;
  bool done_ = false;
};

sqlite3* OpenDb(const std::string& path, bool read_only) {
  sqlite3* db = nullptr;
  const int flags = read_only ? SQLITE_OPEN_READONLY : (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  if (sqlite3_open_v2(path.c_str(), &db, flags | SQLITE_OPEN_FULLMUTEX, nullptr) != SQLITE_OK) {
    const std::string m = db != nullptr ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    throw InputError(fmt::format("{}: cannot open the outbox's state: {}", path, m));
  }
  sqlite3_busy_timeout(db, 10000);
  return db;
}

std::string Utc(TimeNs t) { return FormatUtc(t, TimeBase::kUnixEpoch); }

std::string LockPath(const OutboxOptions& o) { return o.dir + "/lock"; }
std::string DbPath(const OutboxOptions& o) { return o.dir + "/outbox.sqlite"; }

bool IsDepartureFolder(const fs::directory_entry& e) {
  const std::string name = e.path().filename().string();
  return e.is_directory() && !name.empty() && name[0] != '.' &&
         fs::exists(e.path() / "departure.json");
}

ordered_json StatusOf(sqlite3* db, const OutboxOptions& o, const std::string& disk_state,
                      const std::string& disk_message) {
  ordered_json j;
  const auto count = [&](const char* sql) {
    Stmt s(db, sql);
    return s.Step() ? s.Int(0) : 0;
  };
  const auto meta = [&](const char* key) -> ordered_json {
    Stmt s(db, "SELECT value FROM meta WHERE key = ?1");
    s.Bind(1, std::string(key));
    if (s.Step()) return s.Text(0);
    return nullptr;
  };
  j["url"] = RedactUrl(o.server.url);
  j["backlog"] = {
      {"departures_pending", count("SELECT COUNT(*) FROM departures WHERE state = 'pending'")},
      {"archives_ready", count("SELECT COUNT(*) FROM archives WHERE state = 'ready'")},
      {"bytes_ready", count("SELECT COALESCE(SUM(bytes), 0) FROM archives WHERE state = 'ready'")},
      {"departures_failed", count("SELECT COUNT(*) FROM departures WHERE state = 'failed'")}};
  j["uploaded"] = {
      {"archives", count("SELECT COUNT(*) FROM archives WHERE state = 'confirmed'")},
      {"departures",
       count("SELECT COALESCE(SUM(departures), 0) FROM archives WHERE state = 'confirmed'")}};
  j["last_success_utc"] = meta("last_success_utc");
  j["last_error"] = meta("last_error");
  j["last_error_utc"] = meta("last_error_utc");
  j["disk"] = {{"state", disk_state},
               {"message", disk_message},
               {"quota_bytes", o.quota_bytes},
               {"held_bytes",
                count("SELECT COALESCE(SUM(bytes), 0) FROM departures WHERE state != 'deleted'") +
                    count("SELECT COALESCE(SUM(bytes), 0) FROM archives WHERE state = 'ready'")}};
  return j;
}

std::vector<ArchiveInfo> ArchivesOf(sqlite3* db) {
  std::vector<ArchiveInfo> out;
  Stmt s(db,
         "SELECT name, sha256, bytes, departures, state, attempts, COALESCE(last_error, ''), "
         "created_utc, COALESCE(confirmed_utc, '') FROM archives ORDER BY created_utc, name");
  while (s.Step())
    out.push_back({s.Text(0), s.Text(1), s.Int(2), static_cast<int>(s.Int(3)), s.Text(4),
                   static_cast<int>(s.Int(5)), s.Text(6), s.Text(7), s.Text(8)});
  return out;
}

std::vector<DepartureInfo> DeparturesOf(sqlite3* db) {
  std::vector<DepartureInfo> out;
  Stmt s(db,
         "SELECT name, state, COALESCE(archive, ''), bytes, side_dropped, COALESCE(error, '') FROM "
         "departures ORDER BY name");
  while (s.Step())
    out.push_back(
        {s.Text(0), s.Text(1), s.Text(2), s.Int(3), static_cast<int>(s.Int(4)), s.Text(5)});
  return out;
}

// Runs f on a read-only connection to another process's outbox state.
template <typename F>
auto WithReadOnly(const OutboxOptions& options, F&& f) {
  if (!fs::exists(DbPath(options)))
    throw InputError(
        fmt::format("{}: no outbox state yet (nothing was recorded)", DbPath(options)));
  sqlite3* db = OpenDb(DbPath(options), true);
  try {
    auto result = f(db);
    sqlite3_close(db);
    return result;
  } catch (...) {
    sqlite3_close(db);
    throw;
  }
}

}  // namespace

struct Outbox::Impl {
  OutboxOptions o;
  std::unique_ptr<Uploader> uploader;
  int lock_fd = -1;
  sqlite3* db = nullptr;
  mutable std::mutex db_mutex;  // the connection; never held over a zip or an upload
  std::thread worker;
  std::mutex wake_mutex;
  std::condition_variable wake;
  bool wake_flag = false;
  std::atomic<bool> stop{false};
  // Backoff after failed uploads (in the options' clock).
  int failures = 0;
  TimeNs next_attempt = 0;
  std::mt19937 rng{std::random_device{}()};
  std::string disk_state = "ok";
  std::string disk_message;

  // Also when Open() threw half way (the constructor's failure).
  ~Impl() {
    if (db != nullptr) sqlite3_close(db);
    if (lock_fd >= 0) ::close(lock_fd);
  }

  std::string ArchivesDir() const { return o.dir + "/archives"; }

  TimeNs Now() const { return o.now ? o.now() : NowUtc(); }

  void SetMeta(const std::string& key, const std::string& value) {
    Stmt(db,
         "INSERT INTO meta(key, value) VALUES(?1, ?2) ON CONFLICT(key) DO UPDATE SET value = ?2")
        .Bind(1, key)
        .Bind(2, value)
        .Run();
  }
  std::string Meta(const std::string& key) const {
    Stmt s(db, "SELECT value FROM meta WHERE key = ?1");
    s.Bind(1, key);
    return s.Step() ? s.Text(0) : "";
  }

  void Open() {
    std::error_code ec;
    fs::create_directories(ArchivesDir(), ec);
    if (ec)
      throw InputError(fmt::format("{}: cannot create the outbox folder: {}", o.dir, ec.message()));
    lock_fd = ::open(LockPath(o).c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
    if (lock_fd < 0)
      throw InputError(fmt::format("{}: cannot open: {}", LockPath(o), std::strerror(errno)));
    if (::flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
      char pid[32] = {};
      const ssize_t n = ::pread(lock_fd, pid, sizeof pid - 1, 0);
      ::close(lock_fd);
      lock_fd = -1;
      throw ConfigError(fmt::format("outbox {} is in use by process {}", o.dir,
                                    n > 0 ? std::string(pid, static_cast<std::size_t>(n)) : "?"));
    }
    const std::string pid = std::to_string(::getpid());
    if (::ftruncate(lock_fd, 0) != 0 || ::pwrite(lock_fd, pid.data(), pid.size(), 0) < 0)
      spdlog::warn("outbox: cannot write the pid to {}", LockPath(o));
    db = OpenDb(DbPath(o), false);
    Exec(db, "PRAGMA journal_mode=WAL");
    Exec(db, "PRAGMA synchronous=FULL");
    Exec(db, R"(
      CREATE TABLE IF NOT EXISTS departures(
        name TEXT PRIMARY KEY, folder TEXT NOT NULL, added_utc TEXT NOT NULL,
        bytes INTEGER NOT NULL, state TEXT NOT NULL, archive TEXT,
        side_dropped INTEGER NOT NULL DEFAULT 0, error TEXT);
      CREATE TABLE IF NOT EXISTS archives(
        name TEXT PRIMARY KEY, sha256 TEXT NOT NULL, bytes INTEGER NOT NULL,
        departures INTEGER NOT NULL, created_utc TEXT NOT NULL, state TEXT NOT NULL,
        attempts INTEGER NOT NULL DEFAULT 0, last_error TEXT, confirmed_utc TEXT,
        already_there INTEGER NOT NULL DEFAULT 0);
      CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT);
    )");
    const std::string schema = Meta("schema");
    if (schema.empty())
      SetMeta("schema", std::to_string(kSchema));
    else if (schema != std::to_string(kSchema))
      throw ConfigError(fmt::format("{}: outbox state of schema {}, this deptrack knows {}",
                                    DbPath(o), schema, kSchema));
    // The database's and the archives folder's names durable too (SQLite
    // syncs the folder for its WAL only).
    files::SyncDirectory(o.dir);
    files::SyncDirectory(files::ParentDirectory(o.dir));
    RemoveOrphans();
  }

  // Archives written but never recorded (a crash before the transaction)
  // and libzip's temporary files.
  void RemoveOrphans() {
    std::set<std::string> known;
    {
      Stmt s(db, "SELECT name FROM archives WHERE state = 'ready'");
      while (s.Step()) known.insert(s.Text(0));
    }
    std::error_code ec;
    for (fs::directory_iterator it(ArchivesDir(), ec), end; !ec && it != end; it.increment(ec)) {
      const std::string name = it->path().filename().string();
      if (known.count(name) == 0) {
        spdlog::info("outbox: removing {} (an archive never recorded)", name);
        fs::remove(it->path(), ec);
      }
    }
  }

  void Add(const std::string& folder) {
    const std::string name = fs::path(folder).filename().string();
    std::int64_t bytes = 0;
    FolderFiles(folder, &bytes);
    std::lock_guard lock(db_mutex);
    Stmt(db,
         "INSERT INTO departures(name, folder, added_utc, bytes, state) VALUES(?1, ?2, ?3, ?4, "
         "'pending') ON CONFLICT(name) DO NOTHING")
        .Bind(1, name)
        .Bind(2, fs::absolute(folder).lexically_normal().string())
        .Bind(3, Utc(Now()))
        .Bind(4, bytes)
        .Run();
    files::FaultStep();
  }

  // The next batch to zip, oldest first, when one is due.
  std::vector<ArchiveInput> DueBatch(bool force) {
    std::lock_guard lock(db_mutex);
    std::vector<ArchiveInput> batch;
    std::string oldest_added;
    Stmt s(db,
           "SELECT name, folder, added_utc FROM departures WHERE state = 'pending' ORDER BY name "
           "LIMIT ?1");
    s.Bind(1, static_cast<std::int64_t>(o.batch_departures));
    while (s.Step()) {
      batch.push_back({s.Text(0), s.Text(1)});
      if (oldest_added.empty() || s.Text(2) < oldest_added) oldest_added = s.Text(2);
    }
    if (batch.empty() || force || static_cast<int>(batch.size()) >= o.batch_departures)
      return batch;
    const auto parsed = ParseUtc(oldest_added);
    const TimeNs added = parsed ? parsed->t : Now();
    if (Now() - added >= static_cast<TimeNs>(o.batch_max_wait_s * 1e9)) return batch;
    return {};
  }

  void MarkFailed(const std::string& name, const std::string& error) {
    std::lock_guard lock(db_mutex);
    Stmt(db, "UPDATE departures SET state = 'failed', error = ?2 WHERE name = ?1")
        .Bind(1, name)
        .Bind(2, error)
        .Run();
  }

  // Zips one batch; false when there was none due.
  bool ZipOne(bool force) {
    auto batch = DueBatch(force);
    if (batch.empty()) return false;
    // A departure that cannot be read is set aside (failed, with why), not
    // allowed to hold up the others.
    for (auto it = batch.begin(); it != batch.end();) {
      std::error_code ec;
      if (!fs::is_directory(it->folder, ec)) {
        spdlog::error("outbox: departure {} is gone from {}", it->name, it->folder);
        MarkFailed(it->name, "folder missing");
        it = batch.erase(it);
      } else {
        ++it;
      }
    }
    if (batch.empty()) return true;
    const std::string temp = ArchivesDir() + "/.building.zip";
    ordered_json header;
    header["format"] = "deptrack-archive/1";
    header["box"] = o.box;
    header["created_utc"] = Utc(Now());
    header["software"] = {{"name", "deptrack"}, {"version", DEPTRACK_VERSION}};
    BuiltArchive built;
    try {
      built = BuildArchive(batch, temp, header);
    } catch (const UnreadableDeparture& e) {
      // Set aside (failed, with why), not allowed to hold up the others.
      spdlog::error("outbox: departure {} cannot be read, set aside: {}", e.departure, e.what());
      MarkFailed(e.departure, e.what());
      return true;
    }
    for (const auto& c : built.checks)
      if (!c.error.empty()) spdlog::warn("outbox: departure {}: {}", c.name, c.error);
    const std::string name = fmt::format("{}_{}_{}_{}.zip", o.box, batch.front().name, batch.size(),
                                         built.sha256.substr(0, 16));
    const std::string path = ArchivesDir() + "/" + name;
    if (::rename(temp.c_str(), path.c_str()) != 0)
      throw InputError(
          fmt::format("{}: cannot rename the archive: {}", path, std::strerror(errno)));
    files::FaultStep();
    files::SyncDirectory(ArchivesDir());
    files::FaultStep();
    std::lock_guard lock(db_mutex);
    Transaction t(db);
    Stmt(db,
         "INSERT INTO archives(name, sha256, bytes, departures, created_utc, state) VALUES(?1, ?2, "
         "?3, ?4, ?5, 'ready')")
        .Bind(1, name)
        .Bind(2, built.sha256)
        .Bind(3, built.bytes)
        .Bind(4, static_cast<std::int64_t>(batch.size()))
        .Bind(5, Utc(Now()))
        .Run();
    for (const auto& d : batch)
      Stmt(db, "UPDATE departures SET state = 'archived', archive = ?2 WHERE name = ?1")
          .Bind(1, d.name)
          .Bind(2, name)
          .Run();
    t.Commit();
    files::FaultStep();
    spdlog::info("outbox: archive {} ({} departures, {} bytes)", name, batch.size(), built.bytes);
    return true;
  }

  struct Ready {
    std::string name, sha256;
    std::int64_t bytes = 0;
  };
  std::vector<Ready> ReadyArchives() const {
    std::lock_guard lock(db_mutex);
    std::vector<Ready> out;
    Stmt s(db,
           "SELECT name, sha256, bytes FROM archives WHERE state = 'ready' ORDER BY created_utc, "
           "name");
    while (s.Step()) out.push_back({s.Text(0), s.Text(1), s.Int(2)});
    return out;
  }

  double BackoffS() {
    const double base =
        std::min(o.backoff_max_s, o.backoff_initial_s * std::pow(2.0, std::min(failures - 1, 30)));
    std::uniform_real_distribution<double> jitter(0.8, 1.2);
    return std::min(o.backoff_max_s, base * jitter(rng));
  }

  // Uploads ready archives, oldest first, until one fails; returns how
  // many were confirmed.
  int UploadReady(bool force) {
    int confirmed = 0;
    for (const auto& a : ReadyArchives()) {
      if (stop.load()) break;
      if (!force && Now() < next_attempt) break;
      const std::string local = ArchivesDir() + "/" + a.name;
      {
        std::lock_guard lock(db_mutex);
        Stmt(db, "UPDATE archives SET attempts = attempts + 1 WHERE name = ?1")
            .Bind(1, a.name)
            .Run();
      }
      const UploadResult r = uploader->Upload(local, a.name, a.sha256, a.bytes);
      std::lock_guard lock(db_mutex);
      std::error_code ec;
      if (!r.ok && static_cast<std::int64_t>(fs::file_size(local, ec)) != a.bytes) {
        // The local archive is gone or damaged (and not complete on the
        // server, which Upload checks first): its departures, still on
        // disk, are zipped again.
        Transaction t(db);
        Stmt(db, "UPDATE departures SET state = 'pending', archive = NULL WHERE archive = ?1")
            .Bind(1, a.name)
            .Run();
        Stmt(db, "DELETE FROM archives WHERE name = ?1").Bind(1, a.name).Run();
        t.Commit();
        fs::remove(local, ec);
        spdlog::error("outbox: archive {} is damaged on this disk; its departures are zipped again",
                      a.name);
        break;
      }
      if (!r.ok) {
        ++failures;
        const double wait = BackoffS();
        next_attempt = Now() + static_cast<TimeNs>(wait * 1e9);
        Stmt(db, "UPDATE archives SET last_error = ?2 WHERE name = ?1")
            .Bind(1, a.name)
            .Bind(2, r.error)
            .Run();
        SetMeta("last_error", r.error);
        SetMeta("last_error_utc", Utc(Now()));
        spdlog::warn("outbox: upload of {} failed (attempt again in {:.1f} s): {}", a.name, wait,
                     r.error);
        break;
      }
      failures = 0;
      next_attempt = 0;
      {
        Transaction t(db);
        Stmt(db,
             "UPDATE archives SET state = 'confirmed', confirmed_utc = ?2, already_there = ?3, "
             "last_error = NULL WHERE name = ?1")
            .Bind(1, a.name)
            .Bind(2, Utc(Now()))
            .Bind(3, static_cast<std::int64_t>(r.already_there ? 1 : 0))
            .Run();
        SetMeta("last_success_utc", Utc(Now()));
        t.Commit();
      }
      files::FaultStep();
      // The local copy of a confirmed archive is not needed: the
      // departures stay until their room is needed.
      fs::remove(local, ec);
      spdlog::info("outbox: {} confirmed on the server{}", a.name,
                   r.already_there ? " (it was already there)" : "");
      ++confirmed;
    }
    return confirmed;
  }

  // Bytes the outbox holds locally: departures not deleted, archives.
  std::int64_t UsedBytes() const {
    std::int64_t used = 0;
    {
      Stmt s(db, "SELECT COALESCE(SUM(bytes), 0) FROM departures WHERE state != 'deleted'");
      if (s.Step()) used += s.Int(0);
    }
    Stmt s(db, "SELECT COALESCE(SUM(bytes), 0) FROM archives WHERE state = 'ready'");
    if (s.Step()) used += s.Int(0);
    return used;
  }

  std::int64_t FreeBytes() const {
    struct statvfs v {};
    if (::statvfs(o.departures_dir.c_str(), &v) != 0) return -1;
    return static_cast<std::int64_t>(v.f_bavail) * static_cast<std::int64_t>(v.f_frsize);
  }

  bool NeedsRoom(std::int64_t used, std::int64_t free) const {
    return (o.quota_bytes > 0 && used > o.quota_bytes) || (free >= 0 && free < o.min_free_bytes);
  }

  // Deletes confirmed departures (oldest first), then the side camera's
  // JPEGs of departures not yet zipped, while the disk needs room.
  void MakeRoom() {
    std::lock_guard lock(db_mutex);
    // Measured once a pass, and again only after something was removed.
    std::int64_t used = UsedBytes(), free = FreeBytes();
    for (; NeedsRoom(used, free); used = UsedBytes(), free = FreeBytes()) {
      std::string name, folder;
      {
        Stmt s(db,
               "SELECT d.name, d.folder FROM departures d JOIN archives a ON d.archive = a.name "
               "WHERE d.state = 'archived' AND a.state = 'confirmed' ORDER BY d.name LIMIT 1");
        if (s.Step()) {
          name = s.Text(0);
          folder = s.Text(1);
        }
      }
      if (!name.empty()) {
        std::error_code ec;
        fs::remove_all(folder, ec);
        if (ec) spdlog::warn("outbox: removing {}: {}", folder, ec.message());
        files::FaultStep();
        Stmt(db, "UPDATE departures SET state = 'deleted', bytes = 0 WHERE name = ?1")
            .Bind(1, name)
            .Run();
        spdlog::info("outbox: deleted departure {} (uploaded; the disk needs the room)", name);
        continue;
      }
      {
        Stmt s(db,
               "SELECT name, folder FROM departures WHERE state = 'pending' AND side_dropped = 0 "
               "ORDER BY name LIMIT 1");
        if (s.Step()) {
          name = s.Text(0);
          folder = s.Text(1);
        }
      }
      if (name.empty()) break;
      int dropped = 0;
      std::int64_t bytes = 0;
      std::error_code ec;
      for (const auto& f : FolderFiles(folder)) {
        if (f.rfind(kSideJpegPrefix, 0) == 0 && fs::path(f).extension() == ".jpg") {
          fs::remove(folder + "/" + f, ec);
          ++dropped;
        }
      }
      FolderFiles(folder, &bytes);
      Stmt(db, "UPDATE departures SET side_dropped = ?2, bytes = ?3 WHERE name = ?1")
          .Bind(1, name)
          .Bind(2, static_cast<std::int64_t>(std::max(dropped, 1)))
          .Bind(3, bytes)
          .Run();
      if (dropped > 0)
        spdlog::warn(
            "outbox: dropped {} side-camera JPEG(s) of departure {} (not yet uploaded; "
            "the disk needs the room)",
            dropped, name);
    }
    UpdateDiskState(used, free);
  }

  void UpdateDiskState(std::int64_t used, std::int64_t free) {
    const std::string was = disk_state;
    disk_state = "ok";
    disk_message.clear();
    if (o.quota_bytes > 0 && used > o.quota_bytes) {
      disk_state = "critical";
      disk_message = fmt::format(
          "{} MiB held, over the quota of {} MiB, and nothing uploaded is left to delete",
          used >> 20, o.quota_bytes >> 20);
    } else if (free >= 0 && free < o.min_free_bytes) {
      disk_state = "critical";
      disk_message = fmt::format("{} MiB free, less than min_free_mib = {}", free >> 20,
                                 o.min_free_bytes >> 20);
    } else if (o.quota_bytes > 0 &&
               used > static_cast<std::int64_t>(o.warn_fraction *
                                                static_cast<double>(o.quota_bytes))) {
      disk_state = "warn";
      disk_message =
          fmt::format("{} MiB held, {:.0f} % of the quota", used >> 20,
                      100.0 * static_cast<double>(used) / static_cast<double>(o.quota_bytes));
    }
    // Logged when it changes (the status always has it).
    if (disk_state != was && disk_state != "ok")
      spdlog::warn("outbox: disk {}: {}", disk_state, disk_message);
    if (disk_state != was && disk_state == "ok") spdlog::info("outbox: disk ok again");
  }

  bool FlushRequested() {
    std::lock_guard lock(db_mutex);
    if (Meta("flush_requested").empty()) return false;
    Stmt(db, "DELETE FROM meta WHERE key = 'flush_requested'").Run();
    return true;
  }

  int Step(bool force) {
    while (!stop.load() && ZipOne(force)) {
    }
    const int confirmed = UploadReady(force);
    MakeRoom();
    return confirmed;
  }

  void Run() {
    while (!stop.load()) {
      try {
        Step(FlushRequested());
      } catch (const std::exception& e) {
        spdlog::error("outbox: {}", e.what());
        std::lock_guard lock(db_mutex);
        try {
          SetMeta("last_error", e.what());
          SetMeta("last_error_utc", Utc(Now()));
        } catch (const std::exception&) {
        }
      }
      std::unique_lock lock(wake_mutex);
      wake.wait_for(lock, std::chrono::milliseconds(200), [&] { return wake_flag || stop.load(); });
      wake_flag = false;
    }
  }

  ordered_json StatusLocked() const { return StatusOf(db, o, disk_state, disk_message); }
};

Outbox::Outbox(OutboxOptions options, Credentials credentials) : impl_(std::make_unique<Impl>()) {
  CheckOptions(options);
  impl_->o = std::move(options);
  impl_->uploader = std::make_unique<Uploader>(impl_->o.server, std::move(credentials));
  impl_->Open();
}

Outbox::~Outbox() { Stop(); }

void Outbox::Add(const std::string& folder) {
  impl_->Add(folder);
  Wake();
}

int Outbox::Scan() {
  std::set<std::string> known;
  std::vector<std::string> deleted;
  {
    std::lock_guard lock(impl_->db_mutex);
    Stmt s(impl_->db, "SELECT name, state, folder FROM departures");
    while (s.Step()) {
      known.insert(s.Text(0));
      if (s.Text(1) == "deleted") deleted.push_back(s.Text(2));
    }
  }
  // A deletion a power cut undid (uploaded, confirmed, room needed): again.
  for (const auto& folder : deleted) {
    std::error_code ec;
    if (fs::exists(folder, ec)) fs::remove_all(folder, ec);
  }
  int added = 0;
  std::error_code ec;
  std::vector<std::string> found;
  for (fs::directory_iterator it(impl_->o.departures_dir, ec), end; !ec && it != end;
       it.increment(ec))
    if (IsDepartureFolder(*it) && known.count(it->path().filename().string()) == 0)
      found.push_back(it->path().string());
  std::sort(found.begin(), found.end());
  for (const auto& f : found) {
    impl_->Add(f);
    ++added;
  }
  if (added > 0)
    spdlog::info("outbox: {} departure(s) found in {} not yet in the outbox", added,
                 impl_->o.departures_dir);
  return added;
}

int Outbox::Step(bool force) { return impl_->Step(force); }

void Outbox::Start() {
  if (impl_->worker.joinable()) return;
  impl_->stop = false;
  impl_->uploader->Resume();
  impl_->worker = std::thread([this] { impl_->Run(); });
}

void Outbox::Stop() {
  if (!impl_->worker.joinable()) return;
  impl_->stop = true;
  impl_->uploader->Cancel();
  Wake();
  impl_->worker.join();
}

void Outbox::Wake() {
  {
    std::lock_guard lock(impl_->wake_mutex);
    impl_->wake_flag = true;
  }
  impl_->wake.notify_all();
}

nlohmann::ordered_json Outbox::Status() const {
  std::lock_guard lock(impl_->db_mutex);
  return impl_->StatusLocked();
}

std::vector<ArchiveInfo> Outbox::Archives() const {
  std::lock_guard lock(impl_->db_mutex);
  return ArchivesOf(impl_->db);
}

std::vector<DepartureInfo> Outbox::Departures() const {
  std::lock_guard lock(impl_->db_mutex);
  return DeparturesOf(impl_->db);
}

nlohmann::ordered_json ReadStatus(const OutboxOptions& options) {
  return WithReadOnly(options, [&](sqlite3* db) { return StatusOf(db, options, "unknown", ""); });
}

nlohmann::ordered_json ListState(const OutboxOptions& options) {
  return WithReadOnly(options, [&](sqlite3* db) {
    ordered_json j;
    auto& archives = j["archives"] = ordered_json::array();
    for (const auto& a : ArchivesOf(db))
      archives.push_back({{"name", a.name},
                          {"sha256", a.sha256},
                          {"bytes", a.bytes},
                          {"departures", a.departures},
                          {"state", a.state},
                          {"attempts", a.attempts},
                          {"last_error", a.last_error},
                          {"created_utc", a.created_utc},
                          {"confirmed_utc", a.confirmed_utc}});
    auto& deps = j["departures"] = ordered_json::array();
    for (const auto& d : DeparturesOf(db))
      deps.push_back({{"name", d.name},
                      {"state", d.state},
                      {"archive", d.archive},
                      {"bytes", d.bytes},
                      {"side_dropped", d.side_dropped},
                      {"error", d.error}});
    return j;
  });
}

void RequestFlush(const OutboxOptions& options) {
  sqlite3* db = OpenDb(DbPath(options), false);
  try {
    Stmt(db,
         "INSERT INTO meta(key, value) VALUES('flush_requested', '1') ON CONFLICT(key) DO UPDATE "
         "SET value = '1'")
        .Run();
  } catch (...) {
    sqlite3_close(db);
    throw;
  }
  sqlite3_close(db);
}

}  // namespace deptrack::outbox

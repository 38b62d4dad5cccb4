#pragma once
// The outbox: every recorded departure reaches a file server, zipped with
// others, exactly once and byte-identical, and nothing recorded is lost on
// the way (a flaky uplink, a power cut, a kill, a full disk).
//
// - Departures come in as finished folders (the recorder's handoff, or a
//   scan of the departures folder at start for any the handoff missed).
// - After `batch_departures` of them, or when the oldest has waited
//   `batch_max_wait_s`, they are zipped (libzip) with manifest.json (every
//   file's name, size and SHA-256) into archives/<name>.zip, made durable
//   (fsync, rename, fsync of the folder), and recorded in one transaction.
//   The archive's name carries its content hash, so every retry of it,
//   before or after a crash, writes the same remote name.
// - An upload writes <name>.zip.part, checks its remote size, renames it to
//   <name>.zip, checks the size again, then does the same for
//   <name>.zip.sha256 (the `sha256sum` line) and reads that file back. Only
//   then is the archive confirmed. A final name already there with the right
//   size counts as done (a retry after a crash that followed the rename);
//   with a wrong size it is deleted and uploaded again. The transfer's return
//   code alone is never trusted (libcurl 7.88's FTPS TLS 1.3 upload race).
// - Local departures are deleted only when their archive is confirmed and
//   the disk needs the room; when it still needs room, the side camera's
//   JPEGs of departures not yet zipped go first; track data are never
//   deleted before they are confirmed.
//
// State is an SQLite database (outbox.sqlite, WAL, synchronous=FULL) in the
// outbox folder; that folder also holds archives/ and a lock file that one
// process at a time holds while it works the outbox.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "deptrack/core/time.hpp"
#include "deptrack/video/live_source.hpp"

namespace deptrack::outbox {

enum class Scheme { kFtp, kFtps, kSftp };

// What logs in to the server: read from the credentials file (TOML: user,
// password, private_key, public_key, key_passphrase), which must be a
// regular file with no permission for group or others.
struct Credentials {
  std::string user;
  std::string password;
  std::string private_key;  // SFTP: the key files (paths)
  std::string public_key;
  std::string key_passphrase;
};

struct ServerOptions {
  std::string url;  // ftp://, ftps:// (explicit TLS: AUTH TLS) or sftp://host[:port]/dir/
  Scheme scheme = Scheme::kFtps;
  bool allow_plain_ftp = false;  // ftp:// sends the password in clear: must be chosen
  std::string credentials_file;
  std::string ca_file;          // FTPS: a CA bundle for the server's certificate (empty: system's)
  bool ftps_tls13 = false;      // FTPS: allow TLS 1.3 (libcurl 7.88 truncates uploads over it)
  std::string known_hosts;      // SFTP: an OpenSSH known_hosts file, or
  std::string host_key_sha256;  // SFTP: the host key's SHA-256 (base64, as ssh-keygen -l)
  // Every attempt's deadline: connecting, a transfer slower than
  // low_speed_bytes_per_s for low_speed_time_s, and the whole attempt.
  double connect_timeout_s = 20;
  double low_speed_time_s = 30;
  int low_speed_bytes_per_s = 1000;
  double attempt_timeout_s = 600;
  std::int64_t max_send_bytes_per_s = 0;  // 0: as fast as the link goes
  bool verify_download = false;           // also read the whole archive back and hash it
};

struct OutboxOptions {
  std::string departures_dir;  // where the recorder writes departures
  std::string dir;             // outbox.sqlite, archives/, lock
  std::string box;             // the box's name, in every archive name
  int batch_departures = 10;
  double batch_max_wait_s = 3600;
  double backoff_initial_s = 10;
  double backoff_max_s = 600;
  // Disk: departures and archives together. quota_bytes 0: no quota; the
  // status warns from warn_fraction of it, and room is made (oldest
  // confirmed departures, then side-camera JPEGs of departures not yet
  // zipped) when it is exceeded or the file system has less than
  // min_free_bytes free.
  std::int64_t quota_bytes = 0;
  double warn_fraction = 0.8;
  std::int64_t min_free_bytes = 1ll << 30;
  ServerOptions server;
  // The clock batching and backoff go by (a simulated one in tests and for
  // `deptrack run --clock-rate`); empty: the system's.
  std::function<TimeNs()> now;
};

// The [outbox] table of a configuration file (the service's, or one with
// only [outbox]), with [service] data_dir for the defaults; ConfigError
// naming the file, line and key.
OutboxOptions LoadOutboxOptions(const std::string& path);

// Throws ConfigError (exit 78) naming the key: unknown scheme, plain FTP
// without allow_plain_ftp, SFTP without a pinned host key, bad numbers.
void CheckOptions(const OutboxOptions& options);
// Reads the credentials file; ConfigError when it is missing, not a regular
// file, readable or writable by group or others, or malformed.
Credentials ReadCredentials(const std::string& path);
// URLs in messages: the cameras' redaction (user:***@host).
using video::RedactUrl;

// One attempt's outcome (the uploader's).
struct UploadResult {
  bool ok = false;
  bool already_there = false;  // the final name was already complete
  std::string error;           // never holds a credential
  std::int64_t bytes_sent = 0;
};

// Talks to the server (libcurl). Cancel() abandons an attempt in progress
// from another thread (it returns within a second) and refuses new ones
// until Resume().
class Uploader {
 public:
  Uploader(ServerOptions server, Credentials credentials);
  ~Uploader();
  Uploader(const Uploader&) = delete;
  Uploader& operator=(const Uploader&) = delete;
  // Uploads `local` as `name` (and name.sha256 with `sha256`), confirmed as
  // described above.
  UploadResult Upload(const std::string& local, const std::string& name, const std::string& sha256,
                      std::int64_t bytes);
  void Cancel();
  void Resume();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct ArchiveInfo {
  std::string name;  // "<box>_<first departure>_<count>_<sha256 prefix>.zip"
  std::string sha256;
  std::int64_t bytes = 0;
  int departures = 0;
  std::string state;  // "ready", "confirmed"
  int attempts = 0;
  std::string last_error;
  std::string created_utc, confirmed_utc;
};

struct DepartureInfo {
  std::string name;
  std::string state;  // "pending", "archived", "deleted", "failed"
  std::string archive;
  std::int64_t bytes = 0;
  int side_dropped = 0;
  std::string error;
};

// The outbox of one box. Its durable steps count as kill points of the
// crash tests' DEPTRACK_FAULT_KILL_AT (files::FaultStep).
class Outbox {
 public:
  // Opens (creating) the state in options.dir and takes its lock; throws
  // ConfigError when the options are bad or another process holds the lock
  // (naming its pid), InputError when the state cannot be opened.
  Outbox(OutboxOptions options, Credentials credentials);
  ~Outbox();  // stops the worker when running
  Outbox(const Outbox&) = delete;
  Outbox& operator=(const Outbox&) = delete;

  // Records a finished departure folder (idempotent). Durable on return.
  void Add(const std::string& folder);
  // Adds the departures of departures_dir the state does not know; returns
  // how many.
  int Scan();

  // One pass: zip what is due (`force`: whatever is pending), upload what
  // is ready and due (`force`: ignoring backoff), make room. Returns the
  // number of archives confirmed.
  int Step(bool force);
  // The worker thread: Step() whenever something is due, until Stop(),
  // which abandons an upload in progress (retried at the next Start or
  // Step) and returns within about a second.
  void Start();
  void Stop();
  void Wake();

  nlohmann::ordered_json Status() const;  // backlog, last success, last error, disk
  std::vector<ArchiveInfo> Archives() const;
  std::vector<DepartureInfo> Departures() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The status of an outbox another process may hold (read-only).
nlohmann::ordered_json ReadStatus(const OutboxOptions& options);
// Its archives and departures ({"archives": [...], "departures": [...]}).
nlohmann::ordered_json ListState(const OutboxOptions& options);
// Asks the process holding the outbox to flush (it sees it within a second).
void RequestFlush(const OutboxOptions& options);

}  // namespace deptrack::outbox

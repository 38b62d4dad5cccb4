// The outbox's options and credentials: checked before anything starts.

#include <fmt/format.h>
#include <sys/stat.h>
#include <toml++/toml.h>

#include <cerrno>
#include <cstring>

#include "core/toml_reader.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/outbox/outbox.hpp"

namespace deptrack::outbox {

void CheckOptions(const OutboxOptions& o) {
  const auto fail = [](const std::string& key, const std::string& what) {
    throw ConfigError(fmt::format("[outbox]: key '{}' {}", key, what));
  };
  const auto& s = o.server;
  if (s.url.empty()) fail("url", "is missing (ftps://, sftp:// or ftp:// and the server's folder)");
  if (s.url.find('@') != std::string::npos &&
      s.url.find('@') < s.url.find('/', s.url.find("://") + 3))
    fail("url", fmt::format("= \"{}\" holds a user name: credentials go in the credentials file",
                            RedactUrl(s.url)));
  if (s.url.back() != '/')
    fail("url", fmt::format("= \"{}\" must name a folder (end with '/')", RedactUrl(s.url)));
  if (s.scheme == Scheme::kFtp && !s.allow_plain_ftp)
    fail("url",
         "is plain ftp://, which sends the password in clear: use ftps:// (explicit TLS), "
         "or set allow_plain_ftp = true");
  if (s.scheme == Scheme::kSftp && s.known_hosts.empty() && s.host_key_sha256.empty())
    fail("host_key_sha256",
         "or known_hosts is needed for sftp://: the server's host key must be pinned");
  if (s.credentials_file.empty())
    fail("credentials", "is missing (the file with user and password)");
  if (o.dir.empty()) fail("dir", "is missing");
  if (o.departures_dir.empty()) fail("departures", "is missing");
  if (o.box.empty() || o.box.find_first_of("/\\ _") != std::string::npos)
    fail("box", fmt::format("= \"{}\" must be a name without '/', '_' or spaces", o.box));
  if (o.batch_departures < 1 || o.batch_departures > 10000)
    fail("batch_departures", "must be from 1 to 10000");
  const auto positive = [&](const char* key, double v) {
    if (!(v > 0)) fail(key, fmt::format("= {} must be positive", v));
  };
  positive("batch_max_wait_s", o.batch_max_wait_s);
  positive("backoff_initial_s", o.backoff_initial_s);
  positive("backoff_max_s", o.backoff_max_s);
  positive("connect_timeout_s", s.connect_timeout_s);
  positive("low_speed_time_s", s.low_speed_time_s);
  positive("attempt_timeout_s", s.attempt_timeout_s);
  if (s.low_speed_bytes_per_s < 1) fail("low_speed_bytes_per_s", "must be at least 1");
  if (o.backoff_max_s < o.backoff_initial_s)
    fail("backoff_max_s", "must be at least backoff_initial_s");
  if (o.quota_bytes < 0) fail("quota_mib", "must not be negative");
  if (!(o.warn_fraction > 0 && o.warn_fraction <= 1)) fail("warn_fraction", "must be in (0, 1]");
  if (o.min_free_bytes < 0) fail("min_free_mib", "must not be negative");
}

Credentials ReadCredentials(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0)
    throw ConfigError(
        fmt::format("credentials file {}: cannot read it: {}", path, std::strerror(errno)));
  if (!S_ISREG(st.st_mode))
    throw ConfigError(fmt::format("credentials file {}: is not a regular file", path));
  if ((st.st_mode & 077) != 0)
    throw ConfigError(fmt::format(
        "credentials file {}: has mode {:04o}, open to group or others; it must be readable "
        "only by the service (chmod 600 {})",
        path, st.st_mode & 07777, path));
  const std::string text =
      files::ReadTextFile(path, "credentials file", 64 << 10, files::Kind::kConfig);
  toml::table doc;
  try {
    doc = toml::parse(text, path);
  } catch (const toml::parse_error& e) {
    // toml++'s message may quote the offending line, which may hold the
    // password: only the place is given.
    throw ConfigError(
        fmt::format("credentials file {}: not valid TOML at line {}", path, e.source().begin.line));
  }
  TomlOptionReader r(doc, path, "credentials");
  Credentials c;
  r.ReadString("user", c.user);
  r.ReadString("password", c.password);
  r.ReadString("private_key", c.private_key);
  r.ReadString("public_key", c.public_key);
  r.ReadString("key_passphrase", c.key_passphrase);
  r.RejectUnknown();
  if (c.user.empty())
    throw ConfigError(fmt::format("credentials file {}: 'user' is missing", path));
  if (c.password.empty() && c.private_key.empty())
    throw ConfigError(fmt::format("credentials file {}: needs 'password' or 'private_key'", path));
  c.private_key = files::ResolveFrom(path, c.private_key);
  c.public_key = files::ResolveFrom(path, c.public_key);
  return c;
}

}  // namespace deptrack::outbox

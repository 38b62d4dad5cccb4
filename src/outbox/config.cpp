#include "outbox/config.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <filesystem>

#include "core/toml_reader.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"

namespace deptrack::outbox {
namespace {

namespace fs = std::filesystem;

std::string HostName() {
  char name[256] = {};
  if (::gethostname(name, sizeof name - 1) != 0 || name[0] == '\0') return "box";
  std::string s(name);
  for (char& ch : s)
    if (ch == '_' || ch == '/' || ch == ' ' || ch == '\\') ch = '-';
  return s;
}

}  // namespace

OutboxOptions ReadOutboxTable(const toml::table& table, const std::string& file,
                              const std::string& data_dir, toml::table& echo) {
  TomlOptionReader r(table, file, "outbox");
  r.EchoTo(&echo);
  OutboxOptions o;
  auto& s = o.server;
  r.String("url", s.url);
  r.Bool("allow_plain_ftp", s.allow_plain_ftp);
  r.String("credentials", s.credentials_file);
  r.String("ca_file", s.ca_file);
  r.Bool("ftps_tls13", s.ftps_tls13);
  r.String("known_hosts", s.known_hosts);
  r.String("host_key_sha256", s.host_key_sha256);
  r.Number("connect_timeout_s", s.connect_timeout_s);
  r.Number("low_speed_time_s", s.low_speed_time_s);
  r.Int("low_speed_bytes_per_s", s.low_speed_bytes_per_s);
  r.Number("attempt_timeout_s", s.attempt_timeout_s);
  r.Bool("verify_download", s.verify_download);
  double max_send_kib_s = 0;
  r.Number("max_upload_kib_s", max_send_kib_s);
  if (max_send_kib_s < 0)
    r.FailAt("max_upload_kib_s", "key 'max_upload_kib_s' must not be negative");
  s.max_send_bytes_per_s = static_cast<std::int64_t>(max_send_kib_s * 1024);
  o.box = HostName();
  r.String("box", o.box);
  r.String("departures", o.departures_dir);
  r.String("dir", o.dir);
  r.Int("batch_departures", o.batch_departures);
  r.Number("batch_max_wait_s", o.batch_max_wait_s);
  r.Number("backoff_initial_s", o.backoff_initial_s);
  r.Number("backoff_max_s", o.backoff_max_s);
  double quota_mib = 0, min_free_mib = static_cast<double>(o.min_free_bytes >> 20);
  r.Number("quota_mib", quota_mib);
  r.Number("warn_fraction", o.warn_fraction);
  r.Number("min_free_mib", min_free_mib);
  r.RejectUnknown();
  o.quota_bytes = static_cast<std::int64_t>(quota_mib * 1048576.0);
  o.min_free_bytes = static_cast<std::int64_t>(min_free_mib * 1048576.0);
  if (s.url.rfind("sftp://", 0) == 0)
    s.scheme = Scheme::kSftp;
  else if (s.url.rfind("ftps://", 0) == 0)
    s.scheme = Scheme::kFtps;
  else if (s.url.rfind("ftp://", 0) == 0)
    s.scheme = Scheme::kFtp;
  else if (!s.url.empty())
    r.FailAt("url", fmt::format("key 'url' = \"{}\": unknown scheme (ftps://, sftp:// or ftp://)",
                                RedactUrl(s.url)));
  if (o.departures_dir.empty() && !data_dir.empty()) o.departures_dir = data_dir + "/departures";
  if (o.dir.empty() && !data_dir.empty()) o.dir = data_dir + "/outbox";
  s.credentials_file = files::ResolveFrom(file, s.credentials_file);
  s.ca_file = files::ResolveFrom(file, s.ca_file);
  s.known_hosts = files::ResolveFrom(file, s.known_hosts);
  o.departures_dir = files::ResolveFrom(file, o.departures_dir);
  o.dir = files::ResolveFrom(file, o.dir);
  try {
    CheckOptions(o);
  } catch (const ConfigError& e) {
    // At the key's line where the message names one.
    const std::string m = e.what();
    const auto q = m.find("key '");
    const std::string key =
        q == std::string::npos ? "" : m.substr(q + 5, m.find('\'', q + 5) - q - 5);
    r.FailAt(key, m.substr(m.find(": ") + 2));
  }
  echo.insert_or_assign("url", RedactUrl(s.url));
  echo.insert_or_assign("credentials", s.credentials_file);
  echo.insert_or_assign("departures", o.departures_dir);
  echo.insert_or_assign("dir", o.dir);
  return o;
}

OutboxOptions LoadOutboxOptions(const std::string& path) {
  const std::string text =
      files::ReadTextFile(path, "configuration file", files::kMaxConfigBytes, files::Kind::kConfig);
  const toml::table doc = ParseTomlConfig(text, path);
  const toml::node* out = doc.get("outbox");
  if (out == nullptr || !out->is_table())
    throw ConfigError(fmt::format("{}: no [outbox] table", path));
  std::string data_dir;
  if (const auto* svc = doc.get("service"); svc != nullptr && svc->is_table())
    if (const auto* d = svc->as_table()->get("data_dir"); d != nullptr && d->is_string())
      data_dir = files::ResolveFrom(path, d->as_string()->get());
  toml::table echo;
  return ReadOutboxTable(*out->as_table(), path, data_dir, echo);
}

}  // namespace deptrack::outbox

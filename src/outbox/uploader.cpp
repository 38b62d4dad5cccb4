// The outbox's uploads (libcurl): one handle an attempt, so the attempt's
// requests share one connection; every request has the attempt's deadline.

#include <curl/curl.h>
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <mutex>
#include <optional>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/core/hash.hpp"
#include "deptrack/outbox/outbox.hpp"

namespace deptrack::outbox {
namespace {

using Steady = std::chrono::steady_clock;

void GlobalInit() {
  static std::once_flag once;
  std::call_once(once, [] { curl_global_init(CURL_GLOBAL_DEFAULT); });
}

// The folder part of the URL, as the server's commands take it: FTP paths
// are relative to the login folder ("" for the URL's root), SFTP paths are
// absolute.
std::string RemoteFolder(const std::string& url, Scheme scheme) {
  const auto host_start = url.find("://") + 3;
  const auto path_start = url.find('/', host_start);
  std::string path = url.substr(path_start);  // "/dir/", ends with '/'
  if (scheme != Scheme::kSftp) path.erase(0, 1);
  char* unescaped = curl_unescape(path.c_str(), static_cast<int>(path.size()));
  std::string out = unescaped != nullptr ? unescaped : path;
  curl_free(unescaped);
  return out;
}

// What curl is given as the URL: ftps:// means explicit TLS here, which is
// curl's ftp:// with TLS required.
std::string CurlUrl(const ServerOptions& s) {
  if (s.scheme == Scheme::kFtps) return "ftp://" + s.url.substr(s.url.find("://") + 3);
  return s.url;
}

struct Body {
  std::FILE* file = nullptr;
  std::string_view memory;
  std::int64_t size = 0;
  std::int64_t sent = 0;
  bool half_stepped = false;
};

size_t ReadBody(char* buffer, size_t size, size_t count, void* user) {
  auto* b = static_cast<Body*>(user);
  const std::size_t want = size * count;
  std::size_t n = 0;
  if (b->file != nullptr) {
    n = std::fread(buffer, 1, want, b->file);
    if (n == 0 && std::ferror(b->file)) return CURL_READFUNC_ABORT;
  } else {
    n = std::min(want, b->memory.size() - static_cast<std::size_t>(b->sent));
    std::copy_n(b->memory.data() + b->sent, n, buffer);
  }
  b->sent += static_cast<std::int64_t>(n);
  if (!b->half_stepped && b->sent * 2 >= b->size) {
    b->half_stepped = true;
    files::FaultStep();  // a kill point in the middle of an upload
  }
  return n;
}

size_t Discard(char*, size_t size, size_t count, void*) { return size * count; }

size_t WriteString(char* data, size_t size, size_t count, void* user) {
  auto* s = static_cast<std::string*>(user);
  if (s->size() > (16u << 20)) return 0;
  s->append(data, size * count);
  return size * count;
}

size_t WriteHash(char* data, size_t size, size_t count, void* user) {
  static_cast<hash::Sha256*>(user)->Update(data, size * count);
  return size * count;
}

}  // namespace

struct Uploader::Impl {
  ServerOptions s;
  Credentials c;
  std::atomic<bool> cancel{false};
  CURL* curl = nullptr;
  Steady::time_point deadline;
  std::string folder;  // RemoteFolder
  char errbuf[CURL_ERROR_SIZE] = {};

  // Scrubs anything a credential could be in out of a message.
  std::string Clean(std::string m) const {
    for (const std::string* secret : {&c.password, &c.key_passphrase}) {
      if (secret->size() < 3) continue;
      for (auto p = m.find(*secret); p != std::string::npos; p = m.find(*secret))
        m.replace(p, secret->size(), "***");
    }
    return m;
  }

  static int Progress(void* user, curl_off_t, curl_off_t, curl_off_t, curl_off_t) {
    auto* self = static_cast<Impl*>(user);
    return (self->cancel.load() || Steady::now() > self->deadline) ? 1 : 0;
  }

  // A request on the attempt's handle: options reset, then the common ones.
  void Prepare(const std::string& url) {
    curl_easy_reset(curl);
    curl_easy_setopt(curl, CURLOPT_URL, url.c_str());
    curl_easy_setopt(curl, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(curl, CURLOPT_ERRORBUFFER, errbuf);
    // Nothing a request answers goes to standard output.
    curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, &Discard);
    curl_easy_setopt(curl, CURLOPT_HEADERFUNCTION, &Discard);
    errbuf[0] = '\0';
    curl_easy_setopt(curl, CURLOPT_USERNAME, c.user.c_str());
    if (!c.password.empty()) curl_easy_setopt(curl, CURLOPT_PASSWORD, c.password.c_str());
    curl_easy_setopt(curl, CURLOPT_CONNECTTIMEOUT_MS,
                     static_cast<long>(s.connect_timeout_s * 1000));
    curl_easy_setopt(curl, CURLOPT_LOW_SPEED_LIMIT, static_cast<long>(s.low_speed_bytes_per_s));
    curl_easy_setopt(curl, CURLOPT_LOW_SPEED_TIME,
                     static_cast<long>(std::max(1.0, s.low_speed_time_s)));
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Steady::now());
    curl_easy_setopt(curl, CURLOPT_TIMEOUT_MS,
                     static_cast<long>(std::max<std::int64_t>(1, left.count())));
    curl_easy_setopt(curl, CURLOPT_TCP_KEEPALIVE, 1L);
    curl_easy_setopt(curl, CURLOPT_TCP_KEEPIDLE, 30L);
    curl_easy_setopt(curl, CURLOPT_TCP_KEEPINTVL, 10L);
    curl_easy_setopt(curl, CURLOPT_NOPROGRESS, 0L);
    curl_easy_setopt(curl, CURLOPT_XFERINFOFUNCTION, &Impl::Progress);
    curl_easy_setopt(curl, CURLOPT_XFERINFODATA, this);
    // The server's folder is made when it is not there (FTP and SFTP).
    curl_easy_setopt(curl, CURLOPT_FTP_CREATE_MISSING_DIRS,
                     static_cast<long>(CURLFTP_CREATE_DIR_RETRY));
    if (s.scheme == Scheme::kSftp) {
      long auth = 0;
      if (!c.private_key.empty()) {
        auth |= CURLSSH_AUTH_PUBLICKEY;
        curl_easy_setopt(curl, CURLOPT_SSH_PRIVATE_KEYFILE, c.private_key.c_str());
        if (!c.public_key.empty())
          curl_easy_setopt(curl, CURLOPT_SSH_PUBLIC_KEYFILE, c.public_key.c_str());
        if (!c.key_passphrase.empty())
          curl_easy_setopt(curl, CURLOPT_KEYPASSWD, c.key_passphrase.c_str());
      }
      if (!c.password.empty()) auth |= CURLSSH_AUTH_PASSWORD;
      curl_easy_setopt(curl, CURLOPT_SSH_AUTH_TYPES, auth);
      if (!s.host_key_sha256.empty())
        curl_easy_setopt(curl, CURLOPT_SSH_HOST_PUBLIC_KEY_SHA256, s.host_key_sha256.c_str());
      if (!s.known_hosts.empty())
        curl_easy_setopt(curl, CURLOPT_SSH_KNOWNHOSTS, s.known_hosts.c_str());
    } else {
      if (s.scheme == Scheme::kFtps) {
        curl_easy_setopt(curl, CURLOPT_USE_SSL, static_cast<long>(CURLUSESSL_ALL));
        // libcurl 7.88 loses the end of FTPS uploads over TLS 1.3 (the
        // server sees the data connection close early: "426"); TLS 1.2
        // unless the configuration allows 1.3.
        const long max_version = s.ftps_tls13 ? static_cast<long>(CURL_SSLVERSION_MAX_DEFAULT)
                                              : static_cast<long>(CURL_SSLVERSION_MAX_TLSv1_2);
        curl_easy_setopt(curl, CURLOPT_SSLVERSION,
                         static_cast<long>(CURL_SSLVERSION_TLSv1_2) | max_version);
        if (!s.ca_file.empty()) curl_easy_setopt(curl, CURLOPT_CAINFO, s.ca_file.c_str());
      }
      curl_easy_setopt(curl, CURLOPT_FTP_RESPONSE_TIMEOUT,
                       static_cast<long>(std::max(1.0, s.low_speed_time_s)));
    }
  }

  std::string Describe(CURLcode rc, const std::string& what) {
    long response = 0;
    curl_easy_getinfo(curl, CURLINFO_RESPONSE_CODE, &response);
    std::string m = fmt::format("{} on {}: {}", what, RedactUrl(s.url),
                                errbuf[0] != '\0' ? errbuf : curl_easy_strerror(rc));
    if (rc == CURLE_ABORTED_BY_CALLBACK)
      m = fmt::format(
          "{} on {}: {}", what, RedactUrl(s.url),
          cancel.load() ? "abandoned (stop requested)" : "abandoned at the attempt's deadline");
    if (response > 0) m += fmt::format(" (server said {})", response);
    while (!m.empty() && (m.back() == '\n' || m.back() == '\r')) m.pop_back();
    return Clean(m);
  }

  std::string FileUrl(const std::string& name) const { return CurlUrl(s) + name; }

  // The remote file's size; nullopt when it is not there. Throws
  // InputError for any other failure.
  std::optional<std::int64_t> RemoteSize(const std::string& name) {
    Prepare(FileUrl(name));
    curl_easy_setopt(curl, CURLOPT_NOBODY, 1L);
    curl_easy_setopt(curl, CURLOPT_FILETIME, 1L);
    const CURLcode rc = curl_easy_perform(curl);
    NoteEntryPath();
    if (rc == CURLE_REMOTE_FILE_NOT_FOUND || rc == CURLE_FTP_COULDNT_RETR_FILE) return std::nullopt;
    if (rc != CURLE_OK) throw InputError(Describe(rc, "asking the size of " + name));
    curl_off_t size = -1;
    curl_easy_getinfo(curl, CURLINFO_CONTENT_LENGTH_DOWNLOAD_T, &size);
    if (size < 0)
      throw InputError(
          fmt::format("{}: the server did not tell the size of {}", RedactUrl(s.url), name));
    return static_cast<std::int64_t>(size);
  }

  // Server commands (rename, delete) after login; false when the server
  // refused one (the message in *error).
  bool Commands(const std::vector<std::string>& commands, std::string* error) {
    Prepare(CurlUrl(s));
    curl_slist* list = nullptr;
    for (const auto& cmd : commands) list = curl_slist_append(list, cmd.c_str());
    curl_easy_setopt(curl, CURLOPT_QUOTE, list);
    curl_easy_setopt(curl, CURLOPT_NOBODY, 1L);
    const CURLcode rc = curl_easy_perform(curl);
    curl_slist_free_all(list);
    if (rc == CURLE_QUOTE_ERROR) {
      if (error) *error = Describe(rc, commands.front());
      return false;
    }
    if (rc != CURLE_OK) throw InputError(Describe(rc, commands.front()));
    return true;
  }

  // FTP: the folder the server put the login in (its PWD), once known.
  // libcurl sends the commands before it changes folder, in whatever folder
  // a reused connection is in: their paths are made absolute from this.
  std::string entry_path;
  void NoteEntryPath() {
    if (s.scheme == Scheme::kSftp || !entry_path.empty()) return;
    const char* p = nullptr;
    if (curl_easy_getinfo(curl, CURLINFO_FTP_ENTRY_PATH, &p) == CURLE_OK && p != nullptr && *p)
      entry_path = p;
  }
  std::string Remote(const std::string& name) const {
    if (s.scheme == Scheme::kSftp || entry_path.empty()) return folder + name;
    return entry_path + (entry_path.back() == '/' ? "" : "/") + folder + name;
  }

  std::vector<std::string> RenameCommands(const std::string& from, const std::string& to) const {
    if (s.scheme == Scheme::kSftp)
      return {fmt::format("rename \"{}\" \"{}\"", Remote(from), Remote(to))};
    return {"RNFR " + Remote(from), "RNTO " + Remote(to)};
  }
  std::string DeleteCommand(const std::string& name) const {
    if (s.scheme == Scheme::kSftp) return fmt::format("rm \"{}\"", Remote(name));
    return "DELE " + Remote(name);
  }

  void Put(const std::string& name, Body& body) {
    Prepare(FileUrl(name));
    curl_easy_setopt(curl, CURLOPT_UPLOAD, 1L);
    curl_easy_setopt(curl, CURLOPT_READFUNCTION, &ReadBody);
    curl_easy_setopt(curl, CURLOPT_READDATA, &body);
    curl_easy_setopt(curl, CURLOPT_INFILESIZE_LARGE, static_cast<curl_off_t>(body.size));
    if (s.max_send_bytes_per_s > 0)
      curl_easy_setopt(curl, CURLOPT_MAX_SEND_SPEED_LARGE,
                       static_cast<curl_off_t>(s.max_send_bytes_per_s));
    const CURLcode rc = curl_easy_perform(curl);
    if (rc != CURLE_OK) throw InputError(Describe(rc, "uploading " + name));
  }

  // The remote file's bytes, to `write(data, size, count, sink)`.
  void Fetch(const std::string& name, curl_write_callback write, void* sink) {
    Prepare(FileUrl(name));
    curl_easy_setopt(curl, CURLOPT_WRITEFUNCTION, write);
    curl_easy_setopt(curl, CURLOPT_WRITEDATA, sink);
    const CURLcode rc = curl_easy_perform(curl);
    if (rc != CURLE_OK) throw InputError(Describe(rc, "reading back " + name));
  }
  std::string RemoteHash(const std::string& name) {
    hash::Sha256 digest;
    Fetch(name, &WriteHash, &digest);
    return digest.Hex();
  }
  std::string Get(const std::string& name) {
    std::string out;
    Fetch(name, &WriteString, &out);
    return out;
  }

  // One file to its final name, confirmed by size: `.part` first, then the
  // rename. Returns whether the final name was already complete.
  bool Place(const std::string& name, Body& body) {
    if (const auto there = RemoteSize(name)) {
      if (*there == body.size) return true;
      std::string refused;
      if (!Commands({DeleteCommand(name)}, &refused)) throw InputError(refused);
    }
    const std::string part = name + ".part";
    files::FaultStep();
    Put(part, body);
    files::FaultStep();
    const auto got = RemoteSize(part);
    if (!got || *got != body.size)
      throw InputError(
          fmt::format("{}: the server holds {} of {} bytes of {} after the upload (truncated)",
                      RedactUrl(s.url), got ? *got : 0, body.size, part));
    std::string refused;
    if (!Commands(RenameCommands(part, name), &refused)) {
      // SFTP refuses a rename onto an existing file: a complete one there
      // (another attempt's, after a crash) is as good.
      const auto final_size = RemoteSize(name);
      if (!final_size || *final_size != body.size) throw InputError(refused);
      std::string ignored;
      Commands({DeleteCommand(part)}, &ignored);
    }
    files::FaultStep();
    const auto placed = RemoteSize(name);
    if (!placed || *placed != body.size)
      throw InputError(fmt::format("{}: {} has {} bytes on the server after the rename, not {}",
                                   RedactUrl(s.url), name, placed ? *placed : 0, body.size));
    return false;
  }
};

Uploader::Uploader(ServerOptions server, Credentials credentials)
    : impl_(std::make_unique<Impl>()) {
  GlobalInit();
  impl_->s = std::move(server);
  impl_->c = std::move(credentials);
  impl_->folder = RemoteFolder(impl_->s.url, impl_->s.scheme);
}

Uploader::~Uploader() {
  if (impl_->curl != nullptr) curl_easy_cleanup(impl_->curl);
}

void Uploader::Cancel() { impl_->cancel = true; }
void Uploader::Resume() { impl_->cancel = false; }

UploadResult Uploader::Upload(const std::string& local, const std::string& name,
                              const std::string& sha256, std::int64_t bytes) {
  UploadResult result;
  Impl& m = *impl_;
  if (m.cancel.load()) {
    result.error = "abandoned (stop requested)";
    return result;
  }
  m.deadline = Steady::now() +
               std::chrono::milliseconds(static_cast<std::int64_t>(m.s.attempt_timeout_s * 1000));
  if (m.curl == nullptr) m.curl = curl_easy_init();
  if (m.curl == nullptr) {
    result.error = "libcurl could not make a handle";
    return result;
  }
  std::FILE* f = std::fopen(local.c_str(), "rb");
  if (f == nullptr) {
    result.error = fmt::format("{}: cannot open the archive to upload", local);
    return result;
  }
  try {
    Body archive{f, {}, bytes};
    result.already_there = m.Place(name, archive);
    result.bytes_sent = archive.sent;
    std::fclose(f);
    f = nullptr;
    // The checksum file beside it, in sha256sum's format, read back.
    const std::string line = fmt::format("{}  {}\n", sha256, name);
    Body sum{nullptr, line, static_cast<std::int64_t>(line.size())};
    m.Place(name + ".sha256", sum);
    const std::string back = m.Get(name + ".sha256");
    if (back != line)
      throw InputError(fmt::format("{}: {}.sha256 reads back different from what was sent",
                                   RedactUrl(m.s.url), name));
    if (m.s.verify_download) {
      if (m.RemoteHash(name) != sha256)
        throw InputError(
            fmt::format("{}: {} reads back with another SHA-256", RedactUrl(m.s.url), name));
    }
    result.ok = true;
  } catch (const InputError& e) {
    if (f != nullptr) std::fclose(f);
    result.error = m.Clean(e.what());
    // A connection left in an unknown state is not reused.
    curl_easy_cleanup(m.curl);
    m.curl = nullptr;
  }
  return result;
}

}  // namespace deptrack::outbox

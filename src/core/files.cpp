#include "deptrack/core/files.hpp"

#include <fcntl.h>
#include <fmt/core.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "deptrack/core/error.hpp"

namespace deptrack::files {
namespace {

namespace fs = std::filesystem;

std::atomic<std::int64_t> g_steps{0};

std::int64_t KillAt() {
  static const std::int64_t kill_at = [] {
    const char* env = std::getenv("DEPTRACK_FAULT_KILL_AT");
    if (env == nullptr || *env == '\0') return std::int64_t{0};
    char* end = nullptr;
    const long long v = std::strtoll(env, &end, 10);
    return (end != nullptr && *end == '\0' && v > 0) ? static_cast<std::int64_t>(v)
                                                     : std::int64_t{0};
  }();
  return kill_at;
}

// One durable-write step; the test hook's kill point.
void Step() {
  const std::int64_t n = ++g_steps;
  if (n == KillAt()) std::raise(SIGKILL);
}

[[noreturn]] void Fail(Kind kind, const std::string& message) {
  if (kind == Kind::kConfig) throw ConfigError(message);
  throw InputError(message);
}

std::string Errno() { return std::strerror(errno); }

// Writes all of [data, data+size) to fd; false on error (errno set).
bool WriteAll(int fd, const char* data, std::size_t size) {
  while (size > 0) {
    const ssize_t n = ::write(fd, data, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    data += n;
    size -= static_cast<std::size_t>(n);
  }
  return true;
}

bool SyncDirectoryOk(const std::string& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return false;
  const bool ok = ::fsync(fd) == 0 || errno == EINVAL;  // some filesystems cannot sync folders
  ::close(fd);
  return ok;
}

// The commit of an atomic write: the finished temporary (a file or a
// folder) renamed onto its name, then the folder that holds it flushed.
void RenameIntoPlace(const std::string& temp, const std::string& path, const char* what) {
  if (::rename(temp.c_str(), path.c_str()) != 0) {
    const std::string reason = Errno();
    throw InputError(
        fmt::format("{}: cannot move the finished {} into place ({})", path, what, reason));
  }
}

void SyncParentOf(const std::string& path) {
  if (!SyncDirectoryOk(ParentDirectory(path))) {
    const std::string reason = Errno();
    throw InputError(fmt::format("{}: cannot sync its folder ({})", path, reason));
  }
}

struct Identity {
  dev_t dev;
  ino_t ino;
};

std::optional<Identity> Identify(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return std::nullopt;
  return Identity{st.st_dev, st.st_ino};
}

// For a path that does not exist yet: its folder's real path + its name.
std::string WouldBe(const std::string& path) {
  std::error_code ec;
  const fs::path p(path);
  const fs::path parent = fs::weakly_canonical(p.parent_path().empty() ? "." : p.parent_path(), ec);
  return (parent / p.filename()).lexically_normal().string();
}

// The process's umask, read without changing it (umask(2) can only be read
// by setting it, which would race with other threads creating files).
mode_t CurrentUmask() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("Umask:", 0) == 0)
      return static_cast<mode_t>(std::strtol(line.c_str() + 6, nullptr, 8));
  }
  return 022;
}

}  // namespace

std::string_view StripBom(std::string_view text) {
  if (text.size() >= 3 && static_cast<unsigned char>(text[0]) == 0xEF &&
      static_cast<unsigned char>(text[1]) == 0xBB && static_cast<unsigned char>(text[2]) == 0xBF)
    text.remove_prefix(3);
  return text;
}

std::string ReadTextFile(const std::string& path, std::string_view what, std::size_t max_bytes,
                         Kind kind) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0)
    Fail(kind, fmt::format("{}: cannot open {} ({})", path, what, Errno()));
  if (S_ISDIR(st.st_mode)) Fail(kind, fmt::format("{}: is a directory, not a {}", path, what));
  if (!S_ISREG(st.st_mode))
    Fail(kind, fmt::format("{}: is a device or special file, not a {}", path, what));
  if (static_cast<std::uintmax_t>(st.st_size) > max_bytes)
    Fail(kind, fmt::format("{}: {} bytes, more than the {} bytes a {} may have", path, st.st_size,
                           max_bytes, what));
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail(kind, fmt::format("{}: cannot open {} ({})", path, what, Errno()));
  std::string text;
  text.resize(static_cast<std::size_t>(st.st_size));
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  if (in.bad()) Fail(kind, fmt::format("{}: read error in {}", path, what));
  text.resize(static_cast<std::size_t>(in.gcount()));
  const std::string_view body = StripBom(text);
  if (body.size() != text.size()) text.erase(0, text.size() - body.size());
  return text;
}

std::string ParentDirectory(const std::string& path) {
  const fs::path parent = fs::path(path).parent_path();
  return parent.empty() ? std::string(".") : parent.string();
}

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)) {
  const fs::path p(path_);
  const std::string ext = p.extension().string();
  std::string templ =
      (fs::path(ParentDirectory(path_)) / ("." + p.stem().string() + ".tmp-XXXXXX")).string() + ext;
  const int fd = ::mkstemps(templ.data(), static_cast<int>(ext.size()));
  if (fd < 0)
    throw InputError(
        fmt::format("{}: cannot create a temporary file beside it ({})", path_, Errno()));
  // mkstemps makes the file private (0600); an output gets the permissions
  // any new file of this process gets.
  static const mode_t mode = 0666 & ~CurrentUmask();
  ::fchmod(fd, mode);
  ::close(fd);
  temp_path_ = templ;
  Step();
}

AtomicFile::~AtomicFile() {
  if (!committed_ && !temp_path_.empty()) ::unlink(temp_path_.c_str());
}

void AtomicFile::Commit() { CommitText(buffer_.view()); }

void AtomicFile::CommitText(std::string_view text) {
  if (committed_) return;
  const int fd = ::open(temp_path_.c_str(), O_WRONLY | O_APPEND | O_CLOEXEC);
  const auto fail = [&](const char* step) {
    const std::string reason = Errno();
    if (fd >= 0) ::close(fd);
    throw InputError(fmt::format("{}: cannot write ({}: {})", path_, step, reason));
  };
  if (fd < 0) fail("open");
  const std::size_t half = text.size() / 2;
  if (!WriteAll(fd, text.data(), half)) fail("write");
  Step();
  if (!WriteAll(fd, text.data() + half, text.size() - half)) fail("write");
  Step();
  if (::fsync(fd) != 0) fail("fsync");
  if (::close(fd) != 0) {
    const std::string reason = Errno();
    throw InputError(fmt::format("{}: cannot write (close: {})", path_, reason));
  }
  Step();
  RenameIntoPlace(temp_path_, path_, "file");
  committed_ = true;
  Step();
  SyncParentOf(path_);
  Step();
}

void WriteFileAtomically(const std::string& path, std::string_view content) {
  AtomicFile file(path);
  file.CommitText(content);  // straight from the caller's text, not copied into out()
}

namespace {
constexpr std::string_view kPartialMark = ".partial-";
}  // namespace

AtomicDirectory::AtomicDirectory(std::string path) : path_(std::move(path)) {
  while (!path_.empty() && path_.back() == '/') path_.pop_back();
  const fs::path p(path_);
  const std::string parent = ParentDirectory(path_);
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec)
    throw InputError(
        fmt::format("{}: cannot create its folder {} ({})", path_, parent, ec.message()));
  std::string templ =
      (fs::path(parent) / ("." + p.filename().string() + std::string(kPartialMark) + "XXXXXX"))
          .string();
  if (::mkdtemp(templ.data()) == nullptr)
    throw InputError(
        fmt::format("{}: cannot create a temporary folder beside it ({})", path_, Errno()));
  // mkdtemp makes the folder private (0700); a departure gets the
  // permissions any new folder of this process gets.
  static const mode_t mode = 0777 & ~CurrentUmask();
  ::chmod(templ.c_str(), mode);
  temp_path_ = templ;
  Step();
}

AtomicDirectory::~AtomicDirectory() {
  if (committed_ || temp_path_.empty()) return;
  std::error_code ec;
  fs::remove_all(temp_path_, ec);
}

std::string AtomicDirectory::File(std::string_view name) const {
  return temp_path_ + "/" + std::string(name);
}

void AtomicDirectory::Commit() {
  if (committed_) return;
  if (!SyncDirectoryOk(temp_path_))
    throw InputError(fmt::format("{}: cannot sync its files ({})", path_, Errno()));
  Step();
  std::error_code ec;
  if (fs::exists(path_, ec))
    throw InputError(fmt::format("{}: already exists; a finished folder is never replaced", path_));
  RenameIntoPlace(temp_path_, path_, "folder");
  committed_ = true;
  Step();
  SyncParentOf(path_);
  Step();
}

int RemoveUnfinishedDirectories(const std::string& dir) {
  std::error_code ec;
  int removed = 0;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() > 1 && name[0] == '.' && name.find(kPartialMark) != std::string::npos &&
        it->is_directory(ec)) {
      std::error_code rm;
      fs::remove_all(it->path(), rm);
      removed += rm ? 0 : 1;
    }
  }
  return removed;
}

void RefuseOutputsOverInputs(const std::vector<NamedPath>& inputs,
                             const std::vector<NamedPath>& outputs) {
  for (size_t i = 0; i < outputs.size(); ++i) {
    const NamedPath& out = outputs[i];
    const auto out_id = Identify(out.path);
    if (out_id) {
      for (const NamedPath& in : inputs) {
        const auto in_id = Identify(in.path);
        if (in_id && in_id->dev == out_id->dev && in_id->ino == out_id->ino)
          throw ConfigError(
              fmt::format("{} '{}' is the same file as {} '{}': refusing to overwrite an input",
                          out.role, out.path, in.role, in.path));
      }
    }
    for (size_t j = 0; j < i; ++j) {
      const NamedPath& other = outputs[j];
      const auto other_id = Identify(other.path);
      const bool same = (out_id && other_id)
                            ? (out_id->dev == other_id->dev && out_id->ino == other_id->ino)
                            : WouldBe(out.path) == WouldBe(other.path);
      if (same)
        throw ConfigError(fmt::format("{} '{}' and {} '{}' are the same file", other.role,
                                      other.path, out.role, out.path));
    }
  }
}

void EnsureWritableDirectory(const std::string& dir, std::string_view role) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec)
    throw InputError(
        fmt::format("{} '{}': cannot create the output folder ({})", role, dir, ec.message()));
  if (!fs::is_directory(dir, ec))
    throw InputError(fmt::format("{} '{}': is not a folder", role, dir));
  std::string probe = (fs::path(dir) / ".deptrack-write-probe-XXXXXX").string();
  const int fd = ::mkstemp(probe.data());
  if (fd < 0)
    throw InputError(
        fmt::format("{} '{}': cannot write in the output folder ({})", role, dir, Errno()));
  ::close(fd);
  ::unlink(probe.c_str());
}

std::string ResolveFrom(const std::string& file, const std::string& path) {
  if (path.empty() || fs::path(path).is_absolute()) return path;
  return (fs::path(ParentDirectory(file)) / path).lexically_normal().string();
}

std::int64_t DurableWriteSteps() { return g_steps.load(); }

void FaultStep() { Step(); }

void SyncFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw InputError(path + ": cannot open to sync: " + Errno());
  const bool ok = ::fsync(fd) == 0;
  const std::string error = ok ? "" : Errno();
  ::close(fd);
  if (!ok) throw InputError(path + ": fsync failed: " + error);
}

void SyncDirectory(const std::string& dir) {
  if (!SyncDirectoryOk(dir)) throw InputError(dir + ": cannot sync the folder: " + Errno());
}

}  // namespace deptrack::files

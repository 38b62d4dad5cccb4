#include "archive/unpack.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>
#include <zip.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <vector>

#include "deptrack/core/error.hpp"

namespace deptrack::archive::detail {
namespace {

namespace fs = std::filesystem;

std::string LibzipMessage(int code) {
  zip_error_t e;
  zip_error_init_with_code(&e, code);
  std::string m = zip_error_strerror(&e);
  zip_error_fini(&e);
  return m;
}

// Writes one entry to `path`, counting the bytes against `budget`. Returns
// "" or why its data cannot be read.
std::string CopyEntry(zip_t* za, zip_uint64_t index, const std::string& path, std::uint64_t& budget,
                      const std::string& zip, const std::string& name) {
  zip_file_t* zf = zip_fopen_index(za, index, 0);
  if (zf == nullptr) return fmt::format("{}: cannot read: {}", name, zip_strerror(za));
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    zip_fclose(zf);
    throw InputError(
        fmt::format("{}: cannot unpack {} to {}: {}", zip, name, path, std::strerror(errno)));
  }
  std::vector<char> buf(1 << 16);
  std::string error;
  for (;;) {
    const zip_int64_t n = zip_fread(zf, buf.data(), buf.size());
    if (n == 0) break;
    if (n < 0) {
      error = fmt::format("{}: damaged in the archive: {}", name, zip_file_strerror(zf));
      break;
    }
    if (static_cast<std::uint64_t>(n) > budget) {
      zip_fclose(zf);
      ::close(fd);
      throw InputError(fmt::format("{}: unpacks to more than its limit (at {})", zip, name));
    }
    budget -= static_cast<std::uint64_t>(n);
    if (::write(fd, buf.data(), static_cast<std::size_t>(n)) != n) {
      const std::string why = std::strerror(errno);
      zip_fclose(zf);
      ::close(fd);
      throw InputError(fmt::format("{}: cannot unpack {} to {}: {}", zip, name, path, why));
    }
  }
  zip_fclose(zf);
  ::close(fd);
  if (!error.empty()) ::unlink(path.c_str());
  return error;
}

}  // namespace

bool SafeEntryName(const std::string& name, std::string* why) {
  const auto fail = [&](const char* m) {
    if (why != nullptr) *why = m;
    return false;
  };
  if (name.empty()) return fail("an empty name");
  if (name[0] == '/') return fail("an absolute path");
  if (name.find('\\') != std::string::npos) return fail("a backslash in the name");
  if (name.size() >= 2 && name[1] == ':') return fail("a drive letter");
  std::size_t pos = 0;
  const std::string body = name.back() == '/' ? name.substr(0, name.size() - 1) : name;
  while (pos <= body.size()) {
    std::size_t slash = body.find('/', pos);
    if (slash == std::string::npos) slash = body.size();
    const std::string part = body.substr(pos, slash - pos);
    if (part == "..") return fail("a '..' component");
    if (part == "." || part.empty()) return fail("an empty or '.' component");
    pos = slash + 1;
  }
  return true;
}

std::map<std::string, std::string> Unpack(const std::string& zip, const std::string& dest,
                                          const UnpackLimits& limits) {
  int code = 0;
  zip_t* za = zip_open(zip.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &code);
  if (za == nullptr)
    throw InputError(fmt::format("{}: not a readable zip archive (damaged or not a zip): {}", zip,
                                 LibzipMessage(code)));
  struct Discard {
    zip_t* za;
    ~Discard() { zip_discard(za); }
  } discard{za};
  const zip_int64_t n = zip_get_num_entries(za, 0);
  if (n < 0)
    throw InputError(fmt::format("{}: cannot list the archive: {}", zip, zip_strerror(za)));
  if (static_cast<std::uint64_t>(n) > limits.max_entries)
    throw InputError(
        fmt::format("{}: {} entries, more than the limit of {}", zip, n, limits.max_entries));
  // Every name and the declared sizes first: nothing is written from an
  // archive that is refused.
  struct Entry {
    zip_uint64_t index;
    std::string name;
  };
  std::vector<Entry> entries;
  std::uint64_t declared = 0;
  for (zip_int64_t i = 0; i < n; ++i) {
    zip_stat_t st;
    zip_stat_init(&st);
    if (zip_stat_index(za, static_cast<zip_uint64_t>(i), 0, &st) != 0 || st.name == nullptr)
      throw InputError(fmt::format("{}: entry {} unreadable: {}", zip, i, zip_strerror(za)));
    std::string name = st.name, why;
    if (!SafeEntryName(name, &why))
      throw InputError(fmt::format("{}: refused: entry '{}' has {}", zip, name, why));
    if ((st.valid & ZIP_STAT_SIZE) != 0) declared += st.size;
    if (declared > limits.max_bytes)
      throw InputError(
          fmt::format("{}: refused: it unpacks to more than {} bytes", zip, limits.max_bytes));
    entries.push_back({static_cast<zip_uint64_t>(i), std::move(name)});
  }
  std::map<std::string, std::string> damaged;
  std::uint64_t budget = limits.max_bytes;
  std::error_code ec;
  for (const Entry& e : entries) {
    const fs::path target = fs::path(dest) / e.name;
    if (e.name.back() == '/') {
      fs::create_directories(target, ec);
      if (ec) throw InputError(fmt::format("{}: cannot unpack {}: {}", zip, e.name, ec.message()));
      continue;
    }
    fs::create_directories(target.parent_path(), ec);
    if (ec) throw InputError(fmt::format("{}: cannot unpack {}: {}", zip, e.name, ec.message()));
    if (fs::exists(target, ec))
      throw InputError(fmt::format("{}: refused: entry '{}' is there twice", zip, e.name));
    const std::string error = CopyEntry(za, e.index, target.string(), budget, zip, e.name);
    if (!error.empty()) {
      const std::string top = e.name.substr(0, e.name.find('/'));
      damaged.emplace(top, error);
    }
  }
  return damaged;
}

}  // namespace deptrack::archive::detail

#include "outbox/archive.hpp"

#include <fmt/format.h>
#include <zip.h>

#include <algorithm>
#include <filesystem>
#include <memory>

#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/core/hash.hpp"

namespace deptrack::outbox {
namespace {

namespace fs = std::filesystem;

std::string ZipError(zip_t* za) { return zip_strerror(za); }

// Already-compressed files are stored; text is deflated.
bool Compressible(const std::string& name) {
  const auto ext = fs::path(name).extension().string();
  return ext != ".jpg" && ext != ".jpeg" && ext != ".png" && ext != ".mp4" && ext != ".mkv" &&
         ext != ".avi" && ext != ".zip";
}

// The departure's own record of its files (departure.json "files"), to
// check the copy against: empty when it has none.
std::string CheckAgainstRecord(const std::string& folder,
                               const std::vector<std::pair<std::string, std::string>>& hashes) {
  const std::string meta = folder + "/departure.json";
  if (!fs::exists(meta)) return "no departure.json";
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(
        files::ReadTextFile(meta, "departure metadata", files::kMaxTableBytes));
  } catch (const std::exception& e) {
    return fmt::format("departure.json unreadable: {}", e.what());
  }
  if (!j.contains("files") || !j["files"].is_array()) return "departure.json lists no files";
  for (const auto& f : j["files"]) {
    if (!f.is_object() || !f.contains("name") || !f.contains("sha256")) continue;
    const std::string name = f["name"].get<std::string>();
    const auto it =
        std::find_if(hashes.begin(), hashes.end(), [&](const auto& h) { return h.first == name; });
    if (it == hashes.end()) return fmt::format("{} is listed but missing", name);
    if (it->second != f["sha256"].get<std::string>())
      return fmt::format("{} differs from its recorded SHA-256", name);
  }
  return "";
}

// SHA-256 of an entry read back from the zip (libzip checks its CRC too).
std::string EntryHash(zip_t* za, const std::string& entry) {
  zip_file_t* zf = zip_fopen(za, entry.c_str(), 0);
  if (zf == nullptr) throw InputError(fmt::format("{}: cannot read back: {}", entry, ZipError(za)));
  hash::Sha256 digest;
  std::vector<char> buf(1 << 16);
  zip_int64_t n = 0;
  while ((n = zip_fread(zf, buf.data(), buf.size())) > 0)
    digest.Update(buf.data(), static_cast<std::size_t>(n));
  const std::string error = n < 0 ? zip_file_strerror(zf) : "";
  zip_fclose(zf);
  if (n < 0) throw InputError(fmt::format("{}: read back failed: {}", entry, error));
  return digest.Hex();
}

}  // namespace

std::vector<std::string> FolderFiles(const std::string& folder, std::int64_t* bytes) {
  std::vector<std::string> names;
  std::int64_t total = 0;
  std::error_code ec;
  for (fs::directory_iterator it(folder, ec), end; !ec && it != end; it.increment(ec)) {
    if (!it->is_regular_file()) continue;
    names.push_back(it->path().filename().string());
    total += static_cast<std::int64_t>(it->file_size());
  }
  if (ec) throw InputError(fmt::format("{}: cannot list the folder: {}", folder, ec.message()));
  std::sort(names.begin(), names.end());
  if (bytes != nullptr) *bytes = total;
  return names;
}

BuiltArchive BuildArchive(const std::vector<ArchiveInput>& departures, const std::string& path,
                          nlohmann::ordered_json header) {
  BuiltArchive out;
  int zerr = 0;
  zip_t* za = zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &zerr);
  if (za == nullptr)
    throw InputError(fmt::format("{}: cannot create the archive (libzip error {})", path, zerr));
  struct Entry {
    std::string name, sha256;
  };
  std::vector<Entry> entries;
  try {
    auto& list = header["departures"] = nlohmann::ordered_json::array();
    for (const auto& d : departures) {
      nlohmann::ordered_json dj;
      dj["name"] = d.name;
      auto& fj = dj["files"] = nlohmann::ordered_json::array();
      std::vector<std::pair<std::string, std::string>> hashes;
      std::vector<std::string> names;
      try {
        names = FolderFiles(d.folder);
      } catch (const InputError& e) {
        throw UnreadableDeparture(d.name, e.what());
      }
      for (const auto& f : names) {
        const std::string src = d.folder + "/" + f;
        const std::string entry = d.name + "/" + f;
        std::string sha;
        std::int64_t size = 0;
        try {
          sha = hash::Sha256HexOfFile(src);
          size = static_cast<std::int64_t>(fs::file_size(src));
        } catch (const std::exception& e) {
          throw UnreadableDeparture(d.name, e.what());
        }
        zip_source_t* zs = zip_source_file(za, src.c_str(), 0, -1);
        if (zs == nullptr) throw InputError(fmt::format("{}: {}", src, ZipError(za)));
        const zip_int64_t idx = zip_file_add(za, entry.c_str(), zs, ZIP_FL_ENC_UTF_8);
        if (idx < 0) {
          zip_source_free(zs);
          throw InputError(fmt::format("{}: {}", src, ZipError(za)));
        }
        zip_set_file_compression(za, static_cast<zip_uint64_t>(idx),
                                 Compressible(f) ? ZIP_CM_DEFLATE : ZIP_CM_STORE, 0);
        fj.push_back({{"name", f}, {"bytes", size}, {"sha256", sha}});
        hashes.emplace_back(f, sha);
        entries.push_back({entry, sha});
      }
      const std::string check = CheckAgainstRecord(d.folder, hashes);
      dj["check"] = check.empty() ? "ok" : check;
      out.checks.push_back({d.name, check});
      list.push_back(std::move(dj));
    }
    const std::string manifest = header.dump(2) + "\n";
    zip_source_t* ms = zip_source_buffer(za, manifest.data(), manifest.size(), 0);
    if (ms == nullptr || zip_file_add(za, "manifest.json", ms, ZIP_FL_ENC_UTF_8) < 0) {
      if (ms != nullptr) zip_source_free(ms);
      throw InputError(fmt::format("{}: manifest: {}", path, ZipError(za)));
    }
    entries.push_back({"manifest.json", hash::Sha256Hex(manifest)});
    files::FaultStep();
    if (zip_close(za) != 0)
      throw InputError(fmt::format("{}: writing the archive failed: {}", path, ZipError(za)));
    za = nullptr;
    files::FaultStep();
    // Read back: every entry decompresses (CRC) to the bytes hashed.
    zip_t* check = zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &zerr);
    if (check == nullptr)
      throw InputError(
          fmt::format("{}: the archive written does not open (libzip error {})", path, zerr));
    try {
      if (zip_get_num_entries(check, 0) != static_cast<zip_int64_t>(entries.size()))
        throw InputError(fmt::format("{}: the archive holds the wrong number of files", path));
      for (const auto& e : entries)
        if (EntryHash(check, e.name) != e.sha256)
          throw InputError(fmt::format("{}: {} reads back different", path, e.name));
    } catch (...) {
      zip_discard(check);
      throw;
    }
    zip_discard(check);
    files::SyncFile(path);
    files::FaultStep();
  } catch (...) {
    if (za != nullptr) zip_discard(za);
    std::error_code ec;
    fs::remove(path, ec);
    throw;
  }
  out.sha256 = hash::Sha256HexOfFile(path);
  out.bytes = static_cast<std::int64_t>(fs::file_size(path));
  return out;
}

}  // namespace deptrack::outbox

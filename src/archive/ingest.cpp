// Ingesting departures into the catalogue: an outbox archive (unpacked into
// a temporary folder, bounded), a departure folder, or a folder of them.
// Each departure is analysed on its own (one that cannot be is skipped with
// why); all of an input are stored in one transaction.
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <stdlib.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>

#include "archive/unpack.hpp"
#include "deptrack/analysis/departure_io.hpp"
#include "deptrack/archive/catalogue.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"
#include "deptrack/core/hash.hpp"
#include "deptrack/core/time.hpp"

namespace deptrack::archive {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr const char* kArchiveFormat = "deptrack-archive/1";

// A fresh folder, removed with what it holds on destruction.
class TempFolder {
 public:
  explicit TempFolder(std::string parent) {
    if (parent.empty()) {
      const char* t = std::getenv("TMPDIR");
      parent = t != nullptr && *t != '\0' ? t : "/tmp";
    }
    std::string templ = parent + "/deptrack-ingest-XXXXXX";
    if (::mkdtemp(templ.data()) == nullptr)
      throw InputError(fmt::format("{}: cannot create a folder to unpack into: {}", parent,
                                   std::strerror(errno)));
    path_ = templ;
  }
  ~TempFolder() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempFolder(const TempFolder&) = delete;
  TempFolder& operator=(const TempFolder&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

bool IsDepartureFolder(const fs::path& p) {
  const std::string name = p.filename().string();
  std::error_code ec;
  return !name.empty() && name[0] != '.' && fs::is_directory(p, ec) &&
         fs::is_regular_file(p / "departure.json", ec);
}

// A departure of an input: its folder and, from a manifest, the files it
// must hold and why it cannot be taken.
struct Source {
  std::string name;
  std::string path;
  std::string problem;                                     // not "" : skipped with this
  std::string check;                                       // the manifest's "check" when not "ok"
  std::vector<std::pair<std::string, std::string>> files;  // name, sha256
};

struct Manifest {
  std::string box;
  std::vector<Source> departures;
};

// manifest.json of an unpacked archive (or a folder holding one).
Manifest ReadManifest(const std::string& dir, const std::string& shown,
                      const std::map<std::string, std::string>& damaged) {
  const std::string path = dir + "/manifest.json";
  json j;
  try {
    j = json::parse(files::ReadTextFile(path, "archive manifest", files::kMaxTableBytes));
  } catch (const json::exception& e) {
    throw InputError(fmt::format("{}: manifest.json is not JSON: {}", shown, e.what()));
  }
  if (!j.is_object() || !j.contains("format") || !j["format"].is_string() ||
      j["format"].get<std::string>() != kArchiveFormat)
    throw InputError(fmt::format("{}: manifest.json is not of format {}", shown, kArchiveFormat));
  if (!j.contains("box") || !j["box"].is_string() || j["box"].get<std::string>().empty())
    throw InputError(fmt::format("{}: manifest.json names no box", shown));
  if (!j.contains("departures") || !j["departures"].is_array())
    throw InputError(fmt::format("{}: manifest.json lists no departures", shown));
  Manifest m;
  m.box = j["box"].get<std::string>();
  if (m.box.find('/') != std::string::npos)
    throw InputError(fmt::format("{}: manifest.json: box '{}' has a '/'", shown, m.box));
  for (const auto& d : j["departures"]) {
    Source s;
    if (!d.is_object() || !d.contains("name") || !d["name"].is_string()) {
      throw InputError(fmt::format("{}: manifest.json: a departure without a name", shown));
    }
    s.name = d["name"].get<std::string>();
    std::string why;
    if (!detail::SafeEntryName(s.name, &why) || s.name.find('/') != std::string::npos)
      throw InputError(
          fmt::format("{}: manifest.json: departure '{}' is not a folder name", shown, s.name));
    s.path = dir + "/" + s.name;
    if (d.contains("check") && d["check"].is_string() && d["check"].get<std::string>() != "ok")
      s.check = d["check"].get<std::string>();
    if (d.contains("files") && d["files"].is_array())
      for (const auto& f : d["files"])
        if (f.is_object() && f.contains("name") && f["name"].is_string() && f.contains("sha256") &&
            f["sha256"].is_string())
          s.files.emplace_back(f["name"].get<std::string>(), f["sha256"].get<std::string>());
    if (const auto it = damaged.find(s.name); it != damaged.end())
      s.problem = it->second;
    else if (!fs::is_directory(s.path))
      s.problem = "listed in manifest.json but not in the archive";
    m.departures.push_back(std::move(s));
  }
  return m;
}

// "" when every file the manifest lists is there with its hash.
std::string CheckFiles(const Source& s) {
  for (const auto& [name, sha] : s.files) {
    const std::string p = s.path + "/" + name;
    std::error_code ec;
    if (!fs::is_regular_file(p, ec)) return fmt::format("{} is listed but missing", name);
    if (hash::Sha256HexOfFile(p) != sha)
      return fmt::format("{} differs from its SHA-256 in manifest.json", name);
  }
  return "";
}

std::string DayOf(const std::string& first_utc, const std::string& folder) {
  if (first_utc.size() >= 10 && first_utc[4] == '-' && first_utc[7] == '-')
    return first_utc.substr(0, 10);
  // The folder's name: 20130726T115955.816Z-001.
  if (folder.size() >= 9 && folder[8] == 'T' &&
      std::all_of(folder.begin(), folder.begin() + 8, [](char c) { return c >= '0' && c <= '9'; }))
    return folder.substr(0, 4) + "-" + folder.substr(4, 2) + "-" + folder.substr(6, 2);
  return "";
}

DepartureRecord Analyse(const IngestOptions& o, const std::string& path, const std::string& box,
                        const std::string& name, std::vector<std::string>& warnings) {
  if (o.analyse) return o.analyse(path, box, name);
  analysis::FolderAnalysis a = analysis::AnalyzeDepartureFolder(path, o.analysis, o.site);
  for (const auto& w : a.warnings) warnings.push_back(name + ": " + w);
  return RecordFromAnalysis(a, box, name);
}

// The departures of a folder input, and its box.
Manifest FolderSources(const std::string& path, const IngestOptions& o) {
  const fs::path p(path);
  Manifest m;
  const auto box_from = [&](const fs::path& dir) -> std::string {
    if (!o.box.empty()) return o.box;
    if (fs::is_regular_file(dir / "manifest.json")) return ReadManifest(dir.string(), path, {}).box;
    throw ConfigError(fmt::format(
        "{}: which box recorded these departures? (--box NAME; a zip's manifest says it)", path));
  };
  if (IsDepartureFolder(p) || fs::is_regular_file(p / "departure.json")) {
    const fs::path abs = fs::absolute(p).lexically_normal();
    const fs::path folder = abs.filename().empty() ? abs.parent_path() : abs;
    m.box = box_from(folder.parent_path());
    m.departures.push_back({folder.filename().string(), path, "", "", {}});
    return m;
  }
  if (fs::is_regular_file(p / "manifest.json")) {
    m = ReadManifest(path, path, {});
    if (!o.box.empty()) m.box = o.box;
    return m;
  }
  std::vector<fs::path> found;
  std::error_code ec;
  for (fs::directory_iterator it(p, ec), end; !ec && it != end; it.increment(ec))
    if (IsDepartureFolder(it->path())) found.push_back(it->path());
  if (ec) throw InputError(fmt::format("{}: cannot list the folder: {}", path, ec.message()));
  if (found.empty())
    throw InputError(fmt::format("{}: no departure folders (with a departure.json) in it", path));
  std::sort(found.begin(), found.end());
  m.box = box_from(p);
  for (const auto& f : found)
    m.departures.push_back({f.filename().string(), f.string(), "", "", {}});
  return m;
}

}  // namespace

DepartureRecord RecordFromAnalysis(const analysis::FolderAnalysis& a, const std::string& box,
                                   const std::string& folder) {
  DepartureRecord r;
  r.box = box;
  r.folder = folder;
  r.id = box + "/" + folder;
  r.site = a.info.site_name;
  r.runway = a.info.runway_name;
  r.aircraft = a.info.aircraft;
  r.criteria = std::string(analysis::ToString(a.analysis.criteria.set));
  const auto& j = a.json;
  const auto& points = a.analysis.profile.points;
  if (j.contains("track") && j["track"].is_object() && j["track"].contains("first_utc") &&
      j["track"]["first_utc"].is_string())
    r.first_utc = j["track"]["first_utc"].get<std::string>();
  else if (!points.empty())
    r.first_utc = FormatUtc(points.front().t, a.analysis.profile.base);
  r.day = DayOf(r.first_utc, folder);
  r.failed = a.analysis.failed;
  r.undecided = a.analysis.undecided;
  if (j.contains("verdict") && j["verdict"].is_string())
    r.verdict = j["verdict"].get<std::string>();
  else
    r.verdict = !r.failed.empty()                   ? "fail"
                : !r.undecided.empty()              ? "undecided"
                : !a.analysis.not_decidable.empty() ? "incomplete"
                                                    : "pass";
  r.analysis_json = j.dump();
  r.track.reserve(points.size());
  for (const auto& p : points) r.track.push_back({p.lon_deg, p.lat_deg, p.h_ellipsoid_m});
  for (const auto& f : a.analysis.figures)
    r.figures.push_back({f.key, f.label, f.unit, f.value, f.sigma, f.limit, f.margin,
                         f.margin_sigma, std::string(analysis::ToString(f.verdict)), f.note});
  return r;
}

IngestResult Ingest(Catalogue& catalogue, const std::string& path, const IngestOptions& o) {
  IngestResult result;
  result.path = path;
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(fmt::format("{}: no such file or folder", path));
  std::unique_ptr<TempFolder> unpacked;
  Manifest m;
  ArchiveRecord archive;
  const bool is_zip = !fs::is_directory(path, ec);
  if (is_zip) {
    if (!fs::is_regular_file(path, ec))
      throw InputError(fmt::format("{}: not a regular file (a zip or a folder expected)", path));
    result.sha256 = hash::Sha256HexOfFile(path);
    if (const auto known = catalogue.FindArchive(result.sha256); known && known->skipped == 0) {
      result.already_ingested = true;
      result.box = known->box;
      return result;
    }
    unpacked = std::make_unique<TempFolder>(o.temp_dir);
    const auto damaged =
        detail::Unpack(path, unpacked->path(), {o.max_unpacked_bytes, o.max_entries});
    if (const auto it = damaged.find("manifest.json"); it != damaged.end())
      throw InputError(fmt::format("{}: {}", path, it->second));
    if (!fs::is_regular_file(unpacked->path() + "/manifest.json"))
      throw InputError(fmt::format("{}: not a deptrack archive (no manifest.json)", path));
    m = ReadManifest(unpacked->path(), path, damaged);
    archive.sha256 = result.sha256;
    archive.file_name = fs::path(path).filename().string();
    archive.box = m.box;
  } else {
    m = FolderSources(path, o);
  }
  result.box = m.box;
  std::vector<DepartureRecord> records;
  for (const Source& s : m.departures) {
    std::string problem = s.problem;
    try {
      if (problem.empty()) problem = CheckFiles(s);
      if (problem.empty()) {
        if (!s.check.empty())
          result.warnings.push_back(
              fmt::format("{}: recorded on the box as damaged: {}", s.name, s.check));
        DepartureRecord r = Analyse(o, s.path, m.box, s.name, result.warnings);
        r.box = m.box;
        r.folder = s.name;
        r.id = m.box + "/" + s.name;
        records.push_back(std::move(r));
        continue;
      }
    } catch (const std::exception& e) {
      problem = e.what();
    } catch (...) {
      problem = "the analysis failed with an unknown error";
    }
    result.skipped.push_back({s.name, problem});
  }
  archive.departures = static_cast<int>(records.size());
  archive.skipped = static_cast<int>(result.skipped.size());
  if (!catalogue.Store(is_zip ? &archive : nullptr, records)) {
    result.already_ingested = true;  // by another ingest meanwhile
    return result;
  }
  for (const auto& r : records) result.stored.push_back(r.id);
  return result;
}

}  // namespace deptrack::archive

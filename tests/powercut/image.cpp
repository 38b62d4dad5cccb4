// The durable image's two ends outside the shim: recording a clean start,
// and rebuilding the tree a power cut would leave (model and store format:
// image.hpp; the shim writes the same format).
#include "powercut/image.hpp"

#include <dirent.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

namespace deptrack::testing::powercut {
namespace {

namespace fs = std::filesystem;

[[noreturn]] void Fail(const std::string& what, const std::string& path) {
  throw std::runtime_error("powercut: " + what + " " + path + ": " + std::strerror(errno));
}

struct stat Lstat(const std::string& path) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) Fail("lstat", path);
  return st;
}

// A fresh store holds no generations: every key ends in _0.
std::string Key(const struct stat& st) {
  return std::to_string(st.st_dev) + "_" + std::to_string(st.st_ino) + "_0";
}

void WriteFile(const std::string& path, const std::string& data) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << data;
  if (!out.flush()) Fail("write", path);
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail("read", path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

struct Entry {
  char type = 'f';  // f or d
  unsigned mode = 0644;
  std::string key;
  std::string name;
};

// Parses a dir/KEY listing: lines "T MODE KEY LEN:NAME".
std::vector<Entry> ParseListing(const std::string& text, const std::string& path) {
  std::vector<Entry> entries;
  std::size_t at = 0;
  while (at < text.size()) {
    Entry entry;
    const std::size_t colon = text.find(':', at);
    if (colon == std::string::npos) throw std::runtime_error("powercut: bad listing " + path);
    std::istringstream head(text.substr(at, colon - at));
    std::size_t length = 0;
    head >> entry.type >> std::oct >> entry.mode >> entry.key >> std::dec >> length;
    if (!head || colon + 1 + length >= text.size() + 1 ||
        (entry.type != 'f' && entry.type != 'd')) {
      throw std::runtime_error("powercut: bad listing " + path);
    }
    entry.name = text.substr(colon + 1, length);
    at = colon + 1 + length;
    if (at >= text.size() || text[at] != '\n') {
      throw std::runtime_error("powercut: bad listing " + path);
    }
    ++at;
    entries.push_back(std::move(entry));
  }
  return entries;
}

// Records the folder `dir` and all below it as durable.
void SeedFolder(const std::string& dir, const std::string& store, int depth) {
  if (depth > 256) throw std::runtime_error("powercut: tree too deep at " + dir);
  std::string listing;
  std::vector<std::string> folders;
  for (const fs::directory_entry& item : fs::directory_iterator(dir)) {
    const std::string name = item.path().filename().string();
    const std::string path = item.path().string();
    const struct stat st = Lstat(path);
    char type;
    if (S_ISREG(st.st_mode)) {
      type = 'f';
      fs::copy_file(path, store + "/content/" + Key(st), fs::copy_options::overwrite_existing);
    } else if (S_ISDIR(st.st_mode)) {
      type = 'd';
      folders.push_back(path);
    } else {
      continue;
    }
    std::ostringstream line;
    line << type << ' ' << std::oct << (st.st_mode & 07777) << std::dec << ' ' << Key(st) << ' '
         << name.size() << ':' << name << '\n';
    listing += line.str();
  }
  WriteFile(store + "/dir/" + Key(Lstat(dir)), listing);
  for (const std::string& folder : folders) SeedFolder(folder, store, depth + 1);
}

void CopyContent(const std::string& from, const std::string& to) {
  if (fs::exists(from)) {
    fs::copy_file(from, to, fs::copy_options::overwrite_existing);
  } else {
    WriteFile(to, "");  // an entry durable, its bytes never: empty
  }
}

struct Builder {
  std::string store;
  std::map<std::string, std::string> made;  // file key -> first path made for it
  std::set<std::string> open_folders;       // keys of the folders being built (no cycles)

  void Folder(const std::string& dir, const std::string& key, int depth) {
    const std::string listing_path = store + "/dir/" + key;
    if (!fs::exists(listing_path) || depth > 256) return;  // never synced: empty
    open_folders.insert(key);
    std::vector<std::pair<std::string, unsigned>> modes;
    for (const Entry& entry : ParseListing(ReadFile(listing_path), listing_path)) {
      if (entry.name.empty() || entry.name == "." || entry.name == ".." ||
          entry.name.find('/') != std::string::npos) {
        continue;
      }
      const std::string path = dir + "/" + entry.name;
      if (entry.type == 'd') {
        if (::mkdir(path.c_str(), 0700) != 0) Fail("mkdir", path);
        if (open_folders.count(entry.key) == 0) Folder(path, entry.key, depth + 1);
      } else {
        const auto first = made.find(entry.key);
        if (first == made.end() || ::link(first->second.c_str(), path.c_str()) != 0) {
          CopyContent(store + "/content/" + entry.key, path);
          made.emplace(entry.key, path);
        }
      }
      modes.emplace_back(path, entry.mode);
    }
    for (const auto& [path, mode] : modes) ::chmod(path.c_str(), mode);
    open_folders.erase(key);
  }
};

}  // namespace

void Seed(const std::string& root, const std::string& store) {
  fs::remove_all(store);
  for (const char* kind : {"content", "dir", "gen"}) fs::create_directories(store + "/" + kind);
  WriteFile(store + "/state", std::string(4096, '\0'));
  WriteFile(store + "/root", Key(Lstat(root)) + "\n");
  SeedFolder(root, store, 0);
}

void Rebuild(const std::string& root, const std::string& store) {
  std::string root_key = ReadFile(store + "/root");
  while (!root_key.empty() && (root_key.back() == '\n' || root_key.back() == ' ')) {
    root_key.pop_back();
  }
  if (root_key.empty()) throw std::runtime_error("powercut: no root in " + store);
  for (const fs::directory_entry& item : fs::directory_iterator(root)) fs::remove_all(item.path());
  Builder builder;
  builder.store = store;
  builder.Folder(root, root_key, 0);
  Seed(root, store);
}

std::vector<std::string> Environment(const std::string& shim_path, const std::string& root,
                                     const std::string& store, std::int64_t kill_at,
                                     const std::string& count_file) {
  std::vector<std::string> env = {
      "LD_PRELOAD=" + fs::absolute(shim_path).string(),
      "DEPTRACK_POWERCUT_ROOT=" + fs::absolute(root).string(),
      "DEPTRACK_POWERCUT_STORE=" + fs::absolute(store).string(),
      "DEPTRACK_POWERCUT_AT=" + std::to_string(kill_at),
  };
  if (!count_file.empty()) {
    env.push_back("DEPTRACK_POWERCUT_COUNT=" + fs::absolute(count_file).string());
  }
  return env;
}

std::int64_t ReadCount(const std::string& count_file) {
  std::ifstream in(count_file);
  std::int64_t count = -1;
  if (!(in >> count)) return -1;
  return count;
}

}  // namespace deptrack::testing::powercut

#pragma once
// Zipping departures (libzip), internal to the outbox.

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "deptrack/core/error.hpp"

namespace deptrack::outbox {

struct ArchiveInput {
  std::string name;    // the departure's folder name: its files go under name/
  std::string folder;  // where it is
};

struct ArchiveCheck {
  std::string name;
  std::string error;  // empty: every file its departure.json lists is there with its hash
};

// A departure whose own files cannot be read (not a failure to write the
// archive, which is the disk's and passes).
struct UnreadableDeparture : InputError {
  UnreadableDeparture(std::string d, const std::string& what)
      : InputError(what), departure(std::move(d)) {}
  std::string departure;
};

struct BuiltArchive {
  std::string sha256;
  std::int64_t bytes = 0;
  std::vector<ArchiveCheck> checks;
};

// Writes `path` (a new zip: each departure's files under its name, plus
// manifest.json with `header`'s keys and every file's name, size and
// SHA-256), reads it back to check every entry against its hash, and fsyncs
// it. Throws InputError naming the departure or file on any failure (the
// partial zip is removed).
BuiltArchive BuildArchive(const std::vector<ArchiveInput>& departures, const std::string& path,
                          nlohmann::ordered_json header);

// The files of a departure folder (sorted names; sub-folders are not
// expected and not taken), and their total size.
std::vector<std::string> FolderFiles(const std::string& folder, std::int64_t* bytes = nullptr);

}  // namespace deptrack::outbox

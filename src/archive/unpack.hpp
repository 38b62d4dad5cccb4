#pragma once
// Unpacking an outbox archive (libzip) into a folder, bounded, internal to
// the archive.

#include <cstdint>
#include <map>
#include <string>

namespace deptrack::archive::detail {

struct UnpackLimits {
  std::uint64_t max_bytes = 0;    // uncompressed, all entries together
  std::uint64_t max_entries = 0;  // files and folders
};

// Whether a zip entry's name may be unpacked: relative, no '..' or '.'
// component, no backslash, no empty component (a trailing '/' marks a
// folder). `why` says what is wrong otherwise.
bool SafeEntryName(const std::string& name, std::string* why);

// Unpacks `zip` into the existing folder `dest`. Throws InputError naming
// the zip when it cannot be opened (damaged, not a zip), an entry's name is
// unsafe, or the entries exceed the limits. An entry whose data cannot be
// read (a CRC error) is left out; the returned map holds, per first path
// component of such entries (the departure's folder), why.
std::map<std::string, std::string> Unpack(const std::string& zip, const std::string& dest,
                                          const UnpackLimits& limits);

}  // namespace deptrack::archive::detail

#pragma once
// SHA-256 digests (OpenSSL's EVP interface), as lowercase hex: what a
// departure's metadata records of its calibration files and its own files,
// so that a copy can be checked against the box that wrote it.

#include <string>
#include <string_view>

namespace deptrack::hash {

std::string Sha256Hex(std::string_view data);

// The digest of a file's bytes, read in pieces. Throws InputError naming the
// file when it cannot be read.
std::string Sha256HexOfFile(const std::string& path);

}  // namespace deptrack::hash

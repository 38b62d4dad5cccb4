#pragma once
// SHA-256 digests (OpenSSL's EVP interface), as lowercase hex: what a
// departure's metadata records of its calibration files and its own files,
// so that a copy can be checked against the box that wrote it.

#include <cstddef>
#include <memory>
#include <string>
#include <string_view>

namespace deptrack::hash {

// A digest fed in pieces (a stream being read or received).
class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void Update(const void* data, std::size_t n);
  std::string Hex();  // once, at the end

 private:
  struct Ctx;
  std::unique_ptr<Ctx> ctx_;
};

std::string Sha256Hex(std::string_view data);

// The digest of a file's bytes, read in pieces. Throws InputError naming the
// file when it cannot be read.
std::string Sha256HexOfFile(const std::string& path);

}  // namespace deptrack::hash

#pragma once
// Helpers shared by the unit tests: temporary directories and file access.
#include <filesystem>
#include <string>

namespace deptrack::testing {

// A fresh directory under /tmp, removed with everything in it on destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  // Writes `content` to path()/name and returns the full path.
  std::string Write(const std::string& name, const std::string& content) const;

 private:
  std::filesystem::path path_;
};

std::string ReadFile(const std::string& path);
// Absolute path of a file in the source tree (config/, tests/data/).
std::string RepoPath(const std::string& relative);

// A shell command's exit code (-1 when it did not exit normally) and what
// it wrote to stdout.
struct ShellRun {
  int exit_code = -1;
  std::string output;
};
ShellRun Shell(const std::string& cmd);

}  // namespace deptrack::testing

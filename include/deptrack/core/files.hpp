#pragma once
// Reading inputs and writing outputs safely. Every command and the service
// read and write files through these functions only:
//
// - ReadTextFile refuses a directory, a device or a FIFO given as a file,
//   refuses files larger than a limit (a site file is kilobytes; `/dev/zero`
//   or a video given by mistake must not be read until memory runs out) and
//   skips a UTF-8 byte-order mark.
// - AtomicFile / WriteFileAtomically write an output under a temporary name
//   in the same folder, fsync it, rename it onto the final name and fsync the
//   folder: whatever interrupts the write (an error, kill -9, a power cut),
//   the final name holds either the previous complete file or the new
//   complete file, never a part.
// - RefuseOutputsOverInputs compares paths by device and inode (not by
//   name), so `--out` spelled differently from an input, or a hard link or
//   symbolic link to it, is still refused before anything runs.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

namespace deptrack::files {

// Whether a failure to read is a configuration error (exit 78) or a data
// error (exit 65): the exception type thrown (ConfigError or InputError).
enum class Kind { kData, kConfig };

// Read limits for files that should be small. Tracks and sidecars of a long
// recording reach tens of megabytes; configuration is kilobytes.
inline constexpr std::size_t kMaxConfigBytes = 4u << 20;   // 4 MiB
inline constexpr std::size_t kMaxTableBytes = 512u << 20;  // 512 MiB

// The whole file as text, without a leading UTF-8 byte-order mark. `what`
// names the file's role in messages ("site file", "2-D track CSV"). Throws
// InputError (kData) or ConfigError (kConfig) naming the path when it is
// missing, not a regular file (says "is a directory" / "is a device"), larger
// than max_bytes, or unreadable.
std::string ReadTextFile(const std::string& path, std::string_view what, std::size_t max_bytes,
                         Kind kind = Kind::kData);

// Removes a leading UTF-8 byte-order mark (EF BB BF).
std::string_view StripBom(std::string_view text);

// An output file written under a temporary name beside `path` and moved onto
// `path` by Commit(). Text goes into out() (buffered in memory, written at
// Commit); a writer that must write a file itself (a video encoder) writes
// temp_path() instead, which keeps the final name's extension. Destroying an
// uncommitted AtomicFile removes the temporary file. Not copyable.
class AtomicFile {
 public:
  explicit AtomicFile(std::string path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  std::ostream& out() { return buffer_; }
  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return temp_path_; }

  // Appends the buffered text to the temporary file, fsyncs it, renames it
  // onto path() and fsyncs the folder. Throws InputError naming path() on
  // any failure (the temporary file is then removed, the final name is left
  // as it was).
  void Commit();
  // Commit() with `text` instead of what out() holds (which is then unused).
  void CommitText(std::string_view text);

 private:
  std::string path_;
  std::string temp_path_;
  std::ostringstream buffer_;
  bool committed_ = false;
};

// Writes `content` to `path` through an AtomicFile.
void WriteFileAtomically(const std::string& path, std::string_view content);

// A folder of outputs (a departure) that appears whole or not at all: its
// files are written into a temporary folder beside `path` (each durably,
// through AtomicFile), and Commit() fsyncs that folder, renames it onto
// `path` and fsyncs the parent. Destroying an uncommitted AtomicDirectory
// removes the temporary folder with what it holds; a process killed before
// the commit leaves it behind under a name RemoveUnfinishedDirectories
// recognises. `path` must not exist (Commit throws InputError otherwise:
// a finished folder is never replaced). Not copyable.
class AtomicDirectory {
 public:
  explicit AtomicDirectory(std::string path);  // creates the parent when missing
  ~AtomicDirectory();
  AtomicDirectory(const AtomicDirectory&) = delete;
  AtomicDirectory& operator=(const AtomicDirectory&) = delete;

  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return temp_path_; }
  // Where a file of the folder is written before the commit.
  std::string File(std::string_view name) const;
  void Commit();

 private:
  std::string path_;
  std::string temp_path_;
  bool committed_ = false;
};

// Removes, in `dir`, the temporary folders of AtomicDirectory writes that
// were interrupted before their commit; returns how many.
int RemoveUnfinishedDirectories(const std::string& dir);

// A path with the option or role it came from, for messages.
struct NamedPath {
  std::string role;  // e.g. "--track", "--out", "site file"
  std::string path;
};

// Throws ConfigError when an output is the same file (device and inode) as
// an input, or when two outputs are the same file. Outputs that do not exist
// yet are compared by their folder and name.
void RefuseOutputsOverInputs(const std::vector<NamedPath>& inputs,
                             const std::vector<NamedPath>& outputs);

// Creates `dir` (and its parents) when missing and checks that a file can be
// created in it, before any work starts. Throws InputError naming the folder
// and `role` otherwise.
void EnsureWritableDirectory(const std::string& dir, std::string_view role);

// The folder an output file will be written to ("." for a bare name).
std::string ParentDirectory(const std::string& path);

// A path named in `file` (a configuration): absolute or empty as it is,
// relative to `file`'s folder otherwise.
std::string ResolveFrom(const std::string& file, const std::string& path);

// Test hook for crash-safety tests: when the environment variable
// DEPTRACK_FAULT_KILL_AT=N is set, the N-th durable-write step of the process
// (counted over all AtomicFile commits: temporary file created, half
// written, written, synced, renamed, folder synced) raises SIGKILL, as a
// power cut or kill -9 would. Returns the number of steps taken so far.
std::int64_t DurableWriteSteps();
// One step of that count, for durable writes made elsewhere (the outbox's
// archives and uploads): SIGKILL when it is the N-th.
void FaultStep();

// fsync of a file's bytes, and of a folder's entries; InputError naming the
// path on failure (a folder that cannot be synced on this file system
// counts as synced).
void SyncFile(const std::string& path);
void SyncDirectory(const std::string& dir);

}  // namespace deptrack::files

// Reading and writing files safely (core/files.hpp): what a careless user
// hands deptrack as a file, outputs that would replace inputs, and writes
// interrupted by kill -9 at every durable-write step of the real executable.
#include "deptrack/core/files.hpp"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "deptrack/core/error.hpp"
#include "deptrack/core/hash.hpp"
#include "support/support.hpp"

namespace deptrack::files {
namespace {

namespace fs = std::filesystem;
using testing::ReadFile;
using testing::RepoPath;
using testing::TempDir;

template <typename E, typename F>
std::string MessageOf(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  }
  ADD_FAILURE() << "no exception";
  return "";
}

TEST(ReadTextFile, NamesADirectoryAsADirectory) {
  TempDir dir;
  const std::string msg = MessageOf<InputError>(
      [&] { ReadTextFile(dir.path().string(), "site file", kMaxConfigBytes); });
  EXPECT_NE(msg.find("is a directory"), std::string::npos) << msg;
  EXPECT_NE(msg.find(dir.path().string()), std::string::npos) << msg;
}

TEST(ReadTextFile, RefusesADeviceInsteadOfReadingForever) {
  const std::string msg =
      MessageOf<ConfigError>([] { ReadTextFile("/dev/zero", "site file", 1000, Kind::kConfig); });
  EXPECT_NE(msg.find("/dev/zero"), std::string::npos) << msg;
  EXPECT_NE(msg.find("device"), std::string::npos) << msg;
}

TEST(ReadTextFile, RefusesAFileLargerThanItsLimit) {
  TempDir dir;
  const std::string path = dir.Write("big.toml", std::string(2001, 'x'));
  EXPECT_EQ(ReadTextFile(path, "site file", 2001).size(), 2001u);
  const std::string msg = MessageOf<InputError>([&] { ReadTextFile(path, "site file", 2000); });
  EXPECT_NE(msg.find("2001 bytes"), std::string::npos) << msg;
}

TEST(ReadTextFile, MissingFileIsNamed) {
  const std::string msg = MessageOf<InputError>(
      [] { ReadTextFile("/nonexistent/x.csv", "2-D track CSV", kMaxTableBytes); });
  EXPECT_NE(msg.find("/nonexistent/x.csv"), std::string::npos) << msg;
  EXPECT_NE(msg.find("2-D track CSV"), std::string::npos) << msg;
}

TEST(ReadTextFile, SkipsAByteOrderMarkOnlyAtTheStart) {
  TempDir dir;
  const std::string bom = "\xEF\xBB\xBF";
  const std::string path = dir.Write("t.csv", bom + "utc,x\n" + bom);
  EXPECT_EQ(ReadTextFile(path, "CSV", kMaxTableBytes), "utc,x\n" + bom);
  EXPECT_EQ(StripBom("abc"), "abc");
  EXPECT_EQ(StripBom(""), "");
}

TEST(AtomicFile, CommitReplacesTheFileWholeAndLeavesNoTemporary) {
  TempDir dir;
  const std::string path = dir.Write("out.csv", "old\n");
  {
    AtomicFile f(path);
    EXPECT_EQ(fs::path(f.temp_path()).parent_path(), dir.path());
    EXPECT_EQ(fs::path(f.temp_path()).extension(), ".csv");
    f.out() << "new\n";
    EXPECT_EQ(ReadFile(path), "old\n");  // nothing changes before Commit
    f.Commit();
  }
  EXPECT_EQ(ReadFile(path), "new\n");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
}

TEST(AtomicFile, AnUncommittedFileLeavesTheOldOneAndNoTemporary) {
  TempDir dir;
  const std::string path = dir.Write("out.csv", "old\n");
  {
    AtomicFile f(path);
    f.out() << "half of a new fi";
  }
  EXPECT_EQ(ReadFile(path), "old\n");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
}

TEST(AtomicFile, AnExternalWriterWritesTheTemporaryPath) {
  TempDir dir;
  const std::string path = (dir.path() / "video.avi").string();
  AtomicFile f(path);
  std::ofstream(f.temp_path(), std::ios::binary) << "frames";
  EXPECT_FALSE(fs::exists(path));
  f.Commit();
  EXPECT_EQ(ReadFile(path), "frames");
}

TEST(AtomicFile, AFolderThatCannotBeWrittenIsNamed) {
  const std::string msg =
      MessageOf<InputError>([] { WriteFileAtomically("/proc/deptrack-test/out.csv", "x"); });
  EXPECT_NE(msg.find("/proc/deptrack-test/out.csv"), std::string::npos) << msg;
}

TEST(RefuseOutputsOverInputs, ComparesFilesNotNames) {
  TempDir dir;
  const std::string input = dir.Write("track.csv", "utc\n");
  fs::create_directories(dir.path() / "sub");
  const std::string respelled = (dir.path() / "sub" / ".." / "." / "track.csv").string();
  const std::string hard = (dir.path() / "hard.csv").string();
  fs::create_hard_link(input, hard);
  const std::string soft = (dir.path() / "soft.csv").string();
  fs::create_symlink(input, soft);
  for (const std::string& out : {input, respelled, hard, soft}) {
    const std::string msg = MessageOf<ConfigError>([&] {
      RefuseOutputsOverInputs({{"--track", input}}, {{"--out", out}});
    });
    EXPECT_NE(msg.find("--out"), std::string::npos) << msg;
    EXPECT_NE(msg.find("--track"), std::string::npos) << msg;
  }
  // A new output, or an input that does not exist, is fine.
  EXPECT_NO_THROW(RefuseOutputsOverInputs({{"--track", input}, {"--calib", "/nonexistent"}},
                                          {{"--out", (dir.path() / "points.csv").string()}}));
}

TEST(RefuseOutputsOverInputs, TwoOutputsOnOneFileAreRefusedEvenBeforeTheyExist) {
  TempDir dir;
  const std::string a = (dir.path() / "a.csv").string();
  const std::string b = (dir.path() / "sub" / ".." / "a.csv").string();
  fs::create_directories(dir.path() / "sub");
  EXPECT_THROW(RefuseOutputsOverInputs({}, {{"--out", a}, {"--csv", b}}), ConfigError);
  EXPECT_NO_THROW(RefuseOutputsOverInputs({}, {{"--out", a}, {"--csv", a + "x"}}));
}

TEST(EnsureWritableDirectory, CreatesAMissingFolderAndNamesOneThatCannotBe) {
  TempDir dir;
  const std::string nested = (dir.path() / "a" / "b").string();
  EnsureWritableDirectory(nested, "--out");
  EXPECT_TRUE(fs::is_directory(nested));
  EXPECT_TRUE(fs::is_empty(nested));  // the probe file is gone
  const std::string file = dir.Write("plain", "x");
  const std::string msg =
      MessageOf<InputError>([&] { EnsureWritableDirectory(file + "/sub", "--out"); });
  EXPECT_NE(msg.find("--out"), std::string::npos) << msg;
  EXPECT_NE(msg.find(file), std::string::npos) << msg;
}

TEST(AtomicDirectory, TheFolderAppearsWholeOnCommitAndNotBefore) {
  TempDir dir;
  const std::string path = (dir.path() / "deps" / "one").string();
  {
    AtomicDirectory d(path);
    WriteFileAtomically(d.File("a.csv"), "a\n");
    WriteFileAtomically(d.File("b.json"), "{}\n");
    EXPECT_FALSE(fs::exists(path));
    EXPECT_TRUE(fs::exists(d.temp_path()));
    EXPECT_EQ(fs::path(d.temp_path()).filename().string().front(), '.');
    d.Commit();
    EXPECT_FALSE(fs::exists(d.temp_path()));
  }
  EXPECT_EQ(ReadFile(path + "/a.csv"), "a\n");
  EXPECT_EQ(ReadFile(path + "/b.json"), "{}\n");
  const auto perms = fs::status(path).permissions();
  EXPECT_NE(perms & fs::perms::others_read, fs::perms::none);  // not mkdtemp's 0700
  // A finished folder is never replaced.
  AtomicDirectory again(path);
  WriteFileAtomically(again.File("a.csv"), "other\n");
  const std::string msg = MessageOf<InputError>([&] { again.Commit(); });
  EXPECT_NE(msg.find("already exists"), std::string::npos) << msg;
  EXPECT_EQ(ReadFile(path + "/a.csv"), "a\n");
}

TEST(AtomicDirectory, AnUncommittedFolderLeavesNothingAndLeftoversAreRemoved) {
  TempDir dir;
  const std::string root = (dir.path() / "deps").string();
  std::string temp;
  {
    AtomicDirectory d(root + "/one");
    WriteFileAtomically(d.File("a.csv"), "a\n");
    temp = d.temp_path();
  }
  EXPECT_FALSE(fs::exists(temp));
  EXPECT_FALSE(fs::exists(root + "/one"));
  // What a kill leaves: the temporary folder, with files in it.
  fs::create_directories(root + "/.two.partial-abc123");
  std::ofstream(root + "/.two.partial-abc123/x.csv") << "half";
  fs::create_directories(root + "/three");
  std::ofstream(root + "/.not-a-folder.partial-x") << "a file, kept";
  EXPECT_EQ(RemoveUnfinishedDirectories(root), 1);
  EXPECT_FALSE(fs::exists(root + "/.two.partial-abc123"));
  EXPECT_TRUE(fs::exists(root + "/three"));
  EXPECT_TRUE(fs::exists(root + "/.not-a-folder.partial-x"));
  EXPECT_EQ(RemoveUnfinishedDirectories(root + "/missing"), 0);
}

// Runs the real executable with DEPTRACK_FAULT_KILL_AT=n; returns its status.
int RunKilledAt(int n, const std::string& args) {
  const std::string cmd = "DEPTRACK_FAULT_KILL_AT=" + std::to_string(n) + " exec " +
                          std::string(DEPTRACK_BINARY) + " " + args + " > /dev/null 2>&1";
  return std::system(cmd.c_str());
}

// `plan --csv` writes one file in six durable-write steps. Killed at each,
// the final name holds the previous file (before the rename) or the new
// complete one (after it), never a part; nothing else is left but
// temporaries with a dot name.
TEST(CrashSafety, AKillAtEveryWriteStepLeavesTheOldOrTheNewFileWhole) {
  TempDir dir;
  const std::string csv = (dir.path() / "plan.csv").string();
  const std::string args = "plan --site " + RepoPath("config/kokc_17r.toml") + " --csv " + csv;
  ASSERT_EQ(RunKilledAt(0, args), 0);
  const std::string complete = ReadFile(csv);
  ASSERT_GT(complete.size(), 100u);
  for (int n = 1; n <= 6; ++n) {
    { std::ofstream(csv, std::ios::trunc) << "previous run\n"; }
    const int status = RunKilledAt(n, args);
    ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "step " << n;
    const std::string now = ReadFile(csv);
    // Steps 1-4 come before the rename (created, half written, written,
    // synced); 5 and 6 after it (renamed, folder synced).
    if (n <= 4)
      EXPECT_EQ(now, "previous run\n") << "step " << n;
    else
      EXPECT_EQ(now, complete) << "step " << n;
    for (const auto& e : fs::directory_iterator(dir.path())) {
      const std::string name = e.path().filename().string();
      EXPECT_TRUE(name == "plan.csv" || name.rfind(".plan.tmp-", 0) == 0) << name;
    }
  }
  EXPECT_EQ(RunKilledAt(7, args), 0);  // a step past the last is never reached
}

TEST(CrashSafety, AnOutputOverAnInputIsRefusedBeforeAnythingRuns) {
  TempDir dir;
  const std::string site = dir.Write("site.toml", ReadFile(RepoPath("config/kokc_17r.toml")));
  const std::string cmd =
      std::string(DEPTRACK_BINARY) + " plan --site " + site + " --csv " + site + " 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  const int status = ::pclose(p);
  EXPECT_EQ(WEXITSTATUS(status), 78) << out;
  EXPECT_NE(out.find("same file"), std::string::npos) << out;
  EXPECT_EQ(ReadFile(site), ReadFile(RepoPath("config/kokc_17r.toml")));
}

// FIPS 180-2's examples, and a file read in pieces larger than one buffer.
TEST(Sha256, KnownDigestsOfTextAndOfAFile) {
  EXPECT_EQ(hash::Sha256Hex(""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(hash::Sha256Hex("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  TempDir dir;
  const std::string million(1'000'000, 'a');
  const std::string path = dir.Write("a.bin", million);
  EXPECT_EQ(hash::Sha256HexOfFile(path),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  const std::string msg =
      MessageOf<InputError>([&] { hash::Sha256HexOfFile((dir.path() / "none").string()); });
  EXPECT_NE(msg.find("none"), std::string::npos) << msg;
}

}  // namespace
}  // namespace deptrack::files

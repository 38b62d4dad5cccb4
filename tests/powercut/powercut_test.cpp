// Self-tests of the power-cut layer (powercut/image.hpp, shim.cpp): small
// Python writers run under the shim, their folder rebuilt as a power cut
// would leave it. Python's os module calls the libc functions the shim
// interposes one for one (os.write -> write, os.fsync -> fsync, ...), and
// its sqlite3 module is the system's libsqlite3.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "powercut/image.hpp"

extern char** environ;

namespace deptrack::testing::powercut {
namespace {

namespace fs = std::filesystem;

constexpr const char* kPython = "/usr/bin/python3";

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

void Spit(const std::string& path, const std::string& data) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << data;
}

struct Outcome {
  bool killed = false;  // by SIGKILL
  int exit_code = -1;   // when it exited
  std::string output;   // its stdout and stderr
};

// Runs `python3 -c script args...` in `cwd` with `extra` added to this
// process's environment.
Outcome RunPython(const std::string& script, const std::vector<std::string>& args,
                  const std::vector<std::string>& extra, const std::string& cwd) {
  std::vector<std::string> env;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string entry = *e;
    const std::string name = entry.substr(0, entry.find('='));
    const bool replaced = name == "LD_PRELOAD" || name.rfind("DEPTRACK_POWERCUT_", 0) == 0 ||
                          name == "PYTHONDONTWRITEBYTECODE";
    if (!replaced) env.push_back(entry);
  }
  env.insert(env.end(), extra.begin(), extra.end());
  env.push_back("PYTHONDONTWRITEBYTECODE=1");
  std::vector<std::string> argv = {kPython, "-c", script};
  argv.insert(argv.end(), args.begin(), args.end());
  std::vector<char*> argv_c, env_c;
  for (std::string& a : argv) argv_c.push_back(a.data());
  argv_c.push_back(nullptr);
  for (std::string& e : env) env_c.push_back(e.data());
  env_c.push_back(nullptr);
  const std::string log = cwd + "/child.log";
  const pid_t pid = fork();
  if (pid == 0) {
    FILE* out = std::freopen(log.c_str(), "w", stdout);
    if (out == nullptr || dup2(fileno(stdout), STDERR_FILENO) < 0 || chdir(cwd.c_str()) != 0) {
      _exit(126);
    }
    execve(kPython, argv_c.data(), env_c.data());
    _exit(127);
  }
  Outcome outcome;
  int status = 0;
  if (pid < 0 || waitpid(pid, &status, 0) != pid) return outcome;
  outcome.killed = WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL;
  if (WIFEXITED(status)) outcome.exit_code = WEXITSTATUS(status);
  outcome.output = Slurp(log);
  return outcome;
}

class PowercutTest : public ::testing::Test {
 protected:
  void SetUp() override {
    char name[] = "/tmp/powercut_test.XXXXXX";
    ASSERT_NE(mkdtemp(name), nullptr);
    dir_ = name;
    root_ = dir_ + "/root";
    store_ = dir_ + "/store";
    count_ = dir_ + "/count";
    fs::create_directories(root_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // The script under the shim, with the root as argv[1] and `args` after.
  Outcome Run(const std::string& script, std::int64_t kill_at = 0,
              std::vector<std::string> args = {}) {
    args.insert(args.begin(), root_);
    return RunPython(script, args,
                     Environment(DEPTRACK_POWERCUT_SHIM, root_, store_, kill_at, count_), dir_);
  }

  std::string At(const std::string& name) const { return root_ + "/" + name; }

  std::string dir_, root_, store_, count_;
};

// Python helpers every writer starts with.
const std::string kPrelude = R"(
import os, sys
root = sys.argv[1]
def put(name, data, sync=True):
    fd = os.open(os.path.join(root, name), os.O_CREAT | os.O_WRONLY | os.O_TRUNC, 0o644)
    os.write(fd, data)
    if sync:
        os.fsync(fd)
    os.close(fd)
def sync_dir(name=""):
    fd = os.open(os.path.join(root, name), os.O_RDONLY | os.O_DIRECTORY)
    os.fsync(fd)
    os.close(fd)
)";

TEST_F(PowercutTest, SyncedFileWhoseFolderWasNotSyncedVanishes) {
  Seed(root_, store_);
  const Outcome run = Run(kPrelude + "put('a', b'hello')\n");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  ASSERT_EQ(Slurp(At("a")), "hello");
  Rebuild(root_, store_);
  EXPECT_FALSE(fs::exists(At("a")));
}

TEST_F(PowercutTest, FileSyncedRenamedAndFolderSyncedSurvivesWhole) {
  Seed(root_, store_);
  const Outcome run = Run(kPrelude + R"(
data = bytes(range(256)) * 1000
put('a.tmp', data)
os.rename(os.path.join(root, 'a.tmp'), os.path.join(root, 'a'))
sync_dir()
)");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  Rebuild(root_, store_);
  std::string expected;
  for (int i = 0; i < 1000; ++i) {
    for (int b = 0; b < 256; ++b) expected += static_cast<char>(b);
  }
  EXPECT_EQ(Slurp(At("a")), expected);
  EXPECT_FALSE(fs::exists(At("a.tmp")));
  EXPECT_EQ(std::distance(fs::directory_iterator(root_), fs::directory_iterator()), 1);
}

TEST_F(PowercutTest, BytesWrittenAfterTheLastSyncAreLost) {
  Seed(root_, store_);
  const Outcome run = Run(kPrelude + R"(
put('a', b'first')
sync_dir()
fd = os.open(os.path.join(root, 'a'), os.O_WRONLY | os.O_APPEND)
os.write(fd, b' second')
os.close(fd)
put('b', b'never synced', sync=False)
sync_dir()
)");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  ASSERT_EQ(Slurp(At("a")), "first second");
  Rebuild(root_, store_);
  EXPECT_EQ(Slurp(At("a")), "first");
  // Its name durable, its bytes never: an empty file, as ext4 may leave.
  ASSERT_TRUE(fs::exists(At("b")));
  EXPECT_EQ(Slurp(At("b")), "");
}

TEST_F(PowercutTest, WritesThroughAnOSyncFdAreDurableWhenTheyReturn) {
  Seed(root_, store_);
  const Outcome run = Run(kPrelude + R"(
fd = os.open(os.path.join(root, 'a'), os.O_CREAT | os.O_WRONLY | os.O_SYNC, 0o644)
os.write(fd, b'synced')
os.close(fd)
sync_dir()
fd = os.open(os.path.join(root, 'a'), os.O_WRONLY | os.O_APPEND)
os.write(fd, b' not')
os.close(fd)
)");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  Rebuild(root_, store_);
  EXPECT_EQ(Slurp(At("a")), "synced");
}

TEST_F(PowercutTest, RemovalWithoutFolderSyncComesBack) {
  Spit(At("keep"), "old");
  Spit(At("drop"), "older");
  Seed(root_, store_);
  Outcome run = Run(kPrelude + "os.unlink(os.path.join(root, 'keep'))\n");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  ASSERT_FALSE(fs::exists(At("keep")));
  Rebuild(root_, store_);
  EXPECT_EQ(Slurp(At("keep")), "old");
  EXPECT_EQ(Slurp(At("drop")), "older");

  // Rebuild seeded the store again: a removal made durable stays removed.
  run = Run(kPrelude + "os.unlink(os.path.join(root, 'drop'))\nsync_dir()\n");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  Rebuild(root_, store_);
  EXPECT_EQ(Slurp(At("keep")), "old");
  EXPECT_FALSE(fs::exists(At("drop")));
}

TEST_F(PowercutTest, NewFolderNeedsItsParentSyncedAndItsOwn) {
  const std::string writer = kPrelude + R"(
os.mkdir(os.path.join(root, 'sub'))
put('sub/f', b'inside')
if 'own' in sys.argv: sync_dir('sub')
if 'parent' in sys.argv: sync_dir()
)";
  Seed(root_, store_);
  Outcome run = Run(writer, 0, {"own"});
  ASSERT_EQ(run.exit_code, 0) << run.output;
  Rebuild(root_, store_);
  EXPECT_FALSE(fs::exists(At("sub")));

  fs::remove_all(root_);
  fs::create_directories(root_);
  Seed(root_, store_);
  run = Run(writer, 0, {"parent"});
  ASSERT_EQ(run.exit_code, 0) << run.output;
  Rebuild(root_, store_);
  EXPECT_TRUE(fs::is_directory(At("sub")));
  EXPECT_FALSE(fs::exists(At("sub/f")));

  fs::remove_all(root_);
  fs::create_directories(root_);
  Seed(root_, store_);
  run = Run(writer, 0, {"own", "parent"});
  ASSERT_EQ(run.exit_code, 0) << run.output;
  Rebuild(root_, store_);
  EXPECT_EQ(Slurp(At("sub/f")), "inside");
}

// The outbox's pattern: a new file renamed over an old one. Until the folder
// is synced the old name keeps the old bytes, even when the file system
// hands the freed inode number to a new file at once (ext4 does).
TEST_F(PowercutTest, RenameOverKeepsTheOldBytesUntilTheFolderIsSynced) {
  const std::string writer = kPrelude + R"(
put('a.tmp', b'new')
os.rename(os.path.join(root, 'a.tmp'), os.path.join(root, 'a'))
for i in range(20):
    put('c%d' % i, b'other %d' % i)
if 'sync' in sys.argv: sync_dir()
)";
  Spit(At("a"), "old");
  Seed(root_, store_);
  Outcome run = Run(writer);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  Rebuild(root_, store_);
  EXPECT_EQ(Slurp(At("a")), "old");
  EXPECT_FALSE(fs::exists(At("c0")));

  run = Run(writer, 0, {"sync"});
  ASSERT_EQ(run.exit_code, 0) << run.output;
  Rebuild(root_, store_);
  EXPECT_EQ(Slurp(At("a")), "new");
  EXPECT_EQ(Slurp(At("c7")), "other 7");
}

TEST_F(PowercutTest, SyncMakesEverythingDurable) {
  Seed(root_, store_);
  const Outcome run = Run(kPrelude + R"(
os.mkdir(os.path.join(root, 'sub'))
put('sub/f', b'deep', sync=False)
put('g', b'top', sync=False)
os.sync()
put('h', b'late', sync=False)
)");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  Rebuild(root_, store_);
  EXPECT_EQ(Slurp(At("sub/f")), "deep");
  EXPECT_EQ(Slurp(At("g")), "top");
  EXPECT_FALSE(fs::exists(At("h")));
}

TEST_F(PowercutTest, KillPointStopsJustBeforeTheNthMutatingCall) {
  // 1 open with O_CREAT, 10 writes, 1 fsync; the reads, the close and the
  // writes outside the root do not count.
  const std::string writer = kPrelude + R"(
fd = os.open(os.path.join(root, 'f'), os.O_CREAT | os.O_WRONLY, 0o644)
for i in range(10):
    os.write(fd, b'%d' % i)
os.fsync(fd)
os.close(fd)
open(os.path.join(root, 'f')).read()
print('done')
)";
  Seed(root_, store_);
  Outcome run = Run(writer);
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_EQ(ReadCount(count_), 12);
  EXPECT_EQ(Slurp(At("f")), "0123456789");

  fs::remove(At("f"));
  Seed(root_, store_);
  run = Run(writer, 5);
  EXPECT_TRUE(run.killed) << run.output;
  EXPECT_EQ(ReadCount(count_), 4);
  EXPECT_EQ(Slurp(At("f")), "012");  // the open and three writes made
  EXPECT_EQ(run.output.find("done"), std::string::npos);

  fs::remove(At("f"));
  Seed(root_, store_);
  run = Run(writer, 13);
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_EQ(ReadCount(count_), 12);
}

TEST_F(PowercutTest, NothingIsWatchedWithoutARoot) {
  std::vector<std::string> env = Environment(DEPTRACK_POWERCUT_SHIM, root_, store_, 1, count_);
  std::erase_if(env,
                [](const std::string& e) { return e.rfind("DEPTRACK_POWERCUT_ROOT=", 0) == 0; });
  const Outcome run = RunPython(kPrelude + "put('a', b'x')\n", {root_}, env, dir_);
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_EQ(ReadCount(count_), -1);
  EXPECT_EQ(Slurp(At("a")), "x");
}

// SQLite, as the outbox uses it: WAL, synchronous=FULL, one transaction per
// row; the writer notes each id once its COMMIT has returned, in a file
// outside the root.
const std::string kSqliteWriter = R"(
import os, sqlite3, sys
root, log, sync = sys.argv[1], sys.argv[2], sys.argv[3]
db = sqlite3.connect(os.path.join(root, 'outbox.db'), isolation_level=None)
db.execute('PRAGMA journal_mode=WAL')
db.execute('PRAGMA synchronous=' + sync)
committed = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
for i in range(1, 25):
    db.execute('BEGIN')
    db.execute('INSERT INTO item VALUES (?, ?)', (i, bytes([i]) * (700 * i)))
    db.execute('COMMIT')
    os.write(committed, b'%d\n' % i)
    if i == 12:
        db.execute('PRAGMA wal_checkpoint(TRUNCATE)')
db.close()
)";

// Opens the rebuilt database (without the shim): exit 0 when it is sound
// and holds every committed row whole, 1 when it lost one, 2 when broken.
const std::string kSqliteChecker = R"(
import os, sqlite3, sys
path, log = sys.argv[1], sys.argv[2]
committed = [int(x) for x in open(log).read().split()] if os.path.exists(log) else []
if not os.path.exists(path):
    print('no database'); sys.exit(2)
db = sqlite3.connect(path)
check = db.execute('PRAGMA integrity_check').fetchall()
if check != [('ok',)]:
    print('integrity', check); sys.exit(2)
rows = dict(db.execute('SELECT id, data FROM item'))
for i, data in rows.items():
    if data != bytes([i]) * (700 * i):
        print('torn row', i); sys.exit(2)
missing = [i for i in committed if i not in rows]
print('rows', len(rows), 'committed', len(committed), 'missing', missing)
sys.exit(1 if missing else 0)
)";

class PowercutSqliteTest : public PowercutTest {
 protected:
  void SetUp() override {
    PowercutTest::SetUp();
    if (HasFatalFailure()) return;
    fs::create_directories(dir_ + "/template");
    const Outcome made = RunPython(R"(
import sqlite3, sys
db = sqlite3.connect(sys.argv[1])
db.execute('PRAGMA journal_mode=WAL')
db.execute('CREATE TABLE item (id INTEGER PRIMARY KEY, data BLOB NOT NULL)')
db.commit()
db.close()
)",
                                   {dir_ + "/template/outbox.db"}, {}, dir_);
    ASSERT_EQ(made.exit_code, 0) << made.output;
  }

  // A fresh root holding the empty database, seeded; the commit log empty.
  void Fresh() {
    fs::remove_all(root_);
    fs::create_directories(root_);
    fs::copy(dir_ + "/template", root_, fs::copy_options::recursive);
    fs::remove(Log());
    Seed(root_, store_);
  }

  std::string Log() const { return dir_ + "/committed"; }

  // Cuts the power at `kill_at`, rebuilds; the checker's outcome.
  Outcome CutAndCheck(std::int64_t kill_at, const std::string& sync, bool expect_kill) {
    Fresh();
    const Outcome run = Run(kSqliteWriter, kill_at, {Log(), sync});
    EXPECT_EQ(run.killed, expect_kill) << "kill at " << kill_at << ": " << run.output;
    if (expect_kill) {
      EXPECT_EQ(ReadCount(count_), kill_at - 1);
    }
    Rebuild(root_, store_);
    return RunPython(kSqliteChecker, {At("outbox.db"), Log()}, {}, dir_);
  }

  // The number of mutating calls of a whole run.
  std::int64_t Total(const std::string& sync) {
    Fresh();
    const Outcome run = Run(kSqliteWriter, 0, {Log(), sync});
    EXPECT_EQ(run.exit_code, 0) << run.output;
    return ReadCount(count_);
  }
};

TEST_F(PowercutSqliteTest, WalWithFullSyncKeepsEveryCommittedRowAtEveryCut) {
  const std::int64_t total = Total("FULL");
  ASSERT_GT(total, 60);
  EXPECT_EQ(Total("FULL"), total) << "the writer's calls are not deterministic";

  // 30 cuts spread over the run, each at a random call in its stretch.
  std::mt19937 random(20240501);
  std::set<std::int64_t> points = {1, total};
  const int cuts = 30;
  for (int i = 0; i < cuts; ++i) {
    const std::int64_t low = 1 + total * i / cuts, high = std::max(low, total * (i + 1) / cuts);
    points.insert(std::uniform_int_distribution<std::int64_t>(low, high)(random));
  }
  for (const std::int64_t at : points) {
    const Outcome check = CutAndCheck(at, "FULL", true);
    EXPECT_EQ(check.exit_code, 0) << "kill at " << at << " of " << total << ": " << check.output;
  }
  // And a run that ends: everything there.
  const Outcome check = CutAndCheck(total + 1, "FULL", false);
  EXPECT_EQ(check.exit_code, 0) << check.output;
  EXPECT_NE(check.output.find("rows 24 committed 24"), std::string::npos) << check.output;
}

// The other way round: the shim has teeth. Without syncs a cut loses rows
// SQLite reported committed.
TEST_F(PowercutSqliteTest, WalWithoutSyncLosesCommittedRows) {
  const std::int64_t total = Total("OFF");
  ASSERT_GT(total, 20);
  int lost = 0;
  for (const std::int64_t at : {total / 2, total}) {
    const Outcome check = CutAndCheck(at, "OFF", true);
    EXPECT_NE(check.exit_code, 2) << check.output;
    if (check.exit_code == 1) ++lost;
  }
  EXPECT_GT(lost, 0);
}

TEST_F(PowercutTest, RenameWithoutSyncsLosesTheFile) {
  Seed(root_, store_);
  const Outcome run = Run(kPrelude + R"(
put('z.tmp', b'zip bytes', sync=False)
os.rename(os.path.join(root, 'z.tmp'), os.path.join(root, 'z.zip'))
print('stored')
)");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  ASSERT_TRUE(fs::exists(At("z.zip")));
  Rebuild(root_, store_);
  EXPECT_FALSE(fs::exists(At("z.zip")));
  EXPECT_FALSE(fs::exists(At("z.tmp")));
}

}  // namespace
}  // namespace deptrack::testing::powercut

// The power-cut shim: an LD_PRELOAD library that records, as the process
// runs, what a power cut would leave of one folder tree (the model and the
// store's format are described in image.hpp), and that can cut the power
// itself: SIGKILL just before the N-th mutating call into the tree.
//
// Every interposed function forwards to the next definition (libc's, or
// ASan's interceptor when the process is built with it) found with
// dlsym(RTLD_NEXT). Nothing escapes as a C++ exception, errno is left as
// the real call set it, the shim's own file work uses the real functions
// (and a thread-local flag stops any recursion), and one mutex orders the
// counter and the store's updates between threads (and around fork).
//
// Built without sanitizers; never defines its own copies of glibc's
// fortified or 64-bit redirections, so the symbol names below are exactly
// the ones it exports.
#undef _FORTIFY_SOURCE
#undef _FILE_OFFSET_BITS

#include <dirent.h>
#include <dlfcn.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/uio.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdint>
#include <string>
#include <vector>

// glibc's fortified entry points (declared by its headers only under
// _FORTIFY_SOURCE): programs built with it, Python among them, call these
// for open() without a mode.
extern "C" {
int __open_2(const char* path, int flags);
int __open64_2(const char* path, int flags);
int __openat_2(int dirfd, const char* path, int flags);
int __openat64_2(int dirfd, const char* path, int flags);
}

namespace {

// ---------------------------------------------------------------------------
// The real functions.

// clang-format off
#define DEPTRACK_POWERCUT_REAL_FUNCTIONS(X) \
  X(open) X(open64) X(openat) X(openat64) \
  X(__open_2) X(__open64_2) X(__openat_2) X(__openat64_2) \
  X(creat) X(creat64) X(fopen) X(fopen64) \
  X(mkstemp) X(mkstemp64) X(mkostemp) X(mkostemp64) \
  X(write) X(pwrite) X(pwrite64) X(writev) \
  X(pwritev) X(pwritev64) X(pwritev2) X(pwritev64v2) \
  X(fwrite) X(ftruncate) X(ftruncate64) X(truncate) X(truncate64) \
  X(fsync) X(fdatasync) X(sync) X(syncfs) \
  X(rename) X(renameat) X(renameat2) \
  X(unlink) X(unlinkat) X(remove) X(rmdir) \
  X(mkdir) X(mkdirat) X(link) X(linkat)
// clang-format on

struct RealFunctions {
#define DEPTRACK_POWERCUT_MEMBER(fn) decltype(&::fn) fn;
  DEPTRACK_POWERCUT_REAL_FUNCTIONS(DEPTRACK_POWERCUT_MEMBER)
#undef DEPTRACK_POWERCUT_MEMBER
};

RealFunctions ResolveRealFunctions() {
  RealFunctions r{};
#define DEPTRACK_POWERCUT_RESOLVE(fn) \
  r.fn = reinterpret_cast<decltype(&::fn)>(dlsym(RTLD_NEXT, #fn));
  DEPTRACK_POWERCUT_REAL_FUNCTIONS(DEPTRACK_POWERCUT_RESOLVE)
#undef DEPTRACK_POWERCUT_RESOLVE
  return r;
}

const RealFunctions& Real() {
  static const RealFunctions real = ResolveRealFunctions();
  return real;
}

// ---------------------------------------------------------------------------
// State.

// Shared by every process that runs on one store (mapped from its file
// `state`), so forks, execs and several processes count one sequence.
struct Shared {
  std::atomic<std::int64_t> count;
  std::atomic<std::int32_t> dead;  // the power is cut: no more calls, no more updates
};

struct Config {
  bool active = false;
  char root[PATH_MAX] = {};
  std::size_t root_len = 0;
  dev_t root_dev = 0;
  bool has_store = false;
  char store[PATH_MAX] = {};
  bool has_count = false;
  char count[PATH_MAX] = {};
  int count_fd = -1;
  dev_t count_dev = 0;
  ino_t count_ino = 0;
  std::int64_t kill_at = 0;
  Shared* shared = nullptr;
  Shared local{};  // without a store
};

constinit Config g;
pthread_once_t g_once = PTHREAD_ONCE_INIT;
pthread_mutex_t g_mutex = PTHREAD_MUTEX_INITIALIZER;
constinit std::atomic<std::uint64_t> g_temp_seq{0};
char g_copy_buffer[1 << 16];  // used under g_mutex only

// Set while the shim itself works: any interposed call then goes straight on.
__attribute__((tls_model("initial-exec"))) thread_local bool t_inside = false;

class Inside {
 public:
  Inside() : was_(t_inside), errno_(errno) { t_inside = true; }
  ~Inside() {
    t_inside = was_;
    errno = errno_;
  }
  Inside(const Inside&) = delete;
  Inside& operator=(const Inside&) = delete;

 private:
  bool was_;
  int errno_;
};

class Lock {
 public:
  Lock() { pthread_mutex_lock(&g_mutex); }
  ~Lock() { pthread_mutex_unlock(&g_mutex); }
  Lock(const Lock&) = delete;
  Lock& operator=(const Lock&) = delete;
};

[[noreturn]] void Die() {
  kill(getpid(), SIGKILL);
  for (;;) pause();
}

// ---------------------------------------------------------------------------
// Small file helpers on the real functions.

bool Join(char* out, std::size_t size, const char* a, const char* b) {
  const int n = (a[0] == '/' && a[1] == '\0') ? snprintf(out, size, "/%s", b)
                                              : snprintf(out, size, "%s/%s", a, b);
  return n > 0 && static_cast<std::size_t>(n) < size;
}

bool WriteAll(int fd, const char* data, std::size_t size) {
  while (size > 0) {
    const ssize_t n = Real().write(fd, data, size);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    data += n;
    size -= static_cast<std::size_t>(n);
  }
  return true;
}

// A temporary name next to `final_path`, unique in this process and thread.
bool TempName(char* out, std::size_t size, const char* final_path) {
  const int n = snprintf(out, size, "%s.tmp.%d.%ld.%llu", final_path, static_cast<int>(getpid()),
                         static_cast<long>(syscall(SYS_gettid)),
                         static_cast<unsigned long long>(g_temp_seq.fetch_add(1)));
  return n > 0 && static_cast<std::size_t>(n) < size;
}

// Writes `path` whole by temp + rename (the store's own durability does not
// matter: only its consistency when the process is killed).
bool WriteFileAtomic(const char* path, const char* data, std::size_t size) {
  char temp[PATH_MAX + 256];
  if (!TempName(temp, sizeof temp, path)) return false;
  const int fd = Real().open(temp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return false;
  const bool ok = WriteAll(fd, data, size);
  close(fd);
  if (!ok || Real().rename(temp, path) != 0) {
    Real().unlink(temp);
    return false;
  }
  return true;
}

// Copies all of `src` (read from offset 0) to `path`, atomically.
bool CopyFileAtomic(int src, const char* path) {
  char temp[PATH_MAX + 256];
  if (!TempName(temp, sizeof temp, path)) return false;
  const int fd = Real().open(temp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return false;
  bool ok = true;
  off_t offset = 0;
  for (;;) {
    const ssize_t n = pread(src, g_copy_buffer, sizeof g_copy_buffer, offset);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) ok = false;
    if (n <= 0) break;
    if (!WriteAll(fd, g_copy_buffer, static_cast<std::size_t>(n))) {
      ok = false;
      break;
    }
    offset += n;
  }
  close(fd);
  if (!ok || Real().rename(temp, path) != 0) {
    Real().unlink(temp);
    return false;
  }
  return true;
}

// The count file holds one fixed-width record, rewritten in place by one
// pwrite: never empty or short, whenever the process dies, and cheap enough
// for every call (a temp + rename each time costs a journal commit on ext4).
// The fd is checked to be still the file's before each write, in case the
// program closed it and the number now names another file of its own.
void WriteCount(std::int64_t n) {
  if (!g.has_count) return;
  struct stat st;
  if (g.count_fd < 0 || fstat(g.count_fd, &st) != 0 || st.st_dev != g.count_dev ||
      st.st_ino != g.count_ino) {
    g.count_fd = Real().open(g.count, O_WRONLY | O_CREAT | O_CLOEXEC, 0644);
    if (g.count_fd < 0 || fstat(g.count_fd, &st) != 0) return;
    g.count_dev = st.st_dev;
    g.count_ino = st.st_ino;
  }
  char text[32];
  const int len = snprintf(text, sizeof text, "%20lld\n", static_cast<long long>(n));
  if (Real().pwrite(g.count_fd, text, static_cast<std::size_t>(len), 0) == len &&
      st.st_size > len) {
    Real().ftruncate(g.count_fd, len);  // an older, longer file from elsewhere
  }
}

// ---------------------------------------------------------------------------
// Paths.

bool InRoot(const char* path) {
  if (g.root_len == 1) return path[0] == '/';
  return strncmp(path, g.root, g.root_len) == 0 &&
         (path[g.root_len] == '\0' || path[g.root_len] == '/');
}

// The path an fd was opened on (" (deleted)" dropped), if it names a file.
bool FdPath(int fd, char* out) {
  char link[64];
  snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
  const ssize_t n = readlink(link, out, PATH_MAX - 1);
  if (n <= 0) return false;
  out[n] = '\0';
  if (out[0] != '/') return false;  // socket:[..], pipe:[..], anon_inode:..
  static const char kDeleted[] = " (deleted)";
  const std::size_t len = static_cast<std::size_t>(n);
  if (len > sizeof kDeleted - 1 && strcmp(out + len - (sizeof kDeleted - 1), kDeleted) == 0) {
    out[len - (sizeof kDeleted - 1)] = '\0';
  }
  return true;
}

bool FdInRoot(int fd) {
  char path[PATH_MAX];
  return fd >= 0 && FdPath(fd, path) && InRoot(path);
}

// `path` with "." and ".." resolved and repeated slashes dropped, by text.
void Normalize(const char* path, char* out, std::size_t size) {
  std::size_t len = 0;
  out[0] = '\0';
  const char* p = path;
  while (*p != '\0') {
    while (*p == '/') ++p;
    const char* start = p;
    while (*p != '\0' && *p != '/') ++p;
    const std::size_t n = static_cast<std::size_t>(p - start);
    if (n == 0 || (n == 1 && start[0] == '.')) continue;
    if (n == 2 && start[0] == '.' && start[1] == '.') {
      while (len > 0 && out[len - 1] != '/') --len;
      if (len > 0) --len;
      out[len] = '\0';
      continue;
    }
    if (len + 1 + n + 1 > size) break;
    out[len++] = '/';
    memcpy(out + len, start, n);
    len += n;
    out[len] = '\0';
  }
  if (len == 0 && size > 1) {
    out[0] = '/';
    out[1] = '\0';
  }
}

// The canonical absolute path `path` (relative to `dirfd`) names: its
// folder resolved with realpath (symbolic links followed), its last name
// as given. False when it cannot be told.
bool AbsolutePath(int dirfd, const char* path, char* out) {
  if (path == nullptr || path[0] == '\0') return false;
  char joined[PATH_MAX * 2];
  if (path[0] == '/') {
    if (snprintf(joined, sizeof joined, "%s", path) >= static_cast<int>(sizeof joined)) {
      return false;
    }
  } else {
    char base[PATH_MAX];
    if (dirfd == AT_FDCWD) {
      if (getcwd(base, sizeof base) == nullptr) return false;
    } else if (!FdPath(dirfd, base)) {
      return false;
    }
    if (!Join(joined, sizeof joined, base, path)) return false;
  }
  std::size_t len = strlen(joined);
  while (len > 1 && joined[len - 1] == '/') joined[--len] = '\0';
  char* slash = strrchr(joined, '/');
  const char* name = slash + 1;
  char resolved[PATH_MAX];
  if (strcmp(name, ".") == 0 || strcmp(name, "..") == 0 || *name == '\0') {
    if (realpath(joined, resolved) != nullptr) {
      snprintf(out, PATH_MAX, "%s", resolved);
    } else {
      Normalize(joined, out, PATH_MAX);
    }
    return true;
  }
  char folder[PATH_MAX * 2];
  if (slash == joined) {
    snprintf(folder, sizeof folder, "/");
  } else {
    snprintf(folder, sizeof folder, "%.*s", static_cast<int>(slash - joined), joined);
  }
  if (realpath(folder, resolved) != nullptr) {
    if (!Join(out, PATH_MAX, resolved, name)) return false;
  } else {
    Normalize(joined, out, PATH_MAX);
  }
  return true;
}

bool PathInRoot(int dirfd, const char* path) {
  char absolute[PATH_MAX];
  return AbsolutePath(dirfd, path, absolute) && InRoot(absolute);
}

// ---------------------------------------------------------------------------
// The store (its format: image.hpp).

bool StorePath(char* out, std::size_t size, const char* kind, const char* name) {
  const int n = snprintf(out, size, "%s/%s/%s", g.store, kind, name);
  return n > 0 && static_cast<std::size_t>(n) < size;
}

std::uint64_t Generation(dev_t dev, ino_t ino) {
  char name[64];
  snprintf(name, sizeof name, "%llu_%llu", static_cast<unsigned long long>(dev),
           static_cast<unsigned long long>(ino));
  char path[PATH_MAX + 80];
  if (!StorePath(path, sizeof path, "gen", name)) return 0;
  const int fd = Real().open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return 0;
  char text[32] = {};
  const ssize_t n = read(fd, text, sizeof text - 1);
  close(fd);
  return n > 0 ? strtoull(text, nullptr, 10) : 0;
}

// An inode number whose last name went: a later file may reuse it, so what
// is stored of it from now on is told apart from what is stored already.
void NextGeneration(dev_t dev, ino_t ino) {
  if (!g.has_store) return;
  char name[64];
  snprintf(name, sizeof name, "%llu_%llu", static_cast<unsigned long long>(dev),
           static_cast<unsigned long long>(ino));
  char path[PATH_MAX + 80];
  if (!StorePath(path, sizeof path, "gen", name)) return;
  char text[32];
  const int len = snprintf(text, sizeof text, "%llu\n",
                           static_cast<unsigned long long>(Generation(dev, ino) + 1));
  WriteFileAtomic(path, text, static_cast<std::size_t>(len));
}

void Key(const struct stat& st, char* out, std::size_t size) {
  snprintf(out, size, "%llu_%llu_%llu", static_cast<unsigned long long>(st.st_dev),
           static_cast<unsigned long long>(st.st_ino),
           static_cast<unsigned long long>(Generation(st.st_dev, st.st_ino)));
}

void SnapshotContent(int fd, const struct stat& st) {
  if (st.st_nlink == 0) return;  // no name left to find it by
  char key[96];
  Key(st, key, sizeof key);
  char path[PATH_MAX + 128];
  if (!StorePath(path, sizeof path, "content", key)) return;
  CopyFileAtomic(fd, path);
}

// Records the names in the folder open as `dirfd` (consumed) as durable.
// When `files` and `folders` are given, also lists what is in it.
void SnapshotListing(int dirfd, std::vector<std::string>* files,
                     std::vector<std::string>* folders) {
  struct stat self;
  if (fstat(dirfd, &self) != 0) {
    close(dirfd);
    return;
  }
  DIR* dir = fdopendir(dirfd);
  if (dir == nullptr) {
    close(dirfd);
    return;
  }
  std::string listing;
  while (struct dirent* entry = readdir(dir)) {
    const char* name = entry->d_name;
    if (strcmp(name, ".") == 0 || strcmp(name, "..") == 0) continue;
    struct stat st;
    if (fstatat(::dirfd(dir), name, &st, AT_SYMLINK_NOFOLLOW) != 0) continue;
    char type;
    if (S_ISREG(st.st_mode)) {
      type = 'f';
      if (files != nullptr) files->emplace_back(name);
    } else if (S_ISDIR(st.st_mode)) {
      type = 'd';
      if (folders != nullptr) folders->emplace_back(name);
    } else {
      continue;  // symbolic links and special files are not modelled
    }
    char key[96];
    Key(st, key, sizeof key);
    char head[160];
    snprintf(head, sizeof head, "%c %o %s %zu:", type, static_cast<unsigned>(st.st_mode & 07777),
             key, strlen(name));
    listing += head;
    listing += name;
    listing += '\n';
  }
  closedir(dir);
  char key[96];
  Key(self, key, sizeof key);
  char path[PATH_MAX + 128];
  if (!StorePath(path, sizeof path, "dir", key)) return;
  WriteFileAtomic(path, listing.data(), listing.size());
}

// Reopens an fd by its /proc name: a new open file description, so reading
// it moves no offset of the caller's.
int Reopen(int fd, int flags) {
  char link[64];
  snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
  return Real().open(link, flags | O_CLOEXEC);
}

// What an fsync of `fd` makes durable: a file's bytes or a folder's names.
void SnapshotFd(int fd) {
  if (!g.has_store) return;
  if (g.shared->dead.load() != 0) Die();
  struct stat st;
  if (fstat(fd, &st) != 0) return;
  if (S_ISREG(st.st_mode)) {
    const int copy = Reopen(fd, O_RDONLY);
    if (copy >= 0) {
      SnapshotContent(copy, st);
      close(copy);
    } else {
      SnapshotContent(fd, st);  // pread on the caller's fd moves no offset
    }
  } else if (S_ISDIR(st.st_mode)) {
    const int copy = Reopen(fd, O_RDONLY | O_DIRECTORY);
    if (copy >= 0) SnapshotListing(copy, nullptr, nullptr);
  }
}

// sync(): all of the tree durable.
void SnapshotTree(int dirfd, int depth) {
  if (depth > 256) {
    close(dirfd);
    return;
  }
  const int listing_fd = dup(dirfd);
  std::vector<std::string> files, folders;
  if (listing_fd >= 0) SnapshotListing(listing_fd, &files, &folders);
  for (const std::string& name : files) {
    const int fd = Real().openat(dirfd, name.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    if (fd < 0) continue;
    struct stat st;
    if (fstat(fd, &st) == 0 && S_ISREG(st.st_mode)) SnapshotContent(fd, st);
    close(fd);
  }
  for (const std::string& name : folders) {
    const int fd =
        Real().openat(dirfd, name.c_str(), O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
    if (fd >= 0) SnapshotTree(fd, depth + 1);
  }
  close(dirfd);
}

void SnapshotAll() {
  if (!g.has_store) return;
  if (g.shared->dead.load() != 0) Die();
  const int fd = Real().open(g.root, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) SnapshotTree(fd, 0);
}

// ---------------------------------------------------------------------------
// Setup, counting and the kill.

void Init() {
  Inside inside;
  Real();
  const char* root = getenv("DEPTRACK_POWERCUT_ROOT");
  if (root == nullptr || root[0] != '/') return;
  char resolved[PATH_MAX];
  if (realpath(root, resolved) != nullptr) {
    snprintf(g.root, sizeof g.root, "%s", resolved);
  } else {
    Normalize(root, g.root, sizeof g.root);
  }
  g.root_len = strlen(g.root);
  struct stat root_st {};
  const bool root_exists = stat(g.root, &root_st) == 0;
  g.root_dev = root_st.st_dev;

  g.shared = &g.local;
  const char* store = getenv("DEPTRACK_POWERCUT_STORE");
  if (store != nullptr && store[0] == '/') {
    Real().mkdir(store, 0755);
    if (realpath(store, resolved) != nullptr) {
      snprintf(g.store, sizeof g.store, "%s", resolved);
      g.has_store = true;
      char path[PATH_MAX + 16];
      for (const char* kind : {"content", "dir", "gen"}) {
        snprintf(path, sizeof path, "%s/%s", g.store, kind);
        Real().mkdir(path, 0755);
      }
      snprintf(path, sizeof path, "%s/state", g.store);
      const int fd = Real().open(path, O_RDWR | O_CREAT | O_CLOEXEC, 0644);
      struct stat st {};
      if (fd >= 0 && fstat(fd, &st) == 0 &&
          (st.st_size >= 4096 || Real().ftruncate(fd, 4096) == 0)) {
        void* map = mmap(nullptr, 4096, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
        if (map != MAP_FAILED) g.shared = static_cast<Shared*>(map);
      }
      if (fd >= 0) close(fd);
      snprintf(path, sizeof path, "%s/root", g.store);
      if (root_exists && access(path, F_OK) != 0) {
        char key[96];
        Key(root_st, key, sizeof key);
        std::size_t len = strlen(key);
        key[len++] = '\n';
        WriteFileAtomic(path, key, len);
      }
    }
  }
  const char* count = getenv("DEPTRACK_POWERCUT_COUNT");
  if (count != nullptr && count[0] != '\0') {
    snprintf(g.count, sizeof g.count, "%s", count);
    g.has_count = true;
  }
  const char* at = getenv("DEPTRACK_POWERCUT_AT");
  if (at != nullptr) g.kill_at = strtoll(at, nullptr, 10);
  pthread_atfork([] { pthread_mutex_lock(&g_mutex); }, [] { pthread_mutex_unlock(&g_mutex); },
                 [] { pthread_mutex_unlock(&g_mutex); });
  g.active = true;
}

// Whether to look at this call at all.
bool Active() {
  if (t_inside) return false;
  pthread_once(&g_once, Init);
  return g.active;
}

// One mutating call into the tree, about to be made (under g_mutex): counts
// it, or cuts the power instead.
void Tick() {
  if (g.shared->dead.load() != 0) Die();
  const std::int64_t n = g.shared->count.fetch_add(1) + 1;
  if (g.kill_at > 0 && n >= g.kill_at) {
    g.shared->dead.store(1);
    WriteCount(n - 1);
    Die();
  }
  WriteCount(n);
}

__attribute__((constructor)) void PowercutStart() {
  if (!Active()) return;
  Inside inside;
  Lock lock;
  WriteCount(g.shared->count.load());
}

__attribute__((destructor)) void PowercutStop() {
  if (!Active()) return;
  Inside inside;
  Lock lock;
  WriteCount(g.shared->count.load());
}

// ---------------------------------------------------------------------------
// The shapes of call.

bool Creates(int flags) {
  return (flags & (O_CREAT | O_TRUNC)) != 0 || (flags & O_TMPFILE) == O_TMPFILE;
}

bool TakesMode(int flags) { return (flags & O_CREAT) != 0 || (flags & O_TMPFILE) == O_TMPFILE; }

// A call that makes or changes a name at `path`: counted when in the tree.
void BeforePathCall(int dirfd, const char* path) {
  if (!Active()) return;
  try {
    Inside inside;
    if (!PathInRoot(dirfd, path)) return;
    Lock lock;
    Tick();
  } catch (...) {
  }
}

// A call that writes through an fd: counted when in the tree.
bool BeforeFdCall(int fd) {
  if (!Active()) return false;
  Inside inside;
  if (!FdInRoot(fd)) return false;
  Lock lock;
  Tick();
  return true;
}

// After a write through a watched fd: an O_SYNC/O_DSYNC fd is durable as
// soon as the write returns.
void AfterWrite(int fd, ssize_t written) {
  if (written <= 0) return;
  try {
    Inside inside;
    const int flags = fcntl(fd, F_GETFL);
    if (flags < 0 || (flags & O_DSYNC) == 0) return;
    Lock lock;
    SnapshotFd(fd);
  } catch (...) {
  }
}

template <typename Call>
int SyncCall(int fd, Call call) {
  const bool watched = BeforeFdCall(fd);
  const int result = call();
  if (watched && result == 0) {
    try {
      Inside inside;
      Lock lock;
      SnapshotFd(fd);
    } catch (...) {
    }
  }
  return result;
}

// The inode a call may take the last name of: a file with one link, or a
// folder.
struct Victim {
  bool set = false;
  dev_t dev = 0;
  ino_t ino = 0;
};

Victim VictimAt(int dirfd, const char* path) {
  Victim victim;
  struct stat st;
  if (path != nullptr && fstatat(dirfd, path, &st, AT_SYMLINK_NOFOLLOW) == 0 &&
      ((S_ISREG(st.st_mode) && st.st_nlink == 1) || S_ISDIR(st.st_mode))) {
    victim.set = true;
    victim.dev = st.st_dev;
    victim.ino = st.st_ino;
  }
  return victim;
}

// A call that removes a name (`gone` at `dirfd`), or renames `from` onto it:
// counted when either is in the tree; the inode it frees gets a new
// generation. The lock is held across the real call so that no other
// thread's snapshot sees the freed number under its old generation.
template <typename Call>
int RemovingCall(int dirfd, const char* gone, int from_dirfd, const char* from, bool frees,
                 Call call) {
  if (!Active()) return call();
  bool watched = false;
  try {
    Inside inside;
    watched = PathInRoot(dirfd, gone) || (from != nullptr && PathInRoot(from_dirfd, from));
  } catch (...) {
  }
  if (!watched) return call();
  Lock lock;
  Victim victim;
  {
    Inside inside;
    Tick();
    if (frees) {
      victim = VictimAt(dirfd, gone);
      if (victim.set && from != nullptr) {
        struct stat st;
        if (fstatat(from_dirfd, from, &st, AT_SYMLINK_NOFOLLOW) == 0 && st.st_dev == victim.dev &&
            st.st_ino == victim.ino) {
          victim.set = false;  // a rename onto another name of itself changes nothing
        }
      }
    }
  }
  const int result = call();
  if (result == 0 && victim.set) {
    try {
      Inside inside;
      NextGeneration(victim.dev, victim.ino);
    } catch (...) {
    }
  }
  return result;
}

}  // namespace

// ---------------------------------------------------------------------------
// The interposed functions.

extern "C" {

#define DEPTRACK_POWERCUT_MODE(flags)                   \
  mode_t mode = 0;                                      \
  if (TakesMode(flags)) {                               \
    va_list args;                                       \
    va_start(args, flags);                              \
    mode = static_cast<mode_t>(va_arg(args, unsigned)); \
    va_end(args);                                       \
  }

int open(const char* path, int flags, ...) {
  DEPTRACK_POWERCUT_MODE(flags)
  if (Creates(flags)) BeforePathCall(AT_FDCWD, path);
  return Real().open(path, flags, mode);
}

int open64(const char* path, int flags, ...) {
  DEPTRACK_POWERCUT_MODE(flags)
  if (Creates(flags)) BeforePathCall(AT_FDCWD, path);
  return Real().open64(path, flags, mode);
}

int openat(int dirfd, const char* path, int flags, ...) {
  DEPTRACK_POWERCUT_MODE(flags)
  if (Creates(flags)) BeforePathCall(dirfd, path);
  return Real().openat(dirfd, path, flags, mode);
}

int openat64(int dirfd, const char* path, int flags, ...) {
  DEPTRACK_POWERCUT_MODE(flags)
  if (Creates(flags)) BeforePathCall(dirfd, path);
  return Real().openat64(dirfd, path, flags, mode);
}

int __open_2(const char* path, int flags) {
  if (Creates(flags)) BeforePathCall(AT_FDCWD, path);
  return Real().__open_2(path, flags);
}

int __open64_2(const char* path, int flags) {
  if (Creates(flags)) BeforePathCall(AT_FDCWD, path);
  return Real().__open64_2(path, flags);
}

int __openat_2(int dirfd, const char* path, int flags) {
  if (Creates(flags)) BeforePathCall(dirfd, path);
  return Real().__openat_2(dirfd, path, flags);
}

int __openat64_2(int dirfd, const char* path, int flags) {
  if (Creates(flags)) BeforePathCall(dirfd, path);
  return Real().__openat64_2(dirfd, path, flags);
}

int creat(const char* path, mode_t mode) {
  BeforePathCall(AT_FDCWD, path);
  return Real().creat(path, mode);
}

int creat64(const char* path, mode_t mode) {
  BeforePathCall(AT_FDCWD, path);
  return Real().creat64(path, mode);
}

// stdio and libstdc++'s file streams open through these, and glibc's
// fopen reaches open only inside itself, where no interposing reaches.
static bool StdioCreates(const char* mode) {
  return mode != nullptr && (strchr(mode, 'w') != nullptr || strchr(mode, 'a') != nullptr);
}

FILE* fopen(const char* path, const char* mode) {
  if (StdioCreates(mode)) BeforePathCall(AT_FDCWD, path);
  return Real().fopen(path, mode);
}

FILE* fopen64(const char* path, const char* mode) {
  if (StdioCreates(mode)) BeforePathCall(AT_FDCWD, path);
  return Real().fopen64(path, mode);
}

int mkstemp(char* path) {
  BeforePathCall(AT_FDCWD, path);
  return Real().mkstemp(path);
}

int mkstemp64(char* path) {
  BeforePathCall(AT_FDCWD, path);
  return Real().mkstemp64(path);
}

int mkostemp(char* path, int flags) {
  BeforePathCall(AT_FDCWD, path);
  return Real().mkostemp(path, flags);
}

int mkostemp64(char* path, int flags) {
  BeforePathCall(AT_FDCWD, path);
  return Real().mkostemp64(path, flags);
}

ssize_t write(int fd, const void* data, size_t size) {
  const bool watched = BeforeFdCall(fd);
  const ssize_t result = Real().write(fd, data, size);
  if (watched) AfterWrite(fd, result);
  return result;
}

ssize_t pwrite(int fd, const void* data, size_t size, off_t offset) {
  const bool watched = BeforeFdCall(fd);
  const ssize_t result = Real().pwrite(fd, data, size, offset);
  if (watched) AfterWrite(fd, result);
  return result;
}

ssize_t pwrite64(int fd, const void* data, size_t size, off64_t offset) {
  const bool watched = BeforeFdCall(fd);
  const ssize_t result = Real().pwrite64(fd, data, size, offset);
  if (watched) AfterWrite(fd, result);
  return result;
}

ssize_t writev(int fd, const struct iovec* iov, int count) {
  const bool watched = BeforeFdCall(fd);
  const ssize_t result = Real().writev(fd, iov, count);
  if (watched) AfterWrite(fd, result);
  return result;
}

ssize_t pwritev(int fd, const struct iovec* iov, int count, off_t offset) {
  const bool watched = BeforeFdCall(fd);
  const ssize_t result = Real().pwritev(fd, iov, count, offset);
  if (watched) AfterWrite(fd, result);
  return result;
}

ssize_t pwritev64(int fd, const struct iovec* iov, int count, off64_t offset) {
  const bool watched = BeforeFdCall(fd);
  const ssize_t result = Real().pwritev64(fd, iov, count, offset);
  if (watched) AfterWrite(fd, result);
  return result;
}

ssize_t pwritev2(int fd, const struct iovec* iov, int count, off_t offset, int flags) {
  const bool watched = BeforeFdCall(fd);
  const ssize_t result = Real().pwritev2(fd, iov, count, offset, flags);
  if (watched) AfterWrite(fd, result);
  return result;
}

ssize_t pwritev64v2(int fd, const struct iovec* iov, int count, off64_t offset, int flags) {
  const bool watched = BeforeFdCall(fd);
  const ssize_t result = Real().pwritev64v2(fd, iov, count, offset, flags);
  if (watched) AfterWrite(fd, result);
  return result;
}

// Counted per call: stdio's own flushes reach write inside glibc only.
size_t fwrite(const void* data, size_t size, size_t count, FILE* stream) {
  if (size != 0 && count != 0) BeforeFdCall(fileno(stream));
  return Real().fwrite(data, size, count, stream);
}

int ftruncate(int fd, off_t length) noexcept {
  BeforeFdCall(fd);
  return Real().ftruncate(fd, length);
}

int ftruncate64(int fd, off64_t length) noexcept {
  BeforeFdCall(fd);
  return Real().ftruncate64(fd, length);
}

int truncate(const char* path, off_t length) noexcept {
  BeforePathCall(AT_FDCWD, path);
  return Real().truncate(path, length);
}

int truncate64(const char* path, off64_t length) noexcept {
  BeforePathCall(AT_FDCWD, path);
  return Real().truncate64(path, length);
}

int fsync(int fd) {
  return SyncCall(fd, [fd] { return Real().fsync(fd); });
}

int fdatasync(int fd) {
  return SyncCall(fd, [fd] { return Real().fdatasync(fd); });
}

void sync() noexcept {
  Real().sync();
  if (!Active()) return;
  try {
    Inside inside;
    Lock lock;
    SnapshotAll();
  } catch (...) {
  }
}

int syncfs(int fd) noexcept {
  const int result = Real().syncfs(fd);
  if (result != 0 || !Active()) return result;
  try {
    Inside inside;
    struct stat st;
    if (fstat(fd, &st) == 0 && st.st_dev == g.root_dev) {
      Lock lock;
      SnapshotAll();
    }
  } catch (...) {
  }
  return result;
}

int rename(const char* from, const char* to) noexcept {
  return RemovingCall(AT_FDCWD, to, AT_FDCWD, from, true, [&] { return Real().rename(from, to); });
}

int renameat(int from_dirfd, const char* from, int to_dirfd, const char* to) noexcept {
  return RemovingCall(to_dirfd, to, from_dirfd, from, true,
                      [&] { return Real().renameat(from_dirfd, from, to_dirfd, to); });
}

int renameat2(int from_dirfd, const char* from, int to_dirfd, const char* to,
              unsigned flags) noexcept {
  const bool frees = (flags & (RENAME_EXCHANGE | RENAME_NOREPLACE)) == 0;
  return RemovingCall(to_dirfd, to, from_dirfd, from, frees,
                      [&] { return Real().renameat2(from_dirfd, from, to_dirfd, to, flags); });
}

int unlink(const char* path) noexcept {
  return RemovingCall(AT_FDCWD, path, AT_FDCWD, nullptr, true, [&] { return Real().unlink(path); });
}

int unlinkat(int dirfd, const char* path, int flags) noexcept {
  return RemovingCall(dirfd, path, AT_FDCWD, nullptr, true,
                      [&] { return Real().unlinkat(dirfd, path, flags); });
}

int remove(const char* path) noexcept {
  return RemovingCall(AT_FDCWD, path, AT_FDCWD, nullptr, true, [&] { return Real().remove(path); });
}

int rmdir(const char* path) noexcept {
  return RemovingCall(AT_FDCWD, path, AT_FDCWD, nullptr, true, [&] { return Real().rmdir(path); });
}

int mkdir(const char* path, mode_t mode) noexcept {
  BeforePathCall(AT_FDCWD, path);
  return Real().mkdir(path, mode);
}

int mkdirat(int dirfd, const char* path, mode_t mode) noexcept {
  BeforePathCall(dirfd, path);
  return Real().mkdirat(dirfd, path, mode);
}

int link(const char* from, const char* to) noexcept {
  BeforePathCall(AT_FDCWD, to);
  return Real().link(from, to);
}

int linkat(int from_dirfd, const char* from, int to_dirfd, const char* to, int flags) noexcept {
  BeforePathCall(to_dirfd, to);
  return Real().linkat(from_dirfd, from, to_dirfd, to, flags);
}

}  // extern "C"

#pragma once
// A power cut, simulated: what a folder tree would hold after the power
// went at a given moment, for crash-consistency tests of code that makes
// its files durable with fsync (the outbox's SQLite database and its zips).
//
// The shim (tests/powercut/shim.cpp, target deptrack_powercut) is preloaded
// into the process under test. As the process runs it keeps, in a store
// folder outside the tree, the tree's *durable image* in the classic model
// of crash-consistency work (ALICE and others: every file-system operation
// not yet persisted is lost at the cut):
//   - a file's bytes become durable at fsync/fdatasync of an fd on it (the
//     shim copies the file's bytes at that moment, keyed by its inode), or
//     when a write through an O_SYNC/O_DSYNC fd returns;
//   - a folder's names (name -> inode, for regular files and folders) become
//     durable at fsync/fdatasync of an fd on that folder (the shim lists it);
//     a new folder exists after the cut only once its parent was synced, and
//     holds only what its own last sync listed;
//   - sync(), and syncfs() on the tree's file system, make all of it durable.
// The cut itself: with a kill point N the shim sends itself SIGKILL just
// before the N-th mutating call into the tree, counted since the last Seed
// or Rebuild over all processes on one store (forks and execs included):
// write, pwrite(64), writev, pwritev(64)(v2), fwrite, ftruncate(64),
// truncate(64), fsync, fdatasync, rename, renameat(2), unlink(at), remove,
// rmdir, mkdir(at), link(at), open/open64/openat/openat64 (and glibc's
// fortified __open*_2) with O_CREAT, O_TRUNC or O_TMPFILE, creat(64),
// fopen(64) for writing, mkstemp/mkostemp(64). A call counts when its fd
// (by readlink of /proc/self/fd/N) or its path (folder resolved with
// realpath) lies in the tree. After the cut every other shimmed process on
// the store dies at its next counted call, and the store takes no more
// updates: a cut stops the whole machine.
//
// Rebuild then puts the durable image in the tree's place: a name exists
// iff its parent's last durable listing had it (from the root down); a
// file's bytes are its inode's last durable copy, or none (an empty file,
// as ext4 may leave one whose entry was durable and its data not); names
// never made durable vanish; names removed but not durably removed come
// back with their durable bytes.
//
// Limits of the model:
//   - It gives one crash state per kill point, the most pessimistic one
//     (nothing beyond what was synced), not every state a real file system
//     may leave (writeback may persist any later write, a rename may persist
//     before or after data on other file systems, ext4's auto_da_alloc
//     flushes a file renamed over another). Code that passes here is right
//     for POSIX's promise; code that only fails here may still pass on ext4.
//   - A sync snapshots the whole file as it is after the sync returns, so a
//     write another thread makes meanwhile counts as synced too.
//   - Writes and truncations not followed by a sync are all lost together:
//     no torn or partial writes, no reordering among unsynced writes (a
//     file's durable bytes are always some earlier synced version of it).
//   - Only regular files and folders: symbolic links, fifos, sockets,
//     owners, times and extended attributes are not kept (permission bits
//     are). Hard links to one inode come back as hard links.
//   - Writes through mmap (msync), fallocate, sync_file_range and io_uring
//     are not seen; stdio's buffered writes count per fwrite call (its
//     flushes call glibc's internal write, which nothing can interpose), and
//     fputs/fprintf and friends do not count. Bytes are still right: a
//     sync copies what the file holds, however it got there.
//   - Calls made through the raw syscall() or by statically linked code are
//     not seen; only calls through glibc's exported names are.
//   - Inode numbers are told apart by a generation bumped when the shim sees
//     an inode's last name go (unlink, rename over it), so a number the file
//     system reuses for a new file does not give the old name the new
//     bytes. Names removed by processes without the shim are not seen.
//   - The store is written atomically (temp + rename) after every update,
//     so it is consistent whenever the process is killed, but between
//     processes only the counter is shared memory; two processes on one
//     store racing a sync of one folder keep whichever listing lands last.
//     Concurrent processes on one store work; they are simply not ordered.
//   - sync() and syncfs() are no kill points (not counted). A signal
//     handler that writes into the tree while its thread is inside the shim
//     would deadlock on the shim's mutex (SQLite and the outbox do not).
//   - The store's contents are valid only for the inodes of the tree they
//     were taken from: Seed right before a run (Rebuild seeds again itself).
//
// Store layout (STORE/): state (the shared counter and cut flag, mapped by
// the shim), root (the root folder's key), content/KEY (a file's durable
// bytes), dir/KEY (a folder's durable listing: one line per name,
// "T MODE KEY LEN:NAME" with T f or d, MODE octal, LEN the name's length in
// bytes), gen/DEV_INO (the current generation of an inode number). KEY is
// DEV_INO_GEN in decimal.
//
// The shim's variables: DEPTRACK_POWERCUT_ROOT (absolute; unset: the shim
// does nothing), DEPTRACK_POWERCUT_STORE (absolute, outside the root;
// unset: only counting and the kill), DEPTRACK_POWERCUT_AT (N > 0: the kill
// point), DEPTRACK_POWERCUT_COUNT (a file the shim keeps the count of
// mutating calls made so far in: a space-padded decimal of fixed width,
// rewritten in place by one pwrite at start, after each counted call and at
// exit, so it is never empty or partial, even after a SIGKILL; at a kill,
// N - 1; shared by the processes on one store). Preloaded into an ASan
// binary, the child needs ASAN_OPTIONS=verify_asan_link_order=0 (not set
// by Environment).
#include <cstdint>
#include <string>
#include <vector>

namespace deptrack::testing::powercut {

// Makes everything now under `root` durable (a clean start): empties
// `store` (made if missing) and records the tree in it, with the counter at
// zero. Throws std::runtime_error on failure.
void Seed(const std::string& root, const std::string& store);

// After a cut (or a clean exit): replaces all that is under `root` with the
// durable image recorded in `store`, then seeds `store` from the result, so
// a next run on the same store starts clean. Throws std::runtime_error
// when `store` holds no image.
void Rebuild(const std::string& root, const std::string& store);

// "NAME=value" strings to add to a child's environment: LD_PRELOAD of
// `shim_path` and the shim's variables above (`kill_at` 0: never; an empty
// `count_file`: none). Paths are made absolute.
std::vector<std::string> Environment(const std::string& shim_path, const std::string& root,
                                     const std::string& store, std::int64_t kill_at,
                                     const std::string& count_file);

// The count a shim left in `count_file`; -1 when there is none.
std::int64_t ReadCount(const std::string& count_file);

}  // namespace deptrack::testing::powercut

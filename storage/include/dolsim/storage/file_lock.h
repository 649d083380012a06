// An exclusive lock on a database file, held for a process's life (issue 10).
//
// SQLite's own locks are per transaction: two dolsimd on one file both open it, and the second
// one's crash recovery requeues the first one's runs in flight, which then run twice. So the one
// process that writes a database (dolsimd, `dolsim sim`) first takes an exclusive flock(2) on a
// side file, `<db>-lock`, and keeps it until it exits; the kernel drops it when the process dies,
// even by kill -9, so a stale lock never needs cleaning. The file holds the holder's pid and
// program name, for the refusal's message. Readers (read-only connections, backups) need no lock:
// WAL gives them consistent snapshots.
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"

namespace dolsim::storage {

class DatabaseLock {
 public:
  // Takes the lock of the database at db_path (creating `<db_path>-lock`), without waiting.
  // `program` names the holder in the lock file ("dolsimd", "dolsim sim"). FailedPrecondition
  // when another open of the lock file holds it (another process, or another DatabaseLock in
  // this one), naming the holder's pid and program:
  //   database 'x.db' is in use by dolsimd (pid 1234; lock file 'x.db-lock')
  // In-memory databases (":memory:", "") need no lock: a lock that holds nothing is returned.
  static absl::StatusOr<std::unique_ptr<DatabaseLock>> Acquire(const std::string& db_path,
                                                               std::string_view program);
  ~DatabaseLock();  // releases the lock; the file stays (removing it would race a new holder)
  DatabaseLock(const DatabaseLock&) = delete;
  DatabaseLock& operator=(const DatabaseLock&) = delete;

  // The lock file's path ("" for an in-memory database).
  const std::string& path() const { return path_; }

 private:
  DatabaseLock(int fd, std::string path) : fd_(fd), path_(std::move(path)) {}
  int fd_ = -1;
  std::string path_;
};

// The lock file of a database: db_path + "-lock".
std::string LockFilePath(const std::string& db_path);

}  // namespace dolsim::storage

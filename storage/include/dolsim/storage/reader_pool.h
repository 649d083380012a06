// The read-only connections of the RPC handlers: each call leases one connection for the duration
// of its reads, so handlers never share a connection and never touch the writer's. The database
// is in WAL mode: readers see the last committed state and never wait for the writer.
//
// The pool has a fixed ceiling: at most max_open connections ever exist, opened lazily and then
// kept (never closed and reopened: SQLite on Unix cannot close a connection's descriptor while
// another connection of the process holds a POSIX lock on the file, so churning connections under
// load left hundreds of descriptors open). When all are leased, Acquire waits for one, up to
// acquire_timeout, then answers Unavailable; 1 000 Watch streams thus share max_open connections.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "dolsim/storage/database.h"

namespace dolsim::storage {

class ReaderPool {
 public:
  // Connections open lazily (read-only, busy_timeout_ms), at most max_open (>= 1) of them.
  ReaderPool(std::string db_path, int busy_timeout_ms, size_t max_open = 16,
             std::chrono::milliseconds acquire_timeout = std::chrono::seconds(10));
  ReaderPool(const ReaderPool&) = delete;
  ReaderPool& operator=(const ReaderPool&) = delete;

  // A leased connection, returned to the pool on destruction. Use from one thread at a time.
  class Lease {
   public:
    Lease(Lease&& other) noexcept : pool_(other.pool_), db_(std::move(other.db_)) {}
    Lease& operator=(Lease&&) = delete;
    ~Lease();
    Database& operator*() const { return *db_; }
    Database* operator->() const { return db_.get(); }

   private:
    friend class ReaderPool;
    Lease(ReaderPool* pool, std::unique_ptr<Database> db)
        : pool_(pool), db_(std::move(db)) {}
    ReaderPool* pool_;
    std::unique_ptr<Database> db_;
  };

  // An idle connection, a new one while fewer than max_open exist, or the first one returned
  // within acquire_timeout (Unavailable after it). Thread-safe.
  absl::StatusOr<Lease> Acquire();

  // Connections open now (leased or idle); never more than max_open.
  size_t open() const;
  size_t max_open() const { return max_open_; }

 private:
  // Idle connections that keep their page caches; the others release theirs when returned.
  static constexpr size_t kWarmIdle = 2;
  void Return(std::unique_ptr<Database> db);

  // Constant after construction.
  const std::string db_path_;
  const int busy_timeout_ms_;
  const size_t max_open_;
  const std::chrono::milliseconds acquire_timeout_;

  mutable std::mutex mu_;
  std::condition_variable returned_;
  std::vector<std::unique_ptr<Database>> idle_ ABSL_GUARDED_BY(mu_);
  size_t open_ ABSL_GUARDED_BY(mu_) = 0;  // idle + leased + being opened
};

}  // namespace dolsim::storage

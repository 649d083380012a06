// A small pool of read-only connections for the RPC handlers: each call leases one connection
// for the duration of its reads, so handlers never share a connection and never touch the
// writer's. The database is in WAL mode: readers see the last committed state and never wait for
// the writer.
#pragma once

#include <cstddef>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "dolsim/storage/database.h"

namespace dolsim::service {

class ReaderPool {
 public:
  // Connections open lazily (read-only, busy_timeout_ms); at most max_idle are kept between
  // leases, the rest are closed when returned.
  ReaderPool(std::string db_path, int busy_timeout_ms, size_t max_idle = 8);
  ReaderPool(const ReaderPool&) = delete;
  ReaderPool& operator=(const ReaderPool&) = delete;

  // A leased connection, returned to the pool on destruction. Use from one thread at a time.
  class Lease {
   public:
    Lease(Lease&& other) noexcept : pool_(other.pool_), db_(std::move(other.db_)) {}
    Lease& operator=(Lease&&) = delete;
    ~Lease();
    storage::Database& operator*() const { return *db_; }
    storage::Database* operator->() const { return db_.get(); }

   private:
    friend class ReaderPool;
    Lease(ReaderPool* pool, std::unique_ptr<storage::Database> db)
        : pool_(pool), db_(std::move(db)) {}
    ReaderPool* pool_;
    std::unique_ptr<storage::Database> db_;
  };

  // An idle connection, or a new one. Thread-safe.
  absl::StatusOr<Lease> Acquire();

 private:
  void Return(std::unique_ptr<storage::Database> db);

  // Constant after construction.
  const std::string db_path_;
  const int busy_timeout_ms_;
  const size_t max_idle_;

  std::mutex mu_;
  std::vector<std::unique_ptr<storage::Database>> idle_ ABSL_GUARDED_BY(mu_);
};

}  // namespace dolsim::service

#include "dolsim/storage/reader_pool.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"

namespace dolsim::storage {

ReaderPool::ReaderPool(std::string db_path, int busy_timeout_ms, size_t max_open,
                       std::chrono::milliseconds acquire_timeout)
    : db_path_(std::move(db_path)),
      busy_timeout_ms_(busy_timeout_ms),
      max_open_(std::max<size_t>(1, max_open)),
      acquire_timeout_(acquire_timeout) {}

ReaderPool::Lease::~Lease() {
  if (db_ != nullptr) pool_->Return(std::move(db_));
}

absl::StatusOr<ReaderPool::Lease> ReaderPool::Acquire() {
  {
    std::unique_lock<std::mutex> lock(mu_);
    const bool available = returned_.wait_for(
        lock, acquire_timeout_, [&] { return !idle_.empty() || open_ < max_open_; });
    if (!available) {
      return absl::UnavailableError(absl::StrCat("all ", max_open_,
                                                 " database readers stayed busy for ",
                                                 acquire_timeout_.count(), " ms; retry"));
    }
    if (!idle_.empty()) {
      std::unique_ptr<Database> db = std::move(idle_.back());
      idle_.pop_back();
      return Lease(this, std::move(db));
    }
    ++open_;  // reserved while it opens, outside the lock
  }
  absl::StatusOr<std::unique_ptr<Database>> db =
      Database::Open(db_path_, {.read_only = true, .busy_timeout_ms = busy_timeout_ms_});
  if (!db.ok()) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      --open_;
    }
    returned_.notify_one();
    return db.status();
  }
  return Lease(this, *std::move(db));
}

void ReaderPool::Return(std::unique_ptr<Database> db) {
  bool spare;
  {
    std::lock_guard<std::mutex> lock(mu_);
    spare = idle_.size() >= kWarmIdle;
  }
  // Idle connections are reused last in, first out, so beyond the first kWarmIdle they wait for
  // the next burst: their page caches (up to 2 MiB each) go back to the heap meanwhile, and RSS
  // falls back after a load instead of keeping max_open warm caches.
  if (spare) db->ReleaseMemory();
  {
    std::lock_guard<std::mutex> lock(mu_);
    idle_.push_back(std::move(db));
  }
  returned_.notify_one();
}

size_t ReaderPool::open() const {
  std::lock_guard<std::mutex> lock(mu_);
  return open_;
}

}  // namespace dolsim::storage

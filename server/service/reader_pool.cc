#include "dolsim/service/reader_pool.h"

#include <utility>

namespace dolsim::service {

ReaderPool::ReaderPool(std::string db_path, int busy_timeout_ms, size_t max_idle)
    : db_path_(std::move(db_path)), busy_timeout_ms_(busy_timeout_ms), max_idle_(max_idle) {}

ReaderPool::Lease::~Lease() {
  if (db_ != nullptr) pool_->Return(std::move(db_));
}

absl::StatusOr<ReaderPool::Lease> ReaderPool::Acquire() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!idle_.empty()) {
      std::unique_ptr<storage::Database> db = std::move(idle_.back());
      idle_.pop_back();
      return Lease(this, std::move(db));
    }
  }
  absl::StatusOr<std::unique_ptr<storage::Database>> db =
      storage::Database::Open(db_path_, {.read_only = true, .busy_timeout_ms = busy_timeout_ms_});
  if (!db.ok()) return db.status();
  return Lease(this, *std::move(db));
}

void ReaderPool::Return(std::unique_ptr<storage::Database> db) {
  std::lock_guard<std::mutex> lock(mu_);
  if (idle_.size() < max_idle_) idle_.push_back(std::move(db));
}

}  // namespace dolsim::service

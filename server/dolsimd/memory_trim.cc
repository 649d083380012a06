#include "memory_trim.h"

#include <malloc.h>

namespace dolsim::dolsimd {

MemoryTrimmer::MemoryTrimmer(std::chrono::milliseconds period) {
  if (period.count() > 0) thread_ = std::thread([this, period] { Loop(period); });
}

MemoryTrimmer::~MemoryTrimmer() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  stop_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void MemoryTrimmer::Loop(std::chrono::milliseconds period) {
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_cv_.wait_for(lock, period, [this] { return stop_; })) {
    lock.unlock();
    malloc_trim(0);  // a few ms over every arena; concurrent mallocs wait for an arena at most
    lock.lock();
  }
}

}  // namespace dolsim::dolsimd

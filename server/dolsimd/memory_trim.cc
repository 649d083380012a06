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

namespace {
size_t FreeBytes() {
  const struct mallinfo2 m = mallinfo2();
  return m.fordblks + m.fsmblks;  // free chunks and fastbin chunks, all arenas
}
}  // namespace

bool ShouldTrim(size_t free_bytes, size_t* at_last_trim) {
  if (free_bytes < *at_last_trim) *at_last_trim = free_bytes;  // reused since
  return free_bytes >= *at_last_trim + kMinFreedBytes;
}

void MemoryTrimmer::Loop(std::chrono::milliseconds period) {
  std::unique_lock<std::mutex> lock(mu_);
  size_t at_last_trim = 0;  // trim once at the first look
  while (!stop_cv_.wait_for(lock, period, [this] { return stop_; })) {
    lock.unlock();
    if (ShouldTrim(FreeBytes(), &at_last_trim)) {
      malloc_trim(0);  // a few ms over every arena; concurrent mallocs wait for an arena at most
      at_last_trim = FreeBytes();  // trimmed pages stay free chunks: the new level
    }
    lock.lock();
  }
}

}  // namespace dolsim::dolsimd

// Gives freed heap memory back to the kernel (glibc's malloc_trim(0)). glibc keeps what threads
// free in their arenas; after a burst of requests (1 000 Watch streams, 100 clients) the resident
// size stayed at 2.5x its idle baseline although the memory was free.
// Every `period` the trimmer reads the arenas' free bytes (mallinfo2, no system call) and trims
// when they grew by kMinFreedBytes since the last trim: right after a burst ends, rather than up
// to a whole fixed period later (a 10 s period left the load test's RSS 20 MiB high when it was
// read 5 s after the load), and not at all while nothing is freed.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <mutex>
#include <thread>

namespace dolsim::dolsimd {

// Trim now? free_bytes: the arenas' free bytes; *at_last_trim: their level after the last trim,
// lowered when memory is reused (so that the next 1 MiB freed counts); updated by the caller.
bool ShouldTrim(size_t free_bytes, size_t* at_last_trim);
inline constexpr size_t kMinFreedBytes = size_t{1} << 20;

class MemoryTrimmer {
 public:
  // period <= 0: no thread, nothing is ever trimmed.
  explicit MemoryTrimmer(std::chrono::milliseconds period);
  ~MemoryTrimmer();  // stops the thread
  MemoryTrimmer(const MemoryTrimmer&) = delete;
  MemoryTrimmer& operator=(const MemoryTrimmer&) = delete;

 private:
  void Loop(std::chrono::milliseconds period);
  std::mutex mu_;
  std::condition_variable stop_cv_;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace dolsim::dolsimd

// Gives freed heap memory back to the kernel at a fixed period (glibc's malloc_trim(0)). glibc
// keeps what threads free in their arenas; after a burst of requests (1 000 Watch streams, 100
// clients) the resident size stayed at 2.5x its idle baseline although the memory was free.
#pragma once

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

namespace dolsim::dolsimd {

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

// The REST front's worker threads (http_front.cc): at most `max_threads`, started when a request
// finds no idle one, and ended after `idle_exit` without work, down to `keep_threads`.
//
// Why not cpp-httplib's fixed ThreadPool: each of its 64 threads keeps, for the life of the
// process, what glibc's per-thread cache (tcache) holds of the memory it freed. After 32 REST
// clients those caches pinned about 6 MiB of otherwise free heap pages that malloc_trim cannot
// return (bench/service/run.sh, ONLY=load; README "Service"). A thread that ends gives its cache
// back, and the next trim returns the pages.
#pragma once

#include <httplib.h>

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>

namespace dolsim::rest {

class ElasticPool final : public httplib::TaskQueue {
 public:
  ElasticPool(size_t max_threads, size_t keep_threads, std::chrono::milliseconds idle_exit);
  ~ElasticPool() override;  // shutdown()
  ElasticPool(const ElasticPool&) = delete;
  ElasticPool& operator=(const ElasticPool&) = delete;

  // Runs fn on an idle thread, on a new one when none is idle and fewer than max_threads run,
  // else when a thread is free (in order).
  void enqueue(std::function<void()> fn) override;
  // Runs what is queued, then ends every thread and waits for them.
  void shutdown() override;

  size_t threads() const;  // threads alive now
  size_t idle() const;

 private:
  void Work();

  const size_t max_threads_;
  const size_t keep_threads_;
  const std::chrono::milliseconds idle_exit_;
  mutable std::mutex mu_;
  std::condition_variable work_cv_;
  std::condition_variable done_cv_;
  std::deque<std::function<void()>> jobs_;
  size_t threads_ = 0;
  size_t idle_ = 0;
  bool shutdown_ = false;
};

}  // namespace dolsim::rest

#include "elastic_pool.h"

#include <thread>
#include <utility>

namespace dolsim::rest {

ElasticPool::ElasticPool(size_t max_threads, size_t keep_threads,
                         std::chrono::milliseconds idle_exit)
    : max_threads_(std::max<size_t>(1, max_threads)),
      keep_threads_(std::min(keep_threads, std::max<size_t>(1, max_threads))),
      idle_exit_(idle_exit) {}

ElasticPool::~ElasticPool() { shutdown(); }

void ElasticPool::enqueue(std::function<void()> fn) {
  bool start = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (shutdown_) return;
    jobs_.push_back(std::move(fn));
    // Idle threads not yet woken by earlier jobs take this one; else a new thread if allowed.
    if (idle_ < jobs_.size() && threads_ < max_threads_) {
      ++threads_;
      start = true;
    }
  }
  if (start) {
    std::thread([this] { Work(); }).detach();  // shutdown() waits for threads_ == 0
  } else {
    work_cv_.notify_one();
  }
}

void ElasticPool::Work() {
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    while (jobs_.empty() && !shutdown_) {
      ++idle_;
      const bool woken = work_cv_.wait_for(lock, idle_exit_, [this] { return !jobs_.empty() || shutdown_; });
      --idle_;
      if (!woken && threads_ > keep_threads_) {  // idle for idle_exit_: end, giving back its cache
        --threads_;
        done_cv_.notify_all();
        return;
      }
    }
    if (jobs_.empty()) break;  // shutting down, nothing left
    std::function<void()> fn = std::move(jobs_.front());
    jobs_.pop_front();
    lock.unlock();
    fn();
    fn = nullptr;  // what the job captured is released before the thread waits again
    lock.lock();
  }
  --threads_;
  done_cv_.notify_all();  // under the lock: the pool may be destroyed once it is released
}

void ElasticPool::shutdown() {
  std::unique_lock<std::mutex> lock(mu_);
  shutdown_ = true;
  work_cv_.notify_all();
  done_cv_.wait(lock, [this] { return threads_ == 0; });
}

size_t ElasticPool::threads() const {
  std::lock_guard<std::mutex> lock(mu_);
  return threads_;
}

size_t ElasticPool::idle() const {
  std::lock_guard<std::mutex> lock(mu_);
  return idle_;
}

}  // namespace dolsim::rest

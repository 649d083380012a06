// ElasticPool (server/rest/elastic_pool.h): the REST front's workers start on demand, never
// exceed their maximum, and end after being idle down to the number kept (so that glibc's
// per-thread caches go back to the heap; README "Service", RSS after load).
#include "server/rest/elastic_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

namespace dolsim::rest {
namespace {

using namespace std::chrono_literals;

// Waits up to 10 s for pred (the machine may be loaded; nothing here is a speed figure).
template <typename Pred>
bool Eventually(Pred pred) {
  const auto until = std::chrono::steady_clock::now() + 10s;
  while (!pred()) {
    if (std::chrono::steady_clock::now() > until) return false;
    std::this_thread::sleep_for(5ms);
  }
  return true;
}

TEST(ElasticPoolTest, StartsOnDemandCapsAndRetiresIdleThreads) {
  ElasticPool pool(/*max_threads=*/4, /*keep_threads=*/1, /*idle_exit=*/200ms);
  EXPECT_EQ(pool.threads(), 0u) << "no thread before the first job";
  std::mutex mu;
  std::condition_variable cv;
  bool release = false;
  std::atomic<int> running{0}, done{0};
  auto blocking = [&] {
    ++running;
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] { return release; });
    ++done;
  };
  for (int i = 0; i < 6; ++i) pool.enqueue(blocking);
  ASSERT_TRUE(Eventually([&] { return running == 4; }));
  EXPECT_EQ(pool.threads(), 4u) << "six jobs, at most four threads";
  std::this_thread::sleep_for(50ms);
  EXPECT_EQ(running, 4) << "the other two wait for a free thread";
  {
    std::lock_guard<std::mutex> lock(mu);
    release = true;
  }
  cv.notify_all();
  ASSERT_TRUE(Eventually([&] { return done == 6; }));
  // Idle for 200 ms: all but one end.
  ASSERT_TRUE(Eventually([&] { return pool.threads() == 1; })) << pool.threads();
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(pool.threads(), 1u) << "keep_threads stay";
  // The kept thread serves the next job without a new one.
  std::atomic<bool> ran{false};
  pool.enqueue([&] { ran = true; });
  ASSERT_TRUE(Eventually([&] { return ran.load(); }));
  EXPECT_EQ(pool.threads(), 1u);
}

TEST(ElasticPoolTest, ShutdownRunsWhatIsQueuedAndWaitsForEveryThread) {
  std::atomic<int> done{0};
  {
    ElasticPool pool(2, 0, 10s);
    for (int i = 0; i < 20; ++i) {
      pool.enqueue([&] {
        std::this_thread::sleep_for(1ms);
        ++done;
      });
    }
    pool.shutdown();
    EXPECT_EQ(done, 20);
    EXPECT_EQ(pool.threads(), 0u);
    pool.enqueue([&] { ++done; });  // after shutdown: dropped
  }
  EXPECT_EQ(done, 20);
}

}  // namespace
}  // namespace dolsim::rest

// ReaderPool (server/service/reader_pool.cc): a fixed ceiling of read-only connections.
#include "dolsim/storage/reader_pool.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <optional>
#include <thread>
#include <vector>

#include "tests/common/temp_files.h"

namespace dolsim::storage {
namespace {

namespace fs = std::filesystem;

int OpenFdsTo(const std::string& part) {
  int n = 0;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator("/proc/self/fd", ec)) {
    std::error_code link_ec;
    const fs::path target = fs::read_symlink(entry.path(), link_ec);
    if (!link_ec && target.string().find(part) != std::string::npos) ++n;
  }
  return n;
}

class ReaderPoolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = dir_.File("pool.db");
    auto db = storage::Database::Open(path_, {});
    ASSERT_TRUE(db.ok()) << db.status();
    writer_ = *std::move(db);  // holds the file's locks, as dolsimd's writer does
  }
  test_files::TempDir dir_;
  std::string path_;
  std::unique_ptr<storage::Database> writer_;
};

// After a burst, the idle connections beyond the two reused first give their page caches back.
TEST_F(ReaderPoolTest, SpareIdleConnectionsReleaseTheirPageCaches) {
  ASSERT_TRUE(writer_->Migrate().ok());
  ReaderPool pool(path_, 1000, 4);
  std::optional<ReaderPool::Lease> a(*pool.Acquire()), b(*pool.Acquire()), c(*pool.Acquire());
  storage::Database* dbs[] = {&**a, &**b, &**c};
  for (storage::Database* db : dbs) {
    ASSERT_TRUE(db->QuickCheck().ok());  // reads every page of the file
    ASSERT_GT(db->CacheUsedBytes(), 32 * 1024);
  }
  const int64_t warm = dbs[1]->CacheUsedBytes();
  a.reset();  // idle: 0 before it, keeps its cache
  b.reset();  // 1 before it: keeps it
  c.reset();  // 2 before it: a spare, releases it
  ReaderPool::Lease last = *pool.Acquire();  // last in, first out: c
  EXPECT_EQ(&*last, dbs[2]);
  EXPECT_LT(last->CacheUsedBytes(), warm / 4);
  ReaderPool::Lease next = *pool.Acquire();  // b, still warm
  EXPECT_EQ(&*next, dbs[1]);
  EXPECT_EQ(next->CacheUsedBytes(), warm);
}

TEST_F(ReaderPoolTest, AcquireWaitsAtTheCeilingThenTimesOut) {
  ReaderPool pool(path_, 1000, 2, std::chrono::milliseconds(150));
  std::optional<ReaderPool::Lease> a(*pool.Acquire());
  std::optional<ReaderPool::Lease> b(*pool.Acquire());
  EXPECT_EQ(pool.open(), 2u);
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<ReaderPool::Lease> c = pool.Acquire();
  EXPECT_GE(std::chrono::steady_clock::now() - start, std::chrono::milliseconds(140));
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(c.status().message().find("all 2 database readers"), std::string::npos);
  // A lease returned while another waits goes to the waiter.
  std::thread release([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    a.reset();
  });
  absl::StatusOr<ReaderPool::Lease> d = pool.Acquire();
  release.join();
  EXPECT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(pool.open(), 2u);
}

// Issue 10: closing and reopening read connections under load left their descriptors open
// (SQLite defers the close while another connection of the process holds a lock on the file).
TEST_F(ReaderPoolTest, ManyConcurrentReadersNeverOpenMoreThanTheCeiling) {
  const int before = OpenFdsTo("pool.db");
  ReaderPool pool(path_, 1000, 4, std::chrono::seconds(10));
  std::atomic<size_t> max_open{0};
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 32; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 50; ++i) {
        absl::StatusOr<ReaderPool::Lease> lease = pool.Acquire();
        if (!lease.ok()) {
          ++failures;
          continue;
        }
        (void)(*lease)->GetExperiment(1);  // a read through the leased connection
        size_t seen = pool.open();
        size_t prev = max_open.load();
        while (seen > prev && !max_open.compare_exchange_weak(prev, seen)) {
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_LE(max_open.load(), 4u);
  EXPECT_LE(OpenFdsTo("pool.db") - before, 2 * 4);  // each reader: the file and its WAL
}

}  // namespace
}  // namespace dolsim::storage

// Tests the storage-fault handling of server/service/job_manager.cc (issue 10): a storage fault
// while a run's output is stored keeps the output pending (never a FAILED run), pauses claims,
// reports storage as unhealthy, and recovers by itself; a second JobManager on the same file is
// refused; a corrupt file refuses to start unless the integrity check is skipped; claims are fair
// across experiments; the client is stored as the owner of fair queueing.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <mutex>
#include <thread>

#include "absl/strings/match.h"
#include "dolsim/runner/local_runner.h"
#include "dolsim/service/job_manager.h"
#include "tests/service/service_test_util.h"

namespace dolsim::service {
namespace {

using storage::RunState;
using testing::ExpectSameStoredExperiment;
using testing::ExpectSameSummary;
using testing::ReadCounts;
using testing::ReadExperiment;
using testing::SmallSpec;
using testing::TempDbPath;
using testing::WaitFor;
using testing::WaitForEnd;

JobManagerOptions Options(const std::string& path, int workers) {
  JobManagerOptions o;
  o.db_path = path;
  o.workers = workers;
  o.busy_timeout_ms = 50;
  o.storage_retry_initial_ms = 20;
  o.storage_retry_max_ms = 200;
  return o;
}

// Another connection holding the write lock (BEGIN IMMEDIATE): every write of the JobManager
// fails with SQLITE_BUSY after its busy timeout, a transient storage fault like a full disk.
class WriteBlocker {
 public:
  explicit WriteBlocker(const std::string& path) {
    EXPECT_EQ(sqlite3_open(path.c_str(), &db_), SQLITE_OK);
    sqlite3_busy_timeout(db_, 5000);
    EXPECT_EQ(sqlite3_exec(db_, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK)
        << sqlite3_errmsg(db_);
  }
  void Release() {
    if (db_ == nullptr) return;
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    sqlite3_close(db_);
    db_ = nullptr;
  }
  ~WriteBlocker() { Release(); }

 private:
  sqlite3* db_ = nullptr;
};

struct HealthLog {
  std::mutex mu;
  std::vector<bool> changes;
  void Add(bool healthy) {
    std::lock_guard<std::mutex> lock(mu);
    changes.push_back(healthy);
  }
  std::vector<bool> Get() {
    std::lock_guard<std::mutex> lock(mu);
    return changes;
  }
};

TEST(JobManagerStorageTest, AStorageFaultKeepsFinishedRunsPendingAndRecoversToTheSameResult) {
  const dolsim::v1::ExperimentSpec spec = SmallSpec(1, 300);  // 4 runs
  TempDbPath path;
  auto started = JobManager::Start(Options(path.path(), 1));
  ASSERT_TRUE(started.ok()) << started.status();
  JobManager& jobs = **started;
  HealthLog health;
  jobs.SetStorageHealthListener([&](bool h) { health.Add(h); });
  EXPECT_EQ(health.Get(), std::vector<bool>{true});
  auto submitted = jobs.Submit(spec, "");
  ASSERT_TRUE(submitted.ok()) << submitted.status();
  const int64_t id = submitted->experiment_id;
  ASSERT_TRUE(WaitFor([&] { return jobs.Progress(id).runs == 1; }));

  auto blocker = std::make_unique<WriteBlocker>(path.path());
  // The run in flight finishes, its output cannot be stored: storage is unhealthy, and no other
  // run starts meanwhile.
  ASSERT_TRUE(WaitFor([&] { return !jobs.storage_healthy(); }));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // several retries fail
  EXPECT_FALSE(jobs.storage_healthy());
  EXPECT_EQ(jobs.Progress(id).runs, 0);
  const storage::RunCounts during = ReadCounts(jobs, id);  // WAL readers still read
  EXPECT_EQ(during.failed, 0);
  EXPECT_EQ(during.running, 1);  // the finished run, pending in memory
  EXPECT_EQ(during.succeeded + during.running + during.queued, 4);
  // A submission during the fault answers Unavailable and stores nothing.
  auto refused = jobs.Submit(SmallSpec(1, 60), "");
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kUnavailable) << refused.status();

  blocker->Release();
  EXPECT_EQ(WaitForEnd(jobs, id), RunState::kSucceeded);
  EXPECT_TRUE(jobs.storage_healthy());
  EXPECT_EQ(health.Get(), (std::vector<bool>{true, false, true}));
  const storage::RunCounts after = ReadCounts(jobs, id);
  EXPECT_EQ(after.succeeded, 4);
  EXPECT_EQ(after.failed, 0);
  jobs.Shutdown();

  // Exactly what an undisturbed local run stores.
  TempDbPath local_path;
  auto local = storage::testing::OpenMigrated(local_path.path());
  runner::LocalRunOptions options;
  options.threads = 2;
  auto report = runner::RunExperimentLocally(spec, *local, options);
  ASSERT_TRUE(report.ok()) << report.status();
  auto served = storage::Database::Open(path.path(), {.read_only = true});
  ASSERT_TRUE(served.ok());
  ExpectSameStoredExperiment(**served, id, *local, report->experiment_id);
  ExpectSameSummary(**served, id, *local, report->experiment_id);
}

TEST(JobManagerStorageTest, ASecondJobManagerOnTheSameFileIsRefusedNamingThePid) {
  TempDbPath path;
  auto first = JobManager::Start(Options(path.path(), 0));
  ASSERT_TRUE(first.ok()) << first.status();
  auto second = JobManager::Start(Options(path.path(), 0));
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(absl::StrContains(second.status().message(),
                                "in use by dolsimd (pid " + std::to_string(getpid())))
      << second.status();
  (*first)->Shutdown();
  auto third = JobManager::Start(Options(path.path(), 0));
  EXPECT_TRUE(third.ok()) << third.status();
}

TEST(JobManagerStorageTest, ACorruptFileRefusesToStartUnlessTheCheckIsSkipped) {
  TempDbPath path;
  {
    auto jobs = JobManager::Start(Options(path.path(), 0));
    ASSERT_TRUE(jobs.ok());
    for (int i = 0; i < 30; ++i) ASSERT_TRUE((*jobs)->Submit(SmallSpec(25, 60), "").ok());
  }  // closed: the WAL is checkpointed into the file
  ASSERT_NO_FATAL_FAILURE(storage::testing::CorruptMiddleOfFile(path.path()));
  auto refused = JobManager::Start(Options(path.path(), 0));
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_TRUE(absl::StartsWith(refused.status().message(), "database file is corrupt: "))
      << refused.status();
  EXPECT_TRUE(absl::StrContains(refused.status().message(), "--skip-integrity-check"));
  JobManagerOptions skip = Options(path.path(), 0);
  skip.check_integrity = false;
  auto started = JobManager::Start(skip);
  EXPECT_TRUE(started.ok()) << started.status();
}

// One worker, a long experiment submitted first and a short one after it: the short one does not
// wait for the long one (claims alternate between them), and both end as they would alone.
TEST(JobManagerStorageTest, ClaimsAlternateBetweenExperimentsSoNoneWaitsForAnother) {
  TempDbPath path;
  auto started = JobManager::Start(Options(path.path(), 1));
  ASSERT_TRUE(started.ok());
  JobManager& jobs = **started;
  auto huge = jobs.Submit(SmallSpec(10, 120), "");  // 40 runs
  auto small = jobs.Submit(SmallSpec(1, 120), "");  // 4 runs
  ASSERT_TRUE(huge.ok() && small.ok());
  EXPECT_EQ(WaitForEnd(jobs, small->experiment_id), RunState::kSucceeded);
  const storage::RunCounts h = ReadCounts(jobs, huge->experiment_id);
  EXPECT_LE(h.succeeded + h.running, 6) << "the huge experiment ran first";
  ASSERT_TRUE(jobs.Cancel(huge->experiment_id).ok());
  EXPECT_EQ(ReadExperiment(jobs, huge->experiment_id).state, RunState::kCancelled);
}

TEST(JobManagerStorageTest, TheClientIsStoredAsTheOwner) {
  TempDbPath path;
  auto started = JobManager::Start(Options(path.path(), 0));
  ASSERT_TRUE(started.ok());
  auto a = (*started)->Submit(SmallSpec(1, 60), "", "peer:10.0.0.7");
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(ReadExperiment(**started, a->experiment_id).client, "peer:10.0.0.7");
  auto local = (*started)->Submit(SmallSpec(1, 60), "");
  ASSERT_TRUE(local.ok());
  EXPECT_EQ(ReadExperiment(**started, local->experiment_id).client, "");
}

}  // namespace
}  // namespace dolsim::service

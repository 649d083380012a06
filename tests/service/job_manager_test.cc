// Tests server/service/job_manager.cc: submission into the durable queue, workers running it to
// the same stored result as the local runner, idempotency, the queue cap, cancellation, clean
// shutdown, and recovery after a crash (simulated in the database, and a real SIGKILL of a child
// process in the middle of an experiment).
#include "dolsim/service/job_manager.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include "dolsim/runner/local_runner.h"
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

std::unique_ptr<JobManager> StartJobs(const std::string& path, int workers,
                                      int64_t max_queued_runs = 1'000'000) {
  JobManagerOptions o;
  o.db_path = path;
  o.workers = workers;
  o.max_queued_runs = max_queued_runs;
  auto jobs = JobManager::Start(o);
  EXPECT_TRUE(jobs.ok()) << jobs.status();
  return jobs.ok() ? *std::move(jobs) : nullptr;
}

// The same spec run by `dolsim sim`'s runner into its own database.
struct LocalRun {
  TempDbPath path;
  std::unique_ptr<storage::Database> db;
  int64_t experiment_id = 0;
};
std::unique_ptr<LocalRun> RunLocally(const dolsim::v1::ExperimentSpec& spec) {
  auto local = std::make_unique<LocalRun>();
  local->db = storage::testing::OpenMigrated(local->path.path());
  runner::LocalRunOptions options;
  options.threads = 2;
  auto report = runner::RunExperimentLocally(spec, *local->db, options);
  EXPECT_TRUE(report.ok()) << report.status();
  if (report.ok()) local->experiment_id = report->experiment_id;
  return local;
}

std::unique_ptr<storage::Database> OpenReader(const std::string& path) {
  auto db = storage::Database::Open(path, {.read_only = true});
  EXPECT_TRUE(db.ok()) << db.status();
  return db.ok() ? *std::move(db) : nullptr;
}

int64_t CountExperiments(JobManager& jobs) {
  auto reader = jobs.readers().Acquire();
  EXPECT_TRUE(reader.ok());
  auto rows = (*reader)->ListExperiments(0, -1);
  EXPECT_TRUE(rows.ok());
  return rows.ok() ? static_cast<int64_t>(rows->size()) : -1;
}

TEST(JobManagerTest, SubmittedExperimentRunsToTheSameResultAsALocalRun) {
  const dolsim::v1::ExperimentSpec spec = SmallSpec();
  TempDbPath path;
  auto jobs = StartJobs(path.path(), 2);
  ASSERT_NE(jobs, nullptr);
  auto submitted = jobs->Submit(spec, "");
  ASSERT_TRUE(submitted.ok()) << submitted.status();
  EXPECT_TRUE(submitted->created);
  EXPECT_EQ(WaitForEnd(*jobs, submitted->experiment_id), RunState::kSucceeded);
  const storage::RunCounts counts = ReadCounts(*jobs, submitted->experiment_id);
  EXPECT_EQ(counts.succeeded, 8);
  EXPECT_EQ(counts.total(), 8);
  EXPECT_TRUE(ReadExperiment(*jobs, submitted->experiment_id).finished_at_ms.has_value());
  EXPECT_EQ(jobs->queued_runs(), 0);
  jobs->Shutdown();

  auto local = RunLocally(spec);
  auto served = OpenReader(path.path());
  ASSERT_NE(served, nullptr);
  ExpectSameSummary(*served, submitted->experiment_id, *local->db, local->experiment_id);
  ExpectSameStoredExperiment(*served, submitted->experiment_id, *local->db, local->experiment_id);
}

TEST(JobManagerTest, InvalidSpecIsInvalidArgumentNamingTheFieldAndStoresNothing) {
  TempDbPath path;
  auto jobs = StartJobs(path.path(), 0);
  ASSERT_NE(jobs, nullptr);
  dolsim::v1::ExperimentSpec spec = SmallSpec();
  spec.mutable_foraging()->set_densities(0, -0.01);
  auto submitted = jobs->Submit(spec, "r1");
  ASSERT_EQ(submitted.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(submitted.status().message().find("foraging.densities[0]"), absl::string_view::npos)
      << submitted.status();
  EXPECT_EQ(CountExperiments(*jobs), 0);
  EXPECT_EQ(jobs->queued_runs(), 0);
}

TEST(JobManagerTest, RequestIdMakesSubmissionIdempotent) {
  TempDbPath path;
  auto jobs = StartJobs(path.path(), 0);
  ASSERT_NE(jobs, nullptr);
  auto first = jobs->Submit(SmallSpec(), "req-1");
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_TRUE(first->created);
  auto again = jobs->Submit(SmallSpec(), "req-1");
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_FALSE(again->created);
  EXPECT_EQ(again->experiment_id, first->experiment_id);
  auto other = jobs->Submit(SmallSpec(2, 300, /*seed=*/8), "req-1");
  EXPECT_EQ(other.status().code(), absl::StatusCode::kAlreadyExists) << other.status();
  EXPECT_NE(other.status().message().find("request_id"), absl::string_view::npos);
  // No request_id: every submission is a new experiment.
  auto plain1 = jobs->Submit(SmallSpec(), "");
  auto plain2 = jobs->Submit(SmallSpec(), "");
  ASSERT_TRUE(plain1.ok() && plain2.ok());
  EXPECT_NE(plain1->experiment_id, plain2->experiment_id);
  EXPECT_EQ(CountExperiments(*jobs), 3);
  EXPECT_EQ(jobs->queued_runs(), 24);
  EXPECT_EQ(ReadExperiment(*jobs, first->experiment_id).request_id, "req-1");

  // Concurrent resubmissions with one request_id make one experiment.
  std::vector<std::thread> threads;
  std::vector<absl::StatusOr<SubmitResult>> results(8, absl::UnknownError(""));
  for (size_t i = 0; i < results.size(); ++i) {
    threads.emplace_back([&, i] { results[i] = jobs->Submit(SmallSpec(1), "req-2"); });
  }
  for (auto& t : threads) t.join();
  int created = 0;
  for (const auto& r : results) {
    ASSERT_TRUE(r.ok()) << r.status();
    created += r->created ? 1 : 0;
    EXPECT_EQ(r->experiment_id, results[0]->experiment_id);
  }
  EXPECT_EQ(created, 1);
}

TEST(JobManagerTest, FullQueueIsResourceExhaustedAndStoresNothing) {
  TempDbPath path;
  auto jobs = StartJobs(path.path(), 0, /*max_queued_runs=*/12);
  ASSERT_NE(jobs, nullptr);
  ASSERT_TRUE(jobs->Submit(SmallSpec(2), "").ok());  // 8 runs
  auto full = jobs->Submit(SmallSpec(2), "");        // 8 more: 16 > 12
  EXPECT_EQ(full.status().code(), absl::StatusCode::kResourceExhausted) << full.status();
  // The same through the writer's check (a request_id skips the early check).
  auto full_with_id = jobs->Submit(SmallSpec(2), "some-id");
  EXPECT_EQ(full_with_id.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(CountExperiments(*jobs), 1);
  EXPECT_EQ(jobs->queued_runs(), 8);
  auto fits = jobs->Submit(SmallSpec(1), "");  // 4 runs: exactly 12
  EXPECT_TRUE(fits.ok()) << fits.status();
  EXPECT_EQ(jobs->queued_runs(), 12);
}

TEST(JobManagerTest, CancelStopsRunningRunsPromptlyAndCancelsQueuedOnes) {
  TempDbPath path;
  auto jobs = StartJobs(path.path(), 1);
  ASSERT_NE(jobs, nullptr);
  // Runs of 100 000 simulated seconds: each would take tens of seconds.
  auto long_one = jobs->Submit(SmallSpec(2, 100000), "");
  ASSERT_TRUE(long_one.ok()) << long_one.status();
  const int64_t id = long_one->experiment_id;
  ASSERT_TRUE(WaitFor([&] { return jobs->Progress(id).runs == 1; }));
  ASSERT_TRUE(WaitFor([&] { return jobs->Progress(id).runs_fraction > 0; }));
  EXPECT_EQ(ReadExperiment(*jobs, id).state, RunState::kRunning);

  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(jobs->Cancel(id).ok());
  // The experiment and all its runs are CANCELLED as soon as Cancel returns.
  EXPECT_EQ(ReadExperiment(*jobs, id).state, RunState::kCancelled);
  const storage::RunCounts counts = ReadCounts(*jobs, id);
  EXPECT_EQ(counts.cancelled, 8);
  EXPECT_EQ(jobs->queued_runs(), 0);
  // The running run stops within a few control-cycle batches.
  ASSERT_TRUE(WaitFor([&] { return jobs->Progress(id).runs == 0; }));
  const double stop_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(stop_s, 1.0);
  std::printf("cancel: running run stopped %.1f ms after Cancel\n", stop_s * 1e3);

  // Nothing of the cancelled runs is stored, and the worker is free for the next experiment.
  {
    auto reader = jobs->readers().Acquire();
    ASSERT_TRUE(reader.ok());
    const std::vector<storage::RunRow> runs = *(*reader)->ListRuns(id);
    for (const storage::RunRow& r : runs) {
      EXPECT_EQ((*reader)->GetRunResult(r.id).status().code(), absl::StatusCode::kNotFound);
      EXPECT_TRUE((*reader)->GetPlChanges({.run_id = r.id})->empty());
    }
  }
  auto next = jobs->Submit(SmallSpec(1), "");
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(WaitForEnd(*jobs, next->experiment_id), RunState::kSucceeded);
  // Cancelling a finished experiment changes nothing; an unknown one is NotFound.
  EXPECT_TRUE(jobs->Cancel(next->experiment_id).ok());
  EXPECT_EQ(ReadExperiment(*jobs, next->experiment_id).state, RunState::kSucceeded);
  EXPECT_EQ(jobs->Cancel(9999).code(), absl::StatusCode::kNotFound);
}

TEST(JobManagerTest, ShutdownPutsRunningRunsBackToTheQueueAndRestartFinishesThem) {
  const dolsim::v1::ExperimentSpec spec = SmallSpec(2, 3000);
  TempDbPath path;
  int64_t id = 0;
  {
    auto jobs = StartJobs(path.path(), 2);
    ASSERT_NE(jobs, nullptr);
    auto submitted = jobs->Submit(spec, "");
    ASSERT_TRUE(submitted.ok());
    id = submitted->experiment_id;
    ASSERT_TRUE(WaitFor([&] { return jobs->Progress(id).runs_fraction > 0; }));
    jobs->Shutdown();
    EXPECT_EQ(jobs->Submit(spec, "").status().code(), absl::StatusCode::kUnavailable);
    EXPECT_EQ(jobs->Cancel(id).code(), absl::StatusCode::kUnavailable);
  }
  {
    auto db = OpenReader(path.path());
    auto counts = db->CountRuns(id);
    ASSERT_TRUE(counts.ok());
    EXPECT_EQ(counts->running, 0);
    EXPECT_EQ(counts->cancelled, 0);
    EXPECT_GT(counts->queued, 0);
    EXPECT_EQ(counts->total(), 8);
    EXPECT_EQ(db->GetExperiment(id)->state, RunState::kRunning);
    const std::vector<storage::RunRow> runs = *db->ListRuns(id);
    for (const storage::RunRow& r : runs) {
      if (r.state == RunState::kQueued) {
        EXPECT_TRUE(db->GetPlChanges({.run_id = r.id})->empty());
      }
    }
  }
  auto jobs = StartJobs(path.path(), 2);
  ASSERT_NE(jobs, nullptr);
  EXPECT_EQ(WaitForEnd(*jobs, id), RunState::kSucceeded);
  jobs->Shutdown();
  auto local = RunLocally(spec);
  auto served = OpenReader(path.path());
  ExpectSameStoredExperiment(*served, id, *local->db, local->experiment_id);
  ExpectSameSummary(*served, id, *local->db, local->experiment_id);
}

TEST(JobManagerTest, RestartRequeuesRunningRunsAndDiscardsTheirPartialRows) {
  const dolsim::v1::ExperimentSpec spec = SmallSpec();
  TempDbPath path;
  int64_t id = 0;
  {
    auto jobs = StartJobs(path.path(), 0);  // queue only
    auto submitted = jobs->Submit(spec, "");
    ASSERT_TRUE(submitted.ok());
    id = submitted->experiment_id;
  }
  {
    // What a crash can leave: runs RUNNING, one of them with rows of output (which the real
    // writer never leaves, since it stores an output in one transaction, but recovery must not
    // trust that), and an experiment RUNNING.
    auto db = storage::Database::Open(path.path());
    ASSERT_TRUE(db.ok());
    auto claimed = (*db)->ClaimQueuedRuns(3);
    ASSERT_TRUE(claimed.ok());
    ASSERT_EQ(claimed->runs.size(), 3u);
    const int64_t partial = claimed->runs[1].id;
    ASSERT_TRUE((*db)->StoreRunOutput(partial, storage::testing::MakeOutput(1, 2, 50, 20)).ok());
    ASSERT_TRUE((*db)->SetRunState(partial, RunState::kRunning).ok());
    EXPECT_EQ((*db)->GetExperiment(id)->state, RunState::kRunning);
  }
  auto jobs = StartJobs(path.path(), 2);
  ASSERT_NE(jobs, nullptr);
  EXPECT_EQ(WaitForEnd(*jobs, id), RunState::kSucceeded);
  jobs->Shutdown();
  auto local = RunLocally(spec);
  auto served = OpenReader(path.path());
  ExpectSameStoredExperiment(*served, id, *local->db, local->experiment_id);
  ExpectSameSummary(*served, id, *local->db, local->experiment_id);
}

TEST(JobManagerTest, RestartFinishesAnExperimentWhoseRunsAllEndedBeforeTheCrash) {
  TempDbPath path;
  int64_t id = 0;
  {
    auto jobs = StartJobs(path.path(), 2);
    auto submitted = jobs->Submit(SmallSpec(1), "");
    ASSERT_TRUE(submitted.ok());
    id = submitted->experiment_id;
    ASSERT_EQ(WaitForEnd(*jobs, id), RunState::kSucceeded);
  }
  {
    // A crash between storing the last run and marking the experiment.
    auto db = storage::Database::Open(path.path());
    ASSERT_TRUE((*db)->SetExperimentState(id, RunState::kRunning).ok());
  }
  auto jobs = StartJobs(path.path(), 0);
  EXPECT_EQ(ReadExperiment(*jobs, id).state, RunState::kSucceeded);
}

// A real crash: a child process runs the experiment and is killed with SIGKILL while runs are in
// flight; a new JobManager on the same file finishes it, and every stored row equals a local run.
TEST(JobManagerTest, KillDuringAnExperimentThenRestartGivesTheUninterruptedResult) {
  const dolsim::v1::ExperimentSpec spec = SmallSpec(3, 1500);  // 12 runs
  TempDbPath path;
  const pid_t child = fork();
  ASSERT_NE(child, -1);
  if (child == 0) {
    // The child: no gtest assertions, only exit codes.
    JobManagerOptions o;
    o.db_path = path.path();
    o.workers = 2;
    auto jobs = JobManager::Start(o);
    if (!jobs.ok()) _exit(10);
    auto submitted = (*jobs)->Submit(spec, "crash-test");
    if (!submitted.ok()) _exit(11);
    const bool mid = WaitFor([&] {
      auto reader = (*jobs)->readers().Acquire();
      if (!reader.ok()) return false;
      auto c = (*reader)->CountRuns(submitted->experiment_id);
      return c.ok() && c->succeeded >= 3 && c->running >= 1 && c->queued >= 1;
    });
    if (!mid) _exit(12);
    raise(SIGKILL);
    _exit(13);
  }
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)
      << "child exited with " << (WIFEXITED(status) ? WEXITSTATUS(status) : -1);

  int64_t id = 0;
  {
    auto db = OpenReader(path.path());
    auto e = db->FindExperimentByRequestId("crash-test");
    ASSERT_TRUE(e.ok()) << e.status();
    id = e->id;
    auto counts = db->CountRuns(id);
    EXPECT_GE(counts->running, 1);  // what the crash left
    EXPECT_GE(counts->succeeded, 3);
  }
  auto jobs = StartJobs(path.path(), 2);
  ASSERT_NE(jobs, nullptr);
  EXPECT_EQ(WaitForEnd(*jobs, id), RunState::kSucceeded);
  // Resubmitting with the same request_id returns the recovered experiment.
  auto again = jobs->Submit(spec, "crash-test");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->experiment_id, id);
  jobs->Shutdown();

  auto local = RunLocally(spec);
  auto served = OpenReader(path.path());
  ExpectSameStoredExperiment(*served, id, *local->db, local->experiment_id);
  ExpectSameSummary(*served, id, *local->db, local->experiment_id);
}

// Claims alternate between the two experiments (fair queueing, issue 10; the order itself is
// tested in job_manager_storage_test.cc): each one's progress never goes back.
TEST(JobManagerTest, QueueServesExperimentsAndReportsProgress) {
  TempDbPath path;
  auto jobs = StartJobs(path.path(), 1);
  ASSERT_NE(jobs, nullptr);
  auto first = jobs->Submit(SmallSpec(1, 600), "");
  auto second = jobs->Submit(SmallSpec(1, 600), "");
  ASSERT_TRUE(first.ok() && second.ok());
  std::vector<int> events;
  const int handle = jobs->AddListener([&](int64_t) { events.push_back(1); });
  ASSERT_TRUE(WaitFor([&] { return jobs->Progress(first->experiment_id).runs == 1; }));
  double last = 0;
  while (ReadExperiment(*jobs, first->experiment_id).state != RunState::kSucceeded) {
    const storage::RunCounts c = ReadCounts(*jobs, first->experiment_id);
    const double p =
        (static_cast<double>(c.succeeded) + jobs->Progress(first->experiment_id).runs_fraction) /
        static_cast<double>(c.total());
    EXPECT_GE(p + 0.26, last);  // may double-count one finishing run for a moment
    last = std::max(last, p);
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_EQ(WaitForEnd(*jobs, second->experiment_id), RunState::kSucceeded);
  jobs->RemoveListener(handle);
  EXPECT_GE(events.size(), 2u * 4);  // at least one per run ended
}

}  // namespace
}  // namespace dolsim::service

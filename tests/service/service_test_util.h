// Helpers shared by the service tests: small specs, waiting for a state, and comparing two
// stored experiments row by row (runs, results, traces).
#pragma once

#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "dolsim/service/job_manager.h"
#include "dolsim/service/logging.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/storage/database.h"
#include "dolsim/summary/experiment_summary.h"
#include "dolsim/tasks/task.h"
#include "tests/storage/storage_test_util.h"

namespace dolsim::service::testing {

using storage::testing::TempDbPath;

// A database file for a whole test suite (TempDbPath needs a running test), removed with its
// -wal and -shm on destruction.
class SuiteDbPath {
 public:
  explicit SuiteDbPath(const std::string& name)
      : path_((std::filesystem::path(::testing::TempDir()) /
               ("dolsim_service_" + name + "_" + std::to_string(::getpid()) + ".db"))
                  .string()) {
    Remove();
  }
  ~SuiteDbPath() { Remove(); }
  const std::string& path() const { return path_; }

 private:
  void Remove() {
    std::error_code ec;
    for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(path_ + suffix, ec);
  }
  std::string path_;
};

// A JobManager with `workers` workers on a database of its own (SuiteDbPath), shared by a whole
// test suite: made in SetUpTestSuite, deleted in TearDownTestSuite. The manager stops (its
// workers joined) before the database files are removed.
class SuiteJobManager {
 public:
  static absl::StatusOr<std::unique_ptr<SuiteJobManager>> Start(const std::string& name,
                                                                int workers = 2) {
    auto suite = std::unique_ptr<SuiteJobManager>(new SuiteJobManager(name));
    JobManagerOptions o;
    o.db_path = suite->path_.path();
    o.workers = workers;
    absl::StatusOr<std::unique_ptr<JobManager>> jobs = JobManager::Start(o);
    if (!jobs.ok()) return jobs.status();
    suite->jobs_ = std::move(*jobs);
    return suite;
  }
  JobManager& jobs() { return *jobs_; }
  const std::string& db_path() const { return path_.path(); }

 private:
  explicit SuiteJobManager(const std::string& name) : path_(name) {}
  SuiteDbPath path_;                 // declared first: removed after the manager has stopped
  std::unique_ptr<JobManager> jobs_;
};

// Job-state log lines would drown the test output (one per including file: not inline, so that
// it is initialized before main whether used or not).
[[maybe_unused]] static const bool kQuietLogs = [] {
  SetLogLevel("warn");
  return true;
}();

// A small prey-retrieval spec: s-bots, PLANAR, groups of 1 and 2, D = 0.02, VD vs always-out,
// `instances` instances of `duration_s` seconds (8 runs of 300 s by default: well under a second
// of CPU in all).
inline dolsim::v1::ExperimentSpec SmallSpec(int instances = 2, double duration_s = 300,
                                            uint64_t seed = 7, std::string name = "small") {
  const std::string json =
      "{\"name\": \"" + name + "\", \"seed\": " + std::to_string(seed) +
      ", \"instances\": " + std::to_string(instances) +
      ", \"foraging\": {\"robot\": \"SBOT\", \"physics\": \"PLANAR\", \"groupSizes\": [1, 2], "
      "\"densities\": [0.02], \"policies\": [\"VARIABLE_DELTA\", \"ALWAYS_OUT\"], "
      "\"durationS\": " +
      std::to_string(duration_s) + "}}";
  absl::StatusOr<dolsim::v1::ExperimentSpec> spec = spec::ParseSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status();
  return spec.ok() ? *spec : dolsim::v1::ExperimentSpec();
}

// Polls `done` every 5 ms for up to `timeout`; true if it became true.
inline bool WaitFor(const std::function<bool()>& done,
                    std::chrono::milliseconds timeout = std::chrono::seconds(60)) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return done();
}

inline storage::ExperimentRow ReadExperiment(JobManager& jobs, int64_t id) {
  auto reader = jobs.readers().Acquire();
  EXPECT_TRUE(reader.ok()) << reader.status();
  auto row = (*reader)->GetExperiment(id);
  EXPECT_TRUE(row.ok()) << row.status();
  return row.ok() ? *row : storage::ExperimentRow{};
}

inline storage::RunCounts ReadCounts(JobManager& jobs, int64_t id) {
  auto reader = jobs.readers().Acquire();
  EXPECT_TRUE(reader.ok()) << reader.status();
  auto counts = (*reader)->CountRuns(id);
  EXPECT_TRUE(counts.ok()) << counts.status();
  return counts.ok() ? *counts : storage::RunCounts{};
}

// Waits until the experiment is in a terminal state; returns that state.
inline storage::RunState WaitForEnd(JobManager& jobs, int64_t id,
                                    std::chrono::milliseconds timeout = std::chrono::seconds(120)) {
  storage::RunState state = storage::RunState::kQueued;
  WaitFor(
      [&] {
        state = ReadExperiment(jobs, id).state;
        return storage::IsTerminal(state);
      },
      timeout);
  return state;
}

inline bool SameDouble(double a, double b) { return (std::isnan(a) && std::isnan(b)) || a == b; }

// Everything two experiments stored, compared row by row in run_index order: run factors,
// seeds and states, results, robot results, every P_l change and every transition. Wall-clock
// values are not compared.
inline void ExpectSameStoredExperiment(storage::Database& a, int64_t id_a, storage::Database& b,
                                       int64_t id_b) {
  auto runs_a = a.ListRuns(id_a);
  auto runs_b = b.ListRuns(id_b);
  ASSERT_TRUE(runs_a.ok()) << runs_a.status();
  ASSERT_TRUE(runs_b.ok()) << runs_b.status();
  ASSERT_EQ(runs_a->size(), runs_b->size());
  for (size_t i = 0; i < runs_a->size(); ++i) {
    const storage::RunRow& ra = (*runs_a)[i];
    const storage::RunRow& rb = (*runs_b)[i];
    SCOPED_TRACE("run_index " + std::to_string(ra.run_index));
    EXPECT_EQ(ra.run_index, rb.run_index);
    EXPECT_EQ(ra.state, rb.state);
    EXPECT_EQ(ra.policy, rb.policy);
    EXPECT_EQ(ra.group_size, rb.group_size);
    EXPECT_EQ(ra.density, rb.density);
    EXPECT_EQ(ra.instance, rb.instance);
    EXPECT_EQ(ra.run_seed, rb.run_seed);
    EXPECT_EQ(ra.instance_seed, rb.instance_seed);
    auto res_a = a.GetRunResult(ra.id);
    auto res_b = b.GetRunResult(rb.id);
    ASSERT_EQ(res_a.ok(), res_b.ok()) << res_a.status() << " / " << res_b.status();
    if (res_a.ok()) {
      EXPECT_EQ(res_a->prey_appeared, res_b->prey_appeared);
      EXPECT_EQ(res_a->prey_retrieved, res_b->prey_retrieved);
      EXPECT_EQ(res_a->group_duty_time_s, res_b->group_duty_time_s);
      EXPECT_EQ(res_a->efficiency, res_b->efficiency);
      EXPECT_EQ(res_a->simulated_s, res_b->simulated_s);
      ASSERT_EQ(res_a->robots.size(), res_b->robots.size());
      for (size_t r = 0; r < res_a->robots.size(); ++r) {
        EXPECT_EQ(res_a->robots[r].retrieved, res_b->robots[r].retrieved);
        EXPECT_EQ(res_a->robots[r].failures, res_b->robots[r].failures);
        EXPECT_EQ(res_a->robots[r].duty_time_s, res_b->robots[r].duty_time_s);
        EXPECT_EQ(res_a->robots[r].final_pl, res_b->robots[r].final_pl);
        EXPECT_EQ(res_a->robots[r].final_class, res_b->robots[r].final_class);
      }
    }
    auto pl_a = a.GetPlChanges({.run_id = ra.id});
    auto pl_b = b.GetPlChanges({.run_id = rb.id});
    ASSERT_TRUE(pl_a.ok() && pl_b.ok());
    ASSERT_EQ(pl_a->size(), pl_b->size());
    for (size_t k = 0; k < pl_a->size(); ++k) {
      const auto& x = (*pl_a)[k];
      const auto& y = (*pl_b)[k];
      ASSERT_TRUE(x.robot == y.robot && x.t_s == y.t_s && x.seq == y.seq && x.pl == y.pl &&
                  SameDouble(x.tl_s, y.tl_s))
          << "P_l change " << k;
    }
    auto tr_a = a.GetTransitions(ra.id, std::nullopt);
    auto tr_b = b.GetTransitions(rb.id, std::nullopt);
    ASSERT_TRUE(tr_a.ok() && tr_b.ok());
    ASSERT_EQ(tr_a->size(), tr_b->size());
    for (size_t k = 0; k < tr_a->size(); ++k) {
      const auto& x = (*tr_a)[k];
      const auto& y = (*tr_b)[k];
      ASSERT_TRUE(x.robot == y.robot && x.seq == y.seq && x.t_s == y.t_s &&
                  x.from_state == y.from_state && x.to_state == y.to_state)
          << "transition " << k;
    }
  }
}

// The summaries of two experiments, equal but for experiment_id and wall_seconds.
inline void ExpectSameSummary(storage::Database& a, int64_t id_a, storage::Database& b,
                              int64_t id_b) {
  auto sa = tasks::SummarizeExperiment(a, id_a);
  auto sb = tasks::SummarizeExperiment(b, id_b);
  ASSERT_TRUE(sa.ok()) << sa.status();
  ASSERT_TRUE(sb.ok()) << sb.status();
  sa->clear_experiment_id();
  sb->clear_experiment_id();
  sa->clear_wall_seconds();
  sb->clear_wall_seconds();
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(*sa, *sb))
      << sa->DebugString() << "\nvs\n"
      << sb->DebugString();
}

}  // namespace dolsim::service::testing

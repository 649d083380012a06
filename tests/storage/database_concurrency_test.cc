// One writer thread stores finished runs while reader threads query through their own
// connections (WAL): readers never fail or wait for the writer, and they never see half a run.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <thread>

#include "dolsim/storage/database.h"
#include "storage/database_test_peer.h"
#include "tests/storage/storage_test_util.h"

namespace dolsim::storage {
namespace {

using testing::MakeExperiment;
using testing::MakeOutput;
using testing::MakeRuns;
using testing::OpenMigrated;
using testing::TempDbPath;

constexpr int kGroupSize = 6;
constexpr int kChanges = 3000;
constexpr int kTransitions = 500;

TEST(DatabaseConcurrencyTest, ReadersDuringWrites) {
  TempDbPath path;
  auto writer = OpenMigrated(path.path());
  ASSERT_NE(writer, nullptr);
  auto runs = MakeRuns({"VARIABLE_DELTA", "FIXED_DELTA"}, {kGroupSize}, {0.01, 0.02}, 10);
  auto id = writer->CreateExperiment(MakeExperiment(), runs);
  ASSERT_TRUE(id.ok()) << id.status();
  const int64_t experiment_id = *id;
  const int total = static_cast<int>(runs.size());

  std::atomic<bool> done{false};
  std::atomic<int> stored{0};
  absl::Status writer_status;
  // The writer thread owns the writing connection from here on.
  std::thread writer_thread([&, db = std::move(writer)] {
    for (const RunRow& r : runs) {
      absl::Status st = db->SetRunState(r.id, RunState::kRunning);
      if (st.ok())
        st = db->StoreRunOutput(
            r.id, MakeOutput(static_cast<uint64_t>(r.id), kGroupSize, kChanges, kTransitions));
      if (!st.ok()) {
        writer_status = st;
        break;
      }
      stored.fetch_add(1);
    }
    if (writer_status.ok())
      writer_status = db->SetExperimentState(experiment_id, RunState::kSucceeded);
    done.store(true);
  });

  constexpr int kReaders = 2;
  std::atomic<int> reads{0};
  std::atomic<int> reads_while_writing{0};
  std::atomic<int> failures{0};
  std::vector<std::thread> readers;
  for (int k = 0; k < kReaders; ++k) {
    readers.emplace_back([&, k] {
      auto db = Database::Open(path.path(), {.read_only = k == 0});  // read-only or read-write
      if (!db.ok()) {
        ADD_FAILURE() << db.status();
        failures.fetch_add(1);
        return;
      }
      int last_succeeded = 0;
      while (true) {
        const bool finished = done.load();
        auto listed = (*db)->ListRuns(experiment_id);
        if (!listed.ok()) {
          ADD_FAILURE() << listed.status();
          failures.fetch_add(1);
          return;
        }
        int succeeded = 0;
        for (const RunRow& r : *listed) {
          if (r.state != RunState::kSucceeded) continue;
          ++succeeded;
          // A run seen SUCCEEDED has all its output (StoreRunOutput is one transaction).
          if (succeeded % 7 != 1) continue;  // sample a few runs per pass
          auto changes = (*db)->GetPlChanges({.run_id = r.id});
          auto result = (*db)->GetRunResult(r.id);
          auto at = (*db)->ResamplePl(r.id, 0, 0, 2400, 60);
          if (!changes.ok() || !result.ok() || !at.ok()) {
            ADD_FAILURE() << changes.status() << " " << result.status() << " " << at.status();
            failures.fetch_add(1);
            return;
          }
          EXPECT_EQ(changes->size(), static_cast<size_t>(kChanges));
          EXPECT_EQ(result->robots.size(), static_cast<size_t>(kGroupSize));
        }
        EXPECT_GE(succeeded, last_succeeded);  // committed state only grows
        last_succeeded = succeeded;
        reads.fetch_add(1);
        if (!finished) reads_while_writing.fetch_add(1);
        if (finished) {
          EXPECT_EQ(succeeded, total);
          return;
        }
      }
    });
  }
  writer_thread.join();
  for (std::thread& t : readers) t.join();
  ASSERT_TRUE(writer_status.ok()) << writer_status;
  EXPECT_EQ(stored.load(), total);
  EXPECT_EQ(failures.load(), 0);
  EXPECT_GT(reads_while_writing.load(), 0);
  std::printf("[ info     ] %d runs stored while %d readers made %d passes (%d during writes)\n",
              total, kReaders, reads.load(), reads_while_writing.load());

  auto check = Database::Open(path.path(), {.read_only = true});
  ASSERT_TRUE(check.ok());
  EXPECT_EQ((*check)->CountRuns(experiment_id)->succeeded, total);
  EXPECT_EQ((*check)->GetExperiment(experiment_id)->state, RunState::kSucceeded);
}

TEST(DatabaseConcurrencyTest, ReadsDoNotWaitForAnOpenWriteTransaction) {
  TempDbPath path;
  auto writer = OpenMigrated(path.path());
  ASSERT_NE(writer, nullptr);
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 1);
  auto id = writer->CreateExperiment(MakeExperiment(), runs);
  ASSERT_TRUE(id.ok());
  // The writer is inside a write transaction that it has not committed.
  ASSERT_TRUE(
      DatabaseTestPeer::Exec(*writer, "BEGIN IMMEDIATE; UPDATE runs SET state = 'RUNNING'").ok());

  // A reader that would not wait at all still reads, from the last committed state.
  auto reader = Database::Open(path.path(), {.read_only = true, .busy_timeout_ms = 0});
  ASSERT_TRUE(reader.ok());
  auto listed = (*reader)->ListRuns(*id);
  ASSERT_TRUE(listed.ok()) << listed.status();
  EXPECT_EQ(listed->front().state, RunState::kQueued);
  // A second writer is refused (one writer at a time) as Unavailable once its timeout expires.
  auto second = Database::Open(path.path(), {.busy_timeout_ms = 50});
  ASSERT_TRUE(second.ok());
  EXPECT_EQ((*second)->SetRunState(runs[0].id, RunState::kFailed).code(),
            absl::StatusCode::kUnavailable);

  ASSERT_TRUE(DatabaseTestPeer::Exec(*writer, "COMMIT").ok());
  EXPECT_EQ((*reader)->ListRuns(*id)->front().state, RunState::kRunning);
}

}  // namespace
}  // namespace dolsim::storage

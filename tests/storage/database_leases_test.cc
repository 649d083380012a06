// Schema version 7 (issue 12): remote leases and placements. Claims store the placement and the
// lease id; ReleaseLease requeues only under the lease that holds the run; recovery leaves leased
// runs alone (no crash counted); the placements of RUNNING runs are counted per placement.
#include <gtest/gtest.h>

#include "dolsim/storage/database.h"
#include "storage/database_test_peer.h"
#include "storage/migrations.h"
#include "tests/storage/storage_test_util.h"

namespace dolsim::storage {
namespace {

using testing::MakeExperiment;
using testing::MakeOutput;
using testing::MakeRuns;
using testing::OpenMigrated;
using testing::TempDbPath;

class DatabaseLeasesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    db_ = OpenMigrated(path_.path());
    std::vector<RunRow> runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 4);
    auto id = db_->CreateExperiment(MakeExperiment("leases"), runs);
    ASSERT_TRUE(id.ok()) << id.status();
    experiment_ = *id;
  }
  static ClaimAs Worker(const std::string& host, int64_t pid) {
    ClaimAs as;
    as.placement = Placement{"WORKER", host, pid, "81", "80", "2"};
    as.lease_id = [](int64_t run_id) { return std::to_string(run_id) + "-abc"; };
    return as;
  }

  TempDbPath path_;
  std::unique_ptr<Database> db_;
  int64_t experiment_ = 0;
};

TEST_F(DatabaseLeasesTest, ClaimsStorePlacementAndLease) {
  auto leased = db_->ClaimQueuedRuns(2, Worker("node1", 7));
  ASSERT_TRUE(leased.ok()) << leased.status();
  ASSERT_EQ(leased->runs.size(), 2u);
  const RunRow stored = *db_->GetRun(leased->runs[0].id);
  EXPECT_EQ(stored.lease_id, std::to_string(stored.id) + "-abc");
  EXPECT_EQ(stored.placement, (Placement{"WORKER", "node1", 7, "81", "80", "2"}));
  EXPECT_EQ(leased->runs[0].lease_id, stored.lease_id);

  ClaimAs thread;
  thread.placement = Placement{"THREAD", "coord", 99, "", "", ""};
  auto local = db_->ClaimQueuedRuns(1, thread);
  ASSERT_TRUE(local.ok());
  const RunRow t = *db_->GetRun(local->runs[0].id);
  EXPECT_EQ(t.lease_id, "");
  EXPECT_EQ(t.placement.kind, "THREAD");

  auto where = db_->ListRunningPlacements(experiment_);
  ASSERT_TRUE(where.ok()) << where.status();
  ASSERT_EQ(where->size(), 2u);
  EXPECT_EQ((*where)[0].placement.kind, "THREAD");
  EXPECT_EQ((*where)[0].runs, 1);
  EXPECT_EQ((*where)[1].placement.host, "node1");
  EXPECT_EQ((*where)[1].runs, 2);

  EXPECT_TRUE(*db_->HasUnfinishedRuns(experiment_));
  ASSERT_TRUE(db_->CancelExperiment(experiment_).ok());
  EXPECT_FALSE(*db_->HasUnfinishedRuns(experiment_));
}

TEST_F(DatabaseLeasesTest, ReleaseLeaseRequeuesOnlyUnderItsLease) {
  auto leased = db_->ClaimQueuedRuns(1, Worker("node1", 7));
  ASSERT_TRUE(leased.ok());
  const RunRow& r = leased->runs[0];
  EXPECT_FALSE(*db_->ReleaseLease(r.id, "wrong-lease"));
  EXPECT_EQ(db_->GetRun(r.id)->state, RunState::kRunning);
  EXPECT_TRUE(*db_->ReleaseLease(r.id, r.lease_id));
  const RunRow after = *db_->GetRun(r.id);
  EXPECT_EQ(after.state, RunState::kQueued);
  EXPECT_EQ(after.lease_id, "");
  EXPECT_EQ(after.placement.kind, "");
  EXPECT_FALSE(*db_->ReleaseLease(r.id, r.lease_id));  // not RUNNING any more
  EXPECT_EQ(db_->ReleaseLease(999999, "x").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(*db_->CountQueuedRuns(), 4);

  // A stored run keeps its lease id (the idempotency of Complete) and is not released.
  auto again = db_->ClaimQueuedRuns(1, Worker("node2", 8));
  ASSERT_TRUE(again.ok());
  ASSERT_TRUE(db_->StoreRunOutput(again->runs[0].id, MakeOutput(5, 2, 10, 10)).ok());
  const RunRow done = *db_->GetRun(again->runs[0].id);
  EXPECT_EQ(done.state, RunState::kSucceeded);
  EXPECT_EQ(done.lease_id, again->runs[0].lease_id);
  EXPECT_FALSE(*db_->ReleaseLease(done.id, done.lease_id));
  EXPECT_EQ(db_->GetRun(done.id)->state, RunState::kSucceeded);
}

TEST_F(DatabaseLeasesTest, RecoveryLeavesLeasedRunsRunningWithoutACrash) {
  auto leased = db_->ClaimQueuedRuns(1, Worker("node1", 7));
  ASSERT_TRUE(leased.ok());
  ClaimAs thread;
  thread.placement = Placement{"THREAD", "coord", 99, "", "", ""};
  auto local = db_->ClaimQueuedRuns(1, thread);
  ASSERT_TRUE(local.ok());
  for (int start = 0; start < 3; ++start) {  // three start-ups with quarantine after 2
    auto recovered = db_->RecoverRunningRuns(2);
    ASSERT_TRUE(recovered.ok()) << recovered.status();
    ASSERT_EQ(recovered->leased.size(), 1u);
    EXPECT_EQ(recovered->leased[0].id, leased->runs[0].id);
    EXPECT_EQ(recovered->leased[0].lease_id, leased->runs[0].lease_id);
    if (start == 0) {
      ASSERT_EQ(recovered->requeued.size(), 1u);
      EXPECT_EQ(recovered->requeued[0].id, local->runs[0].id);
    }
  }
  const RunRow r = *db_->GetRun(leased->runs[0].id);
  EXPECT_EQ(r.state, RunState::kRunning);
  EXPECT_EQ(r.placement.host, "node1");
}

// A batch makes many calls one transaction: each call's own transaction is a savepoint (a refused
// call changes nothing, the others stay), the commit makes them durable, a rollback drops them.
TEST_F(DatabaseLeasesTest, BatchesCommitOrRollBackTogether) {
  ASSERT_TRUE(db_->BeginBatch().ok());
  EXPECT_EQ(db_->BeginBatch().code(), absl::StatusCode::kFailedPrecondition);
  auto a = db_->ClaimQueuedRuns(1, Worker("node1", 7));
  ASSERT_TRUE(a.ok()) << a.status();
  RunOutput bad = MakeOutput(5, 2, 10, 10);
  bad.result.prey_retrieved = -1;  // refused by a CHECK: its savepoint rolls back alone
  EXPECT_FALSE(db_->StoreRunOutput(a->runs[0].id, bad).ok());
  ASSERT_TRUE(db_->StoreRunOutput(a->runs[0].id, MakeOutput(5, 2, 10, 10)).ok());
  db_->RollbackBatch();
  EXPECT_EQ(db_->GetRun(a->runs[0].id)->state, RunState::kQueued);
  EXPECT_EQ(*db_->CountQueuedRuns(), 4);

  ASSERT_TRUE(db_->BeginBatch().ok());
  auto b = db_->ClaimQueuedRuns(2, Worker("node1", 7));
  ASSERT_TRUE(b.ok());
  ASSERT_TRUE(db_->StoreRunOutput(b->runs[0].id, MakeOutput(6, 2, 10, 10)).ok());
  ASSERT_TRUE(db_->CommitBatch().ok());
  auto reader = Database::Open(path_.path(), {.read_only = true});
  ASSERT_TRUE(reader.ok());
  EXPECT_EQ((*reader)->GetRun(b->runs[0].id)->state, RunState::kSucceeded);
  EXPECT_EQ((*reader)->GetRun(b->runs[1].id)->state, RunState::kRunning);
  EXPECT_EQ(*(*reader)->CountQueuedRuns(), 2);
}

// The writer's savepoint journals stay in memory (PRAGMA temp_store = MEMORY): the savepoint of
// each call in a batch journals every page it touches, which spilled to a temporary file beyond
// 64 KiB (two pwrites a page: the coordinator's largest cost under 1 000 workers). A call
// refused after thousands of rows (hundreds of journaled pages) still rolls back alone.
TEST_F(DatabaseLeasesTest, BatchSavepointsJournalInMemoryAndStillRollBackAlone) {
  auto mode = DatabaseTestPeer::Query(*db_, "PRAGMA temp_store");
  ASSERT_TRUE(mode.ok()) << mode.status();
  EXPECT_EQ((*mode)[0][0], "2");  // MEMORY
  ASSERT_TRUE(db_->BeginBatch().ok());
  auto claimed = db_->ClaimQueuedRuns(2, Worker("node1", 7));
  ASSERT_TRUE(claimed.ok()) << claimed.status();
  RunOutput bad = MakeOutput(7, 2, 20000, 20000);
  bad.transitions.back().from_state = 9;  // refused by a CHECK after 40 000 rows
  EXPECT_FALSE(db_->StoreRunOutput(claimed->runs[0].id, bad).ok());
  ASSERT_TRUE(db_->StoreRunOutput(claimed->runs[1].id, MakeOutput(8, 2, 20000, 20000)).ok());
  ASSERT_TRUE(db_->CommitBatch().ok());
  const auto count = [&](const std::string& sql) {
    auto rows = DatabaseTestPeer::Query(*db_, sql);
    EXPECT_TRUE(rows.ok()) << rows.status();
    return rows.ok() ? (*rows)[0][0] : std::string();
  };
  const std::string first = std::to_string(claimed->runs[0].id);
  const std::string second = std::to_string(claimed->runs[1].id);
  EXPECT_EQ(count("SELECT count(*) FROM pl_changes WHERE run_id = " + first), "0");
  EXPECT_EQ(count("SELECT count(*) FROM run_results WHERE run_id = " + first), "0");
  EXPECT_EQ(db_->GetRun(claimed->runs[0].id)->state, RunState::kRunning);
  EXPECT_EQ(count("SELECT count(*) FROM pl_changes WHERE run_id = " + second), "20000");
  EXPECT_EQ(db_->GetRun(claimed->runs[1].id)->state, RunState::kSucceeded);
}

// A version 6 file keeps its runs: a RUNNING run of before version 7 has no lease (recovery
// requeues it as before) and reads with an empty placement.
TEST(DatabaseLeasesMigrationTest, Version6DatabaseMigratesWithoutLeases) {
  TempDbPath path;
  {
    auto db = Database::Open(path.path());
    ASSERT_TRUE(db.ok()) << db.status();
    const std::span<const Migration> all = SchemaMigrations();
    ASSERT_GE(all.size(), 7u);
    ASSERT_TRUE(DatabaseTestPeer::ApplyMigrations(**db, all.first(6)).ok());
    ASSERT_TRUE(DatabaseTestPeer::Exec(**db,
                                       "INSERT INTO experiments (name, kind, spec_json, seed, "
                                       "state, created_at_ms) VALUES ('old', 'foraging', '{}', 1, "
                                       "'RUNNING', 0)")
                    .ok());
    ASSERT_TRUE(DatabaseTestPeer::Exec(**db,
                                       "INSERT INTO runs (experiment_id, run_index, state, policy, "
                                       "robot_kind, fidelity, group_size, density, instance, "
                                       "run_seed, instance_seed) VALUES (1, 0, 'RUNNING', "
                                       "'VARIABLE_DELTA', 'SBOT', 'PLANAR', 2, 0.01, 0, 5, 6)")
                    .ok());
  }
  std::unique_ptr<Database> db = OpenMigrated(path.path());
  EXPECT_EQ(*db->SchemaVersion(), LatestSchemaVersion());
  const RunRow r = *db->GetRun(1);
  EXPECT_EQ(r.lease_id, "");
  EXPECT_EQ(r.placement, Placement{});
  auto recovered = db->RecoverRunningRuns(2);
  ASSERT_TRUE(recovered.ok()) << recovered.status();
  EXPECT_EQ(recovered->requeued.size(), 1u);
  EXPECT_TRUE(recovered->leased.empty());
}

}  // namespace
}  // namespace dolsim::storage

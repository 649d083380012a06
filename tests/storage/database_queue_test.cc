// Tests the job-queue calls of storage/database.cc (schema version 2): claiming in fair order,
// crash recovery, cancellation, counting, listing unfinished experiments, the query plans of the
// queue, and ResamplePlPage against ResamplePl.
#include <gtest/gtest.h>

#include <map>
#include <random>
#include <string>
#include <vector>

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

class DatabaseQueueTest : public ::testing::Test {
 protected:
  void SetUp() override { db_ = OpenMigrated(path_.path()); }

  int64_t Create(int instances, std::string name = "e") {
    std::vector<RunRow> runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, instances);
    auto id = db_->CreateExperiment(MakeExperiment(std::move(name)), runs);
    EXPECT_TRUE(id.ok()) << id.status();
    return id.ok() ? *id : 0;
  }

  TempDbPath path_;
  std::unique_ptr<Database> db_;
};

TEST_F(DatabaseQueueTest, ClaimsRoundRobinOverExperimentsInRunIndexOrderAndStartsExperiments) {
  const int64_t a = Create(3);
  const int64_t b = Create(2);
  EXPECT_EQ(*db_->CountQueuedRuns(), 5);
  auto first = db_->ClaimQueuedRuns(2);
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_EQ(first->runs.size(), 2u);
  // One owner (client ''): its experiments take turns, each in run_index order.
  EXPECT_EQ(first->runs[0].experiment_id, a);
  EXPECT_EQ(first->runs[0].run_index, 0);
  EXPECT_EQ(first->runs[1].experiment_id, b);
  EXPECT_EQ(first->runs[1].run_index, 0);
  EXPECT_EQ(first->runs[0].state, RunState::kRunning);
  EXPECT_TRUE(first->runs[0].started_at_ms.has_value());
  EXPECT_EQ(first->started_experiments, (std::vector<int64_t>{a, b}));
  EXPECT_EQ(db_->GetExperiment(a)->state, RunState::kRunning);
  EXPECT_EQ(db_->GetRun(first->runs[1].id)->state, RunState::kRunning);

  auto second = db_->ClaimQueuedRuns(10);
  ASSERT_TRUE(second.ok());
  ASSERT_EQ(second->runs.size(), 3u);
  EXPECT_EQ(second->runs[0].experiment_id, a);
  EXPECT_EQ(second->runs[0].run_index, 1);
  EXPECT_EQ(second->runs[1].experiment_id, b);
  EXPECT_EQ(second->runs[1].run_index, 1);
  EXPECT_EQ(second->runs[2].experiment_id, a);
  EXPECT_EQ(second->runs[2].run_index, 2);
  EXPECT_TRUE(second->started_experiments.empty());  // both were RUNNING already
  EXPECT_EQ(*db_->CountQueuedRuns(), 0);
  EXPECT_TRUE(db_->ClaimQueuedRuns(4)->runs.empty());
  EXPECT_TRUE(db_->ClaimQueuedRuns(0)->runs.empty());
  EXPECT_EQ(db_->ClaimQueuedRuns(-1).status().code(), absl::StatusCode::kInvalidArgument);
}

// Issue 13: RunsAheadInQueue predicts, for every experiment with a queued run, after how many
// claims of the real fair order (ClaimQueuedRuns, one run at a time) its next run is claimed.
// Several owners, experiments of different sizes, some already served, new submissions between
// checks, and owners whose queue empties first.
TEST_F(DatabaseQueueTest, RunsAheadInQueueIsWhenTheFairOrderClaimsTheExperimentsNextRun) {
  std::mt19937 rng(13);
  const std::vector<std::string> clients = {"", "peer:a", "peer:b", "principal:c"};
  std::vector<int64_t> ids;
  const auto submit = [&](int n) {
    NewExperiment e = MakeExperiment("e");
    e.client = clients[rng() % clients.size()];
    std::vector<RunRow> runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, n);
    auto id = db_->CreateExperiment(e, runs);
    ASSERT_TRUE(id.ok()) << id.status();
    ids.push_back(*id);
  };
  int checks = 0;
  for (int round = 0; round < 6; ++round) {
    for (int i = 0; i < 4; ++i) submit(1 + static_cast<int>(rng() % 7));
    if (round == 0) {  // some served before the check
      ASSERT_TRUE(db_->ClaimQueuedRuns(3).ok());
    }
    if (round == 2) {  // a finished experiment's claims still count in its owner's turn
      ASSERT_TRUE(db_->CancelExperiment(ids[1]).ok());
    }
    auto ahead = db_->RunsAheadInQueue(ids);
    ASSERT_TRUE(ahead.ok()) << ahead.status();
    // What the real order does on a copy of the file.
    TempDbPath copy;
    ASSERT_TRUE(db_->BackupTo(copy.path()).ok());
    auto replay = Database::Open(copy.path());
    ASSERT_TRUE(replay.ok());
    std::map<int64_t, int64_t> first_claim;  // experiment -> claims before its next run
    for (int64_t n = 0;; ++n) {
      auto c = (*replay)->ClaimQueuedRuns(1);
      ASSERT_TRUE(c.ok()) << c.status();
      if (c->runs.empty()) {
        break;
      }
      first_claim.emplace(c->runs[0].experiment_id, n);
    }
    EXPECT_EQ(*ahead, first_claim) << "round " << round;
    for (const auto& [id, n] : *ahead) checks += n > 0;
    // Serve part of the queue before the next round's submissions.
    ASSERT_TRUE(db_->ClaimQueuedRuns(static_cast<int>(rng() % 9)).ok());
  }
  EXPECT_GT(checks, 20);  // the positions were not all 0
  // Unknown ids and experiments with nothing queued are left out.
  auto none = db_->RunsAheadInQueue({999999});
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
  while (!db_->ClaimQueuedRuns(100)->runs.empty()) {
  }
  EXPECT_TRUE(db_->RunsAheadInQueue(ids)->empty());
}

TEST_F(DatabaseQueueTest, SumRunRobotsCountsAllAndEndedRunsWithTheirGroupSizes) {
  std::vector<RunRow> runs = MakeRuns({"VARIABLE_DELTA"}, {2, 4}, {0.01}, 2);  // 2, 2, 4, 4
  const int64_t id = *db_->CreateExperiment(MakeExperiment("e"), runs);
  auto sums = db_->SumRunRobots(id);
  ASSERT_TRUE(sums.ok()) << sums.status();
  EXPECT_EQ(sums->runs, 4);
  EXPECT_EQ(sums->robots, 12);
  EXPECT_EQ(sums->ended_runs, 0);
  EXPECT_EQ(sums->ended_robots, 0);
  auto claimed = db_->ClaimQueuedRuns(1);  // run_index 0: 2 robots
  ASSERT_TRUE(db_->StoreRunOutput(claimed->runs[0].id, MakeOutput(1, 2, 10, 5)).ok());
  EXPECT_EQ(db_->SumRunRobots(id)->ended_robots, 2);
  ASSERT_TRUE(db_->CancelExperiment(id).ok());
  EXPECT_EQ(db_->SumRunRobots(id)->ended_runs, 4);
  EXPECT_EQ(db_->SumRunRobots(id)->ended_robots, 12);
  EXPECT_EQ(db_->SumRunRobots(999).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(DatabaseQueueTest, RequeueRunningRunsDeletesTheirRowsAndKeepsFinishedOnes) {
  const int64_t id = Create(3);
  auto claimed = db_->ClaimQueuedRuns(3);
  ASSERT_TRUE(claimed.ok());
  const int64_t done = claimed->runs[0].id;
  const int64_t partial = claimed->runs[1].id;
  const int64_t bare = claimed->runs[2].id;
  ASSERT_TRUE(db_->StoreRunOutput(done, MakeOutput(1, 2, 40, 10)).ok());
  ASSERT_TRUE(db_->StoreRunOutput(partial, MakeOutput(2, 2, 40, 10)).ok());
  ASSERT_TRUE(db_->SetRunState(partial, RunState::kRunning).ok());  // rows of a RUNNING run

  auto requeued = db_->RequeueRunningRuns();
  ASSERT_TRUE(requeued.ok()) << requeued.status();
  ASSERT_EQ(requeued->size(), 2u);
  EXPECT_EQ((*requeued)[0].id, partial);
  EXPECT_EQ((*requeued)[1].id, bare);
  EXPECT_EQ((*requeued)[0].state, RunState::kQueued);
  EXPECT_EQ(db_->GetRun(partial)->state, RunState::kQueued);
  EXPECT_FALSE(db_->GetRun(partial)->finished_at_ms.has_value());
  EXPECT_EQ(db_->GetRunResult(partial).status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(db_->GetPlChanges({.run_id = partial})->empty());
  EXPECT_TRUE(db_->GetTransitions(partial, std::nullopt)->empty());
  EXPECT_EQ(db_->GetRun(done)->state, RunState::kSucceeded);
  EXPECT_EQ(db_->GetPlChanges({.run_id = done})->size(), 40u);
  EXPECT_EQ(db_->GetExperiment(id)->state, RunState::kRunning);  // experiments keep theirs
  EXPECT_EQ(*db_->CountQueuedRuns(), 2);
  EXPECT_TRUE(db_->RequeueRunningRuns()->empty());
  // The queue serves them again in order.
  auto again = db_->ClaimQueuedRuns(5);
  ASSERT_EQ(again->runs.size(), 2u);
  EXPECT_EQ(again->runs[0].id, partial);
}

TEST_F(DatabaseQueueTest, CancelExperimentCancelsQueuedAndRunningRunsOnly) {
  const int64_t id = Create(4);
  auto claimed = db_->ClaimQueuedRuns(2);
  const int64_t other = Create(1, "other");
  ASSERT_TRUE(db_->StoreRunOutput(claimed->runs[0].id, MakeOutput(1, 2, 10, 5)).ok());
  auto before = db_->CancelExperiment(id);
  ASSERT_TRUE(before.ok()) << before.status();
  EXPECT_EQ(before->succeeded, 1);
  EXPECT_EQ(before->running, 1);
  EXPECT_EQ(before->queued, 2);
  auto after = db_->CountRuns(id);
  EXPECT_EQ(after->succeeded, 1);
  EXPECT_EQ(after->cancelled, 3);
  const ExperimentRow e = *db_->GetExperiment(id);
  EXPECT_EQ(e.state, RunState::kCancelled);
  EXPECT_TRUE(e.finished_at_ms.has_value());
  EXPECT_EQ(db_->CountRuns(other)->queued, 1);  // other experiments untouched
  EXPECT_EQ(*db_->CountQueuedRuns(), 1);
  // A terminal experiment is left as it is.
  auto again = db_->CancelExperiment(id);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->cancelled, 3);
  EXPECT_EQ(db_->CancelExperiment(999).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(DatabaseQueueTest, ListUnfinishedExperiments) {
  const int64_t a = Create(1);
  const int64_t b = Create(1);
  const int64_t c = Create(1);
  ASSERT_TRUE(db_->SetExperimentState(b, RunState::kSucceeded).ok());
  ASSERT_TRUE(db_->SetExperimentState(c, RunState::kRunning).ok());
  auto rows = db_->ListUnfinishedExperiments();
  ASSERT_TRUE(rows.ok());
  ASSERT_EQ(rows->size(), 2u);
  EXPECT_EQ((*rows)[0].id, a);
  EXPECT_EQ((*rows)[1].id, c);
}

TEST_F(DatabaseQueueTest, QueueQueriesUseTheirIndexes) {
  const auto plan = [&](std::string_view sql) { return testing::QueryPlan(*db_, sql); };
  const std::string head = plan(
      "SELECT id FROM runs WHERE experiment_id = 1 AND state = 'QUEUED' ORDER BY run_index "
      "LIMIT 1");
  EXPECT_NE(head.find("runs_queued"), std::string::npos) << head;
  EXPECT_EQ(head.find("TEMP B-TREE"), std::string::npos) << head;
  const std::string count =
      plan("SELECT count(*) FROM runs INDEXED BY runs_queued WHERE state = 'QUEUED'");
  EXPECT_NE(count.find("runs_queued"), std::string::npos) << count;
  const std::string by_state =
      plan("SELECT state, count(*) FROM runs WHERE experiment_id = 1 GROUP BY state");
  EXPECT_NE(by_state.find("COVERING INDEX runs_by_state"), std::string::npos) << by_state;
  const std::string running = plan("SELECT id FROM runs WHERE state = 'RUNNING' ORDER BY id");
  EXPECT_NE(running.find("runs_running"), std::string::npos) << running;
}

TEST_F(DatabaseQueueTest, ResamplePlPageGivesResamplePlInPages) {
  std::vector<RunRow> runs = MakeRuns({"LI"}, {4}, {0.01}, 1);
  auto id = db_->CreateExperiment(MakeExperiment(), runs);
  ASSERT_TRUE(id.ok());
  ASSERT_TRUE(db_->StoreRunOutput(runs[0].id, MakeOutput(5, 4, 300, 10, 2400, true)).ok());
  for (std::optional<int32_t> robot : {std::optional<int32_t>(), std::optional<int32_t>(2)}) {
    auto whole = db_->ResamplePl(runs[0].id, robot, 3.5, 2000, 9.25);
    ASSERT_TRUE(whole.ok());
    ASSERT_GT(whole->size(), 100u);
    for (int limit : {1, 7, 100, 100000}) {
      std::vector<PlSample> paged;
      ResampleQuery q{.run_id = runs[0].id,
                      .robot = robot,
                      .from_s = 3.5,
                      .to_s = 2000,
                      .step_s = 9.25,
                      .after = std::nullopt,
                      .limit = limit};
      for (int guard = 0; guard < 10000; ++guard) {
        auto page = db_->ResamplePlPage(q);
        ASSERT_TRUE(page.ok()) << page.status();
        paged.insert(paged.end(), page->begin(), page->end());
        if (page->size() < static_cast<size_t>(limit)) break;
        q.after = KeyOf(page->back());
      }
      ASSERT_EQ(paged.size(), whole->size()) << "limit " << limit;
      for (size_t i = 0; i < paged.size(); ++i) {
        const PlSample& x = paged[i];
        const PlSample& y = (*whole)[i];
        ASSERT_TRUE(x.robot == y.robot && x.t_s == y.t_s && x.changed_s == y.changed_s &&
                    x.pl == y.pl && x.tl_s == y.tl_s && x.index == y.index)
            << "limit " << limit << " point " << i;
        EXPECT_EQ(x.t_s, 3.5 + static_cast<double>(x.index) * 9.25);
      }
    }
  }
  EXPECT_EQ(db_->ResamplePlPage({.run_id = runs[0].id, .from_s = 0, .to_s = 1, .step_s = 0})
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      db_->ResamplePlPage({.run_id = 999, .from_s = 0, .to_s = 1, .step_s = 1}).status().code(),
      absl::StatusCode::kNotFound);
}

TEST_F(DatabaseQueueTest, VersionOneFilesMigrateWithTheirData) {
  TempDbPath path;
  {
    auto db = Database::Open(path.path());
    ASSERT_TRUE(db.ok());
    const auto migrations = SchemaMigrations();
    ASSERT_TRUE(DatabaseTestPeer::ApplyMigrations(**db, migrations.first(1)).ok());
    ASSERT_TRUE(DatabaseTestPeer::Exec(**db, "PRAGMA journal_mode = WAL").ok());
    ASSERT_EQ(testing::InsertLegacyExperiment<DatabaseTestPeer>(**db, 3).size(), 3u);
    ASSERT_EQ(*(*db)->SchemaVersion(), 1);
  }
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->SchemaVersion(), LatestSchemaVersion());
  EXPECT_EQ(*db->CountQueuedRuns(), 3);
  EXPECT_EQ(db->ClaimQueuedRuns(5)->runs.size(), 3u);
}

}  // namespace
}  // namespace dolsim::storage

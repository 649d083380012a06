// Crash quarantine and per-client queue counts (schema version 4, issue 10).
#include <gtest/gtest.h>

#include "dolsim/storage/database.h"
#include "tests/storage/storage_test_util.h"

namespace dolsim::storage {
namespace {

using testing::MakeExperiment;
using testing::MakeRuns;
using testing::OpenMigrated;
using testing::TempDbPath;

class DatabaseRecoveryTest : public ::testing::Test {
 protected:
  void SetUp() override { db_ = OpenMigrated(path_.path()); }

  int64_t Create(int instances, const std::string& client = "") {
    std::vector<RunRow> runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, instances);
    NewExperiment e = MakeExperiment("e");
    e.client = client;
    auto id = db_->CreateExperiment(e, runs);
    EXPECT_TRUE(id.ok()) << id.status();
    return id.ok() ? *id : 0;
  }

  TempDbPath path_;
  std::unique_ptr<Database> db_;
};

TEST_F(DatabaseRecoveryTest, ARunFoundRunningAtTwoStartsIsQuarantined) {
  Create(2);
  auto claimed = db_->ClaimQueuedRuns(2);
  ASSERT_TRUE(claimed.ok());
  const int64_t crasher = claimed->runs[0].id;
  const int64_t other = claimed->runs[1].id;

  // First start-up after a crash: both were RUNNING, both go back to the queue.
  auto first = db_->RecoverRunningRuns(2);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ(first->requeued.size(), 2u);
  EXPECT_TRUE(first->quarantined.empty());

  // Only `crasher` runs again and the process dies again.
  auto again = db_->ClaimQueuedRuns(1);
  ASSERT_EQ(again->runs.size(), 1u);
  ASSERT_EQ(again->runs[0].id, crasher);
  auto second = db_->RecoverRunningRuns(2);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_TRUE(second->requeued.empty());
  ASSERT_EQ(second->quarantined.size(), 1u);
  EXPECT_EQ(second->quarantined[0].id, crasher);
  const RunRow failed = *db_->GetRun(crasher);
  EXPECT_EQ(failed.state, RunState::kFailed);
  EXPECT_TRUE(failed.finished_at_ms.has_value());
  EXPECT_NE(failed.error.find("quarantined"), std::string::npos) << failed.error;
  EXPECT_NE(failed.error.find("2 times"), std::string::npos) << failed.error;
  EXPECT_EQ(db_->GetRun(other)->state, RunState::kQueued);
  EXPECT_EQ(*db_->CountQueuedRuns(), 1);
}

TEST_F(DatabaseRecoveryTest, RequeueRunningRunsNeverQuarantines) {
  Create(1);
  for (int i = 0; i < 3; ++i) {
    ASSERT_EQ(db_->ClaimQueuedRuns(1)->runs.size(), 1u);
    ASSERT_EQ(db_->RequeueRunningRuns()->size(), 1u);
  }
  EXPECT_EQ(*db_->CountQueuedRuns(), 1);
}

TEST_F(DatabaseRecoveryTest, CountsQueuedRunsPerClient) {
  Create(3, "peer:127.0.0.1");
  const int64_t b = Create(2, "peer:10.0.0.2");
  Create(4, "peer:127.0.0.1");
  EXPECT_EQ(*db_->CountQueuedRunsOfClient("peer:127.0.0.1"), 7);
  EXPECT_EQ(*db_->CountQueuedRunsOfClient("peer:10.0.0.2"), 2);
  EXPECT_EQ(*db_->CountQueuedRunsOfClient("nobody"), 0);
  // Fair order (clients take turns, then their experiments): the first experiment's run 0, b's
  // run 0, the third experiment's run 0, b's run 1.
  ASSERT_EQ(db_->ClaimQueuedRuns(4)->runs.size(), 4u);
  EXPECT_EQ(*db_->CountQueuedRunsOfClient("peer:127.0.0.1"), 5);
  EXPECT_EQ(*db_->CountQueuedRunsOfClient("peer:10.0.0.2"), 0);
  ASSERT_TRUE(db_->CancelExperiment(b).ok());
  EXPECT_EQ(*db_->CountQueuedRunsOfClient("peer:10.0.0.2"), 0);
}

}  // namespace
}  // namespace dolsim::storage

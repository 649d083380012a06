// Schema version 8 (issue 11 item 7): each run's factor levels (runs.factor_levels, a JSON array
// the server writes). Stored and read back as text, a cell key of PlAtTime; a version 7 file
// migrates with '[]' for every run and serves the same rows as before.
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

constexpr char kLow[] = R"([{"path":"policyOverrides.variableDelta.delta","value":"0.001","number":0.001}])";
constexpr char kHigh[] = R"([{"path":"policyOverrides.variableDelta.delta","value":"0.02","number":0.02}])";

TEST(DatabaseFactorLevelsTest, LevelsAreStoredReadAndACellKey) {
  TempDbPath path;
  std::unique_ptr<Database> db = OpenMigrated(path.path());
  std::vector<RunRow> runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 4);
  runs[0].factor_levels = kLow;
  runs[1].factor_levels = kLow;
  runs[2].factor_levels = kHigh;
  runs[3].factor_levels = kHigh;
  auto id = db->CreateExperiment(MakeExperiment("levels"), runs);
  ASSERT_TRUE(id.ok()) << id.status();
  auto listed = db->ListRuns(*id);
  ASSERT_TRUE(listed.ok()) << listed.status();
  ASSERT_EQ(listed->size(), 4u);
  EXPECT_EQ((*listed)[0].factor_levels, kLow);
  EXPECT_EQ((*listed)[3].factor_levels, kHigh);
  EXPECT_EQ(db->GetRun(runs[2].id)->factor_levels, kHigh);
  for (const RunRow& r : runs) ASSERT_TRUE(db->StoreRunOutput(r.id, MakeOutput(r.id, 2, 3, 2)).ok());

  CellKey cell;
  cell.policy = "VARIABLE_DELTA";
  cell.robot_kind = runs[0].robot_kind;
  cell.group_size = 2;
  cell.density = 0.01;
  EXPECT_EQ(db->PlAtTime(*id, cell, 1e9)->size(), 4u * 2);  // any levels: 4 runs x 2 robots
  cell.factor_levels = kHigh;
  auto high = db->PlAtTime(*id, cell, 1e9);
  ASSERT_TRUE(high.ok()) << high.status();
  ASSERT_EQ(high->size(), 2u * 2);
  for (const CellSample& s : *high) EXPECT_TRUE(s.run_id == runs[2].id || s.run_id == runs[3].id);

  // Not a JSON array: refused by the schema, nothing stored.
  std::vector<RunRow> bad = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 1);
  bad[0].factor_levels = "{not json";
  EXPECT_FALSE(db->CreateExperiment(MakeExperiment("bad"), bad).ok());
  EXPECT_EQ(db->ListExperiments(0, 10)->size(), 1u);
}

// A version 7 file (before factors) migrates: its runs read with no levels, and the same rows.
TEST(DatabaseFactorLevelsTest, Version7DatabaseMigratesWithoutLevels) {
  TempDbPath path;
  std::vector<RunRow> before;
  {
    auto db = Database::Open(path.path());
    ASSERT_TRUE(db.ok()) << db.status();
    const std::span<const Migration> all = SchemaMigrations();
    ASSERT_GE(all.size(), 8u);
    ASSERT_TRUE(DatabaseTestPeer::ApplyMigrations(**db, all.first(7)).ok());
    ASSERT_TRUE(DatabaseTestPeer::Exec(**db,
                                       "INSERT INTO experiments (name, kind, spec_json, seed, "
                                       "state, created_at_ms) VALUES ('old', 'foraging', '{}', 1, "
                                       "'SUCCEEDED', 0)")
                    .ok());
    ASSERT_TRUE(DatabaseTestPeer::Exec(**db,
                                       "INSERT INTO runs (experiment_id, run_index, state, policy, "
                                       "robot_kind, fidelity, group_size, density, instance, "
                                       "run_seed, instance_seed) VALUES (1, 0, 'SUCCEEDED', "
                                       "'VARIABLE_DELTA', 'SBOT', 'PLANAR', 2, 0.01, 0, 5, 6), "
                                       "(1, 1, 'QUEUED', 'ALWAYS_OUT', 'SBOT', 'PLANAR', 2, 0.01, "
                                       "0, 7, 6)")
                    .ok());
  }
  std::unique_ptr<Database> db = OpenMigrated(path.path());
  EXPECT_EQ(*db->SchemaVersion(), LatestSchemaVersion());
  auto runs = db->ListRuns(1);
  ASSERT_TRUE(runs.ok()) << runs.status();
  ASSERT_EQ(runs->size(), 2u);
  for (const RunRow& r : *runs) EXPECT_EQ(r.factor_levels, "[]");
  EXPECT_EQ((*runs)[0].policy, "VARIABLE_DELTA");
  EXPECT_EQ((*runs)[0].run_seed, 5u);
  EXPECT_EQ((*runs)[1].state, RunState::kQueued);
  EXPECT_EQ((*runs)[1].run_seed, 7u);
  auto rows = DatabaseTestPeer::Query(*db, "SELECT factor_levels FROM runs ORDER BY id");
  ASSERT_TRUE(rows.ok()) << rows.status();
  ASSERT_EQ(rows->size(), 2u);
  EXPECT_EQ((*rows)[0][0], "[]");
}

}  // namespace
}  // namespace dolsim::storage

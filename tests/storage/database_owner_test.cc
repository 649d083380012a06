// Experiment owners (schema version 6, issue 10: only the owner or an admin may cancel).
#include <gtest/gtest.h>

#include "dolsim/storage/database.h"
#include "storage/database_test_peer.h"
#include "storage/migrations.h"
#include "tests/storage/storage_test_util.h"

namespace dolsim::storage {
namespace {

using testing::MakeExperiment;
using testing::MakeRuns;
using testing::OpenMigrated;
using testing::TempDbPath;

TEST(DatabaseOwnerTest, OwnerIsStoredAndReadBack) {
  TempDbPath path;
  std::unique_ptr<Database> db = OpenMigrated(path.path());
  std::vector<RunRow> runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 1);
  NewExperiment owned = MakeExperiment("owned");
  owned.client = "principal:alice";
  owned.owner = "alice";
  auto a = db->CreateExperiment(owned, runs);
  ASSERT_TRUE(a.ok()) << a.status();
  std::vector<RunRow> more = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 1);
  auto b = db->CreateExperiment(MakeExperiment("open"), more);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(db->GetExperiment(*a)->owner, "alice");
  EXPECT_EQ(db->GetExperiment(*a)->client, "principal:alice");
  EXPECT_EQ(db->GetExperiment(*b)->owner, "");
  auto listed = db->ListExperiments(0, 10);
  ASSERT_TRUE(listed.ok());
  ASSERT_EQ(listed->size(), 2u);
  EXPECT_EQ((*listed)[0].owner, "alice");
}

// A database written at version 5 (before owners) keeps its experiments: after the migration
// they read with owner "" (only admins may cancel them once authentication is on).
TEST(DatabaseOwnerTest, Version5DatabaseMigratesWithEmptyOwners) {
  TempDbPath path;
  {
    auto db = Database::Open(path.path());
    ASSERT_TRUE(db.ok()) << db.status();
    const std::span<const Migration> all = SchemaMigrations();
    ASSERT_GE(all.size(), 6u);
    ASSERT_TRUE(DatabaseTestPeer::ApplyMigrations(**db, all.first(5)).ok());
    ASSERT_TRUE(DatabaseTestPeer::Exec(**db,
                                       "INSERT INTO experiments (name, kind, spec_json, seed, "
                                       "state, created_at_ms, client) VALUES ('old', 'foraging', "
                                       "'{}', 1, 'QUEUED', 0, 'peer:127.0.0.1')")
                    .ok());
  }
  std::unique_ptr<Database> db = OpenMigrated(path.path());
  EXPECT_EQ(*db->SchemaVersion(), LatestSchemaVersion());
  auto row = db->GetExperiment(1);
  ASSERT_TRUE(row.ok()) << row.status();
  EXPECT_EQ(row->name, "old");
  EXPECT_EQ(row->client, "peer:127.0.0.1");
  EXPECT_EQ(row->owner, "");
}

}  // namespace
}  // namespace dolsim::storage

// Tests storage/migrations.cc: numbered migrations, idempotence, versions, pragmas.
#include "storage/migrations.h"

#include <gtest/gtest.h>

#include "dolsim/storage/database.h"
#include "storage/database_test_peer.h"
#include "tests/storage/storage_test_util.h"

namespace dolsim::storage {
namespace {

using testing::OpenMigrated;
using testing::TempDbPath;

std::vector<std::vector<std::string>> Query(Database& db, std::string_view sql) {
  auto rows = DatabaseTestPeer::Query(db, sql);
  EXPECT_TRUE(rows.ok()) << rows.status();
  return rows.ok() ? *rows : std::vector<std::vector<std::string>>{};
}

TEST(MigrationsTest, VersionsAreConsecutive) {
  const auto migrations = SchemaMigrations();
  ASSERT_FALSE(migrations.empty());
  for (size_t i = 0; i < migrations.size(); ++i) EXPECT_EQ(migrations[i].version, int(i) + 1);
  EXPECT_EQ(LatestSchemaVersion(), static_cast<int>(migrations.size()));
}

TEST(MigrationsTest, FreshDatabaseIsMigratedToLatestAndSecondMigrateChangesNothing) {
  TempDbPath path;
  auto db = Database::Open(path.path());
  ASSERT_TRUE(db.ok()) << db.status();
  EXPECT_EQ(*(*db)->SchemaVersion(), 0);
  ASSERT_TRUE((*db)->Migrate().ok());
  EXPECT_EQ(*(*db)->SchemaVersion(), LatestSchemaVersion());
  const auto schema = Query(**db, "SELECT type, name, sql FROM sqlite_schema ORDER BY name");
  EXPECT_GE(schema.size(), 6u);

  ASSERT_TRUE((*db)->Migrate().ok());  // same connection
  EXPECT_EQ(Query(**db, "SELECT type, name, sql FROM sqlite_schema ORDER BY name"), schema);
  db->reset();

  auto again = Database::Open(path.path());  // a new connection, as after a restart
  ASSERT_TRUE(again.ok());
  ASSERT_TRUE((*again)->Migrate().ok());
  EXPECT_EQ(*(*again)->SchemaVersion(), LatestSchemaVersion());
  EXPECT_EQ(Query(**again, "SELECT type, name, sql FROM sqlite_schema ORDER BY name"), schema);
}

TEST(MigrationsTest, ExpectedTablesAndPragmas) {
  TempDbPath path;
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  std::vector<std::string> tables;
  for (const auto& row :
       Query(*db, "SELECT name FROM sqlite_schema WHERE type = 'table' ORDER BY name")) {
    tables.push_back(row[0]);
  }
  EXPECT_EQ(tables, (std::vector<std::string>{"experiments", "foraging_factors", "pl_changes",
                                              "robot_results", "run_results", "runs",
                                              "sanet_entropy", "sanet_factors", "sanet_help",
                                              "sanet_packets", "sanet_run_results",
                                              "sanet_task_snapshots", "state_transitions",
                                              "storage_probe"}));
  EXPECT_EQ(Query(*db, "PRAGMA journal_mode")[0][0], "wal");
  EXPECT_EQ(Query(*db, "PRAGMA foreign_keys")[0][0], "1");
  EXPECT_EQ(Query(*db, "PRAGMA synchronous")[0][0], "1");  // NORMAL
  // The key of the change points is (run_id, robot, t_s, seq), clustered (WITHOUT ROWID).
  const auto pk = Query(*db, "SELECT name FROM pragma_index_info('sqlite_autoindex_pl_changes_1')");
  ASSERT_EQ(pk.size(), 4u);
  EXPECT_EQ(pk[0][0], "run_id");
  EXPECT_EQ(pk[1][0], "robot");
  EXPECT_EQ(pk[2][0], "t_s");
  EXPECT_EQ(pk[3][0], "seq");
  EXPECT_EQ(Query(*db, "SELECT wr FROM pragma_table_list WHERE name = 'pl_changes'")[0][0], "1");
}

TEST(MigrationsTest, AppliesOnlyPendingMigrationsInOrder) {
  TempDbPath path;
  auto db = Database::Open(path.path());
  ASSERT_TRUE(db.ok());
  const Migration v1[] = {{1, "CREATE TABLE t (a INTEGER);"}};
  ASSERT_TRUE(DatabaseTestPeer::ApplyMigrations(**db, v1).ok());
  EXPECT_EQ(*(*db)->SchemaVersion(), 1);
  // v1 again would fail ("table t already exists"): it must be skipped.
  const Migration v2[] = {{1, "CREATE TABLE t (a INTEGER);"},
                          {2, "ALTER TABLE t ADD COLUMN b TEXT; INSERT INTO t VALUES (1, 'x');"}};
  ASSERT_TRUE(DatabaseTestPeer::ApplyMigrations(**db, v2).ok());
  EXPECT_EQ(*(*db)->SchemaVersion(), 2);
  ASSERT_TRUE(DatabaseTestPeer::ApplyMigrations(**db, v2).ok());  // idempotent
  EXPECT_EQ(Query(**db, "SELECT count(*) FROM t")[0][0], "1");
}

TEST(MigrationsTest, FailingMigrationRollsBackAndKeepsPreviousVersion) {
  TempDbPath path;
  auto db = Database::Open(path.path());
  ASSERT_TRUE(db.ok());
  const Migration list[] = {{1, "CREATE TABLE t (a INTEGER);"},
                            {2, "CREATE TABLE u (x INTEGER); INSERT INTO missing VALUES (1);"}};
  const absl::Status st = DatabaseTestPeer::ApplyMigrations(**db, list);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("migration 2"), std::string_view::npos) << st;
  EXPECT_EQ(*(*db)->SchemaVersion(), 1);
  EXPECT_TRUE(Query(**db, "SELECT name FROM sqlite_schema WHERE name = 'u'").empty());
  // Fixed migration 2 applies.
  const Migration fixed[] = {{1, "CREATE TABLE t (a INTEGER);"},
                             {2, "CREATE TABLE u (x INTEGER);"}};
  ASSERT_TRUE(DatabaseTestPeer::ApplyMigrations(**db, fixed).ok());
  EXPECT_EQ(*(*db)->SchemaVersion(), 2);
}

TEST(MigrationsTest, RefusesGapsAndNewerDatabases) {
  TempDbPath path;
  auto db = Database::Open(path.path());
  ASSERT_TRUE(db.ok());
  const Migration gap[] = {{1, "SELECT 1;"}, {3, "SELECT 1;"}};
  EXPECT_EQ(DatabaseTestPeer::ApplyMigrations(**db, gap).code(),
            absl::StatusCode::kInvalidArgument);

  ASSERT_TRUE(DatabaseTestPeer::Exec(**db, "PRAGMA user_version = 99").ok());
  const absl::Status st = (*db)->Migrate();
  EXPECT_EQ(st.code(), absl::StatusCode::kFailedPrecondition) << st;
  EXPECT_EQ(*(*db)->SchemaVersion(), 99);
}

TEST(MigrationsTest, ReadOnlyConnections) {
  TempDbPath path;
  auto missing = Database::Open(path.path(), {.read_only = true});
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound) << missing.status();

  auto writer = OpenMigrated(path.path());
  ASSERT_NE(writer, nullptr);
  auto reader = Database::Open(path.path(), {.read_only = true});
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ(*(*reader)->SchemaVersion(), LatestSchemaVersion());
  EXPECT_EQ((*reader)->Migrate().code(), absl::StatusCode::kFailedPrecondition);
  std::vector<RunRow> runs;
  EXPECT_EQ((*reader)->CreateExperiment(testing::MakeExperiment(), runs).status().code(),
            absl::StatusCode::kFailedPrecondition);
  auto list = (*reader)->ListExperiments(0, 10);
  ASSERT_TRUE(list.ok()) << list.status();
  EXPECT_TRUE(list->empty());
}

}  // namespace
}  // namespace dolsim::storage

// Schema version 9 (issue 11 item 1): one factor table per kind of task, keyed by run id.
// Migration 9 moves the factors of a version 8 file's runs of both kinds out of runs
// (foraging: policy, robot_kind, fidelity, group_size, density, speed_factors; SANET: the robots
// and help density it kept in group_size and density) and drops those columns; the reads then
// give the same rows. It runs in one transaction: a failure, early (a run of no known kind) or
// after the columns are gone, or the process killed before the commit, leaves the version 8 file
// as it was, and it migrates once fixed.
// New runs go into their experiment kind's table.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <sstream>
#include <string>
#include <vector>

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

using Rows = std::vector<std::vector<std::string>>;

Rows Query(Database& db, std::string_view sql) {
  auto rows = DatabaseTestPeer::Query(db, sql);
  EXPECT_TRUE(rows.ok()) << rows.status();
  return rows.ok() ? *rows : Rows{};
}

std::vector<std::string> Column(const Rows& rows, size_t i = 0) {
  std::vector<std::string> out;
  for (const auto& row : rows) out.push_back(row.at(i));
  return out;
}

// The columns of a table, in order.
std::vector<std::string> Columns(Database& db, std::string_view table) {
  return Column(Query(db, "SELECT name FROM pragma_table_info('" + std::string(table) + "')"));
}

// A version 8 file as the release wrote it (raw SQL, the version 8 columns): experiment 1 is
// foraging with 4 runs (two cells, one run with speed factors, one with factor levels, one
// SUCCEEDED with its P_l changes), experiment 2 SANET with 3 runs (robots in group_size, help
// density in density, '' for the foraging factors; one SUCCEEDED with task snapshots).
constexpr char kVersion8Data[] = R"sql(
INSERT INTO experiments (id, name, kind, spec_json, seed, state, created_at_ms)
  VALUES (1, 'f', 'foraging', '{}', 1, 'RUNNING', 0), (2, 's', 'sanet', '{}', 2, 'RUNNING', 0);
INSERT INTO runs (id, experiment_id, run_index, state, policy, robot_kind, fidelity, group_size,
                  density, instance, speed_factors, run_seed, instance_seed, factor_levels) VALUES
  (10, 1, 0, 'SUCCEEDED', 'VARIABLE_DELTA', 'SBOT', 'PLANAR', 2, 0.01, 0, '[]', 11, -1, '[]'),
  (11, 1, 1, 'QUEUED', 'VARIABLE_DELTA', 'SBOT', 'PLANAR', 2, 0.01, 1, '[]', 12, -2,
   '[{"path":"x","value":"1","number":1}]'),
  (12, 1, 2, 'QUEUED', 'ALLIANCE', 'MINDSBOT', 'WHEELED', 3, 0.02, 0, '[0.5,1.5,1]', 13, -1, '[]'),
  (13, 1, 3, 'FAILED', 'ALLIANCE', 'MINDSBOT', 'WHEELED', 3, 0.02, 1, '[]', 14, -2, '[]'),
  (20, 2, 0, 'SUCCEEDED', '', '', '', 4, 2.5e-05, 0, '[]', 21, 7, '[]'),
  (21, 2, 1, 'QUEUED', '', '', '', 8, 2.5e-05, 0, '[]', 22, 7, '[]'),
  (22, 2, 2, 'RUNNING', '', '', '', 4, 5e-05, 0, '[]', 23, 7, '[]');
INSERT INTO run_results VALUES (10, 5, 3, 100.0, 0.03, 2400.0);
INSERT INTO pl_changes VALUES (10, 0, 0.0, 0, 0.033, NULL), (10, 1, 0.0, 1, 0.033, NULL),
                              (10, 0, 50.0, 2, 0.04, NULL);
INSERT INTO sanet_task_snapshots VALUES (20, 0.0, 0, 0, 1, 1, 0.25, 0.25, 0.25, 0.25),
                                        (20, 0.0, 1, 1, 2, 2, 0.7, 0.1, 0.1, 0.1);
)sql";

// A version 8 file with kVersion8Data (and `extra` SQL) at path.
void WriteVersion8(const std::string& path, const std::string& extra = "") {
  auto db = Database::Open(path);
  ASSERT_TRUE(db.ok()) << db.status();
  ASSERT_GE(SchemaMigrations().size(), 9u);
  ASSERT_TRUE(DatabaseTestPeer::ApplyMigrations(**db, SchemaMigrations().first(8)).ok());
  ASSERT_TRUE(DatabaseTestPeer::Exec(**db, "PRAGMA journal_mode = WAL").ok());
  const absl::Status st = DatabaseTestPeer::Exec(**db, std::string(kVersion8Data) + extra);
  ASSERT_TRUE(st.ok()) << st;
  ASSERT_EQ(*(*db)->SchemaVersion(), 8);
}

// What a version 8 file holds after a failed migration: everything, unchanged (`runs` runs).
void ExpectVersion8(Database& db, int runs) {
  EXPECT_EQ(*db.SchemaVersion(), 8);
  EXPECT_EQ(Query(db, "SELECT id, policy, robot_kind, fidelity, group_size, density, "
                      "speed_factors FROM runs WHERE id IN (12, 20) ORDER BY id"),
            (Rows{{"12", "ALLIANCE", "MINDSBOT", "WHEELED", "3", "0.02", "[0.5,1.5,1]"},
                  {"20", "", "", "", "4", "2.5e-05", "[]"}}));
  EXPECT_EQ(Query(db, "SELECT count(*) FROM runs")[0][0], std::to_string(runs));
  EXPECT_EQ(Query(db, "SELECT count(*) FROM pl_changes")[0][0], "3");
  EXPECT_TRUE(Query(db, "SELECT name FROM sqlite_schema WHERE name LIKE '%factors%'").empty());
  EXPECT_EQ(Column(Query(db, "SELECT name FROM sqlite_schema WHERE name = 'runs_by_cell'")),
            std::vector<std::string>{"runs_by_cell"});
}

TEST(DatabaseFactorTablesTest, Version8FileMovesTheFactorsOfBothKinds) {
  TempDbPath path;
  WriteVersion8(path.path());
  std::unique_ptr<Database> db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->SchemaVersion(), 9);
  EXPECT_EQ(LatestSchemaVersion(), 9);

  // The rows, moved as they were.
  EXPECT_EQ(Query(*db, "SELECT * FROM foraging_factors ORDER BY run_id"),
            (Rows{{"10", "1", "VARIABLE_DELTA", "SBOT", "PLANAR", "2", "0.01", "[]"},
                  {"11", "1", "VARIABLE_DELTA", "SBOT", "PLANAR", "2", "0.01", "[]"},
                  {"12", "1", "ALLIANCE", "MINDSBOT", "WHEELED", "3", "0.02", "[0.5,1.5,1]"},
                  {"13", "1", "ALLIANCE", "MINDSBOT", "WHEELED", "3", "0.02", "[]"}}));
  EXPECT_EQ(Query(*db, "SELECT * FROM sanet_factors ORDER BY run_id"),
            (Rows{{"20", "2", "4", "2.5e-05"}, {"21", "2", "8", "2.5e-05"},
                  {"22", "2", "4", "5.0e-05"}}));
  // runs keeps what both kinds have; the old index is gone, the cells have theirs.
  const std::vector<std::string> columns = Columns(*db, "runs");
  for (const char* gone : {"policy", "robot_kind", "fidelity", "group_size", "density",
                           "speed_factors"}) {
    EXPECT_EQ(std::count(columns.begin(), columns.end(), gone), 0) << gone;
  }
  for (const char* kept : {"instance", "run_seed", "instance_seed", "factor_levels", "state"}) {
    EXPECT_EQ(std::count(columns.begin(), columns.end(), kept), 1) << kept;
  }
  EXPECT_EQ(Column(Query(*db, "SELECT name FROM sqlite_schema WHERE type = 'index' AND name IN "
                              "('runs_by_cell', 'foraging_factors_by_cell', "
                              "'sanet_factors_by_cell') ORDER BY name")),
            (std::vector<std::string>{"foraging_factors_by_cell", "sanet_factors_by_cell"}));
  EXPECT_TRUE(Query(*db, "PRAGMA foreign_key_check").empty());
  EXPECT_EQ(Query(*db, "PRAGMA integrity_check"), (Rows{{"ok"}}));
  EXPECT_TRUE(Query(*db, "SELECT name FROM sqlite_temp_schema").empty());

  // The reads give the version 8 rows: a SANET run's robots and help density as group_size and
  // density, '' and [] for the foraging factors.
  auto foraging = db->ListRuns(1);
  ASSERT_TRUE(foraging.ok()) << foraging.status();
  ASSERT_EQ(foraging->size(), 4u);
  const RunRow& r12 = (*foraging)[2];
  EXPECT_EQ(r12.id, 12);
  EXPECT_EQ(r12.policy, "ALLIANCE");
  EXPECT_EQ(r12.robot_kind, "MINDSBOT");
  EXPECT_EQ(r12.fidelity, "WHEELED");
  EXPECT_EQ(r12.group_size, 3);
  EXPECT_EQ(r12.density, 0.02);
  EXPECT_EQ(r12.speed_factors, (std::vector<double>{0.5, 1.5, 1}));
  EXPECT_EQ(r12.run_seed, 13u);
  EXPECT_EQ(r12.instance_seed, ~uint64_t{0});
  EXPECT_EQ((*foraging)[1].factor_levels, R"([{"path":"x","value":"1","number":1}])");
  const RunRow s21 = *db->GetRun(21);
  EXPECT_EQ(s21.experiment_id, 2);
  EXPECT_EQ(s21.policy, "");
  EXPECT_EQ(s21.robot_kind, "");
  EXPECT_EQ(s21.fidelity, "");
  EXPECT_EQ(s21.group_size, 8);
  EXPECT_EQ(s21.density, 2.5e-05);
  EXPECT_TRUE(s21.speed_factors.empty());
  EXPECT_EQ(s21.state, RunState::kQueued);
  const RunRobotSums sums = *db->SumRunRobots(2);
  EXPECT_EQ(sums.runs, 3);
  EXPECT_EQ(sums.robots, 16);
  EXPECT_EQ(sums.ended_runs, 1);
  EXPECT_EQ(sums.ended_robots, 4);
  EXPECT_EQ(db->SumRunRobots(1)->robots, 10);
  EXPECT_EQ(db->SumRunRobots(1)->ended_robots, 5);

  // The cells are found through the new indexes.
  auto cell = db->PlAtTime(1, {.policy = "VARIABLE_DELTA", .robot_kind = "SBOT",
                               .group_size = 2, .density = 0.01}, 60);
  ASSERT_TRUE(cell.ok()) << cell.status();
  ASSERT_EQ(cell->size(), 2u);  // run 10's two robots (run 11 has no change points)
  EXPECT_EQ((*cell)[0].run_id, 10);
  EXPECT_EQ((*cell)[0].pl, 0.04);
  EXPECT_TRUE(db->PlAtTime(1, {.policy = "VARIABLE_DELTA", .robot_kind = "SBOT",
                               .group_size = 2, .density = 0.01, .fidelity = "WHEELED"}, 60)
                  ->empty());
  TaskHistogramQuery q{.experiment_id = 2, .robots = 4, .help_density = 2.5e-05,
                       .time_bin_s = 10, .time_bins = 1, .value_bins = 2};
  auto histograms = db->GetTaskHistograms(q);
  ASSERT_TRUE(histograms.ok()) << histograms.status();
  EXPECT_EQ(histograms->runs, 1);
  EXPECT_EQ(histograms->counts[0], (std::vector<int32_t>{1, 1}));  // p1 0.25 and 0.7
  q.robots = 8;
  EXPECT_EQ(db->GetTaskHistograms(q)->runs, 0);

  // The queue and recovery read the moved factors too.
  auto recovered = db->RecoverRunningRuns(2);
  ASSERT_TRUE(recovered.ok()) << recovered.status();
  ASSERT_EQ(recovered->requeued.size(), 1u);
  EXPECT_EQ(recovered->requeued[0].group_size, 4);
  EXPECT_EQ(recovered->requeued[0].density, 5e-05);
  auto claimed = db->ClaimQueuedRuns(10);
  ASSERT_TRUE(claimed.ok()) << claimed.status();
  ASSERT_EQ(claimed->runs.size(), 4u);  // 11, 12, 21 and 22
  for (const RunRow& r : claimed->runs) {
    EXPECT_EQ(r.policy.empty(), r.experiment_id == 2) << r.id;
    EXPECT_GE(r.group_size, 2) << r.id;
  }

  // A second open migrates nothing.
  const Rows schema = Query(*db, "SELECT type, name, sql FROM sqlite_schema ORDER BY name");
  db.reset();
  db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(Query(*db, "SELECT type, name, sql FROM sqlite_schema ORDER BY name"), schema);
}

// The plans of the statements that read the factors (their SQL as Database prepares it): the
// cells by a range scan of the kind's index, every run's factors by rowid, no table scan.
TEST(DatabaseFactorTablesTest, TheStatementsReadTheFactorsByTheirKeys) {
  TempDbPath path;
  WriteVersion8(path.path());
  std::unique_ptr<Database> db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  using S = DatabaseTestPeer::HotStatement;
  const auto plan = [&](S s) {
    const std::string text = testing::QueryPlan(*db, DatabaseTestPeer::Sql(s));
    EXPECT_FALSE(text.empty());
    // A full scan of a table reads "SCAN t" (with no index named): none of runs or the factors.
    std::istringstream lines(text);
    for (std::string line; std::getline(lines, line);) {
      for (const std::string table : {"r", "f", "s", "c", "runs", "foraging_factors",
                                      "sanet_factors"}) {
        EXPECT_FALSE(line == "SCAN " + table ||
                     (line.rfind("SCAN " + table + " ", 0) == 0 &&
                      line.find("USING") == std::string::npos))
            << line << "\n" << text;
      }
    }
    return text;
  };
  const auto has = [](const std::string& text, std::string_view part) {
    return text.find(part) != std::string::npos;
  };
  const std::string by_rowid_f = "SEARCH f USING INTEGER PRIMARY KEY (rowid=?) LEFT-JOIN";
  const std::string by_rowid_s = "SEARCH s USING INTEGER PRIMARY KEY (rowid=?) LEFT-JOIN";

  const std::string cell = plan(S::kPlAtTime);
  EXPECT_TRUE(has(cell, "SEARCH f USING INDEX foraging_factors_by_cell (experiment_id=? AND "
                        "policy=? AND robot_kind=? AND group_size=? AND density=?)"))
      << cell;
  EXPECT_TRUE(has(cell, "SEARCH r USING INTEGER PRIMARY KEY (rowid=?)")) << cell;
  for (S s : {S::kTaskHistogram, S::kTaskHistogramRuns}) {
    const std::string sanet = plan(s);
    EXPECT_TRUE(has(sanet, "USING COVERING INDEX sanet_factors_by_cell (experiment_id=? AND "
                           "robots=? AND help_density=?)"))
        << sanet;
    EXPECT_TRUE(has(sanet, "SEARCH r USING INTEGER PRIMARY KEY (rowid=?)")) << sanet;
  }
  const std::string run = plan(S::kGetRun);
  EXPECT_TRUE(has(run, "SEARCH r USING INTEGER PRIMARY KEY (rowid=?)")) << run;
  const std::string list = plan(S::kListRuns);
  EXPECT_TRUE(has(list, "SEARCH r USING INDEX sqlite_autoindex_runs_1 (experiment_id=? AND "
                        "run_index>?)"))
      << list;
  const std::string head = plan(S::kQueueHead);
  EXPECT_TRUE(has(head, "SEARCH r USING INDEX runs_queued (experiment_id=?)")) << head;
  const std::string sums = plan(S::kSumRunRobots);
  EXPECT_TRUE(has(sums, "runs_by_state (experiment_id=?)")) << sums;
  for (const std::string* p : {&run, &list, &head, &sums}) {
    EXPECT_TRUE(has(*p, by_rowid_f)) << *p;
    EXPECT_TRUE(has(*p, by_rowid_s)) << *p;
    EXPECT_FALSE(has(*p, "TEMP B-TREE")) << *p;
  }
}

// A run whose experiment is of no known kind has no table to go to: the migration fails on its
// check and leaves the version 8 file as it was, usable; once the kind is fixed it migrates.
TEST(DatabaseFactorTablesTest, FailedMigrationLeavesTheVersion8FileAsItWas) {
  TempDbPath path;
  WriteVersion8(path.path(),
                "INSERT INTO experiments (id, name, kind, spec_json, seed, state, created_at_ms) "
                "VALUES (3, 'x', 'swarm', '{}', 3, 'QUEUED', 0); "
                "INSERT INTO runs (experiment_id, run_index, policy, robot_kind, fidelity, "
                "group_size, density, instance, run_seed, instance_seed) "
                "VALUES (3, 0, 'P', 'R', 'F', 1, 0, 0, 1, 1);");
  {
    auto db = Database::Open(path.path());
    ASSERT_TRUE(db.ok()) << db.status();
    const absl::Status st = (*db)->Migrate();
    EXPECT_FALSE(st.ok());
    EXPECT_NE(st.message().find("migration 9"), std::string_view::npos) << st;
    EXPECT_NE(st.message().find("runs_of_unknown_kind"), std::string_view::npos) << st;
    ExpectVersion8(**db, 8);
  }
  {
    auto db = Database::Open(path.path());  // a restart: same answer, same file
    ASSERT_TRUE(db.ok()) << db.status();
    EXPECT_FALSE((*db)->Migrate().ok());
    EXPECT_EQ(*(*db)->SchemaVersion(), 8);
    ASSERT_TRUE(DatabaseTestPeer::Exec(**db, "UPDATE experiments SET kind = 'foraging' "
                                             "WHERE id = 3").ok());
  }
  std::unique_ptr<Database> db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->SchemaVersion(), 9);
  EXPECT_EQ(Query(*db, "SELECT count(*) FROM foraging_factors")[0][0], "5");
  EXPECT_EQ(db->ListRuns(3)->at(0).policy, "P");
}

// A failure after the columns are dropped (here: a statement appended to migration 9 that
// fails) rolls the whole migration back: the version 8 columns and rows are all there.
TEST(DatabaseFactorTablesTest, FailureAfterTheColumnsAreDroppedRollsBackEverything) {
  TempDbPath path;
  WriteVersion8(path.path());
  const std::span<const Migration> real = SchemaMigrations();
  const std::string failing = std::string(real[8].sql) + "\nINSERT INTO missing VALUES (1);\n";
  std::vector<Migration> list(real.begin(), real.begin() + 8);
  list.push_back({9, failing});
  {
    auto db = Database::Open(path.path());
    ASSERT_TRUE(db.ok()) << db.status();
    const absl::Status st = DatabaseTestPeer::ApplyMigrations(**db, list);
    EXPECT_FALSE(st.ok());
    EXPECT_NE(st.message().find("migration 9"), std::string_view::npos) << st;
    EXPECT_NE(st.message().find("missing"), std::string_view::npos) << st;
    ExpectVersion8(**db, 7);
    EXPECT_EQ(Query(**db, "PRAGMA integrity_check"), (Rows{{"ok"}}));
  }
  std::unique_ptr<Database> db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->SchemaVersion(), 9);
  EXPECT_EQ(db->GetRun(22)->group_size, 4);
}

// A process killed inside migration 9 (every statement of it and its user_version run, the
// commit not reached; a small page cache so that changes spill into the WAL first) leaves the
// version 8 file: the next open recovers it whole, and migrates it.
TEST(DatabaseFactorTablesTest, AProcessKilledInsideTheMigrationLeavesTheVersion8File) {
  TempDbPath path;
  WriteVersion8(path.path());
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ::close(fds[0]);
    auto db = Database::Open(path.path());
    const absl::Status st =
        db.ok() ? DatabaseTestPeer::Exec(**db, "PRAGMA cache_size = 2; BEGIN IMMEDIATE;\n" +
                                                   std::string(SchemaMigrations()[8].sql) +
                                                   "\nPRAGMA user_version = 9;")
                : db.status();
    const char done = st.ok() ? 'y' : 'n';
    if (::write(fds[1], &done, 1) != 1) ::_exit(1);
    ::pause();  // killed here, inside the transaction
    ::_exit(0);
  }
  ::close(fds[1]);
  char done = 0;
  ASSERT_EQ(::read(fds[0], &done, 1), 1);
  ::close(fds[0]);
  ASSERT_EQ(::kill(child, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFSIGNALED(status));
  EXPECT_EQ(done, 'y');  // the child ran all of migration 9 before it died
  {
    auto db = Database::Open(path.path());
    ASSERT_TRUE(db.ok()) << db.status();
    ExpectVersion8(**db, 7);
    EXPECT_EQ(Query(**db, "PRAGMA integrity_check"), (Rows{{"ok"}}));
  }
  std::unique_ptr<Database> db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->SchemaVersion(), 9);
  EXPECT_EQ(db->GetRun(22)->group_size, 4);
  EXPECT_EQ(db->GetRun(12)->speed_factors, (std::vector<double>{0.5, 1.5, 1}));
}

// New runs go into the table of their experiment's kind, and only there.
TEST(DatabaseFactorTablesTest, NewRunsGoIntoTheirKindsTable) {
  TempDbPath path;
  std::unique_ptr<Database> db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  std::vector<RunRow> foraging = MakeRuns({"LI"}, {5}, {0.015}, 2);
  foraging[1].speed_factors = {1, 1, 1, 0.5, 2};
  auto f = db->CreateExperiment(MakeExperiment("f"), foraging);
  ASSERT_TRUE(f.ok()) << f.status();
  std::vector<RunRow> sanet(2);
  for (size_t i = 0; i < sanet.size(); ++i) {
    sanet[i].run_index = static_cast<int32_t>(i);
    sanet[i].group_size = 12;
    sanet[i].density = 1e-4;
    sanet[i].instance = static_cast<int32_t>(i);
  }
  NewExperiment sanet_experiment = MakeExperiment("s");
  sanet_experiment.kind = "sanet";
  auto s = db->CreateExperiment(sanet_experiment, sanet);
  ASSERT_TRUE(s.ok()) << s.status();

  const std::string fid = std::to_string(*f);
  const std::string sid = std::to_string(*s);
  EXPECT_EQ(Query(*db, "SELECT run_id, experiment_id, policy, robot_kind, fidelity, group_size, "
                       "density, speed_factors FROM foraging_factors ORDER BY run_id"),
            (Rows{{std::to_string(foraging[0].id), fid, "LI", "SBOT", "PLANAR", "5", "0.015",
                   "[]"},
                  {std::to_string(foraging[1].id), fid, "LI", "SBOT", "PLANAR", "5", "0.015",
                   "[1,1,1,0.5,2]"}}));
  EXPECT_EQ(Query(*db, "SELECT run_id, experiment_id, robots, help_density FROM sanet_factors "
                       "ORDER BY run_id"),
            (Rows{{std::to_string(sanet[0].id), sid, "12", "0.0001"},
                  {std::to_string(sanet[1].id), sid, "12", "0.0001"}}));
  EXPECT_EQ(db->GetRun(foraging[1].id)->speed_factors, foraging[1].speed_factors);
  EXPECT_EQ(db->GetRun(sanet[1].id)->group_size, 12);
  EXPECT_EQ(db->GetRun(sanet[1].id)->policy, "");

  // A kind without a table, and a factor its table refuses: nothing stored.
  std::vector<RunRow> other = MakeRuns({"LI"}, {1}, {0.01}, 1);
  NewExperiment unknown = MakeExperiment("u");
  unknown.kind = "swarm";
  const auto refused = db->CreateExperiment(unknown, other);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument) << refused.status();
  EXPECT_NE(refused.status().message().find("'swarm'"), std::string_view::npos);
  std::vector<RunRow> no_robots = sanet;
  no_robots[1].group_size = 0;
  EXPECT_EQ(db->CreateExperiment(sanet_experiment, no_robots).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db->ListExperiments(0, -1)->size(), 2u);
  EXPECT_EQ(Query(*db, "SELECT count(*) FROM runs")[0][0], "4");

  // Deleting an experiment deletes its runs' factors.
  ASSERT_TRUE(DatabaseTestPeer::Exec(*db, "DELETE FROM experiments WHERE id = " + sid).ok());
  EXPECT_EQ(Query(*db, "SELECT count(*) FROM sanet_factors")[0][0], "0");
  EXPECT_EQ(Query(*db, "SELECT count(*) FROM foraging_factors")[0][0], "2");
  ASSERT_TRUE(db->StoreRunOutput(foraging[0].id, MakeOutput(3, 5, 20, 10)).ok());
  EXPECT_EQ(db->PlAtTime(*f, {.policy = "LI", .robot_kind = "SBOT", .group_size = 5,
                              .density = 0.015, .speed_factors = std::vector<double>{}}, 1e9)
                ->size(),
            5u);
}

}  // namespace
}  // namespace dolsim::storage

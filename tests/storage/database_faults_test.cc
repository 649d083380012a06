// Storage faults and maintenance (issue 10): a full disk is Unavailable with a clear message and
// leaves the data as it was; a corrupt file fails QuickCheck; the database lock refuses a second
// holder and names it; an online backup taken while a writer commits is one committed state;
// the claim order is fair across owners (clients) and across experiments; version 4 files migrate.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <thread>

#include "absl/strings/match.h"
#include "dolsim/storage/database.h"
#include "dolsim/storage/file_lock.h"
#include "storage/database_test_peer.h"
#include "tests/storage/storage_test_util.h"

namespace dolsim::storage {
namespace {

using testing::MakeExperiment;
using testing::MakeOutput;
using testing::MakeRuns;
using testing::OpenMigrated;
using testing::TempDbPath;

int64_t QueryInt(Database& db, const std::string& sql) {
  auto rows = DatabaseTestPeer::Query(db, sql);
  EXPECT_TRUE(rows.ok()) << rows.status();
  if (!rows.ok() || rows->empty()) return -1;
  return std::stoll((*rows)[0][0]);
}

int64_t CreateRuns(Database& db, int runs, std::string owner = "") {
  std::vector<RunRow> rows = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, runs);
  NewExperiment e = MakeExperiment(owner);
  e.client = std::move(owner);
  auto id = db.CreateExperiment(e, rows);
  EXPECT_TRUE(id.ok()) << id.status();
  return id.ok() ? *id : 0;
}

// --- Disk full ---

// PRAGMA max_page_count caps the file at its current size: SQLite then answers SQLITE_FULL, as on
// a full file system.
TEST(DatabaseFaultsTest, DiskFullIsUnavailableWithAClearMessageAndChangesNothing) {
  TempDbPath path;
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  const int64_t id = CreateRuns(*db, 2);
  auto claimed = db->ClaimQueuedRuns(1);
  ASSERT_TRUE(claimed.ok());
  const int64_t run = claimed->runs[0].id;
  const int64_t pages = QueryInt(*db, "PRAGMA page_count");
  ASSERT_TRUE(
      DatabaseTestPeer::Exec(*db, "PRAGMA max_page_count = " + std::to_string(pages)).ok());

  const absl::Status full = db->StoreRunOutput(run, MakeOutput(1, 8, 20000, 5000));
  EXPECT_EQ(full.code(), absl::StatusCode::kUnavailable) << full;  // not ResourceExhausted (429)
  EXPECT_TRUE(absl::StartsWith(full.message(), "database disk is full: ")) << full;
  // Nothing of the failed transaction is visible, and the connection still works.
  EXPECT_EQ(db->GetRun(run)->state, RunState::kRunning);
  EXPECT_EQ(db->GetRunResult(run).status().code(), absl::StatusCode::kNotFound);
  std::vector<RunRow> big = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 5000);
  const auto refused = db->CreateExperiment(MakeExperiment("big"), big);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kUnavailable) << refused.status();
  EXPECT_EQ(db->ListExperiments(0, -1)->size(), 1u);

  // Space comes back: the same calls succeed.
  ASSERT_TRUE(DatabaseTestPeer::Exec(*db, "PRAGMA max_page_count = 1073741823").ok());
  ASSERT_TRUE(db->ProbeWrite().ok());
  const absl::Status stored = db->StoreRunOutput(run, MakeOutput(1, 8, 20000, 5000));
  ASSERT_TRUE(stored.ok()) << stored;
  EXPECT_EQ(db->GetRun(run)->state, RunState::kSucceeded);
  EXPECT_EQ(db->GetPlChanges({.run_id = run})->size(), 20000u);
  EXPECT_EQ(db->CountRuns(id)->queued, 1);
}

TEST(DatabaseFaultsTest, ProbeWriteCommitsOneRow) {
  TempDbPath path;
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  ASSERT_TRUE(db->ProbeWrite().ok());
  ASSERT_TRUE(db->ProbeWrite().ok());
  EXPECT_EQ(QueryInt(*db, "SELECT count(*) FROM storage_probe"), 1);
  auto reader = Database::Open(path.path(), {.read_only = true});
  ASSERT_TRUE(reader.ok());
  EXPECT_EQ((*reader)->ProbeWrite().code(), absl::StatusCode::kFailedPrecondition);
}

// --- Corruption ---

TEST(DatabaseFaultsTest, QuickCheckFindsBytesOverwrittenMidFile) {
  TempDbPath path;
  {
    auto db = OpenMigrated(path.path());
    ASSERT_NE(db, nullptr);
    for (int i = 0; i < 4; ++i) CreateRuns(*db, 500);
    ASSERT_TRUE(db->QuickCheck().ok());
  }  // the last connection closes: WAL checkpointed into the file
  ASSERT_NO_FATAL_FAILURE(testing::CorruptMiddleOfFile(path.path()));
  auto db = Database::Open(path.path());
  ASSERT_TRUE(db.ok());
  const absl::Status check = (*db)->QuickCheck();
  EXPECT_EQ(check.code(), absl::StatusCode::kDataLoss) << check;
  EXPECT_TRUE(absl::StartsWith(check.message(), "database file is corrupt: ")) << check;
}

TEST(DatabaseFaultsTest, QuickCheckRefusesAFileThatIsNotADatabase) {
  TempDbPath path;
  {
    std::FILE* f = std::fopen(path.path().c_str(), "wb");
    ASSERT_NE(f, nullptr);
    const std::string text(16384, 'x');
    std::fwrite(text.data(), 1, text.size(), f);
    std::fclose(f);
  }
  // Open itself reads the header (a PRAGMA): either it or QuickCheck refuses the file.
  auto db = Database::Open(path.path());
  const absl::Status check = db.ok() ? (*db)->QuickCheck() : db.status();
  EXPECT_EQ(check.code(), absl::StatusCode::kDataLoss) << check;
  EXPECT_TRUE(absl::StartsWith(check.message(), "database file is corrupt: ")) << check;
}

// --- The database lock ---

TEST(DatabaseLockTest, ASecondHolderIsRefusedWithTheFirstOnesPid) {
  TempDbPath path;
  auto first = DatabaseLock::Acquire(path.path(), "dolsimd");
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ((*first)->path(), path.path() + "-lock");
  // Another open of the lock file conflicts even in the same process (flock, not fcntl).
  auto second = DatabaseLock::Acquire(path.path(), "dolsim sim");
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition);
  const std::string pid = std::to_string(::getpid());
  EXPECT_NE(second.status().message().find("in use by dolsimd (pid " + pid),
            absl::string_view::npos)
      << second.status();
  EXPECT_NE(second.status().message().find(path.path() + "-lock"), absl::string_view::npos);

  // A child process is refused too, and takes the lock once the holder let it go.
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    auto in_child = DatabaseLock::Acquire(path.path(), "child");
    ::_exit(!in_child.ok() && in_child.status().code() == absl::StatusCode::kFailedPrecondition
                ? 0
                : 1);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;

  first->reset();
  auto third = DatabaseLock::Acquire(path.path(), "dolsim sim");
  EXPECT_TRUE(third.ok()) << third.status();
  std::filesystem::remove(path.path() + "-lock");
}

// A holder killed while a process it forked still has the lock's descriptor (a run process
// between fork and closing what it inherited): a restart waits for the lock instead of refusing.
TEST(DatabaseLockTest, ADeadHoldersChildrenAreWaitedFor) {
  TempDbPath path;
  const pid_t holder = ::fork();
  ASSERT_GE(holder, 0);
  if (holder == 0) {
    auto lock = DatabaseLock::Acquire(path.path(), "dolsimd");
    if (!lock.ok()) ::_exit(1);
    if (::fork() == 0) {  // the grandchild keeps the descriptor (and the flock) a while
      ::usleep(400'000);
      ::_exit(0);
    }
    ::_exit(0);  // the holder dies at once, without unlocking
  }
  int status = 0;
  ASSERT_EQ(::waitpid(holder, &status, 0), holder);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  auto restarted = DatabaseLock::Acquire(path.path(), "dolsimd");
  EXPECT_TRUE(restarted.ok()) << restarted.status();
  restarted->reset();
  std::filesystem::remove(path.path() + "-lock");
}

TEST(DatabaseLockTest, InMemoryDatabasesNeedNoLock) {
  auto a = DatabaseLock::Acquire(":memory:", "x");
  auto b = DatabaseLock::Acquire(":memory:", "y");
  EXPECT_TRUE(a.ok() && b.ok());
}

// --- Online backup ---

// A writer commits experiments of 50 runs as fast as it can while backups are taken from a
// read-only connection: every backup is sound and holds whole experiments only.
TEST(DatabaseBackupTest, ABackupDuringWritesIsOneCommittedState) {
  TempDbPath path;
  TempDbPath copy;
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  CreateRuns(*db, 50);
  std::atomic<bool> stop{false};
  std::atomic<int> written{1};
  std::thread writer([&] {
    auto w = Database::Open(path.path());
    ASSERT_TRUE(w.ok());
    while (!stop.load()) {
      std::vector<RunRow> rows = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 50);
      if ((*w)->CreateExperiment(MakeExperiment(), rows).ok()) written.fetch_add(1);
    }
  });
  auto reader = Database::Open(path.path(), {.read_only = true});
  ASSERT_TRUE(reader.ok());
  int64_t last = 0;
  for (int i = 0; i < 8; ++i) {
    const int before = written.load();
    const absl::Status st = (*reader)->BackupTo(copy.path());
    ASSERT_TRUE(st.ok()) << st;
    auto b = Database::Open(copy.path(), {.read_only = true});
    ASSERT_TRUE(b.ok());
    EXPECT_TRUE((*b)->QuickCheck().ok());
    const int64_t experiments = QueryInt(**b, "SELECT count(*) FROM experiments");
    EXPECT_GE(experiments, before);
    EXPECT_GE(experiments, last);
    last = experiments;
    EXPECT_EQ(QueryInt(**b, "SELECT count(*) FROM runs"), 50 * experiments);
    EXPECT_EQ(QueryInt(**b,
                       "SELECT count(*) FROM experiments AS e WHERE (SELECT count(*) FROM runs "
                       "WHERE experiment_id = e.id) <> 50"),
              0);
    EXPECT_EQ(*(*b)->SchemaVersion(), LatestSchemaVersion());
    EXPECT_FALSE(std::filesystem::exists(copy.path() + ".tmp"));
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  stop.store(true);
  writer.join();
  EXPECT_GT(written.load(), 1);
  // The copy is a working database: a writer can migrate and use it.
  auto restored = OpenMigrated(copy.path());
  ASSERT_NE(restored, nullptr);
  EXPECT_TRUE(restored->ClaimQueuedRuns(1).ok());
}

TEST(DatabaseBackupTest, RefusesItsOwnFileAndAnEmptyPath) {
  TempDbPath path;
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(db->BackupTo(path.path()).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db->BackupTo("").code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db->BackupTo("/nonexistent-dir/x.db").code(), absl::StatusCode::kNotFound);
}

// --- Fair queueing ---

std::vector<int64_t> ClaimExperimentOrder(Database& db, int n, int batch) {
  std::vector<int64_t> order;
  while (static_cast<int>(order.size()) < n) {
    auto claimed = db.ClaimQueuedRuns(batch);
    EXPECT_TRUE(claimed.ok()) << claimed.status();
    if (!claimed.ok() || claimed->runs.empty()) break;
    for (const RunRow& r : claimed->runs) order.push_back(r.experiment_id);
  }
  return order;
}

TEST(DatabaseFairQueueTest, OwnersTakeTurnsThenTheirExperiments) {
  TempDbPath path;
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  const int64_t huge = CreateRuns(*db, 1000, "alice");  // first, and huge
  const int64_t b1 = CreateRuns(*db, 2, "bob");
  const int64_t b2 = CreateRuns(*db, 2, "bob");
  const int64_t c = CreateRuns(*db, 1, "carol");
  EXPECT_EQ(db->GetExperiment(b1)->client, "bob");
  const std::vector<int64_t> order = ClaimExperimentOrder(*db, 10, 1);
  // alice, bob, carol, then alice and bob alternate; bob's experiments alternate too.
  EXPECT_EQ(order, (std::vector<int64_t>{huge, b1, c, huge, b2, huge, b1, huge, b2, huge}));
  // Within one experiment, run_index order.
  auto runs = db->ListRuns(huge);
  int32_t next_index = 0;
  for (const RunRow& r : *runs) {
    if (r.state == RunState::kRunning) {
      EXPECT_EQ(r.run_index, next_index++);
    }
  }
  EXPECT_EQ(next_index, 5);
}

TEST(DatabaseFairQueueTest, ExperimentsOfOneOwnerTakeTurnsInBatchesToo) {
  TempDbPath path;
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  const int64_t huge = CreateRuns(*db, 100);
  const int64_t small = CreateRuns(*db, 2);
  const std::vector<int64_t> first = ClaimExperimentOrder(*db, 4, 4);
  EXPECT_EQ(first, (std::vector<int64_t>{huge, small, huge, small}));
  // A later experiment joins the rotation at once instead of waiting for the huge one.
  const int64_t late = CreateRuns(*db, 3);
  const std::vector<int64_t> next = ClaimExperimentOrder(*db, 6, 2);
  EXPECT_EQ(next, (std::vector<int64_t>{late, huge, late, huge, late, huge}));
  // Cancelled and finished experiments drop out.
  ASSERT_TRUE(db->CancelExperiment(huge).ok());
  EXPECT_TRUE(db->ClaimQueuedRuns(5)->runs.empty());
  EXPECT_EQ(*db->CountQueuedRuns(), 0);
}

TEST(DatabaseFairQueueTest, ClaimQueriesUseTheirIndexes) {
  TempDbPath path;
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  const auto plan = [&](std::string_view sql) { return testing::QueryPlan(*db, sql); };
  const std::string next = plan(
      "SELECT e.id FROM experiments AS e INDEXED BY experiments_active "
      "WHERE e.state IN ('QUEUED', 'RUNNING') AND e.client = 'a' AND EXISTS (SELECT 1 FROM runs "
      "AS r WHERE r.experiment_id = e.id AND r.state = 'QUEUED') "
      "ORDER BY e.last_claim_seq, e.id LIMIT 1");
  EXPECT_NE(next.find("SEARCH e USING INDEX experiments_active (client=?)"), std::string::npos)
      << next;
  EXPECT_EQ(next.find("TEMP B-TREE"), std::string::npos) << next;
  EXPECT_EQ(next.find("SCAN r"), std::string::npos) << next;
  const std::string owner_max =
      plan("SELECT max(last_claim_seq) FROM experiments WHERE client = 'a'");
  EXPECT_NE(owner_max.find("experiments_by_owner"), std::string::npos) << owner_max;
  const std::string last = plan("SELECT max(last_claim_seq) FROM experiments");
  EXPECT_NE(last.find("experiments_by_claim"), std::string::npos) << last;
}

// Prints (does not assert) the cost of one claim with many experiments waiting.
TEST(DatabaseFairQueueTest, TimingClaimWithManyQueuedExperiments) {
  TempDbPath path;
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  for (int i = 0; i < 2000; ++i) CreateRuns(*db, 1, i % 2 == 0 ? "even" : "odd");
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<int64_t> order = ClaimExperimentOrder(*db, 100, 1);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(order.size(), 100u);
  std::printf("one claim among 2000 queued experiments: %.3f ms\n", ms / 100);
}

// --- Migration ---

TEST(DatabaseFaultsMigrationTest, VersionFourFilesMigrateWithTheirData) {
  TempDbPath path;
  std::vector<int64_t> runs;
  {
    auto db = Database::Open(path.path());
    ASSERT_TRUE(db.ok());
    ASSERT_TRUE(DatabaseTestPeer::ApplyMigrations(**db, SchemaMigrations().first(4)).ok());
    ASSERT_TRUE(DatabaseTestPeer::Exec(**db, "PRAGMA journal_mode = WAL").ok());
    runs = testing::InsertLegacyExperiment<DatabaseTestPeer>(**db, 3);
    ASSERT_EQ(runs.size(), 3u);
    ASSERT_TRUE(DatabaseTestPeer::Exec(**db, "UPDATE experiments SET state = 'RUNNING'; "
                                             "UPDATE runs SET state = 'RUNNING' WHERE id = " +
                                                 std::to_string(runs[0]))
                    .ok());
  }
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->SchemaVersion(), LatestSchemaVersion());
  auto e = db->GetExperiment(1);
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_EQ(e->client, "");
  EXPECT_EQ(e->state, RunState::kRunning);
  auto claimed = db->ClaimQueuedRuns(5);
  ASSERT_TRUE(claimed.ok()) << claimed.status();
  ASSERT_EQ(claimed->runs.size(), 2u);
  EXPECT_EQ(claimed->runs[0].id, runs[1]);
  EXPECT_TRUE(db->ProbeWrite().ok());
}

}  // namespace
}  // namespace dolsim::storage

// Service-level tests of storage faults (issue 10, "Storage faults are survivable"), each against
// the real dolsimd:
//   - a full disk (a small tmpfs filled up while runs are in flight): 503 "database disk is
//     full", health NOT_SERVING, no run FAILED; once space comes back the experiment ends
//     SUCCEEDED with the summary of an undisturbed `dolsim sim`, and health is SERVING again;
//   - a database corrupted mid-file: dolsimd refuses to start (nonzero exit, a clear message)
//     unless --skip-integrity-check;
//   - two dolsimd (or dolsimd and `dolsim sim`) on one database: the second is refused, naming
//     the first one's pid;
//   - `dolsim admin backup` while the server writes: every copy is one committed state;
//   - fair queueing: a small experiment submitted after a huge one does not wait for it.
#include <gtest/gtest.h>
#include <sys/mount.h>

#include <atomic>
#include <thread>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

std::string SubmitBody(const SpecBuilder& spec) { return R"({"spec": )" + spec.Json() + "}"; }

// One integer from a query on a database file (read-only), -1 on error.
int64_t QueryInt(const std::string& db_path, const std::string& sql) {
  sqlite3* db = nullptr;
  int64_t value = -1;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
      value = sqlite3_column_int64(st, 0);
    } else {
      ADD_FAILURE() << sql << ": " << sqlite3_errmsg(db);
    }
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  return value;
}

std::string QueryText(const std::string& db_path, const std::string& sql) {
  sqlite3* db = nullptr;
  std::string value;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
      value = reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
    }
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  return value;
}

// --- Disk full ---

// The database lives on a 2 MB tmpfs mounted for the test (root only; skipped otherwise). The
// WAL only grows while dolsimd holds the file open (it checkpoints at 1000 pages, 4 MB), so once
// the file system is full every commit fails with SQLITE_FULL until space is freed.
class DiskFullTest : public DolsimdTest {
 protected:
  void SetUp() override {
    mount_ = dir_.path() / "tmpfs";
    fs::create_directories(mount_);
    if (::mount("tmpfs", mount_.c_str(), "tmpfs", 0, "size=2m") != 0) {
      GTEST_SKIP() << "cannot mount a tmpfs (" << std::strerror(errno)
                   << "); this test needs root";
    }
    mounted_ = true;
    DolsimdTest::SetUp();
  }
  void TearDown() override {
    DolsimdTest::TearDown();
    if (mounted_) ::umount2(mount_.c_str(), MNT_DETACH);
  }
  ServerOptions Options() override {
    ServerOptions o;
    o.db = (mount_ / "dolsim.db").string();
    o.workers = 1;
    return o;
  }
  // Writes a file until the file system is full.
  void Fill() {
    const std::string path = (mount_ / "filler").string();
    const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    ASSERT_GE(fd, 0);
    const std::string block(4096, 'f');
    while (::write(fd, block.data(), block.size()) > 0) {
    }
    ::close(fd);
  }
  void Free() { fs::remove(mount_ / "filler"); }
  int Healthz() {
    const auto r = http().Get("/healthz");
    return r ? r->status : -1;
  }

  fs::path mount_;
  bool mounted_ = false;
};

TEST_F(DiskFullTest, RunsWaitInMemoryAnd503UntilSpaceComesBackThenTheExperimentSucceeds) {
  SpecBuilder spec;
  spec.name = "disk-full";
  spec.seed = 77;
  spec.instances = 4;
  spec.group_sizes = {4};
  spec.duration_s = 900;
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Submit(spec.Proto(), "", &e).ok());
  bool reached = false;
  rpc_.WaitFor(e.id(), [](const v1::Experiment& x) { return x.state() == v1::RUNNING; }, 30,
               &reached, 5);
  ASSERT_TRUE(reached);
  ASSERT_EQ(Healthz(), 200);

  ASSERT_NO_FATAL_FAILURE(Fill());
  // The run in flight ends; its output cannot be stored: NOT_SERVING.
  const auto deadline = Clock::now() + std::chrono::seconds(30);
  while (Healthz() == 200 && Clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const auto health = http().Get("/healthz");
  ASSERT_TRUE(health.has_value());
  EXPECT_EQ(health->status, 503) << DescribeHttp(health);
  EXPECT_NE(health->body.find("NOT_SERVING"), std::string::npos) << health->body;

  // A submission: 503 UNAVAILABLE, "database disk is full" (it was 429 with SQLite's text).
  SpecBuilder more;
  more.instances = 50;
  const auto refused = http().Post("/v1/experiments", SubmitBody(more), "application/json");
  ASSERT_TRUE(refused.has_value());
  EXPECT_EQ(refused->status, 503) << DescribeHttp(refused);
  EXPECT_EQ(ErrorStatus(*refused), "UNAVAILABLE") << DescribeHttp(refused);
  EXPECT_TRUE(ErrorMessage(*refused).rfind("database disk is full: ", 0) == 0)
      << DescribeHttp(refused);
  v1::Experiment none;
  const grpc::Status grpc_refused = rpc_.Submit(more.Proto(), "", &none);
  EXPECT_EQ(grpc_refused.error_code(), grpc::StatusCode::UNAVAILABLE) << Describe(grpc_refused);

  // No run failed, none started after the fault (claims pause), nothing is lost.
  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(e.id(), &runs).ok());
  int running = 0;
  for (const v1::Run& r : runs) {
    EXPECT_NE(r.state(), v1::FAILED) << r.ShortDebugString();
    running += r.state() == v1::RUNNING;
  }
  EXPECT_EQ(running, 1);

  Free();
  const v1::Experiment done = rpc_.WaitTerminal(e.id(), 60, &reached);
  ASSERT_TRUE(reached) << done.ShortDebugString();
  EXPECT_EQ(done.state(), v1::SUCCEEDED) << done.ShortDebugString();
  ASSERT_TRUE(rpc_.AllRuns(e.id(), &runs).ok());
  for (const v1::Run& r : runs) EXPECT_EQ(r.state(), v1::SUCCEEDED) << r.ShortDebugString();
  const auto healthy_by = Clock::now() + std::chrono::seconds(10);
  while (Healthz() != 200 && Clock::now() < healthy_by) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(Healthz(), 200);
  EXPECT_NE(server_.Stderr().find("event=storage_recovered"), std::string::npos);

  // The same rows as an undisturbed local run.
  const std::string spec_path = SpecFile("disk-full.json", spec.Json());
  const ProcessResult local =
      RunCli({"sim", spec_path, "--db", dir_.File("local.db"), "--threads", "2", "--json"});
  ASSERT_EQ(local.exit_code, kExitOk) << local.Describe();
  const ProcessResult served =
      RunCli({"summary", std::to_string(e.id()), "--server", address(), "--json"});
  ASSERT_EQ(served.exit_code, kExitOk) << served.Describe();
  EXPECT_EQ(StripSummaryJson(LastLine(served.out), true),
            StripSummaryJson(LastLine(local.out), true));
}

// --- Corruption ---

TEST(CorruptDatabaseTest, DolsimdRefusesToStartUnlessTheCheckIsSkipped) {
  TempDir dir;
  const std::string db = dir.File("dolsim.db");
  {
    Dolsimd server;
    std::string error;
    ServerOptions o;
    o.db = db;
    o.workers = 0;
    ASSERT_TRUE(server.Start(o, dir.path(), "fill", &error)) << error;
    Clients rpc(server.grpc_address());
    SpecBuilder spec;
    spec.instances = 100;
    for (int i = 0; i < 10; ++i) {
      v1::Experiment e;
      ASSERT_TRUE(rpc.Submit(spec.Proto(), "", &e).ok());
    }
    rpc = Clients();
    EXPECT_EQ(server.Terminate().exit_code, 0);
  }
  // Everything into the main file, then 8 KB of garbage in its middle.
  {
    sqlite3* h = nullptr;
    ASSERT_EQ(sqlite3_open(db.c_str(), &h), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(h, "PRAGMA wal_checkpoint(TRUNCATE)", nullptr, nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(h);
    const auto size = fs::file_size(db);
    ASSERT_GT(size, 64u * 1024);
    const int fd = ::open(db.c_str(), O_WRONLY);
    ASSERT_GE(fd, 0);
    const std::string garbage(8192, '\x5a');
    ASSERT_EQ(::pwrite(fd, garbage.data(), garbage.size(), static_cast<off_t>(size / 2)),
              static_cast<ssize_t>(garbage.size()));
    ::close(fd);
  }
  const ProcessResult refused = RunProcess(
      DolsimdPath(),
      {"--db", db, "--grpc-listen", "127.0.0.1:0", "--http-listen", "127.0.0.1:0"}, 30);
  EXPECT_EQ(refused.exit_code, 1) << refused.Describe();
  EXPECT_NE(refused.err.find("dolsimd: database file is corrupt: PRAGMA quick_check"),
            std::string::npos)
      << refused.Describe();
  EXPECT_NE(refused.err.find("--skip-integrity-check"), std::string::npos);
  EXPECT_EQ(refused.out.find("dolsimd listening"), std::string::npos);

  // --skip-integrity-check: no check. Start-up reads only a few pages (recovery, counts), so
  // it usually serves; if it reads the garbage, it fails there, not in the check.
  Dolsimd anyway;
  std::string error;
  ServerOptions o;
  o.db = db;
  o.workers = 0;
  o.extra_args = {"--skip-integrity-check"};
  if (anyway.Start(o, dir.path(), "skip", &error)) {
    EXPECT_EQ(anyway.Stderr().find("event=integrity_check"), std::string::npos);
    anyway.Terminate();
  } else {
    EXPECT_EQ(error.find("quick_check"), std::string::npos) << error;
  }
}

// --- One writer per database ---

class TwoWritersTest : public DolsimdTest {};

TEST_F(TwoWritersTest, ASecondDolsimdAndDolsimSimAreRefusedNamingTheFirstOnesPid) {
  const std::string holder = "in use by dolsimd (pid " + std::to_string(server_.pid());
  const ProcessResult second = RunProcess(
      DolsimdPath(),
      {"--db", db_path(), "--grpc-listen", "127.0.0.1:0", "--http-listen", "127.0.0.1:0"}, 30);
  EXPECT_EQ(second.exit_code, 1) << second.Describe();
  EXPECT_NE(second.err.find(holder), std::string::npos) << second.Describe();
  EXPECT_NE(second.err.find(db_path() + "-lock"), std::string::npos) << second.Describe();
  EXPECT_EQ(second.out.find("dolsimd listening"), std::string::npos);

  SpecBuilder spec;
  spec.duration_s = 60;
  const ProcessResult sim = RunCli({"sim", SpecFile("s.json", spec.Json()), "--db", db_path()});
  EXPECT_EQ(sim.exit_code, 1) << sim.Describe();
  EXPECT_NE(sim.err.find(holder), std::string::npos) << sim.Describe();
  EXPECT_EQ(QueryInt(db_path(), "SELECT count(*) FROM experiments"), 0);  // nothing stored

  // The first server is unaffected.
  SubmitAndWait(spec);
}

// --- Online backup ---

class BackupTest : public DolsimdTest {};

TEST_F(BackupTest, BackupsWhileTheServerWritesAreConsistentAndServable) {
  SpecBuilder spec;
  spec.instances = 50;  // 50 runs per experiment
  spec.duration_s = 30;
  std::atomic<bool> stop{false};
  std::atomic<int> submitted{0};
  std::thread writer([&] {
    Clients rpc(address());
    while (!stop.load()) {
      v1::Experiment e;
      if (rpc.Submit(spec.Proto(), "", &e).ok()) submitted.fetch_add(1);
    }
  });
  const std::string copy = dir_.File("backup.db");
  int64_t last = 0;
  for (int i = 0; i < 3; ++i) {
    while (submitted.load() <= last) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    const ProcessResult b = RunCli({"admin", "backup", "--db", db_path(), "--out", copy}, 60);
    ASSERT_EQ(b.exit_code, kExitOk) << b.Describe();
    EXPECT_NE(b.out.find("written to " + copy), std::string::npos) << b.out;
    EXPECT_EQ(QueryText(copy, "PRAGMA quick_check"), "ok");
    const int64_t experiments = QueryInt(copy, "SELECT count(*) FROM experiments");
    EXPECT_GE(experiments, last);
    last = experiments;
    EXPECT_EQ(QueryInt(copy, "SELECT count(*) FROM runs"), 50 * experiments);
    // Finished runs carry their output: a run SUCCEEDED without its result is a torn copy.
    EXPECT_EQ(QueryInt(copy,
                       "SELECT count(*) FROM runs AS r WHERE r.state = 'SUCCEEDED' AND NOT "
                       "EXISTS (SELECT 1 FROM run_results WHERE run_id = r.id)"),
              0);
  }
  stop.store(true);
  writer.join();
  EXPECT_GT(last, 0);

  // The copy is a database dolsimd serves.
  Dolsimd restored;
  std::string error;
  ServerOptions o;
  o.db = copy;
  o.workers = 0;
  ASSERT_TRUE(restored.Start(o, dir_.path(), "restored", &error)) << error;
  Clients rpc(restored.grpc_address());
  std::vector<v1::Experiment> all;
  ASSERT_TRUE(rpc.AllExperiments(&all).ok());
  EXPECT_EQ(static_cast<int64_t>(all.size()), last);
  rpc = Clients();
  restored.Terminate();

  const ProcessResult missing =
      RunCli({"admin", "backup", "--db", dir_.File("missing.db"), "--out", copy});
  EXPECT_EQ(missing.exit_code, kExitNotFound) << missing.Describe();
  const ProcessResult itself = RunCli({"admin", "backup", "--db", db_path(), "--out", db_path()});
  EXPECT_EQ(itself.exit_code, kExitBadInput) << itself.Describe();
}

// --- Fair queueing ---

using FairQueueTest = OneWorkerDolsimdTest;

// One huge experiment first, then a small one: with FIFO the small one waited for all 200 runs;
// now claims alternate, so it ends after a few of the huge one's runs.
TEST_F(FairQueueTest, ASmallExperimentDoesNotWaitBehindAHugeOne) {
  SpecBuilder huge;
  huge.name = "huge";
  huge.instances = 200;
  huge.duration_s = 300;
  SpecBuilder small;
  small.name = "small";
  small.instances = 2;
  small.duration_s = 300;
  v1::Experiment h, s;
  ASSERT_TRUE(rpc_.Submit(huge.Proto(), "", &h).ok());
  ASSERT_TRUE(rpc_.Submit(small.Proto(), "", &s).ok());
  bool reached = false;
  const v1::Experiment done = rpc_.WaitTerminal(s.id(), 60, &reached);
  ASSERT_TRUE(reached);
  EXPECT_EQ(done.state(), v1::SUCCEEDED);
  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(h.id(), &runs).ok());
  int started = 0;
  for (const v1::Run& r : runs) started += r.state() != v1::QUEUED;
  EXPECT_LE(started, 4) << "the huge experiment kept the small one waiting";
  v1::Experiment cancelled;
  ASSERT_TRUE(rpc_.Cancel(h.id(), &cancelled).ok());
}

}  // namespace
}  // namespace dolsim::e2e

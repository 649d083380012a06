// Remote workers (issue 12): dolsimd's WorkerService driven by the real `dolsim worker` and by
// raw gRPC calls. Each test starts its own dolsimd on loopback ports (tests/e2e/e2e_util.h) with
// short leases (--lease-seconds) so that expiries take about a second.
#include <gtest/gtest.h>

#include <fstream>
#include <set>

#include "absl/strings/str_cat.h"
#include "dolsim/v1/worker.grpc.pb.h"
#include "dolsim/workers/wire.h"
#include "tests/common/fnv_hash.h"
#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

using test_hash::Fnv1a;

void MixText(Fnv1a& h, std::string_view text) {
  for (char c : text) h.Mix(c);
  h.Mix(text.size());
}

// Per run_index: FNV-1a of everything the database stored for the run (results, robots, P_l
// changes, transitions; SANET results, packets, help, entropy, snapshots), wall time excluded.
std::map<int, uint64_t> StoredHashes(const std::string& db_path, int64_t experiment_id) {
  std::map<int, uint64_t> out;
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    ADD_FAILURE() << "cannot open " << db_path;
    sqlite3_close(db);
    return out;
  }
  const auto hash_query = [&](Fnv1a& h, const std::string& sql, int64_t run_id) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) != SQLITE_OK) {
      ADD_FAILURE() << sql << ": " << sqlite3_errmsg(db);
      return;
    }
    sqlite3_bind_int64(st, 1, run_id);
    int rows = 0;
    while (sqlite3_step(st) == SQLITE_ROW) {
      ++rows;
      for (int c = 0; c < sqlite3_column_count(st); ++c) {
        switch (sqlite3_column_type(st, c)) {
          case SQLITE_INTEGER: h.Mix(sqlite3_column_int64(st, c)); break;
          case SQLITE_FLOAT: h.Mix(sqlite3_column_double(st, c)); break;
          case SQLITE_TEXT:
            MixText(h, reinterpret_cast<const char*>(sqlite3_column_text(st, c)));
            break;
          default: h.Mix(uint8_t{0xff}); break;  // NULL
        }
      }
    }
    h.Mix(rows);
    sqlite3_finalize(st);
  };
  sqlite3_stmt* runs = nullptr;
  sqlite3_prepare_v2(db, "SELECT id, run_index FROM runs WHERE experiment_id = ? ORDER BY run_index",
                     -1, &runs, nullptr);
  sqlite3_bind_int64(runs, 1, experiment_id);
  std::vector<std::pair<int64_t, int>> ids;
  while (sqlite3_step(runs) == SQLITE_ROW) {
    ids.emplace_back(sqlite3_column_int64(runs, 0), sqlite3_column_int(runs, 1));
  }
  sqlite3_finalize(runs);
  for (const auto& [id, index] : ids) {
    Fnv1a h;
    hash_query(h, "SELECT state, simulated_s FROM runs WHERE id = ?", id);
    hash_query(h, "SELECT prey_appeared, prey_retrieved, group_duty_time_s, efficiency, "
                  "simulated_s FROM run_results WHERE run_id = ?", id);
    hash_query(h, "SELECT * FROM robot_results WHERE run_id = ? ORDER BY robot", id);
    hash_query(h, "SELECT * FROM pl_changes WHERE run_id = ? ORDER BY robot, t_s, seq", id);
    hash_query(h, "SELECT * FROM state_transitions WHERE run_id = ? ORDER BY robot, seq", id);
    hash_query(h, "SELECT * FROM sanet_run_results WHERE run_id = ?", id);
    hash_query(h, "SELECT * FROM sanet_packets WHERE run_id = ? ORDER BY packet_type", id);
    hash_query(h, "SELECT * FROM sanet_help WHERE run_id = ? ORDER BY seq", id);
    hash_query(h, "SELECT * FROM sanet_entropy WHERE run_id = ? ORDER BY t_s", id);
    hash_query(h, "SELECT * FROM sanet_task_snapshots WHERE run_id = ? ORDER BY t_s, agent", id);
    out[index] = h.hash();
  }
  sqlite3_close(db);
  return out;
}

// One integer read from the database file.
int64_t StoredInt(const std::string& db_path, const std::string& sql) {
  sqlite3* db = nullptr;
  int64_t v = -1;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
      v = sqlite3_column_int64(st, 0);
    } else {
      ADD_FAILURE() << sql << ": " << sqlite3_errmsg(db);
    }
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  return v;
}

// A `dolsim worker` child process.
class WorkerProcess {
 public:
  ~WorkerProcess() { Kill9(); }
  bool Start(const std::string& server, const std::vector<std::string>& extra,
             const fs::path& dir, const std::string& tag, std::string* error) {
    out_ = (dir / ("worker-" + tag + ".out")).string();
    err_ = (dir / ("worker-" + tag + ".err")).string();
    std::vector<std::string> args = {"worker", "--server", server};
    args.insert(args.end(), extra.begin(), extra.end());
    pid_ = Spawn(CliPath(), args, out_, err_, error);
    return pid_ > 0;
  }
  WaitResult Wait(double timeout_s) {
    WaitResult w = WaitChild(pid_, timeout_s);
    if (w.exited) pid_ = -1;
    return w;
  }
  void Signal(int sig) {
    if (pid_ > 0) kill(pid_, sig);  // our own child
  }
  void Kill9() {
    if (pid_ <= 0) return;
    kill(pid_, SIGKILL);
    WaitChild(pid_, 10);
    pid_ = -1;
  }
  pid_t pid() const { return pid_; }
  std::string Stderr() const { return ReadFileOrEmpty(err_); }

 private:
  pid_t pid_ = -1;
  std::string out_, err_;
};

// A small output for raw Complete calls (the lease tests do not simulate).
runner::ExecutedRun FakeOutput(double marker) {
  runner::ExecutedRun run;
  run.foraging().result.prey_appeared = 3;
  run.foraging().result.prey_retrieved = 2;
  run.foraging().result.group_duty_time_s = 100;
  run.foraging().result.efficiency = 0.02;
  run.foraging().result.simulated_s = 600;
  run.foraging().result.robots.push_back(storage::RobotResultRow{0, 1.0, 2, 0, 100, 0.1, 10,
                                                             storage::RobotClass::kForager});
  for (int i = 0; i < 3; ++i) {
    run.foraging().pl_changes.push_back(storage::PlChangeRow{0, i * 10.0, 0, marker, std::nan("")});
  }
  run.foraging().wall_seconds = 0.5;
  return run;
}

// The wire format round-trips every row bit for bit, in small chunks, and refuses malformed
// streams naming what is wrong.
TEST(WorkerWireTest, RoundTripsBothKindsBitForBitAndRefusesMalformedStreams) {
  runner::ExecutedRun foraging = FakeOutput(0.125);
  foraging.foraging().pl_changes.push_back(storage::PlChangeRow{1, 7.5, 0, -0.0, 3.25});
  foraging.foraging().transitions.push_back(storage::TransitionRow{1, 0, 7.5, 0, 1});
  runner::ExecutedRun sanet;
  storage::SanetRunOutput& so = sanet.output.emplace<storage::SanetRunOutput>();
  so.result.motes = 25;
  so.result.entropy_method = "SINGLE_LINKAGE";
  so.result.median_time_to_serve_s = std::nan("");
  so.packets.push_back(storage::PacketCounterRow{"TEMPERATURE", 1, 2, 3, 4, 5, 6, 7});
  so.help.push_back(storage::HelpRow{3, 1.5, std::nan(""), -1});
  so.help.push_back(storage::HelpRow{4, 2.5, 9.0, 27});
  for (int i = 0; i < 7; ++i) so.entropy.push_back(storage::EntropyRow{i * 1.0, 0.1 * i, 0.2 * i});
  for (int i = 0; i < 5; ++i) {
    storage::TaskSnapshotRow t;
    t.t_s = i;
    t.agent = i;
    t.kind = i % 2;
    t.p = {0.1, 0.2, 0.3, 0.4 + i};
    so.snapshots.push_back(t);
  }
  for (const runner::ExecutedRun* run : {&foraging, &sanet}) {
    workers::CompleteAssembler a;
    int chunks = 0;
    ASSERT_TRUE(workers::WriteCompleteChunks(
        "5-x", *run,
        [&](const v1::CompleteChunk& c) {
          ++chunks;
          return a.Add(c).ok();
        },
        3));
    EXPECT_GT(chunks, 2);
    absl::StatusOr<runner::ExecutedRun> back = a.Finish();
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(a.lease_id(), "5-x");
    // Compare through the same bytes a hash would see.
    const auto bytes = [](const runner::ExecutedRun& r) {
      Fnv1a h;
      h.Mix(static_cast<int>(r.kind()));
      if (r.kind() == ::dolsim::spec::RunKind::kForaging) {
        for (const auto& p : r.foraging().pl_changes) {
          h.Mix(p.robot); h.Mix(p.t_s); h.Mix(p.pl); h.Mix(p.tl_s);
        }
        for (const auto& t : r.foraging().transitions) {
          h.Mix(t.robot); h.Mix(t.t_s); h.Mix(t.from_state); h.Mix(t.to_state);
        }
        h.Mix(r.foraging().result.efficiency);
        for (const auto& b : r.foraging().result.robots) h.Mix(b.final_pl);
      } else {
        for (const auto& e : r.sanet().entropy) { h.Mix(e.t_s); h.Mix(e.balch_cu); }
        for (const auto& t : r.sanet().snapshots) { h.Mix(t.p); h.Mix(t.kind); }
        for (const auto& x : r.sanet().help) { h.Mix(std::isnan(x.served_s)); h.Mix(x.robot); }
        MixText(h, r.sanet().packets.at(0).type);
        h.Mix(std::isnan(r.sanet().result.median_time_to_serve_s));
      }
      return h.hash();
    };
    EXPECT_EQ(bytes(*back), bytes(*run));
  }
  // Malformed: trace rows before the header; more rows than announced; fewer.
  {
    workers::CompleteAssembler a;
    v1::CompleteChunk c;
    c.mutable_pl_changes()->add_robot(0);
    EXPECT_EQ(a.Add(c).code(), absl::StatusCode::kInvalidArgument);
  }
  {
    workers::CompleteAssembler a;
    v1::CompleteChunk h;
    h.mutable_header()->set_lease_id("1-a");
    h.mutable_header()->mutable_foraging();
    h.mutable_header()->set_pl_changes(1);
    ASSERT_TRUE(a.Add(h).ok());
    v1::CompleteChunk c;
    auto* p = c.mutable_pl_changes();
    for (int i = 0; i < 2; ++i) {
      p->add_robot(0); p->add_t_s(i); p->add_pl(0.5); p->add_tl_s(0);
    }
    const absl::Status s = a.Add(c);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(s.message().find("pl_changes"), std::string_view::npos) << s;
  }
  {
    workers::CompleteAssembler a;
    v1::CompleteChunk h;
    h.mutable_header()->set_lease_id("1-a");
    h.mutable_header()->mutable_foraging();
    h.mutable_header()->set_transitions(4);
    ASSERT_TRUE(a.Add(h).ok());
    EXPECT_EQ(a.Finish().status().code(), absl::StatusCode::kInvalidArgument);
  }
}

class WorkerTest : public DolsimdTest {
 protected:
  ServerOptions Options() override {
    ServerOptions o = DolsimdTest::Options();
    o.workers = 0;
    o.extra_args = {"--lease-seconds", lease_seconds_};
    o.extra_args.insert(o.extra_args.end(), extra_.begin(), extra_.end());
    if (port_ > 0) o.grpc_listen = "127.0.0.1:" + std::to_string(port_);
    return o;
  }
  void SetUp() override {
    DolsimdTest::SetUp();
    ConnectWorkerStub();
  }
  void ConnectWorkerStub() {
    workers_ = v1::WorkerService::NewStub(
        grpc::CreateChannel(address(), grpc::InsecureChannelCredentials()));
  }

  grpc::Status Lease(int n, v1::LeaseResponse* out, const std::string& token = "") {
    v1::LeaseRequest req;
    req.mutable_worker()->set_hostname("test-host");
    req.mutable_worker()->set_pid(4242);
    req.mutable_worker()->set_slurm_job_id("77");
    req.mutable_worker()->set_slurm_array_job_id("70");
    req.mutable_worker()->set_slurm_array_task_id("3");
    req.set_max_runs(n);
    auto ctx = Ctx();
    if (!token.empty()) ctx->AddMetadata("authorization", "Bearer " + token);
    return workers_->Lease(ctx.get(), req, out);
  }
  grpc::Status Complete(const std::string& lease_id, const runner::ExecutedRun& run,
                        v1::CompleteResponse* out) {
    auto ctx = Ctx();
    auto writer = workers_->Complete(ctx.get(), out);
    workers::WriteCompleteChunks(lease_id, run,
                                 [&](const v1::CompleteChunk& c) { return writer->Write(c); }, 2);
    writer->WritesDone();
    return writer->Finish();
  }
  grpc::Status Heartbeat(const std::vector<std::string>& leases, v1::HeartbeatResponse* out) {
    v1::HeartbeatRequest req;
    for (const std::string& l : leases) req.add_leases()->set_lease_id(l);
    return workers_->Heartbeat(Ctx().get(), req, out);
  }
  int64_t Submit(const SpecBuilder& spec) {
    v1::Experiment e;
    const grpc::Status s = rpc_.Submit(spec.Proto(), "", &e);
    EXPECT_TRUE(s.ok()) << Describe(s);
    return e.id();
  }

  std::string lease_seconds_ = "1";
  std::vector<std::string> extra_;
  int port_ = 0;
  std::unique_ptr<v1::WorkerService::Stub> workers_;
};

SpecBuilder SmallSpec() {
  SpecBuilder s;
  s.name = "workers";
  s.seed = 12;
  s.instances = 2;
  s.group_sizes = {2, 3};
  s.policies = {"VARIABLE_DELTA"};
  s.duration_s = 600;
  return s;
}

// The same spec executed by dolsimd's threads and by two `dolsim worker` processes stores the
// same bits (hashes of every stored row of every run); the runs record where they ran.
TEST_F(WorkerTest, RemoteWorkersStoreWhatThreadsStore) {
  const SpecBuilder spec = SmallSpec();
  // In-process reference: a second dolsimd with threads.
  TempDir ref_dir;
  Dolsimd ref;
  ServerOptions ro;
  ro.db = ref_dir.File("ref.db");
  ro.workers = 2;
  std::string error;
  ASSERT_TRUE(ref.Start(ro, ref_dir.path(), "ref", &error)) << error;
  Clients ref_rpc(ref.grpc_address());
  v1::Experiment re;
  ASSERT_TRUE(ref_rpc.Submit(spec.Proto(), "", &re).ok());
  bool reached = false;
  re = ref_rpc.WaitTerminal(re.id(), 120, &reached);
  ASSERT_EQ(re.state(), v1::SUCCEEDED) << re.ShortDebugString();
  std::vector<v1::Run> ref_runs;
  ASSERT_TRUE(ref_rpc.AllRuns(re.id(), &ref_runs).ok());
  for (const v1::Run& r : ref_runs) EXPECT_EQ(r.placement().kind(), "THREAD");
  ref_rpc = Clients();
  ref.Terminate();

  const int64_t id = Submit(spec);
  WorkerProcess w1, w2;
  ASSERT_TRUE(w1.Start(address(), {"--slots", "1", "--idle-exit", "1"}, dir_.path(), "1", &error))
      << error;
  ASSERT_TRUE(w2.Start(address(), {"--slots", "2", "--max-runs", "2"}, dir_.path(), "2", &error))
      << error;
  v1::Experiment e = rpc_.WaitTerminal(id, 120, &reached);
  ASSERT_EQ(e.state(), v1::SUCCEEDED) << e.ShortDebugString() << w1.Stderr() << w2.Stderr();
  const WaitResult x1 = w1.Wait(30), x2 = w2.Wait(30);
  EXPECT_TRUE(x1.exited && x1.exit_code == 0) << w1.Stderr();
  EXPECT_TRUE(x2.exited && x2.exit_code == 0) << w2.Stderr();

  const std::map<int, uint64_t> remote = StoredHashes(db_path(), id);
  const std::map<int, uint64_t> local = StoredHashes(ro.db, re.id());
  ASSERT_EQ(remote.size(), static_cast<size_t>(spec.Runs()));
  EXPECT_EQ(remote, local);

  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(id, &runs).ok());
  std::set<int64_t> pids;
  for (const v1::Run& r : runs) {
    EXPECT_EQ(r.placement().kind(), "WORKER") << r.ShortDebugString();
    EXPECT_FALSE(r.placement().host().empty());
    pids.insert(r.placement().pid());
  }
  EXPECT_EQ(pids.count(0), 0u);
  // `dolsim runs` shows the placement.
  const ProcessResult out = RunCli({"runs", std::to_string(id), "--server", address()});
  EXPECT_EQ(out.exit_code, 0) << out.Describe();
  EXPECT_NE(out.out.find("on worker "), std::string::npos) << out.out;
}

// A lease not extended expires: the run goes back to the queue, is leased again, and the late
// Complete of the first lease is refused and stores nothing. A repeated Complete of the second
// lease answers OK (duplicate) and stores nothing more.
TEST_F(WorkerTest, ExpiredLeaseRequeuesAndItsLateCompleteStoresNothing) {
  SpecBuilder spec = SmallSpec();
  spec.instances = 1;
  spec.group_sizes = {2};
  const int64_t id = Submit(spec);
  v1::LeaseResponse first;
  ASSERT_TRUE(Lease(4, &first).ok());
  ASSERT_EQ(first.runs_size(), 1);
  EXPECT_DOUBLE_EQ(first.lease_seconds(), 1.0);
  const std::string old_lease = first.runs(0).lease_id();
  const int64_t run_id = first.runs(0).run_id();
  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(id, &runs).ok());
  EXPECT_EQ(runs[0].state(), v1::RUNNING);
  EXPECT_EQ(runs[0].placement().host(), "test-host");
  EXPECT_EQ(runs[0].placement().slurm_array_task_id(), "3");
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Get(id, &e).ok());
  ASSERT_EQ(e.running_on_size(), 1) << e.ShortDebugString();
  EXPECT_EQ(e.running_on(0).placement().pid(), 4242);

  // No heartbeat: expired after 1 s, requeued.
  const auto t0 = Clock::now();
  v1::LeaseResponse second;
  while (Clock::now() - t0 < std::chrono::seconds(10)) {
    second.Clear();
    ASSERT_TRUE(Lease(1, &second).ok());
    if (second.runs_size() > 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_EQ(second.runs_size(), 1) << "the expired lease's run was not leased again";
  EXPECT_EQ(second.runs(0).run_id(), run_id);
  EXPECT_NE(second.runs(0).lease_id(), old_lease);

  v1::CompleteResponse answer;
  grpc::Status s = Complete(old_lease, FakeOutput(0.25), &answer);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << Describe(s);
  EXPECT_EQ(StoredInt(db_path(), "SELECT count(*) FROM run_results"), 0);
  EXPECT_EQ(StoredInt(db_path(), "SELECT count(*) FROM pl_changes"), 0);
  // The heartbeat of the old lease says it is lost.
  v1::HeartbeatResponse hb;
  ASSERT_TRUE(Heartbeat({old_lease}, &hb).ok());
  ASSERT_EQ(hb.cancel_size(), 1);
  EXPECT_EQ(hb.cancel(0).reason(), v1::LEASE_LOST);

  ASSERT_TRUE(Complete(second.runs(0).lease_id(), FakeOutput(0.5), &answer).ok());
  EXPECT_FALSE(answer.duplicate());
  s = Complete(second.runs(0).lease_id(), FakeOutput(0.75), &answer);
  EXPECT_TRUE(s.ok()) << Describe(s);
  EXPECT_TRUE(answer.duplicate());
  EXPECT_EQ(StoredInt(db_path(), "SELECT count(*) FROM run_results"), 1);
  EXPECT_EQ(StoredInt(db_path(), "SELECT count(*) FROM pl_changes"), 3);
  EXPECT_EQ(StoredInt(db_path(), "SELECT count(*) FROM pl_changes WHERE pl = 0.5"), 3);
  // An unknown lease.
  s = Complete("999999-0123456789abcdef", FakeOutput(1), &answer);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << Describe(s);
  ASSERT_TRUE(rpc_.Get(id, &e).ok());
  EXPECT_EQ(e.state(), v1::SUCCEEDED);
}

// kill -9 of a worker mid-run: the run is requeued when its lease expires, another worker does
// it, and every run is stored once.
TEST_F(WorkerTest, KillDashNineOfAWorkerRequeuesItsRunAfterTheLease) {
  SpecBuilder spec = SmallSpec();
  spec.instances = 1;
  spec.group_sizes = {8};
  spec.policies = {"ALWAYS_OUT"};
  spec.duration_s = 4000;  // about 2 s of simulation: long enough to be killed mid-run
  const int64_t id = Submit(spec);
  WorkerProcess w1;
  std::string error;
  ASSERT_TRUE(w1.Start(address(), {}, dir_.path(), "victim", &error)) << error;
  bool reached = false;
  rpc_.WaitFor(id, [](const v1::Experiment& e) { return e.runs_running() == 1; }, 30, &reached);
  ASSERT_TRUE(reached);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto killed = Clock::now();
  w1.Kill9();
  rpc_.WaitFor(id, [](const v1::Experiment& e) { return e.runs_running() == 0; }, 30, &reached);
  ASSERT_TRUE(reached) << "the dead worker's run was not requeued";
  const double requeue_s = std::chrono::duration<double>(Clock::now() - killed).count();
  std::printf("kill -9 of a worker: its run was requeued %.2f s later (--lease-seconds 1)\n",
              requeue_s);
  EXPECT_GT(requeue_s, 0.2);  // by the expiry (lease minus the time since the last heartbeat), not at once
  WorkerProcess w2;
  ASSERT_TRUE(w2.Start(address(), {"--max-runs", "1"}, dir_.path(), "second", &error)) << error;
  v1::Experiment e = rpc_.WaitTerminal(id, 120, &reached);
  EXPECT_EQ(e.state(), v1::SUCCEEDED) << e.ShortDebugString() << w2.Stderr();
  EXPECT_EQ(StoredInt(db_path(), "SELECT count(*) FROM run_results"), 1);
  EXPECT_EQ(StoredInt(db_path(), "SELECT crashes FROM runs"), 0);
  const WaitResult x = w2.Wait(30);
  EXPECT_TRUE(x.exited && x.exit_code == 0) << w2.Stderr();
}

// Cancelling an experiment reaches the worker through its next heartbeat; its Complete is then
// refused and stores nothing.
TEST_F(WorkerTest, CancelIsToldThroughTheHeartbeat) {
  lease_seconds_ = "3";
  server_.Terminate();
  StartServer();
  ConnectWorkerStub();
  const int64_t id = Submit(SmallSpec());
  v1::LeaseResponse leased;
  ASSERT_TRUE(Lease(2, &leased).ok());
  ASSERT_EQ(leased.runs_size(), 2);
  v1::HeartbeatResponse hb;
  ASSERT_TRUE(Heartbeat({leased.runs(0).lease_id(), leased.runs(1).lease_id()}, &hb).ok());
  EXPECT_EQ(hb.cancel_size(), 0);
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Cancel(id, &e).ok());
  ASSERT_TRUE(Heartbeat({leased.runs(0).lease_id(), leased.runs(1).lease_id()}, &hb).ok());
  ASSERT_EQ(hb.cancel_size(), 2);
  EXPECT_EQ(hb.cancel(0).reason(), v1::EXPERIMENT_CANCELLED);
  v1::CompleteResponse answer;
  const grpc::Status s = Complete(leased.runs(0).lease_id(), FakeOutput(0.5), &answer);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << Describe(s);
  EXPECT_EQ(StoredInt(db_path(), "SELECT count(*) FROM run_results"), 0);
  ASSERT_TRUE(rpc_.Get(id, &e).ok());
  EXPECT_EQ(e.state(), v1::CANCELLED);

  // The real worker stops a run of a cancelled experiment and sends nothing.
  SpecBuilder longer = SmallSpec();
  longer.instances = 1;
  longer.group_sizes = {8};
  longer.policies = {"ALWAYS_OUT"};
  longer.duration_s = 200000;
  const int64_t id2 = Submit(longer);
  WorkerProcess w;
  std::string error;
  ASSERT_TRUE(w.Start(address(), {"--idle-exit", "1"}, dir_.path(), "cancel", &error)) << error;
  bool reached = false;
  rpc_.WaitFor(id2, [](const v1::Experiment& x) { return x.runs_running() == 1; }, 30, &reached);
  ASSERT_TRUE(reached);
  ASSERT_TRUE(rpc_.Cancel(id2, &e).ok());
  // Heartbeats come every second with 3 s leases: the worker notices within that.
  const WaitResult x = w.Wait(30);
  EXPECT_TRUE(x.exited && x.exit_code == 0) << w.Stderr();
  EXPECT_NE(w.Stderr().find("experiment cancelled"), std::string::npos) << w.Stderr();
  EXPECT_EQ(StoredInt(db_path(), "SELECT count(*) FROM run_results"), 0);
}

// Worker tokens: without --worker-token-file the service serves loopback; with it, a missing or
// wrong token is UNAUTHENTICATED; with --auth-tokens and no worker tokens it is closed.
TEST_F(WorkerTest, WorkerTokensAreChecked) {
  v1::LeaseResponse r;
  EXPECT_TRUE(Lease(1, &r).ok());  // open mode, loopback peer

  const ProcessResult hashed =
      RunCli({"admin", "hash-token", "worker-secret-00001", "--principal", "pool", "--role", "reader"});
  ASSERT_EQ(hashed.exit_code, 0) << hashed.Describe();
  const std::string tokens = dir_.File("workers.tokens");
  WriteFile(tokens, hashed.out);
  extra_ = {"--worker-token-file", tokens};
  server_.Terminate();
  StartServer();
  ConnectWorkerStub();
  grpc::Status s = Lease(1, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << Describe(s);
  s = Lease(1, &r, "wrong");
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << Describe(s);
  v1::HeartbeatResponse hb;
  s = Heartbeat({"1-0"}, &hb);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << Describe(s);
  s = Lease(1, &r, "worker-secret-00001");
  EXPECT_TRUE(s.ok()) << Describe(s);
  // The real worker with a token file runs an experiment.
  WriteFile(dir_.File("token"), "worker-secret-00001\n");
  SpecBuilder spec = SmallSpec();
  spec.instances = 1;
  const int64_t id = Submit(spec);
  WorkerProcess w;
  std::string error;
  ASSERT_TRUE(w.Start(address(), {"--token-file", dir_.File("token"), "--idle-exit", "0.5"},
                      dir_.path(), "token", &error))
      << error;
  bool reached = false;
  const v1::Experiment e = rpc_.WaitTerminal(id, 60, &reached);
  EXPECT_EQ(e.state(), v1::SUCCEEDED) << e.ShortDebugString() << w.Stderr();
  EXPECT_EQ(w.Wait(30).exit_code, 0) << w.Stderr();
  // A wrong token: the worker exits 1 naming UNAUTHENTICATED.
  const ProcessResult refused = RunCli({"worker", "--server", address(), "--token", "nope"}, 30);
  EXPECT_EQ(refused.exit_code, 1) << refused.Describe();

  // --auth-tokens without --worker-token-file: closed.
  const ProcessResult admin =
      RunCli({"admin", "hash-token", "user-token-000001", "--principal", "alice", "--role", "admin"});
  WriteFile(dir_.File("users.tokens"), admin.out);
  extra_ = {"--auth-tokens", dir_.File("users.tokens")};
  server_.Terminate();
  StartServer();
  ConnectWorkerStub();
  s = Lease(1, &r, "user-token-000001");
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << Describe(s);
  EXPECT_NE(s.error_message().find("--worker-token-file"), std::string::npos) << Describe(s);
}

// A coordinator restart (SIGTERM, or kill -9) while a worker holds a lease loses nothing: the
// lease survives in the database, the worker's Complete after the restart is accepted, and the
// run counts no crash.
TEST_F(WorkerTest, CoordinatorRestartKeepsTheLeases) {
  lease_seconds_ = "5";
  server_.Terminate();
  StartServer();
  ConnectWorkerStub();
  SpecBuilder spec = SmallSpec();
  spec.instances = 1;
  spec.group_sizes = {2};
  const int64_t id = Submit(spec);
  v1::LeaseResponse leased;
  ASSERT_TRUE(Lease(1, &leased).ok());
  ASSERT_EQ(leased.runs_size(), 1);
  const std::string lease = leased.runs(0).lease_id();
  port_ = std::stoi(address().substr(address().rfind(':') + 1));
  server_.Kill9();
  EXPECT_EQ(StoredInt(db_path(), "SELECT count(*) FROM runs WHERE state = 'RUNNING' AND "
                                 "lease_id IS NOT NULL"),
            1);
  StartServer();
  ConnectWorkerStub();
  v1::HeartbeatResponse hb;
  ASSERT_TRUE(Heartbeat({lease}, &hb).ok());
  EXPECT_EQ(hb.cancel_size(), 0) << hb.ShortDebugString();
  v1::CompleteResponse answer;
  const grpc::Status s = Complete(lease, FakeOutput(0.5), &answer);
  EXPECT_TRUE(s.ok()) << Describe(s);
  bool reached = false;
  const v1::Experiment e = rpc_.WaitTerminal(id, 10, &reached);
  EXPECT_EQ(e.state(), v1::SUCCEEDED) << e.ShortDebugString();
  EXPECT_EQ(StoredInt(db_path(), "SELECT crashes FROM runs"), 0);

  // With a real worker: the coordinator is killed mid-run and comes back on the same port; the
  // worker's Complete is retried until it is accepted.
  SpecBuilder longer = spec;
  longer.group_sizes = {8};
  longer.policies = {"ALWAYS_OUT"};
  longer.duration_s = 4000;
  const int64_t id2 = Submit(longer);
  WorkerProcess w;
  std::string error;
  ASSERT_TRUE(w.Start(address(), {"--idle-exit", "1"}, dir_.path(), "restart", &error)) << error;
  rpc_.WaitFor(id2, [](const v1::Experiment& x) { return x.runs_running() == 1; }, 30, &reached);
  ASSERT_TRUE(reached);
  server_.Kill9();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  StartServer();
  const v1::Experiment e2 = rpc_.WaitTerminal(id2, 60, &reached);
  EXPECT_EQ(e2.state(), v1::SUCCEEDED) << e2.ShortDebugString() << w.Stderr();
  EXPECT_EQ(StoredInt(db_path(), "SELECT count(*) FROM run_results"), 2);
  EXPECT_EQ(StoredInt(db_path(), "SELECT max(crashes) FROM runs"), 0);
  EXPECT_EQ(w.Wait(30).exit_code, 0) << w.Stderr();
}

// dolsimd's threads now (Threads: in /proc/PID/status); -1 when unreadable.
int ThreadsOf(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("Threads:", 0) == 0) return std::atoi(line.c_str() + 8);
  }
  return -1;
}

// WorkerService calls waiting on the coordinator hold no thread (gRPC's callback API), and
// --worker-max-calls bounds the calls in progress: with 200 Complete streams open (a header
// sent, the stream not finished), dolsimd has far fewer than 200 threads; of 201 streams opened
// with a bound of 200, exactly one is refused UNAVAILABLE naming the bound (whichever came
// last), and every other one is answered once it ends.
TEST_F(WorkerTest, OpenCallsHoldNoThreadAndAreBounded) {
  constexpr int kChannels = 4, kPerChannel = 51, kOpen = kChannels * kPerChannel - 3;  // 201
  extra_ = {"--worker-max-calls", std::to_string(kOpen - 1)};
  server_.Terminate();
  StartServer();
  ConnectWorkerStub();
  const int threads_before = ThreadsOf(server_.pid());
  ASSERT_GT(threads_before, 0);
  std::vector<std::unique_ptr<v1::WorkerService::Stub>> stubs;
  for (int c = 0; c < kChannels; ++c) {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);  // a connection of its own
    args.SetInt("test.channel", c);
    stubs.push_back(v1::WorkerService::NewStub(
        grpc::CreateCustomChannel(address(), grpc::InsecureChannelCredentials(), args)));
  }
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<v1::CompleteResponse> responses(kOpen);
  std::vector<std::unique_ptr<grpc::ClientWriter<v1::CompleteChunk>>> streams;
  for (int i = 0; i < kOpen; ++i) {
    contexts.push_back(Ctx());
    streams.push_back(stubs[static_cast<size_t>(i / kPerChannel)]->Complete(
        contexts.back().get(), &responses[static_cast<size_t>(i)]));
    v1::CompleteChunk header;
    header.mutable_header()->set_lease_id(absl::StrCat(900000 + i, "-0000000000000000"));
    header.mutable_header()->mutable_foraging();
    (void)streams.back()->Write(header);  // false for the one the server refused already
  }
  std::this_thread::sleep_for(std::chrono::seconds(1));  // all of them reach the server
  const int threads_open = ThreadsOf(server_.pid());
  EXPECT_LT(threads_open, threads_before + kOpen / 4)
      << "threads before " << threads_before << ", with " << kOpen << " calls open "
      << threads_open;
  int busy = 0, answered = 0;
  for (int i = 0; i < kOpen; ++i) {
    streams[static_cast<size_t>(i)]->WritesDone();
    const grpc::Status s = streams[static_cast<size_t>(i)]->Finish();
    if (s.error_code() == grpc::StatusCode::UNAVAILABLE &&
        s.error_message().find("busy") != std::string::npos) {
      ++busy;
    } else {
      EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << i << ": " << Describe(s);
      ++answered;
    }
  }
  EXPECT_EQ(busy, 1);
  EXPECT_EQ(answered, kOpen - 1);
  v1::LeaseResponse r;
  EXPECT_TRUE(Lease(1, &r).ok());  // the bound is free again
}

}  // namespace
}  // namespace dolsim::e2e

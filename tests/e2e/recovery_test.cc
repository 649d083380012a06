// Service-level tests: the durable queue. `kill -9` mid-experiment, restart on the same database,
// and the finished experiment equals one that never crashed (summary, run results, P_l traces and
// state transitions of every run). SIGTERM puts running runs back to the queue and loses nothing.
#include <gtest/gtest.h>

#include <future>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

// Run states of one experiment read straight from the database file (the server is down).
std::map<std::string, int> StoredRunStates(const std::string& db_path, int64_t experiment_id) {
  std::map<std::string, int> states;
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    ADD_FAILURE() << "cannot open " << db_path << ": " << sqlite3_errmsg(db);
    sqlite3_close(db);
    return states;
  }
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(db, "SELECT state, count(*) FROM runs WHERE experiment_id = ? GROUP BY state",
                         -1, &st, nullptr) != SQLITE_OK) {
    ADD_FAILURE() << "prepare: " << sqlite3_errmsg(db);
  } else {
    sqlite3_bind_int64(st, 1, experiment_id);
    while (sqlite3_step(st) == SQLITE_ROW) {
      states[reinterpret_cast<const char*>(sqlite3_column_text(st, 0))] =
          sqlite3_column_int(st, 1);
    }
  }
  sqlite3_finalize(st);
  sqlite3_close(db);
  return states;
}

std::string StatesString(const std::map<std::string, int>& states) {
  std::string s;
  for (const auto& [state, n] : states) s += state + "=" + std::to_string(n) + " ";
  return s;
}

// ExportTrace's CSV of one run.
std::string ExportCsv(Clients& rpc, int64_t run_id, v1::ExportTraceRequest::Kind kind) {
  v1::ExportTraceRequest req;
  req.set_run_id(run_id);
  req.set_kind(kind);
  auto ctx = Ctx(60);
  auto reader = rpc.traces->ExportTrace(ctx.get(), req);
  std::string csv;
  v1::ExportTraceChunk chunk;
  while (reader->Read(&chunk)) csv += chunk.csv();
  const grpc::Status s = reader->Finish();
  EXPECT_TRUE(s.ok()) << "ExportTrace " << run_id << ": " << Describe(s);
  return csv;
}

// 8 runs of 1200 s (2 policies x 2 group sizes x 2 instances): a few seconds on 2 workers, so
// a kill finds some runs finished, some running and some queued.
SpecBuilder CrashSpec() {
  SpecBuilder s;
  s.name = "e2e-crash";
  s.seed = 2024;
  s.instances = 2;
  s.group_sizes = {4, 8};
  s.densities = {0.02};
  s.policies = {"VARIABLE_DELTA", "ALWAYS_OUT"};
  s.duration_s = 1200;
  return s;
}

class RecoveryTest : public DolsimdTest {
 protected:
  // Submits CrashSpec, stops the server (kill -9, or SIGTERM) once some runs have finished and
  // some are running, checks what the file holds, restarts on the same database and waits for
  // the end. Returns the experiment.
  v1::Experiment InterruptAndFinish(const SpecBuilder& spec, bool kill9) {
    v1::Experiment crashed;
    EXPECT_TRUE(rpc_.Submit(spec.Proto(), "crash", &crashed).ok());
    bool reached = false;
    v1::Experiment seen = rpc_.WaitFor(
        crashed.id(),
        [](const v1::Experiment& x) { return x.runs_succeeded() >= 1 && x.runs_running() >= 1; },
        60, &reached, 5);
    EXPECT_TRUE(reached) << seen.ShortDebugString();
    // Into the second run of a worker.
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (kill9) {
      server_.Kill9();
    } else {
      rpc_ = Clients();
      const WaitResult w = server_.Terminate(30);
      EXPECT_TRUE(w.exited && w.exit_code == 0)
          << "SIGTERM: exited " << w.exited << " code " << w.exit_code << " signal " << w.signal;
    }

    // What the stop left in the file.
    const std::map<std::string, int> at_stop = StoredRunStates(db_path(), crashed.id());
    std::printf("runs in the file after the %s: %s\n", kill9 ? "kill -9" : "SIGTERM",
                StatesString(at_stop).c_str());
    const int succeeded_at_stop = at_stop.count("SUCCEEDED") ? at_stop.at("SUCCEEDED") : 0;
    EXPECT_LT(succeeded_at_stop, spec.Runs()) << "finished before the stop; make the spec longer";
    EXPECT_EQ(at_stop.count("FAILED"), 0u) << StatesString(at_stop);
    EXPECT_EQ(at_stop.count("CANCELLED"), 0u) << StatesString(at_stop);
    if (kill9) {
      EXPECT_GT(at_stop.count("RUNNING") ? at_stop.at("RUNNING") : 0, 0)
          << "no run was running at the kill: " << StatesString(at_stop);
    } else {
      EXPECT_EQ(at_stop.count("RUNNING"), 0u)
          << "a clean shutdown puts running runs back to the queue: " << StatesString(at_stop);
    }

    StartServer();
    v1::Experiment after;
    EXPECT_TRUE(rpc_.Get(crashed.id(), &after).ok());
    EXPECT_FALSE(IsTerminal(after.state())) << after.ShortDebugString();
    EXPECT_GE(after.runs_succeeded(), succeeded_at_stop) << "finished runs were lost";
    EXPECT_EQ(after.runs_failed(), 0);
    after = rpc_.WaitTerminal(crashed.id(), 120, &reached);
    EXPECT_TRUE(reached) << after.ShortDebugString();
    EXPECT_EQ(after.state(), v1::SUCCEEDED) << after.ShortDebugString();
    EXPECT_EQ(after.runs_succeeded(), spec.Runs());
    EXPECT_DOUBLE_EQ(after.progress(), 1.0);
    return after;
  }

  // The interrupted experiment against the same spec run uninterrupted on the same server:
  // summary, run results, P_l traces and state transitions of every run.
  void ExpectSameAsUninterrupted(const SpecBuilder& spec, const v1::Experiment& crashed);
};

TEST_F(RecoveryTest, KillDashNineMidExperimentThenRestartEqualsUninterruptedRun) {
  const SpecBuilder spec = CrashSpec();
  const v1::Experiment crashed = InterruptAndFinish(spec, /*kill9=*/true);
  ASSERT_FALSE(HasFailure());
  ExpectSameAsUninterrupted(spec, crashed);
}

TEST_F(RecoveryTest, SigtermMidExperimentThenRestartEqualsUninterruptedRun) {
  const SpecBuilder spec = CrashSpec();
  const v1::Experiment crashed = InterruptAndFinish(spec, /*kill9=*/false);
  ASSERT_FALSE(HasFailure());
  ExpectSameAsUninterrupted(spec, crashed);
}

void RecoveryTest::ExpectSameAsUninterrupted(const SpecBuilder& spec,
                                             const v1::Experiment& crashed) {
  // The requestId survived the crash.
  v1::Experiment again;
  ASSERT_TRUE(rpc_.Submit(spec.Proto(), "crash", &again).ok());
  EXPECT_EQ(again.id(), crashed.id());

  // The same spec, uninterrupted.
  const v1::Experiment reference = SubmitAndWait(spec, "reference");
  ASSERT_EQ(reference.state(), v1::SUCCEEDED);
  ASSERT_NE(reference.id(), crashed.id());

  v1::ExperimentSummary crashed_summary, reference_summary;
  ASSERT_TRUE(rpc_.Summary(crashed.id(), &crashed_summary).ok());
  ASSERT_TRUE(rpc_.Summary(reference.id(), &reference_summary).ok());
  EXPECT_EQ(crashed_summary.runs(), spec.Runs());
  for (v1::ExperimentSummary* s : {&crashed_summary, &reference_summary}) {
    s->clear_wall_seconds();
    s->clear_experiment_id();
  }
  EXPECT_EQ(Diff(crashed_summary, reference_summary), "");
  const ProcessResult a =
      RunCli({"summary", std::to_string(crashed.id()), "--server", address(), "--json"});
  const ProcessResult b =
      RunCli({"summary", std::to_string(reference.id()), "--server", address(), "--json"});
  ASSERT_EQ(a.exit_code, kExitOk) << a.Describe();
  ASSERT_EQ(b.exit_code, kExitOk) << b.Describe();
  EXPECT_EQ(StripSummaryJson(LastLine(a.out), true), StripSummaryJson(LastLine(b.out), true));

  std::vector<v1::Run> crashed_runs, reference_runs;
  ASSERT_TRUE(rpc_.AllRuns(crashed.id(), &crashed_runs).ok());
  ASSERT_TRUE(rpc_.AllRuns(reference.id(), &reference_runs).ok());
  ASSERT_EQ(crashed_runs.size(), static_cast<size_t>(spec.Runs()));
  ASSERT_EQ(reference_runs.size(), crashed_runs.size());
  for (size_t i = 0; i < crashed_runs.size(); ++i) {
    const v1::Run& x = crashed_runs[i];
    const v1::Run& y = reference_runs[i];
    SCOPED_TRACE("run index " + std::to_string(x.run_index()));
    ASSERT_EQ(x.run_index(), y.run_index());
    EXPECT_EQ(x.state(), v1::SUCCEEDED);
    EXPECT_EQ(x.policy(), y.policy());
    EXPECT_EQ(x.group_size(), y.group_size());
    EXPECT_EQ(x.instance(), y.instance());
    EXPECT_EQ(x.simulated_s(), y.simulated_s());

    v1::RunResult rx, ry;
    ASSERT_TRUE(rpc_.Result(x.id(), &rx).ok());
    ASSERT_TRUE(rpc_.Result(y.id(), &ry).ok());
    rx.clear_run_id();
    ry.clear_run_id();
    EXPECT_EQ(Diff(rx, ry), "");

    std::vector<v1::PlPoint> px, py;
    v1::GetPlTraceRequest req;
    req.set_run_id(x.id());
    ASSERT_TRUE(ReadWholeTrace(*rpc_.traces, req, &px).ok());
    req.set_run_id(y.id());
    ASSERT_TRUE(ReadWholeTrace(*rpc_.traces, req, &py).ok());
    EXPECT_FALSE(py.empty());
    EXPECT_EQ(TraceDiff(px, py), "") << "P_l traces differ";

    EXPECT_EQ(ExportCsv(rpc_, x.id(), v1::ExportTraceRequest::TRANSITIONS),
              ExportCsv(rpc_, y.id(), v1::ExportTraceRequest::TRANSITIONS))
        << "state transitions differ";
  }
}

// SIGTERM while runs run: a clean exit within the server's grace, open watch streams end, the
// running runs are back in the queue (not failed, not cancelled), finished experiments are
// intact, and after a restart the runs run again.
TEST_F(RecoveryTest, SigtermRequeuesRunningRunsAndLosesNothing) {
  SpecBuilder small;
  small.name = "e2e-small";
  small.instances = 2;
  small.duration_s = 300;
  const v1::Experiment finished = SubmitAndWait(small);
  v1::ExperimentSummary finished_before;
  ASSERT_TRUE(rpc_.Summary(finished.id(), &finished_before).ok());

  SpecBuilder long_spec;
  long_spec.name = "e2e-long";
  long_spec.instances = 3;
  long_spec.group_sizes = {4};
  long_spec.duration_s = 100000;
  v1::Experiment running;
  ASSERT_TRUE(rpc_.Submit(long_spec.Proto(), "", &running).ok());
  bool reached = false;
  rpc_.WaitFor(running.id(),
               [](const v1::Experiment& x) { return x.runs_running() == 2 && x.progress() > 0; },
               30, &reached);
  ASSERT_TRUE(reached);

  // Open streams: a gRPC watch and a REST watch.
  const std::string address_before = address();
  const int http_port = server_.http_port();
  std::future<grpc::Status> grpc_watch = std::async(std::launch::async, [&] {
    Clients own(address_before);
    v1::WatchExperimentRequest req;
    req.set_id(running.id());
    auto ctx = Ctx(60);
    auto reader = own.experiments->WatchExperiment(ctx.get(), req);
    v1::ExperimentEvent event;
    while (reader->Read(&event)) {
    }
    return reader->Finish();
  });
  std::future<std::optional<HttpResponse>> rest_watch = std::async(std::launch::async, [&] {
    return rest::test_http::Fetch(
        http_port,
        {"GET", "/v1/experiments/" + std::to_string(running.id()) + ":watch", "", "", true});
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(500));

  rpc_ = Clients();  // our idle channel would hold the server's shutdown for its grace
  const auto start = Clock::now();
  const WaitResult w = server_.Terminate(30);
  const double took = std::chrono::duration<double>(Clock::now() - start).count();
  ASSERT_TRUE(w.exited) << "no exit 30 s after SIGTERM";
  EXPECT_EQ(w.exit_code, 0) << "signal " << w.signal;
  EXPECT_LT(took, 10) << "shutdown took " << took << " s";
  ASSERT_EQ(grpc_watch.wait_for(std::chrono::seconds(20)), std::future_status::ready);
  ASSERT_EQ(rest_watch.wait_for(std::chrono::seconds(20)), std::future_status::ready);
  grpc_watch.get();
  rest_watch.get();

  const std::map<std::string, int> stored = StoredRunStates(db_path(), running.id());
  EXPECT_EQ(stored.count("RUNNING"), 0u) << StatesString(stored);
  EXPECT_EQ(stored.count("FAILED"), 0u) << StatesString(stored);
  EXPECT_EQ(stored.count("CANCELLED"), 0u) << StatesString(stored);
  EXPECT_EQ(stored.count("QUEUED") ? stored.at("QUEUED") : 0, 3) << StatesString(stored);
  const std::map<std::string, int> small_stored = StoredRunStates(db_path(), finished.id());
  EXPECT_EQ(StatesString(small_stored), "SUCCEEDED=2 ");

  ASSERT_NO_FATAL_FAILURE(StartServer());
  v1::Experiment again = rpc_.WaitFor(
      running.id(), [](const v1::Experiment& x) { return x.runs_running() == 2; }, 30, &reached);
  EXPECT_TRUE(reached) << "the requeued runs did not run again: " << again.ShortDebugString();
  EXPECT_EQ(again.state(), v1::RUNNING);
  EXPECT_EQ(again.runs_failed() + again.runs_cancelled() + again.runs_succeeded(), 0);
  v1::ExperimentSummary finished_after;
  ASSERT_TRUE(rpc_.Summary(finished.id(), &finished_after).ok());
  EXPECT_EQ(Diff(finished_before, finished_after), "");
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Cancel(running.id(), &e).ok());
}

// kill -9 while a 100000-run expansion is being stored: after the restart the experiment is
// either absent or whole ("the whole expansion is stored in one transaction or not at all").
class SubmissionCrashTest : public DolsimdTest {
 protected:
  ServerOptions Options() override {
    ServerOptions o = DolsimdTest::Options();
    o.workers = 0;  // nothing runs: only the submission writes
    return o;
  }
};

TEST_F(SubmissionCrashTest, KillDuringSubmissionStoresAllOrNothing) {
  SpecBuilder big;
  big.name = "e2e-big";
  big.instances = 20000;
  big.group_sizes = {2, 4, 6, 8, 10};
  big.duration_s = 300;
  ASSERT_EQ(big.Runs(), 100000);
  const std::string body = R"({"spec": )" + big.Json() + "}";
  const int port = server_.http_port();
  std::future<std::optional<HttpResponse>> submit = std::async(std::launch::async, [&] {
    return rest::test_http::Fetch(port, {"POST", "/v1/experiments", body, "application/json", true});
  });
  // Storing 100000 runs takes about a second, so a kill 300 ms after sending usually lands inside
  // the transaction; landing after the commit is checked too.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  server_.Kill9();
  std::optional<HttpResponse> answer = submit.get();
  std::printf("submission answered before the kill: %s\n",
              answer ? std::to_string(answer->status).c_str() : "no");

  ASSERT_NO_FATAL_FAILURE(StartServer());
  std::vector<v1::Experiment> all;
  ASSERT_TRUE(rpc_.AllExperiments(&all).ok());
  ASSERT_LE(all.size(), 1u);
  if (all.empty()) {
    EXPECT_FALSE(answer && answer->status == 200) << "an acknowledged submission was lost";
    std::printf("the experiment was not stored (killed before the commit)\n");
  } else {
    EXPECT_EQ(all[0].runs_total(), 100000) << all[0].ShortDebugString();
    const std::map<std::string, int> stored = StoredRunStates(db_path(), all[0].id());
    EXPECT_EQ(StatesString(stored), "QUEUED=100000 ");
    std::printf("the experiment was stored whole (killed after the commit)\n");
  }
  // The server works on: a small submission is accepted.
  SpecBuilder small;
  v1::Experiment e;
  EXPECT_TRUE(rpc_.Submit(small.Proto(), "", &e).ok());
}

}  // namespace
}  // namespace dolsim::e2e

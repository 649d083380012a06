// Service-level tests of issue 10, item 1 ("Runs cannot take the server down"): the specs that
// killed dolsimd are refused (400 / INVALID_ARGUMENT naming the field) and the server stays up;
// cost ceilings and the per-client queue quota refuse before anything is stored; an engine fault
// fails its run alone; a run found RUNNING at two start-ups is quarantined; cancel and SIGTERM
// stop a run of 100 000 physics steps per control cycle at once.
#include <gtest/gtest.h>
#include <signal.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

using RunSafetyTest = DolsimdTest;

std::string ForagingSpec(const std::string& foraging_extra, int instances = 1,
                         const std::string& group_sizes = "[1]", double duration_s = 100) {
  std::ostringstream s;
  s << R"({"instances": )" << instances
    << R"(, "foraging": {"robot": "SBOT", "groupSizes": )" << group_sizes
    << R"(, "densities": [0.01], "policies": ["VARIABLE_DELTA"], "durationS": )" << duration_s
    << (foraging_extra.empty() ? "" : ", ") << foraging_extra << "}}";
  return s.str();
}

void ExpectNothingStored(Clients& rpc) {
  std::vector<v1::Experiment> all;
  const grpc::Status s = rpc.AllExperiments(&all);
  ASSERT_TRUE(s.ok()) << Describe(s);
  EXPECT_TRUE(all.empty()) << all.size() << " experiments stored";
}

// POST /v1/experiments with `spec`: the status and the error message.
std::pair<int, std::string> PostSpec(RawHttpClient& http, const std::string& spec) {
  std::optional<HttpResponse> r = http.Post("/v1/experiments", R"({"spec": )" + spec + "}",
                                            "application/json");
  if (!r.has_value()) return {0, "no response"};
  return {r->status, ErrorMessage(*r)};
}

// The child processes of `pid` (the run processes of a dolsimd).
std::set<pid_t> ChildrenOf(pid_t pid) {
  std::set<pid_t> out;
  std::error_code ec;
  for (const auto& task : fs::directory_iterator("/proc/" + std::to_string(pid) + "/task", ec)) {
    std::ifstream in(task.path() / "children");
    for (pid_t child; in >> child;) out.insert(child);
  }
  return out;
}

bool Alive(pid_t pid) {
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  if (!std::getline(stat, line)) return false;
  const size_t paren = line.rfind(')');
  return paren != std::string::npos && paren + 2 < line.size() && line[paren + 2] != 'Z';
}

TEST_F(RunSafetyTest, TheSpecsThatCrashedTheServerAreRefusedAndItStaysUp) {
  struct Case {
    std::string what, spec, field;
  };
  const std::vector<Case> cases = {
      {"control step 4 s (SIGFPE)", ForagingSpec(R"("timing": {"controlStepS": 4})"),
       "foraging.timing.controlStepS: 4 is out of range; allowed [0.001, 1]"},
      {"denormal wheel base, PLANAR (dxNormalize4)",
       ForagingSpec(R"("physics": "PLANAR", "robotOverrides": {"wheelBaseM": 5e-324})"),
       "foraging.robotOverrides.wheelBaseM: 5e-324 is out of range"},
      {"denormal SANET wheel mass (dMassCheck)",
       R"({"instances": 1, "sanet": {"robot": {"wheelMassKg": 5e-324}}})",
       "sanet.robot.wheelMassKg: 5e-324 is out of range"},
      {"physics step 1 ns", ForagingSpec(R"("timing": {"physicsStepS": 1e-9})"),
       "foraging.timing.physicsStepS: 1e-09 is out of range"},
      {"SANET period 1 ns", R"({"instances": 1, "sanet": {"app": {"taskPeriodS": 1e-9}}})",
       "sanet.app.taskPeriodS: 1e-09 is out of range"},
  };
  for (const Case& c : cases) {
    const auto [status, message] = PostSpec(http(), c.spec);
    EXPECT_EQ(status, 400) << c.what << ": " << message;
    EXPECT_NE(message.find(c.field), std::string::npos) << c.what << ": " << message;
    v1::ExperimentSpec spec;
    ASSERT_EQ(FromJson(c.spec, &spec), "") << c.what;
    v1::Experiment e;
    const grpc::Status s = rpc_.Submit(spec, "", &e);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.what << ": " << Describe(s);
  }
  ASSERT_TRUE(server_.running());
  std::optional<HttpResponse> health = http().Get("/healthz");
  ASSERT_TRUE(health.has_value());
  EXPECT_EQ(health->status, 200);
  ExpectNothingStored(rpc_);
}

TEST_F(RunSafetyTest, CostCeilingsRefuseBeforeAnythingIsStored) {
  // One experiment of 10^6 runs (it used to be accepted, 518 MB peak, and fill the queue).
  const auto [huge, huge_message] =
      PostSpec(http(), ForagingSpec("", 100000, "[1, 2, 3, 4, 5, 6, 7, 8, 9, 10]"));
  EXPECT_EQ(huge, 400) << huge_message;
  EXPECT_NE(huge_message.find("1000000 runs"), std::string::npos) << huge_message;
  EXPECT_NE(huge_message.find("allowed at most 100000 runs per experiment"), std::string::npos)
      << huge_message;
  // 10^9 physics steps in one run: each field is in range, the product is not.
  const auto [steps, steps_message] =
      PostSpec(http(), ForagingSpec(R"("timing": {"physicsStepS": 1e-5, "controlStepS": 0.1})", 1,
                                    "[1]", 10000));
  EXPECT_EQ(steps, 400) << steps_message;
  EXPECT_NE(steps_message.find("foraging.timing.physicsStepS: 1e-05 gives 1e+09 physics "
                               "steps per run"),
            std::string::npos)
      << steps_message;
  EXPECT_NE(steps_message.find("allowed at most 50000000"), std::string::npos) << steps_message;
  // SANET: 25 motes saying hello every millisecond for 10^5 s.
  const auto [events, events_message] = PostSpec(
      http(), R"({"instances": 1, "sanet": {"durationS": 100000,
                   "network": {"helloPeriodMoteS": 0.001, "helloPeriodRobotS": 0.001}}})");
  EXPECT_EQ(events, 400) << events_message;
  EXPECT_NE(events_message.find("simulation events per run"), std::string::npos)
      << events_message;
  ExpectNothingStored(rpc_);
}

class ClientQuotaTest : public DolsimdTest {
 protected:
  ServerOptions Options() override {
    ServerOptions o = DolsimdTest::Options();
    o.workers = 0;  // nothing leaves the queue
    o.extra_args = {"--max-queued-runs-per-client", "5"};
    return o;
  }
};

TEST_F(ClientQuotaTest, AClientBeyondItsQueueQuotaIsResourceExhausted) {
  v1::ExperimentSpec four, two;
  ASSERT_EQ(FromJson(ForagingSpec("", 4), &four), "");
  ASSERT_EQ(FromJson(ForagingSpec("", 2), &two), "");
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Submit(four, "", &e).ok());
  const grpc::Status s = rpc_.Submit(two, "", &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << Describe(s);
  EXPECT_NE(s.error_message().find("client 'peer:127.0.0.1' has 4 runs queued, this experiment "
                                   "adds 2, at most 5 per client"),
            std::string::npos)
      << s.error_message();
  // Over REST too (429): the gateway passes on the HTTP client's address, the same host.
  const auto [status, message] = PostSpec(http(), ForagingSpec("", 2));
  EXPECT_EQ(status, 429) << message;
  EXPECT_NE(message.find("client 'peer:127.0.0.1'"), std::string::npos) << message;
  // One more run still fits.
  v1::ExperimentSpec one;
  ASSERT_EQ(FromJson(ForagingSpec("", 1), &one), "");
  EXPECT_TRUE(rpc_.Submit(one, "", &e).ok());
  std::vector<v1::Experiment> all;
  ASSERT_TRUE(rpc_.AllExperiments(&all).ok());
  EXPECT_EQ(all.size(), 2u);
}

// A run that trips a real ODE assertion (the test-only hook DOLSIM_TEST_FAULT_RUN_INDEX, read in
// the run's own process) fails alone, with the signal and ODE's message; the server stays up.
class EngineFaultTest : public DolsimdTest {
 protected:
  void SetUp() override {
    setenv("DOLSIM_TEST_FAULT_RUN_INDEX", "1", 1);  // inherited by the dolsimd we spawn
    DolsimdTest::SetUp();
    unsetenv("DOLSIM_TEST_FAULT_RUN_INDEX");
  }
};

TEST_F(EngineFaultTest, AnEngineAbortFailsThatRunAloneAndTheServerStaysUp) {
  v1::ExperimentSpec spec;
  ASSERT_EQ(FromJson(ForagingSpec("", 3, "[2]", 200), &spec), "");
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Submit(spec, "", &e).ok());
  bool reached = false;
  const v1::Experiment done = rpc_.WaitTerminal(e.id(), 60, &reached);
  ASSERT_TRUE(reached) << done.ShortDebugString();
  EXPECT_EQ(done.state(), v1::FAILED);
  EXPECT_EQ(done.runs_succeeded(), 2);
  EXPECT_EQ(done.runs_failed(), 1);
  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(e.id(), &runs).ok());
  for (const v1::Run& r : runs) {
    if (r.run_index() != 1) {
      EXPECT_EQ(r.state(), v1::SUCCEEDED) << r.ShortDebugString();
      continue;
    }
    EXPECT_EQ(r.state(), v1::FAILED);
    EXPECT_NE(r.error().find("killed by signal 6 (Aborted)"), std::string::npos) << r.error();
    EXPECT_NE(r.error().find("dMassCheck"), std::string::npos) << r.error();
  }
  ASSERT_TRUE(server_.running());
  EXPECT_TRUE(Alive(server_.pid()));
  // It still takes and runs work.
  v1::ExperimentSpec next;
  ASSERT_EQ(FromJson(ForagingSpec("", 1, "[2]", 100), &next), "");
  v1::Experiment e2;
  ASSERT_TRUE(rpc_.Submit(next, "", &e2).ok());
  const v1::Experiment done2 = rpc_.WaitTerminal(e2.id(), 60, &reached);
  ASSERT_TRUE(reached);
  EXPECT_EQ(done2.state(), v1::SUCCEEDED);
}

// A run of 100 000 physics steps per control cycle (control 1 s, physics 10 us).
std::string HeavySpec() {
  return ForagingSpec(R"("timing": {"controlStepS": 1, "physicsStepS": 1e-5})", 1, "[4]", 400);
}

using OneWorkerTest = OneWorkerDolsimdTest;

TEST_F(OneWorkerTest, CancelFreesTheWorkerAtOnceWhateverTheStepSizes) {
  v1::ExperimentSpec heavy, next;
  ASSERT_EQ(FromJson(HeavySpec(), &heavy), "");
  ASSERT_EQ(FromJson(ForagingSpec("", 1, "[2]", 100), &next), "");
  v1::Experiment a, b;
  ASSERT_TRUE(rpc_.Submit(heavy, "", &a).ok());
  ASSERT_TRUE(rpc_.Submit(next, "", &b).ok());
  bool reached = false;
  rpc_.WaitFor(a.id(), [](const v1::Experiment& e) { return e.runs_running() == 1; }, 30,
               &reached);
  ASSERT_TRUE(reached);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // well inside a control cycle
  v1::Experiment cancelled;
  ASSERT_TRUE(rpc_.Cancel(a.id(), &cancelled).ok());
  // The only worker is free again: the next experiment runs to its end. Before, the cancelled
  // run kept it for the next poll, 256 control cycles (2.56e7 physics steps) later.
  const v1::Experiment done = rpc_.WaitTerminal(b.id(), 10, &reached);
  ASSERT_TRUE(reached) << "the worker was still busy with the cancelled run: "
                       << done.ShortDebugString();
  EXPECT_EQ(done.state(), v1::SUCCEEDED);
}

TEST_F(OneWorkerTest, SigtermStopsAHeavyRunAndRequeuesIt) {
  v1::ExperimentSpec heavy;
  ASSERT_EQ(FromJson(HeavySpec(), &heavy), "");
  v1::Experiment a;
  ASSERT_TRUE(rpc_.Submit(heavy, "", &a).ok());
  bool reached = false;
  rpc_.WaitFor(a.id(), [](const v1::Experiment& e) { return e.runs_running() == 1; }, 30,
               &reached);
  ASSERT_TRUE(reached);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  rpc_ = Clients();
  const WaitResult w = server_.Terminate(10);
  ASSERT_TRUE(w.exited) << "dolsimd did not exit within 10 s of SIGTERM";
  EXPECT_EQ(w.exit_code, 0);
  ASSERT_NO_FATAL_FAILURE(StartServer());
  // Back in the queue (and running again), not failed or lost.
  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(a.id(), &runs).ok());
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_TRUE(runs[0].state() == v1::QUEUED || runs[0].state() == v1::RUNNING)
      << runs[0].ShortDebugString();
  v1::Experiment after;
  ASSERT_TRUE(rpc_.Cancel(a.id(), &after).ok());  // a quick teardown
}

// kill -9 twice while the same run is RUNNING: the second restart fails it as quarantined
// instead of running it again, and no run process outlives its server.
TEST_F(OneWorkerTest, ARunRunningAtTwoCrashesIsQuarantined) {
  v1::ExperimentSpec heavy;
  ASSERT_EQ(FromJson(HeavySpec(), &heavy), "");
  v1::Experiment a;
  ASSERT_TRUE(rpc_.Submit(heavy, "", &a).ok());
  for (int crash = 1; crash <= 2; ++crash) {
    bool reached = false;
    rpc_.WaitFor(a.id(), [](const v1::Experiment& e) { return e.runs_running() == 1; }, 30,
                 &reached);
    ASSERT_TRUE(reached) << "crash " << crash;
    std::set<pid_t> children;
    for (int i = 0; i < 100 && children.empty(); ++i) {
      children = ChildrenOf(server_.pid());
      if (children.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ASSERT_EQ(children.size(), 1u) << "one run process per running run";
    rpc_ = Clients();
    server_.Kill9();
    // The run process dies with its server (PR_SET_PDEATHSIG).
    for (int i = 0; i < 200 && Alive(*children.begin()); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    EXPECT_FALSE(Alive(*children.begin())) << "run process " << *children.begin() << " orphaned";
    ASSERT_NO_FATAL_FAILURE(StartServer());
  }
  v1::Experiment after;
  ASSERT_TRUE(rpc_.Get(a.id(), &after).ok());
  EXPECT_EQ(after.state(), v1::FAILED) << after.ShortDebugString();
  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(a.id(), &runs).ok());
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0].state(), v1::FAILED);
  EXPECT_NE(runs[0].error().find("quarantined"), std::string::npos) << runs[0].error();
  EXPECT_NE(runs[0].error().find("2 times while it was RUNNING"), std::string::npos)
      << runs[0].error();
}

// `dolsim sim` has the same protection: the crashing specs exit 2 with the field named and leave
// no database; an engine abort fails its run alone (exit 1, the run FAILED, the others stored).
TEST(SimRunSafetyTest, CrashingSpecsAreBadInputAndTouchNothing) {
  TempDir dir;
  const std::string spec = dir.File("spec.json");
  const std::string db = dir.File("sim.db");
  WriteFile(spec, ForagingSpec(R"("timing": {"controlStepS": 4})"));
  const ProcessResult r = RunCli({"sim", spec, "--db", db, "--threads", "1"});
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("foraging.timing.controlStepS: 4 is out of range"), std::string::npos)
      << r.err;
  WriteFile(spec, ForagingSpec(R"("timing": {"physicsStepS": 1e-5})", 1, "[1]", 10000));
  const ProcessResult cost = RunCli({"sim", spec, "--db", db, "--threads", "1"});
  EXPECT_EQ(cost.exit_code, kExitBadInput) << cost.Describe();
  EXPECT_NE(cost.err.find("physics steps per run"), std::string::npos) << cost.err;
  // Its own ceilings can be raised (and lowered) like dolsimd's.
  WriteFile(spec, ForagingSpec("", 3));
  const ProcessResult runs =
      RunCli({"sim", spec, "--db", db, "--threads", "1", "--max-runs-per-experiment", "2"});
  EXPECT_EQ(runs.exit_code, kExitBadInput) << runs.Describe();
  EXPECT_NE(runs.err.find("allowed at most 2 runs per experiment"), std::string::npos) << runs.err;
  EXPECT_FALSE(fs::exists(db));
}

TEST(SimRunSafetyTest, AnEngineAbortFailsThatRunAlone) {
  TempDir dir;
  const std::string spec = dir.File("spec.json");
  const std::string db = dir.File("sim.db");
  WriteFile(spec, ForagingSpec("", 3, "[2]", 200));
  setenv("DOLSIM_TEST_FAULT_RUN_INDEX", "2", 1);
  const ProcessResult r = RunCli({"sim", spec, "--db", db, "--threads", "2"});
  unsetenv("DOLSIM_TEST_FAULT_RUN_INDEX");
  EXPECT_EQ(r.exit_code, 1) << r.Describe();
  EXPECT_NE(r.err.find("1 of 3 runs failed"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("killed by signal 6 (Aborted)"), std::string::npos) << r.err;
  sqlite3* handle = nullptr;
  ASSERT_EQ(sqlite3_open_v2(db.c_str(), &handle, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(handle, "SELECT run_index, state, error FROM runs ORDER BY run_index",
                               -1, &st, nullptr),
            SQLITE_OK);
  std::vector<std::string> states;
  while (sqlite3_step(st) == SQLITE_ROW) {
    states.push_back(reinterpret_cast<const char*>(sqlite3_column_text(st, 1)));
    if (sqlite3_column_int(st, 0) == 2) {
      EXPECT_NE(std::string(reinterpret_cast<const char*>(sqlite3_column_text(st, 2)))
                    .find("dMassCheck"),
                std::string::npos);
    }
  }
  sqlite3_finalize(st);
  sqlite3_close(handle);
  EXPECT_EQ(states, (std::vector<std::string>{"SUCCEEDED", "SUCCEEDED", "FAILED"}));
}

}  // namespace
}  // namespace dolsim::e2e

// Service-level tests: cancelling experiments (running runs stop promptly and the workers are
// free again; queued runs never start; finished experiments keep their results).
#include <cstdio>
#include <gtest/gtest.h>

#include <future>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

// CPU seconds (user + system) the process `pid` has used so far, from /proc/PID/stat.
double CpuSeconds(pid_t pid) {
  const std::string stat = ReadFileOrEmpty("/proc/" + std::to_string(pid) + "/stat");
  const size_t paren = stat.rfind(')');
  if (paren == std::string::npos) return -1;
  std::istringstream in(stat.substr(paren + 2));
  std::string field;
  std::vector<std::string> fields;
  while (in >> field) fields.push_back(field);
  // After "pid (comm)": state is field 3, utime 14, stime 15 (1-based) -> indexes 11, 12 here.
  if (fields.size() < 13) return -1;
  return (std::stod(fields[11]) + std::stod(fields[12])) / sysconf(_SC_CLK_TCK);
}

// Runs long enough (1e5 simulated s, some tens of seconds each) that a cancel finds them running.
SpecBuilder LongSpec(int instances) {
  SpecBuilder s;
  s.name = "e2e-long";
  s.instances = instances;
  s.group_sizes = {4};
  s.duration_s = 100000;
  return s;
}

using CancelTest = DolsimdTest;

TEST_F(CancelTest, CancelStopsRunningRunsPromptly) {
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Submit(LongSpec(3).Proto(), "", &e).ok());
  bool reached = false;
  e = rpc_.WaitFor(
      e.id(), [](const v1::Experiment& x) { return x.runs_running() == 2 && x.progress() > 0; },
      30, &reached);
  ASSERT_TRUE(reached) << "two runs never ran: " << e.ShortDebugString();

  // A watcher: an event at least once a second while the experiment runs, and the end.
  std::vector<Clock::time_point> received_at;
  std::future<std::vector<v1::ExperimentEvent>> watched =
      std::async(std::launch::async, [this, &received_at, id = e.id()] {
        Clients own(address());
        v1::WatchExperimentRequest req;
        req.set_id(id);
        auto ctx = Ctx(60);
        auto reader = own.experiments->WatchExperiment(ctx.get(), req);
        std::vector<v1::ExperimentEvent> events;
        v1::ExperimentEvent event;
        while (reader->Read(&event)) {
          events.push_back(event);
          received_at.push_back(Clock::now());
        }
        const grpc::Status s = reader->Finish();
        EXPECT_TRUE(s.ok()) << "watch: " << Describe(s);
        return events;
      });
  const auto watch_start = Clock::now();
  std::this_thread::sleep_for(std::chrono::milliseconds(3100));

  const auto cancelled_at = Clock::now();
  const ProcessResult cli = RunCli({"cancel", std::to_string(e.id()), "--server", address()});
  EXPECT_EQ(cli.exit_code, kExitOk) << cli.Describe();
  EXPECT_NE(cli.out.find("CANCELLED"), std::string::npos) << cli.Describe();
  e = rpc_.WaitFor(
      e.id(),
      [](const v1::Experiment& x) { return x.state() == v1::CANCELLED && x.runs_running() == 0; },
      20, &reached, 5);
  const double stop_s = std::chrono::duration<double>(Clock::now() - cancelled_at).count();
  ASSERT_TRUE(reached) << "not CANCELLED with no run running 20 s after the cancel: "
                       << e.ShortDebugString();
  EXPECT_LT(stop_s, 5.0) << "runs took " << stop_s << " s to stop";
  EXPECT_EQ(e.runs_cancelled(), 3);
  EXPECT_EQ(e.runs_succeeded(), 0);
  EXPECT_GT(e.finished_at_ms(), 0);
  // status and list show the runs that ran to an end, not 100 % (issue 13, item 5).
  const ProcessResult status = RunCli({"status", std::to_string(e.id()), "--server", address()});
  EXPECT_EQ(status.exit_code, kExitOk) << status.Describe();
  EXPECT_NE(status.out.find("progress   cancelled after 0 of 3 runs (0.0%)"), std::string::npos)
      << status.Describe();
  const ProcessResult list = RunCli({"list", "--server", address()});
  EXPECT_NE(list.out.find("CANCELLED      0.0%            0/3"), std::string::npos)
      << list.Describe();
  // Cancelling it again changes nothing, and says that it had already ended, with its state.
  const ProcessResult again = RunCli({"cancel", std::to_string(e.id()), "--server", address()});
  EXPECT_EQ(again.exit_code, kExitOk) << again.Describe();
  EXPECT_NE(again.err.find("had already ended (CANCELLED); nothing cancelled"), std::string::npos)
      << again.Describe();

  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(e.id(), &runs).ok());
  ASSERT_EQ(runs.size(), 3u);
  int started = 0;
  std::string all_runs;
  for (const v1::Run& r : runs) {
    all_runs += r.ShortDebugString() + "\n";
    EXPECT_EQ(r.state(), v1::CANCELLED) << r.ShortDebugString();
    EXPECT_LT(r.simulated_s(), 100000) << r.ShortDebugString();
    if (r.simulated_s() > 0) ++started;
    v1::RunResult result;
    const grpc::Status s = rpc_.Result(r.id(), &result);
    EXPECT_FALSE(s.ok()) << "a cancelled run has a result: " << result.ShortDebugString();
  }
  // A cancelled run keeps the simulated time it reached (runs.simulated_s, schema version 3):
  // the two runs that were running report it, the queued one 0.
  EXPECT_EQ(started, 2) << "runs reporting simulated time after cancel:\n" << all_runs;

  // The runs really stopped: their simulated time stays put and the server idles.
  const double cpu0 = CpuSeconds(server_.pid());
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  const double cpu1 = CpuSeconds(server_.pid());
  EXPECT_LT(cpu1 - cpu0, 0.5) << "dolsimd used " << cpu1 - cpu0
                              << " CPU s in 1.5 s after the cancel: the runs still run";
  std::vector<v1::Run> later;
  ASSERT_TRUE(rpc_.AllRuns(e.id(), &later).ok());
  ASSERT_EQ(later.size(), runs.size());
  for (size_t i = 0; i < runs.size(); ++i) {
    EXPECT_EQ(later[i].simulated_s(), runs[i].simulated_s()) << "run " << runs[i].id();
    EXPECT_EQ(later[i].state(), v1::CANCELLED);
  }

  ASSERT_EQ(watched.wait_for(std::chrono::seconds(20)), std::future_status::ready)
      << "the watch stream did not end after the cancel";
  const std::vector<v1::ExperimentEvent> events = watched.get();
  ASSERT_FALSE(events.empty());
  int before_cancel = 0;
  for (const Clock::time_point t : received_at) before_cancel += t < cancelled_at ? 1 : 0;
  EXPECT_GE(before_cancel, 3) << "events in the "
                              << std::chrono::duration<double>(cancelled_at - watch_start).count()
                              << " s before the cancel; want at least one a second";
  EXPECT_EQ(events.back().experiment().state(), v1::CANCELLED)
      << events.back().ShortDebugString();

  // `dolsim watch` reports the cancelled end.
  const ProcessResult watch = RunCli({"watch", std::to_string(e.id()), "--server", address()});
  EXPECT_NE(LastLine(watch.out).find("CANCELLED"), std::string::npos) << watch.Describe();

  // The workers are free: a small experiment runs at once.
  SpecBuilder small;
  small.duration_s = 300;
  small.instances = 2;
  SubmitAndWait(small, "", 30);

  // The summary of the cancelled experiment exists and counts no run.
  v1::ExperimentSummary summary;
  const grpc::Status s = rpc_.Summary(e.id(), &summary);
  EXPECT_TRUE(s.ok()) << Describe(s);
  EXPECT_EQ(summary.runs(), 0);
}

// A queued experiment cancelled over REST (a bare POST, as `curl -X POST` sends): its runs never
// start; the running experiment is untouched; cancelling twice is fine.
TEST_F(CancelTest, CancelQueuedExperimentOverRest) {
  v1::Experiment running, queued;
  ASSERT_TRUE(rpc_.Submit(LongSpec(2).Proto(), "", &running).ok());
  bool reached = false;
  rpc_.WaitFor(running.id(), [](const v1::Experiment& x) { return x.runs_running() == 2; }, 30,
               &reached);
  ASSERT_TRUE(reached);
  SpecBuilder small;
  small.instances = 2;
  small.duration_s = 300;
  ASSERT_TRUE(rpc_.Submit(small.Proto(), "", &queued).ok());
  EXPECT_EQ(queued.state(), v1::QUEUED);

  const std::string target = "/v1/experiments/" + std::to_string(queued.id()) + ":cancel";
  std::optional<HttpResponse> r = http().PostBare(target);
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  v1::Experiment answer;
  ASSERT_EQ(FromJson(r->body, &answer), "") << r->body;
  EXPECT_EQ(answer.id(), queued.id());
  EXPECT_EQ(answer.state(), v1::CANCELLED) << answer.ShortDebugString();
  EXPECT_EQ(answer.runs_cancelled(), 2);

  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(queued.id(), &runs).ok());
  for (const v1::Run& run : runs) {
    EXPECT_EQ(run.state(), v1::CANCELLED);
    EXPECT_EQ(run.simulated_s(), 0) << "a queued run started: " << run.ShortDebugString();
  }
  v1::Experiment other;
  ASSERT_TRUE(rpc_.Get(running.id(), &other).ok());
  EXPECT_EQ(other.state(), v1::RUNNING);
  EXPECT_EQ(other.runs_running(), 2);

  // Again, with a JSON body this time: still CANCELLED, nothing else changes.
  r = http().Post(target, "{}", "application/json");
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  ASSERT_EQ(FromJson(r->body, &answer), "");
  EXPECT_EQ(answer.state(), v1::CANCELLED);
  EXPECT_EQ(answer.runs_cancelled(), 2);

  v1::Experiment e;
  ASSERT_TRUE(rpc_.Cancel(running.id(), &e).ok());
  e = rpc_.WaitFor(running.id(),
                   [](const v1::Experiment& x) { return x.state() == v1::CANCELLED; }, 10,
                   &reached);
  EXPECT_TRUE(reached) << e.ShortDebugString();
}

// Cancelling a finished experiment does not touch it: still SUCCEEDED, same summary.
TEST_F(CancelTest, CancelFinishedExperimentKeepsItsResults) {
  SpecBuilder small;
  small.instances = 2;
  small.duration_s = 300;
  const v1::Experiment done = SubmitAndWait(small);
  v1::ExperimentSummary before, after;
  ASSERT_TRUE(rpc_.Summary(done.id(), &before).ok());
  v1::Experiment e;
  const grpc::Status s = rpc_.Cancel(done.id(), &e);
  EXPECT_TRUE(s.ok() || s.error_code() == grpc::StatusCode::FAILED_PRECONDITION) << Describe(s);
  if (s.ok()) {
    EXPECT_EQ(e.state(), v1::SUCCEEDED) << e.ShortDebugString();
  }
  ASSERT_TRUE(rpc_.Get(done.id(), &e).ok());
  EXPECT_EQ(e.state(), v1::SUCCEEDED);
  EXPECT_EQ(e.runs_succeeded(), 2);
  EXPECT_EQ(e.runs_cancelled(), 0);
  ASSERT_TRUE(rpc_.Summary(done.id(), &after).ok());
  EXPECT_EQ(Diff(before, after), "");
}

}  // namespace
}  // namespace dolsim::e2e

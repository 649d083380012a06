// Service-level tests: submission through the CLI, REST and gRPC; watching to completion; the
// service's summary against a local `dolsim sim` of the same spec; idempotent resubmission with
// a requestId; a full queue.
#include <gtest/gtest.h>

#include <atomic>
#include <future>
#include <set>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

// 8 runs of 600 s: 2 policies x 2 group sizes x 2 instances, with a density change.
SpecBuilder EightRunSpec() {
  SpecBuilder s;
  s.name = "e2e-eight";
  s.seed = 11;
  s.instances = 2;
  s.group_sizes = {1, 3};
  s.densities = {0.02};
  s.policies = {"VARIABLE_DELTA", "ALWAYS_OUT"};
  s.duration_s = 600;
  s.extra_foraging = R"("densityChanges": [{"atS": 300, "density": 0.04}])";
  return s;
}

using SubmitTest = DolsimdTest;

// `dolsim submit --watch`, then `status`, `runs`, `list` and `summary --json`: the summary equals
// the one a local `dolsim sim --json` prints for the same spec (all but wall_seconds), and every
// run's P_l trace equals the local runner's.
TEST_F(SubmitTest, CliSubmitWatchAndSummaryEqualLocalSim) {
  const SpecBuilder spec = EightRunSpec();
  const std::string spec_path = SpecFile("spec.json", spec.Json());

  const ProcessResult submit =
      RunCli({"submit", spec_path, "--server", address(), "--watch"}, 180);
  ASSERT_EQ(submit.exit_code, kExitOk) << submit.Describe();
  const std::string id_text = FirstLine(submit.out);
  ASSERT_TRUE(std::regex_match(id_text, std::regex("[0-9]+"))) << submit.Describe();
  const int64_t id = std::stoll(id_text);
  EXPECT_NE(LastLine(submit.out).find("SUCCEEDED"), std::string::npos) << submit.Describe();

  v1::Experiment e;
  ASSERT_TRUE(rpc_.Get(id, &e).ok());
  EXPECT_EQ(e.state(), v1::SUCCEEDED);
  EXPECT_EQ(e.runs_total(), 8);
  EXPECT_EQ(e.runs_succeeded(), 8);
  EXPECT_EQ(e.runs_running(), 0);
  EXPECT_DOUBLE_EQ(e.progress(), 1.0);
  EXPECT_EQ(e.name(), "e2e-eight");
  EXPECT_GT(e.created_at_ms(), 0);
  EXPECT_GE(e.finished_at_ms(), e.created_at_ms());
  EXPECT_EQ(Diff(e.spec(), spec.Proto()), "");

  const ProcessResult status = RunCli({"status", id_text, "--server", address()});
  EXPECT_EQ(status.exit_code, kExitOk) << status.Describe();
  EXPECT_NE(status.out.find("SUCCEEDED"), std::string::npos) << status.Describe();
  EXPECT_NE(status.out.find("8 total: 8 succeeded"), std::string::npos) << status.Describe();

  const ProcessResult runs = RunCli({"runs", id_text, "--server", address()});
  EXPECT_EQ(runs.exit_code, kExitOk) << runs.Describe();
  int succeeded_lines = 0;
  for (const std::string& line : Lines(runs.out)) {
    if (line.find("SUCCEEDED") != std::string::npos) ++succeeded_lines;
  }
  EXPECT_EQ(succeeded_lines, 8) << runs.Describe();

  const ProcessResult list = RunCli({"list", "--server", address()});
  EXPECT_EQ(list.exit_code, kExitOk) << list.Describe();
  EXPECT_TRUE(std::regex_search(
      list.out, std::regex("(^|\n) *" + id_text + " +SUCCEEDED .*8/8 .*e2e-eight")))
      << list.Describe();

  const ProcessResult summary = RunCli({"summary", id_text, "--server", address(), "--json"});
  ASSERT_EQ(summary.exit_code, kExitOk) << summary.Describe();
  const std::string local_db = dir_.File("local.db");
  const ProcessResult local = RunCli({"sim", spec_path, "--db", local_db, "--json"}, 180);
  ASSERT_EQ(local.exit_code, kExitOk) << local.Describe();

  // Same text once wall_seconds is gone: same rows, same field names, same numbers. Both are
  // experiment 1 of their database.
  const std::string service_json = LastLine(summary.out);
  const std::string local_json = LastLine(local.out);
  EXPECT_EQ(StripSummaryJson(service_json, false), StripSummaryJson(local_json, false));

  v1::ExperimentSummary from_service, from_local;
  ASSERT_EQ(FromJson(service_json, &from_service), "") << service_json;
  ASSERT_EQ(FromJson(local_json, &from_local), "") << local_json;
  EXPECT_EQ(from_service.runs(), 8);
  EXPECT_DOUBLE_EQ(from_service.simulated_seconds(), 8 * 600.0);
  EXPECT_EQ(from_service.groups_size(), 4);
  for (const v1::GroupSummary& g : from_service.groups()) EXPECT_EQ(g.runs(), 2);
  EXPECT_GT(from_service.wall_seconds(), 0);
  from_service.clear_wall_seconds();
  from_local.clear_wall_seconds();
  EXPECT_EQ(Diff(from_service, from_local), "");

  // The CLI prints what gRPC returns.
  v1::ExperimentSummary grpc_summary;
  ASSERT_TRUE(rpc_.Summary(id, &grpc_summary).ok());
  v1::ExperimentSummary cli_summary;
  ASSERT_EQ(FromJson(service_json, &cli_summary), "");
  EXPECT_EQ(Diff(grpc_summary, cli_summary), "");

  // Traces: the service's equal the local runner's, run by run.
  std::vector<v1::Run> service_runs;
  ASSERT_TRUE(rpc_.AllRuns(id, &service_runs).ok());
  ASSERT_EQ(service_runs.size(), 8u);
  for (const v1::Run& run : service_runs) {
    EXPECT_EQ(run.state(), v1::SUCCEEDED);
    EXPECT_DOUBLE_EQ(run.simulated_s(), 600);
    v1::GetPlTraceRequest req;
    req.set_run_id(run.id());
    std::vector<v1::PlPoint> points;
    ASSERT_TRUE(ReadWholeTrace(*rpc_.traces, req, &points).ok());
    EXPECT_FALSE(points.empty());
    EXPECT_EQ(TraceDiff(points, LocalPlTrace(local_db, 1, run.run_index())), "")
        << "run index " << run.run_index();
  }
}

// The same for the summary's other shapes: MindS-bots, a zero density (no prey: no relative
// performance), a speed-factor pool (by_speed_factor rows), ALLIANCE and FIXED_DELTA.
TEST_F(SubmitTest, HeterogeneousSummaryEqualsLocalSim) {
  const std::string spec_json =
      R"({"name": "e2e-het", "seed": 9, "instances": 1, "foraging": {"robot": "MINDSBOT", )"
      R"("groupSizes": [2], "densities": [0, 0.03], "speedFactorPool": [0.5, 1, 1.5], )"
      R"("policies": ["ALLIANCE", "FIXED_DELTA"], "durationS": 300}})";
  const std::string spec_path = SpecFile("het.json", spec_json);
  const ProcessResult submit =
      RunCli({"submit", spec_path, "--server", address(), "--watch"}, 180);
  ASSERT_EQ(submit.exit_code, kExitOk) << submit.Describe();
  const std::string id = FirstLine(submit.out);
  const ProcessResult summary = RunCli({"summary", id, "--server", address(), "--json"});
  ASSERT_EQ(summary.exit_code, kExitOk) << summary.Describe();
  const ProcessResult local =
      RunCli({"sim", spec_path, "--db", dir_.File("local.db"), "--json"}, 180);
  ASSERT_EQ(local.exit_code, kExitOk) << local.Describe();
  EXPECT_EQ(StripSummaryJson(LastLine(summary.out), false),
            StripSummaryJson(LastLine(local.out), false));
  v1::ExperimentSummary parsed;
  ASSERT_EQ(FromJson(LastLine(summary.out), &parsed), "");
  EXPECT_EQ(parsed.runs(), 12);
  ASSERT_EQ(parsed.groups_size(), 4);
  for (const v1::GroupSummary& g : parsed.groups()) {
    EXPECT_EQ(g.robot(), "MINDSBOT");
    EXPECT_EQ(g.by_speed_factor_size(), 3) << g.ShortDebugString();
    EXPECT_EQ(g.has_median_relative_performance(), g.density() > 0) << g.ShortDebugString();
  }
}

// POST /v1/experiments, then the NDJSON watch stream to the end, then the experiment, summary,
// runs and run results over REST, each equal to what gRPC returns.
TEST_F(SubmitTest, RestSubmitWatchAndRead) {
  SpecBuilder spec = EightRunSpec();
  spec.name = "e2e-rest";
  const std::string body = R"({"spec": )" + spec.Json() + R"(, "requestId": "rest-1"})";
  std::optional<HttpResponse> posted = http().Post("/v1/experiments", body, "application/json");
  ASSERT_TRUE(posted && posted->status == 200) << DescribeHttp(posted);
  v1::Experiment submitted;
  ASSERT_EQ(FromJson(posted->body, &submitted), "") << posted->body;
  EXPECT_GT(submitted.id(), 0);
  EXPECT_EQ(submitted.request_id(), "rest-1");
  EXPECT_EQ(submitted.runs_total(), 8);
  EXPECT_EQ(submitted.name(), "e2e-rest");
  EXPECT_EQ(Diff(submitted.spec(), spec.Proto()), "");
  const std::string id = std::to_string(submitted.id());

  // Watch: one JSON ExperimentEvent per line, the last one terminal.
  std::optional<HttpResponse> watch = rest::test_http::Fetch(
      server_.http_port(), {"GET", "/v1/experiments/" + id + ":watch", "", "", true});
  ASSERT_TRUE(watch && watch->status == 200) << DescribeHttp(watch);
  EXPECT_TRUE(watch->complete) << "the watch stream was cut off";
  EXPECT_NE(watch->Header("content-type").find("ndjson"), std::string::npos);
  std::vector<v1::ExperimentEvent> events;
  for (const std::string& line : Lines(watch->body)) {
    v1::ExperimentEvent event;
    ASSERT_EQ(FromJson(line, &event), "") << line;
    events.push_back(event);
  }
  ASSERT_FALSE(events.empty());
  EXPECT_EQ(events.back().experiment().state(), v1::SUCCEEDED)
      << events.back().ShortDebugString();
  EXPECT_DOUBLE_EQ(events.back().experiment().progress(), 1.0);
  for (size_t i = 0; i + 1 < events.size(); ++i) {
    EXPECT_FALSE(IsTerminal(events[i].experiment().state()))
        << "event " << i << " is terminal but the stream went on";
    EXPECT_LE(events[i].experiment().progress(), events[i + 1].experiment().progress() + 1e-12)
        << "progress went back at event " << i + 1;
  }

  std::optional<HttpResponse> got = http().Get("/v1/experiments/" + id);
  ASSERT_TRUE(got && got->status == 200) << DescribeHttp(got);
  v1::Experiment rest_experiment, grpc_experiment;
  ASSERT_EQ(FromJson(got->body, &rest_experiment), "") << got->body;
  ASSERT_TRUE(rpc_.Get(submitted.id(), &grpc_experiment).ok());
  EXPECT_EQ(Diff(rest_experiment, grpc_experiment), "");
  EXPECT_EQ(rest_experiment.state(), v1::SUCCEEDED);
  EXPECT_EQ(rest_experiment.runs_succeeded(), 8);

  std::optional<HttpResponse> summary = http().Get("/v1/experiments/" + id + "/summary");
  ASSERT_TRUE(summary && summary->status == 200) << DescribeHttp(summary);
  v1::ExperimentSummary rest_summary, grpc_summary;
  ASSERT_EQ(FromJson(summary->body, &rest_summary), "") << summary->body;
  ASSERT_TRUE(rpc_.Summary(submitted.id(), &grpc_summary).ok());
  EXPECT_EQ(Diff(rest_summary, grpc_summary), "");
  EXPECT_EQ(rest_summary.runs(), 8);

  std::optional<HttpResponse> runs = http().Get("/v1/experiments/" + id + "/runs");
  ASSERT_TRUE(runs && runs->status == 200) << DescribeHttp(runs);
  v1::ListRunsResponse rest_runs;
  ASSERT_EQ(FromJson(runs->body, &rest_runs), "") << runs->body;
  ASSERT_EQ(rest_runs.runs_size(), 8);
  EXPECT_EQ(rest_runs.next_page_token(), "");
  std::set<std::pair<std::string, int>> cells;
  for (const v1::Run& run : rest_runs.runs()) {
    EXPECT_EQ(run.experiment_id(), submitted.id());
    EXPECT_EQ(run.state(), v1::SUCCEEDED);
    EXPECT_EQ(run.physics(), "PLANAR");
    EXPECT_EQ(run.robot(), "SBOT");
    cells.insert({run.policy(), run.group_size()});
    std::optional<HttpResponse> result =
        http().Get("/v1/runs/" + std::to_string(run.id()) + "/result");
    ASSERT_TRUE(result && result->status == 200) << DescribeHttp(result);
    v1::RunResult rest_result, grpc_result;
    ASSERT_EQ(FromJson(result->body, &rest_result), "") << result->body;
    ASSERT_TRUE(rpc_.Result(run.id(), &grpc_result).ok());
    EXPECT_EQ(Diff(rest_result, grpc_result), "");
    EXPECT_EQ(rest_result.run_id(), run.id());
    EXPECT_DOUBLE_EQ(rest_result.simulated_s(), 600);
    EXPECT_EQ(rest_result.robots_size(), run.group_size());
    int retrieved = 0;
    for (const v1::RobotResult& r : rest_result.robots()) retrieved += r.retrieved();
    EXPECT_EQ(retrieved, rest_result.prey_retrieved());
    EXPECT_LE(rest_result.prey_retrieved(), rest_result.prey_appeared());
  }
  EXPECT_EQ(cells.size(), 4u);

  // `dolsim watch` of a finished experiment ends at once with its final line.
  const ProcessResult cli_watch = RunCli({"watch", id, "--server", address()}, 60);
  EXPECT_EQ(cli_watch.exit_code, kExitOk) << cli_watch.Describe();
  EXPECT_NE(LastLine(cli_watch.out).find("SUCCEEDED"), std::string::npos)
      << cli_watch.Describe();
}

// WatchExperiment over gRPC: events until the terminal one, then the stream ends with OK.
TEST_F(SubmitTest, GrpcWatchEndsAfterTheTerminalEvent) {
  SpecBuilder spec;
  spec.name = "e2e-watch";
  spec.instances = 3;
  spec.group_sizes = {4};
  spec.duration_s = 1200;
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Submit(spec.Proto(), "", &e).ok());
  v1::WatchExperimentRequest req;
  req.set_id(e.id());
  auto ctx = Ctx(120);
  auto reader = rpc_.experiments->WatchExperiment(ctx.get(), req);
  std::vector<v1::ExperimentEvent> events;
  v1::ExperimentEvent event;
  while (reader->Read(&event)) events.push_back(event);
  const grpc::Status status = reader->Finish();
  EXPECT_TRUE(status.ok()) << Describe(status);
  ASSERT_FALSE(events.empty());
  const v1::Experiment& last = events.back().experiment();
  EXPECT_EQ(last.state(), v1::SUCCEEDED) << last.ShortDebugString();
  EXPECT_EQ(last.runs_succeeded(), 3);
  EXPECT_DOUBLE_EQ(last.progress(), 1.0);
  EXPECT_DOUBLE_EQ(events.back().eta_s(), 0.0);
  for (size_t i = 0; i < events.size(); ++i) {
    const v1::Experiment& x = events[i].experiment();
    EXPECT_EQ(x.id(), e.id());
    EXPECT_GE(x.progress(), 0.0);
    EXPECT_LE(x.progress(), 1.0);
    EXPECT_GE(events[i].eta_s(), 0.0);
    if (i + 1 < events.size()) {
      EXPECT_FALSE(IsTerminal(x.state())) << "event " << i;
      EXPECT_LE(x.progress(), events[i + 1].experiment().progress() + 1e-12) << "event " << i;
      EXPECT_LE(x.runs_succeeded(), events[i + 1].experiment().runs_succeeded());
    }
  }
}

// requestId: the same id and spec return the same experiment (gRPC, REST and CLI alike), the
// same id with another spec is ALREADY_EXISTS / 409 / exit 2, and nothing new is stored.
TEST_F(SubmitTest, RequestIdMakesSubmissionIdempotent) {
  SpecBuilder spec;
  spec.name = "e2e-idem";
  spec.seed = 5;
  spec.duration_s = 300;
  v1::Experiment first, again;
  ASSERT_TRUE(rpc_.Submit(spec.Proto(), "same-key", &first).ok());
  grpc::Status s = rpc_.Submit(spec.Proto(), "same-key", &again);
  ASSERT_TRUE(s.ok()) << Describe(s);
  EXPECT_EQ(again.id(), first.id());
  EXPECT_EQ(again.request_id(), "same-key");

  // The same spec in other JSON (keys reordered, spacing) over REST.
  const std::string reordered =
      R"({"requestId":"same-key","spec":{"foraging":{"durationS":300,"policies":["VARIABLE_DELTA"],)"
      R"("densities":[0.02],"groupSizes":[2],"physics":"PLANAR","robot":"SBOT"},)"
      R"("instances":1,"seed":5,"name":"e2e-idem"}})";
  std::optional<HttpResponse> r = http().Post("/v1/experiments", reordered, "application/json");
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  v1::Experiment via_rest;
  ASSERT_EQ(FromJson(r->body, &via_rest), "");
  EXPECT_EQ(via_rest.id(), first.id());

  const std::string spec_path = SpecFile("spec.json", spec.Json());
  ProcessResult cli =
      RunCli({"submit", spec_path, "--server", address(), "--request-id", "same-key"});
  EXPECT_EQ(cli.exit_code, kExitOk) << cli.Describe();
  EXPECT_EQ(FirstLine(cli.out), std::to_string(first.id())) << cli.Describe();

  // Another spec under the same key.
  SpecBuilder other = spec;
  other.seed = 6;
  v1::Experiment clash;
  s = rpc_.Submit(other.Proto(), "same-key", &clash);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::ALREADY_EXISTS) << Describe(s);
  r = http().Post("/v1/experiments", R"({"spec": )" + other.Json() + R"(, "requestId": "same-key"})",
                  "application/json");
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status, 409) << DescribeHttp(r);
  EXPECT_EQ(ErrorStatus(*r), "ALREADY_EXISTS") << r->body;
  EXPECT_EQ(ErrorMessage(*r), s.error_message()) << "REST and gRPC error messages differ";
  const std::string other_path = SpecFile("other.json", other.Json());
  cli = RunCli({"submit", other_path, "--server", address(), "--request-id", "same-key"});
  EXPECT_EQ(cli.exit_code, kExitBadInput) << cli.Describe();

  // Still one experiment; after it finished, the key still returns it.
  std::vector<v1::Experiment> all;
  ASSERT_TRUE(rpc_.AllExperiments(&all).ok());
  EXPECT_EQ(all.size(), 1u);
  bool reached = false;
  rpc_.WaitTerminal(first.id(), 60, &reached);
  ASSERT_TRUE(reached);
  s = rpc_.Submit(spec.Proto(), "same-key", &again);
  ASSERT_TRUE(s.ok()) << Describe(s);
  EXPECT_EQ(again.id(), first.id());
  EXPECT_EQ(again.state(), v1::SUCCEEDED);

  // Without a key, or with another key, the same spec is a new experiment each time.
  v1::Experiment a, b, c;
  ASSERT_TRUE(rpc_.Submit(spec.Proto(), "", &a).ok());
  ASSERT_TRUE(rpc_.Submit(spec.Proto(), "", &b).ok());
  ASSERT_TRUE(rpc_.Submit(spec.Proto(), "other-key", &c).ok());
  EXPECT_EQ(std::set<int64_t>({first.id(), a.id(), b.id(), c.id()}).size(), 4u);
  ASSERT_TRUE(rpc_.AllExperiments(&all).ok());
  EXPECT_EQ(all.size(), 4u);
}

// --max-queued-runs: a submission that would overfill the queue is RESOURCE_EXHAUSTED (HTTP 429)
// and stores nothing; one that fits is accepted.
class QueueLimitTest : public DolsimdTest {
 protected:
  ServerOptions Options() override {
    ServerOptions o = DolsimdTest::Options();
    o.workers = 1;
    o.max_queued_runs = 4;
    return o;
  }
};

TEST_F(QueueLimitTest, FullQueueIsResourceExhaustedAndStoresNothing) {
  SpecBuilder five;
  five.instances = 5;
  five.duration_s = 300;
  v1::Experiment e;
  grpc::Status s = rpc_.Submit(five.Proto(), "", &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << Describe(s);
  std::optional<HttpResponse> r =
      http().Post("/v1/experiments", R"({"spec": )" + five.Json() + "}", "application/json");
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status, 429) << DescribeHttp(r);
  EXPECT_EQ(ErrorMessage(*r), s.error_message());
  std::vector<v1::Experiment> all;
  ASSERT_TRUE(rpc_.AllExperiments(&all).ok());
  EXPECT_TRUE(all.empty()) << all.size() << " experiments stored";

  // Four long runs: one runs, three wait.
  SpecBuilder four;
  four.instances = 4;
  four.duration_s = 100000;
  v1::Experiment long_one;
  s = rpc_.Submit(four.Proto(), "", &long_one);
  ASSERT_TRUE(s.ok()) << Describe(s);
  bool reached = false;
  rpc_.WaitFor(long_one.id(), [](const v1::Experiment& x) { return x.runs_running() == 1; }, 30,
               &reached);
  ASSERT_TRUE(reached);

  SpecBuilder two;
  two.instances = 2;
  two.duration_s = 300;
  s = rpc_.Submit(two.Proto(), "", &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << Describe(s);
  SpecBuilder one;
  one.duration_s = 300;
  v1::Experiment fits;
  s = rpc_.Submit(one.Proto(), "", &fits);
  EXPECT_TRUE(s.ok()) << Describe(s);
  ASSERT_TRUE(rpc_.AllExperiments(&all).ok());
  EXPECT_EQ(all.size(), 2u);

  ASSERT_TRUE(rpc_.Cancel(long_one.id(), &e).ok());
  if (s.ok()) {
    rpc_.WaitTerminal(fits.id(), 60, &reached);
    EXPECT_TRUE(reached);
  }
}

// No workers, room for 10 queued runs: 8 clients submit 3 runs each at the same moment. Exactly
// three submissions fit; the others are RESOURCE_EXHAUSTED and store nothing.
class QueueRaceTest : public DolsimdTest {
 protected:
  ServerOptions Options() override {
    ServerOptions o = DolsimdTest::Options();
    o.workers = 0;
    o.max_queued_runs = 10;
    return o;
  }
};

TEST_F(QueueRaceTest, ConcurrentSubmissionsNeverOverfillTheQueue) {
  std::atomic<bool> go{false};
  std::vector<std::future<grpc::Status>> results;
  for (int i = 0; i < 8; ++i) {
    results.push_back(std::async(std::launch::async, [&, i] {
      SpecBuilder spec;
      spec.seed = 500 + i;
      spec.instances = 3;
      spec.duration_s = 300;
      const v1::ExperimentSpec proto = spec.Proto();
      Clients own(address());
      while (!go.load()) std::this_thread::yield();
      v1::Experiment e;
      return own.Submit(proto, "", &e);
    }));
  }
  go = true;
  int accepted = 0;
  for (auto& f : results) {
    const grpc::Status s = f.get();
    if (s.ok()) {
      ++accepted;
    } else {
      EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << Describe(s);
    }
  }
  EXPECT_EQ(accepted, 3);
  std::vector<v1::Experiment> all;
  ASSERT_TRUE(rpc_.AllExperiments(&all).ok());
  EXPECT_EQ(static_cast<int>(all.size()), accepted);
  int queued_runs = 0;
  for (const v1::Experiment& e : all) {
    EXPECT_EQ(e.runs_total(), 3);
    EXPECT_EQ(e.state(), v1::QUEUED);
    std::vector<v1::Run> runs;
    ASSERT_TRUE(rpc_.AllRuns(e.id(), &runs).ok());
    queued_runs += static_cast<int>(runs.size());
  }
  EXPECT_LE(queued_runs, 10);
}

// Issue 13: a queued experiment's position in the queue in `dolsim status`, `dolsim list` and
// REST, with a server that runs nothing (--workers 0). One client: each experiment waits for one
// run of each older one.
class QueuedTest : public DolsimdTest {
 protected:
  ServerOptions Options() override {
    ServerOptions o = DolsimdTest::Options();
    o.workers = 0;
    return o;
  }
};

TEST_F(QueuedTest, StatusListAndRestShowTheQueuePosition) {
  SpecBuilder spec;
  spec.instances = 2;
  spec.duration_s = 300;
  std::vector<int64_t> ids;
  for (int i = 0; i < 3; ++i) {
    v1::Experiment e;
    ASSERT_TRUE(rpc_.Submit(spec.Proto(), "", &e).ok());
    EXPECT_EQ(e.queue_position(), i);
    ids.push_back(e.id());
  }
  const ProcessResult first = RunCli({"status", std::to_string(ids[0]), "--server", address()});
  EXPECT_EQ(first.exit_code, kExitOk) << first.Describe();
  EXPECT_NE(first.out.find("  queue      next in the queue\n"), std::string::npos) << first.Describe();
  const ProcessResult third = RunCli({"status", std::to_string(ids[2]), "--server", address()});
  EXPECT_NE(third.out.find("  queue      2 runs ahead in the queue\n"), std::string::npos)
      << third.Describe();
  const ProcessResult list = RunCli({"list", "--server", address()});
  EXPECT_EQ(list.exit_code, kExitOk) << list.Describe();
  EXPECT_TRUE(std::regex_search(list.out, std::regex("(^|\n) *" + std::to_string(ids[1]) +
                                                     " +QUEUED .* 1  [^\n]*\n")))
      << list.Describe();
  std::optional<HttpResponse> r = http().Get("/v1/experiments/" + std::to_string(ids[2]));
  ASSERT_TRUE(r.has_value());
  EXPECT_NE(r->body.find("\"queuePosition\":\"2\""), std::string::npos) << r->body;
  // Not queued any more: no position.
  const ProcessResult cancel = RunCli({"cancel", std::to_string(ids[2]), "--server", address()});
  EXPECT_EQ(cancel.exit_code, kExitOk) << cancel.Describe();
  const ProcessResult after = RunCli({"status", std::to_string(ids[2]), "--server", address()});
  EXPECT_EQ(after.out.find("  queue "), std::string::npos) << after.Describe();
}

}  // namespace
}  // namespace dolsim::e2e

// Service-level tests: bad input (malformed JSON, unknown fields, out-of-range values) and
// unknown ids answer the documented codes over REST (400 / 404), gRPC (INVALID_ARGUMENT /
// NOT_FOUND) and the CLI (exit 2 / 3) with messages naming the field, and store nothing; the CLI
// exits 4 when the server is unreachable.
#include <gtest/gtest.h>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

using ErrorTest = DolsimdTest;

// A submission body: a spec with one instance of s-bots under Variable Delta and the given
// foraging fields (densities, durationS, ...).
std::string ForagingBody(const std::string& foraging_fields,
                         const std::string& group_sizes = "[2]") {
  return R"({"spec": {"instances": 1, "foraging": {"robot": "SBOT", "groupSizes": )" +
         group_sizes + R"(, "policies": ["VARIABLE_DELTA"], )" + foraging_fields + "}}}";
}

// Nothing was stored.
void ExpectNoExperiments(Clients& rpc) {
  std::vector<v1::Experiment> all;
  const grpc::Status s = rpc.AllExperiments(&all);
  ASSERT_TRUE(s.ok()) << Describe(s);
  EXPECT_TRUE(all.empty()) << all.size() << " experiments were stored; the first: "
                           << all.front().ShortDebugString();
}

TEST_F(ErrorTest, MalformedJsonAndUnknownFieldsAre400) {
  struct Case {
    std::string what, body, must_contain;
  };
  const std::vector<Case> cases = {
      {"cut off", R"({"spec": {"name": "x")", ""},
      {"not JSON", "this is not json", ""},
      {"a JSON array", "[1, 2]", ""},
      {"unknown top-level field", R"({"requestIdd": "x", "spec": {}})", "requestIdd"},
      {"unknown spec field", R"({"spec": {"instances": 1, "bogusField": 3}})", "bogusField"},
      {"unknown foraging field", ForagingBody(R"("densities": [0.01], "durationS": 60, "speeed": 1)"),
       "speeed"},
      {"wrong type", R"({"spec": {"instances": "many"}})", "instances"},
      {"unknown enum value", ForagingBody(R"("densities": [0.01], "durationS": 60, "physics": "QUANTUM")"),
       "physics"},
  };
  for (const Case& c : cases) {
    std::optional<HttpResponse> r = http().Post("/v1/experiments", c.body, "application/json");
    ASSERT_TRUE(r.has_value()) << c.what;
    EXPECT_EQ(r->status, 400) << c.what << ": " << DescribeHttp(r);
    EXPECT_EQ(ErrorStatus(*r), "INVALID_ARGUMENT") << c.what << ": " << r->body;
    EXPECT_FALSE(ErrorMessage(*r).empty()) << c.what << ": " << r->body;
    if (!c.must_contain.empty()) {
      EXPECT_NE(ErrorMessage(*r).find(c.must_contain), std::string::npos)
          << c.what << ": " << r->body;
    }
  }
  ExpectNoExperiments(rpc_);
}

// Out-of-range and missing values: the same message over gRPC and REST, naming the field in its
// JSON spelling, with the value; the CLI refuses the spec with exit 2 and the same field.
TEST_F(ErrorTest, OutOfRangeValuesNameTheField) {
  struct Case {
    std::string body;  // the whole REST body
    std::vector<std::string> must_contain;
  };
  const std::vector<Case> cases = {
      {ForagingBody(R"("densities": [0.01, -0.01], "durationS": 600)"),
       {"foraging.densities[1]", "-0.01"}},
      {R"({"spec": {"instances": 0, "foraging": {"robot": "SBOT", "groupSizes": [2], )"
       R"("policies": ["VARIABLE_DELTA"], "densities": [0.01], "durationS": 600}}})",
       {"instances", "0"}},
      {ForagingBody(R"("densities": [0.01], "durationS": 2000000)"),
       {"foraging.durationS", "2000000"}},
      {ForagingBody(R"("densities": [0.01], "durationS": 0)"), {"foraging.durationS"}},
      {ForagingBody(R"("densities": [0.01], "durationS": 600)", "[4, 21]"),
       {"foraging.groupSizes[1]", "21"}},
      {ForagingBody(R"("densities": [0.01], "durationS": 600)", "[0]"),
       {"foraging.groupSizes[0]", "0"}},
      {ForagingBody(R"("densities": ["NaN"], "durationS": 600)"), {"foraging.densities[0]"}},
      {ForagingBody(R"("densities": [0.01], "durationS": 600, )"
                    R"("policyOverrides": {"variableDelta": {"delta": 2}})"),
       {"foraging.policyOverrides.variableDelta.delta", "2"}},
      {ForagingBody(R"("densities": [0.01], "durationS": 600, )"
                    R"("densityChanges": [{"atS": 700, "density": 0.02}])"),
       {"foraging.densityChanges[0].atS", "700"}},
      {R"({"spec": {"instances": 1, "foraging": {"groupSizes": [2], "densities": [0.01], )"
       R"("policies": ["VARIABLE_DELTA"], "durationS": 600}}})",
       {"foraging.robot"}},
      {R"({"spec": {"instances": 1}})", {"foraging"}},
      {"{}", {"spec"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.body);
    std::optional<HttpResponse> r = http().Post("/v1/experiments", c.body, "application/json");
    ASSERT_TRUE(r.has_value());
    EXPECT_EQ(r->status, 400) << DescribeHttp(r);
    EXPECT_EQ(ErrorStatus(*r), "INVALID_ARGUMENT") << r->body;
    const std::string rest_message = ErrorMessage(*r);
    for (const std::string& word : c.must_contain) {
      EXPECT_NE(rest_message.find(word), std::string::npos) << "REST: " << rest_message;
    }

    v1::SubmitExperimentRequest req;
    ASSERT_EQ(FromJson(c.body, &req), "");
    v1::Experiment e;
    const grpc::Status s = rpc_.experiments->SubmitExperiment(Ctx().get(), req, &e);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
    EXPECT_EQ(s.error_message(), rest_message) << "gRPC and REST messages differ";

    // The CLI reads the spec itself (the body's "spec", as written).
    std::optional<google::protobuf::Struct> body = ParseObject(c.body);
    ASSERT_TRUE(body.has_value());
    auto spec = body->fields().find("spec");
    if (spec == body->fields().end()) continue;
    const std::string spec_json = ToJson(spec->second);
    const std::string path = SpecFile("bad.json", spec_json);
    const ProcessResult cli = RunCli({"submit", path, "--server", address()});
    EXPECT_EQ(cli.exit_code, kExitBadInput) << cli.Describe();
    EXPECT_NE(cli.err.find(c.must_contain.front()), std::string::npos) << cli.Describe();
  }
  ExpectNoExperiments(rpc_);
}

// Unknown ids: NOT_FOUND on every gRPC call, 404 on every REST route, exit 3 from the CLI.
TEST_F(ErrorTest, UnknownIdsAreNotFound) {
  // One real experiment, so that "unknown" is not just "empty database".
  SpecBuilder spec;
  spec.duration_s = 300;
  const v1::Experiment real = SubmitAndWait(spec);
  const int64_t missing = real.id() + 1000;
  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(real.id(), &runs).ok());
  ASSERT_EQ(runs.size(), 1u);
  const int64_t missing_run = runs[0].id() + 1000;

  auto expect_not_found = [](const char* call, const grpc::Status& s) {
    EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << call << ": " << Describe(s);
    EXPECT_NE(s.error_message().find("not found"), std::string::npos)
        << call << ": " << s.error_message();
  };
  v1::Experiment e;
  expect_not_found("GetExperiment", rpc_.Get(missing, &e));
  expect_not_found("CancelExperiment", rpc_.Cancel(missing, &e));
  v1::ListRunsRequest lr;
  lr.set_experiment_id(missing);
  v1::ListRunsResponse lresp;
  expect_not_found("ListRuns", rpc_.experiments->ListRuns(Ctx().get(), lr, &lresp));
  v1::ExperimentSummary summary;
  expect_not_found("GetExperimentSummary", rpc_.Summary(missing, &summary));
  v1::RunResult result;
  expect_not_found("GetRunResult", rpc_.Result(missing_run, &result));
  v1::GetPlTraceRequest tr;
  tr.set_run_id(missing_run);
  expect_not_found("GetPlTrace", ReadTracePage(*rpc_.traces, tr).status);
  tr.set_step_s(10);
  expect_not_found("GetPlTrace resampled", ReadTracePage(*rpc_.traces, tr).status);
  {
    v1::WatchExperimentRequest wr;
    wr.set_id(missing);
    auto ctx = Ctx();
    auto reader = rpc_.experiments->WatchExperiment(ctx.get(), wr);
    v1::ExperimentEvent event;
    int n = 0;
    while (reader->Read(&event)) ++n;
    EXPECT_EQ(n, 0);
    expect_not_found("WatchExperiment", reader->Finish());
  }
  {
    v1::ExportTraceRequest xr;
    xr.set_run_id(missing_run);
    auto ctx = Ctx();
    auto reader = rpc_.traces->ExportTrace(ctx.get(), xr);
    v1::ExportTraceChunk chunk;
    while (reader->Read(&chunk)) {
    }
    expect_not_found("ExportTrace", reader->Finish());
  }
  {
    v1::GetPlDistributionRequest dr;
    dr.set_experiment_id(missing);
    dr.set_policy("VARIABLE_DELTA");
    dr.set_group_size(2);
    dr.set_density(0.02);
    v1::PlDistribution d;
    expect_not_found("GetPlDistribution", rpc_.traces->GetPlDistribution(Ctx().get(), dr, &d));
  }

  const std::string id = std::to_string(missing);
  const std::string run = std::to_string(missing_run);
  const std::vector<std::pair<std::string, std::string>> routes = {
      {"GET", "/v1/experiments/" + id},
      {"POST", "/v1/experiments/" + id + ":cancel"},
      {"GET", "/v1/experiments/" + id + ":watch"},
      {"GET", "/v1/experiments/" + id + "/runs"},
      {"GET", "/v1/experiments/" + id + "/summary"},
      {"GET", "/v1/experiments/" + id +
                  "/pl-distribution?policy=VARIABLE_DELTA&groupSize=2&density=0.02"},
      {"GET", "/v1/runs/" + run + "/result"},
      {"GET", "/v1/runs/" + run + "/pl"},
      {"GET", "/v1/runs/" + run + "/pl?format=json"},
      {"GET", "/v1/runs/" + run + "/pl?stepS=10"},
      {"GET", "/v1/runs/" + run + ":export"},
  };
  for (const auto& [method, target] : routes) {
    std::optional<HttpResponse> r =
        rest::test_http::Fetch(server_.http_port(), {method, target, method == "POST" ? "{}" : "",
                                                     "application/json", true});
    ASSERT_TRUE(r.has_value()) << method << " " << target;
    EXPECT_EQ(r->status, 404) << method << " " << target << ": " << DescribeHttp(r);
    EXPECT_EQ(ErrorStatus(*r), "NOT_FOUND") << method << " " << target << ": " << r->body;
  }
  // Not an id at all: 400.
  std::optional<HttpResponse> r = http().Get("/v1/experiments/abc");
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status, 400) << DescribeHttp(r);

  const std::vector<std::vector<std::string>> commands = {
      {"status", id},  {"summary", id}, {"summary", id, "--json"}, {"runs", id},
      {"cancel", id},  {"watch", id},   {"trace", run},            {"trace", run, "--step", "5"},
  };
  for (std::vector<std::string> args : commands) {
    args.push_back("--server");
    args.push_back(address());
    const ProcessResult cli = RunCli(args, 60);
    EXPECT_EQ(cli.exit_code, kExitNotFound) << args[0] << ": " << cli.Describe();
    EXPECT_NE(cli.err.find(args[1]), std::string::npos)
        << "the message should name the id: " << cli.Describe();
  }
}

// No server at the address: every client command exits 4, and promptly.
TEST_F(ErrorTest, UnreachableServerIsExit4) {
  ClosedPort closed;
  ASSERT_GT(closed.port, 0);
  const std::string nowhere = "127.0.0.1:" + std::to_string(closed.port);
  SpecBuilder spec;
  const std::string path = SpecFile("spec.json", spec.Json());
  const std::vector<std::vector<std::string>> commands = {
      {"submit", path}, {"status", "1"}, {"list"},          {"cancel", "1"},
      {"summary", "1"}, {"runs", "1"},   {"trace", "1"},    {"watch", "1"},
  };
  for (std::vector<std::string> args : commands) {
    args.push_back("--server");
    args.push_back(nowhere);
    const ProcessResult cli = RunCli(args, 90);
    EXPECT_EQ(cli.exit_code, kExitUnreachable) << args[0] << ": " << cli.Describe();
    EXPECT_FALSE(cli.err.empty()) << args[0];
    EXPECT_LT(cli.seconds, 35) << args[0] << " took " << cli.seconds << " s to give up";
  }
  // $DOLSIM_SERVER is not needed for this: --server wins. The real server is still fine.
  const ProcessResult ok = RunCli({"list", "--server", address()});
  EXPECT_EQ(ok.exit_code, kExitOk) << ok.Describe();
}

}  // namespace
}  // namespace dolsim::e2e

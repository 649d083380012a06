// RestGateway (server/rest/rest_gateway.cc) against an in-process fake of dolsim.v1's services:
// routes from the annotations, bindings, JSON bodies, status mapping, streaming, health.
#include "dolsim/rest/rest_gateway.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/create_channel.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server.h>
#include <grpcpp/server_builder.h>

#include "dolsim/v1/service.grpc.pb.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "tests/rest/raw_http_client.h"

namespace dolsim::rest {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using ::testing::StartsWith;
using test_http::HttpResponse;
using test_http::RawHttpClient;
using Result = std::optional<HttpResponse>;

v1::Experiment CannedExperiment() {
  v1::Experiment e;
  e.set_id(42);
  e.set_name("ch4");
  e.set_state(v1::RUNNING);
  e.set_runs_total(120);
  e.set_runs_succeeded(30);
  e.set_runs_running(2);
  e.set_progress(0.26);
  e.set_created_at_ms(1700000000000);
  e.mutable_spec()->set_name("ch4");
  e.mutable_spec()->set_seed(7);
  return e;
}

class FakeExperimentService final : public v1::ExperimentService::Service {
 public:
  std::atomic<int> submits{0};

  grpc::Status SubmitExperiment(grpc::ServerContext*, const v1::SubmitExperimentRequest* req,
                                v1::Experiment* out) override {
    ++submits;
    if (req->spec().name().empty()) {
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "name: must not be empty");
    }
    if (req->request_id() == "taken") {
      return grpc::Status(grpc::StatusCode::ALREADY_EXISTS,
                          "requestId \"taken\" was used with another spec");
    }
    if (req->spec().name() == "full") {
      return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, "queue full");
    }
    out->set_id(1);
    out->set_name(req->spec().name());
    *out->mutable_spec() = req->spec();
    out->set_request_id(req->request_id());
    out->set_state(v1::QUEUED);
    return grpc::Status::OK;
  }
  grpc::Status GetExperiment(grpc::ServerContext*, const v1::GetExperimentRequest* req,
                             v1::Experiment* out) override {
    if (req->id() != 42) {
      return grpc::Status(grpc::StatusCode::NOT_FOUND,
                          "experiment " + std::to_string(req->id()) + " not found");
    }
    *out = CannedExperiment();
    return grpc::Status::OK;
  }
  grpc::Status ListExperiments(grpc::ServerContext*, const v1::ListExperimentsRequest* req,
                               v1::ListExperimentsResponse* out) override {
    *out->add_experiments() = CannedExperiment();
    out->set_next_page_token("size=" + std::to_string(req->page_size()) +
                             ",token=" + req->page_token());
    return grpc::Status::OK;
  }
  grpc::Status CancelExperiment(grpc::ServerContext*, const v1::CancelExperimentRequest* req,
                                v1::Experiment* out) override {
    if (req->id() != 42) return grpc::Status(grpc::StatusCode::NOT_FOUND, "no such experiment");
    *out = CannedExperiment();
    out->set_state(v1::CANCELLED);
    return grpc::Status::OK;
  }
  // 42: three events, the last SUCCEEDED. 13: one event, then ABORTED. 77: an event every 20 ms
  // until the call is cancelled. Others: NOT_FOUND before any event.
  grpc::Status WatchExperiment(grpc::ServerContext* ctx, const v1::WatchExperimentRequest* req,
                               grpc::ServerWriter<v1::ExperimentEvent>* writer) override {
    v1::ExperimentEvent ev;
    *ev.mutable_experiment() = CannedExperiment();
    if (req->id() == 42) {
      for (double p : {0.5, 0.75, 1.0}) {
        ev.mutable_experiment()->set_progress(p);
        ev.mutable_experiment()->set_state(p < 1 ? v1::RUNNING : v1::SUCCEEDED);
        ev.set_eta_s(p < 1 ? 10 * (1 - p) : 0);
        writer->Write(ev);
      }
      return grpc::Status::OK;
    }
    if (req->id() == 13) {
      writer->Write(ev);
      return grpc::Status(grpc::StatusCode::ABORTED, "worker lost");
    }
    if (req->id() == 77) {
      while (!ctx->IsCancelled()) {
        if (!writer->Write(ev)) break;
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      return grpc::Status::CANCELLED;
    }
    return grpc::Status(grpc::StatusCode::NOT_FOUND, "experiment not found");
  }
  grpc::Status ListRuns(grpc::ServerContext*, const v1::ListRunsRequest* req,
                        v1::ListRunsResponse* out) override {
    v1::Run* r = out->add_runs();
    r->set_id(5);
    r->set_experiment_id(req->experiment_id());
    r->add_speed_factors(0.5);
    r->add_speed_factors(1.5);
    return grpc::Status::OK;
  }
};

// GetRunResult and GetExperimentSummary are left UNIMPLEMENTED.
class FakeTraceService final : public v1::TraceService::Service {
 public:
  // Run 9: two chunks; the first point echoes the request (robot, from_s, to_s, step_s; -1 for
  // absent), the second chunk carries a page token. Other runs: NOT_FOUND.
  grpc::Status GetPlTrace(grpc::ServerContext*, const v1::GetPlTraceRequest* req,
                          grpc::ServerWriter<v1::PlTraceChunk>* writer) override {
    if (req->run_id() != 9) return grpc::Status(grpc::StatusCode::NOT_FOUND, "run not found");
    v1::PlTraceChunk c1;
    v1::PlPoint* p = c1.add_points();
    p->set_robot(req->has_robot() ? req->robot() : -1);
    p->set_t_s(req->has_from_s() ? req->from_s() : -1);
    p->set_pl(req->has_to_s() ? req->to_s() : -1);
    p->set_tl_s(req->step_s());
    writer->Write(c1);
    v1::PlTraceChunk c2;
    c2.add_points()->set_robot(1);
    c2.add_points()->set_robot(2);
    c2.set_next_page_token(req->page_token() + "more");
    writer->Write(c2);
    return grpc::Status::OK;
  }
  grpc::Status ExportTrace(grpc::ServerContext*, const v1::ExportTraceRequest* req,
                           grpc::ServerWriter<v1::ExportTraceChunk>* writer) override {
    v1::ExportTraceChunk c;
    c.set_csv(req->kind() == v1::ExportTraceRequest::TRANSITIONS ? "robot,t_s,from,to\n"
                                                                 : "robot,t_s,pl\n");
    writer->Write(c);
    c.set_csv("0,0,0.5\n");
    writer->Write(c);
    if (req->run_id() == 13) return grpc::Status(grpc::StatusCode::INTERNAL, "disk");
    return grpc::Status::OK;
  }
  grpc::Status GetPlDistribution(grpc::ServerContext*, const v1::GetPlDistributionRequest* req,
                                 v1::PlDistribution* out) override {
    out->set_runs(req->value());  // echoes the enum's number
    out->add_time_edges_s(req->density());
    out->add_value_edges(req->has_value_min() ? req->value_min() : -1);
    out->add_counts()->add_counts(req->group_size());
    return grpc::Status::OK;
  }
};

class RestGatewayTest : public ::testing::Test {
 protected:
  virtual RestGatewayOptions Options() { return {}; }

  void SetUp() override {
    grpc::EnableDefaultHealthCheckService(true);
    grpc::ServerBuilder builder;
    int grpc_port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &grpc_port);
    builder.RegisterService(&experiments_);
    builder.RegisterService(&traces_);
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    ASSERT_GT(grpc_port, 0);
    channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(grpc_port),
                                   grpc::InsecureChannelCredentials());
    absl::StatusOr<std::unique_ptr<RestGateway>> gw =
        RestGateway::Start(channel_, "127.0.0.1:0", Options());
    ASSERT_TRUE(gw.ok()) << gw.status();
    gateway_ = *std::move(gw);
    ASSERT_GT(gateway_->port(), 0);
    http_ = std::make_unique<RawHttpClient>(gateway_->port());
  }
  void TearDown() override {
    http_.reset();
    if (gateway_) gateway_->Shutdown();
    if (server_) server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  }

  // Checks an error body: {"code": <grpc code>, "status": NAME, "message": ...}.
  static void ExpectError(const Result& r, int http_status, grpc::StatusCode code,
                          const std::string& message_part) {
    ASSERT_TRUE(r) << "no response";
    EXPECT_EQ(r->status, http_status) << r->body;
    EXPECT_EQ(r->Header("content-type"), "application/json");
    EXPECT_THAT(r->body, StartsWith("{\"code\":" + std::to_string(static_cast<int>(code)) +
                                    ",\"status\":\""));
    EXPECT_THAT(r->body, HasSubstr(message_part));
  }

  template <typename M>
  static M Parse(const std::string& json) {
    M m;
    const auto s = google::protobuf::util::JsonStringToMessage(json, &m);
    EXPECT_TRUE(s.ok()) << s.ToString() << " in " << json;
    return m;
  }

  static std::vector<std::string> Lines(const std::string& body) {
    std::vector<std::string> lines;
    size_t start = 0;
    while (start < body.size()) {
      const size_t nl = body.find('\n', start);
      EXPECT_NE(nl, std::string::npos) << "last line not terminated";
      if (nl == std::string::npos) break;
      lines.push_back(body.substr(start, nl - start));
      start = nl + 1;
    }
    return lines;
  }

  FakeExperimentService experiments_;
  FakeTraceService traces_;
  std::unique_ptr<grpc::Server> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<RestGateway> gateway_;
  std::unique_ptr<RawHttpClient> http_;
};

constexpr char kJson[] = "application/json";

TEST_F(RestGatewayTest, GetExperimentReturnsTheMessageInJsonMapping) {
  const Result r = http_->Get("/v1/experiments/42");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->Header("content-type"), kJson);
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(Parse<v1::Experiment>(r->body),
                                                                 CannedExperiment()));
  // lowerCamelCase names, enums by name, int64 as strings, zero fields printed.
  EXPECT_THAT(r->body, HasSubstr("\"runsTotal\":120"));
  EXPECT_THAT(r->body, HasSubstr("\"state\":\"RUNNING\""));
  EXPECT_THAT(r->body, HasSubstr("\"id\":\"42\""));
  EXPECT_THAT(r->body, HasSubstr("\"runsFailed\":0"));
}

TEST_F(RestGatewayTest, GrpcErrorsMapToHttpCodesWithTheSameMessage) {
  const Result r = http_->Get("/v1/experiments/7");
  ExpectError(r, 404, grpc::StatusCode::NOT_FOUND, "");
  EXPECT_EQ(r->body, R"({"code":5,"status":"NOT_FOUND","message":"experiment 7 not found"})");

  ExpectError(http_->Post("/v1/experiments", R"({"spec": {"seed": 1}})", kJson), 400,
              grpc::StatusCode::INVALID_ARGUMENT, "\"message\":\"name: must not be empty\"");
  ExpectError(http_->Post("/v1/experiments", R"({"spec": {"name": "a"}, "requestId": "taken"})",
                          kJson),
              409, grpc::StatusCode::ALREADY_EXISTS, "requestId \\\"taken\\\" was used");
  ExpectError(http_->Post("/v1/experiments", R"({"spec": {"name": "full"}})", kJson), 429,
              grpc::StatusCode::RESOURCE_EXHAUSTED, "queue full");
  ExpectError(http_->Get("/v1/runs/1/result"), 501, grpc::StatusCode::UNIMPLEMENTED, "");
}

TEST_F(RestGatewayTest, SubmitBindsTheBodyToTheWholeRequest) {
  const Result r = http_->Post(
      "/v1/experiments",
      R"({"spec": {"name": "demo", "seed": 3, "foraging": {"groupSizes": [2, 4]}},
          "requestId": "r-1"})",
      kJson);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const v1::Experiment e = Parse<v1::Experiment>(r->body);
  EXPECT_EQ(e.name(), "demo");
  EXPECT_EQ(e.request_id(), "r-1");
  EXPECT_EQ(e.spec().seed(), 3u);
  EXPECT_EQ(e.spec().foraging().group_sizes_size(), 2);
  EXPECT_EQ(e.state(), v1::QUEUED);
  // A charset parameter is fine.
  const Result charset = http_->Post("/v1/experiments", R"({"spec": {"name": "f"}})",
                                     "application/json; charset=utf-8");
  ASSERT_TRUE(charset);
  ASSERT_EQ(charset->status, 200) << charset->body;
  EXPECT_EQ(Parse<v1::Experiment>(charset->body).name(), "f");
}

TEST_F(RestGatewayTest, BadBodiesAreRefusedBeforeAnyCall) {
  ExpectError(http_->Post("/v1/experiments", R"({"spec": {"name": "a"}, "bogus": 1})", kJson),
              400, grpc::StatusCode::INVALID_ARGUMENT, "bogus");
  ExpectError(http_->Post("/v1/experiments", R"({"spec": {"name": "a", "foraging": {"dens": 1}}})",
                          kJson),
              400, grpc::StatusCode::INVALID_ARGUMENT, "dens");
  ExpectError(http_->Post("/v1/experiments", R"({"spec": )", kJson), 400,
              grpc::StatusCode::INVALID_ARGUMENT, "invalid JSON body");
  ExpectError(http_->Post("/v1/experiments", R"({"spec": {"seed": "x"}})", kJson), 400,
              grpc::StatusCode::INVALID_ARGUMENT, "is not a valid uint64");
  // Unknown fields are named as the CLI names them, with the closest known field.
  ExpectError(http_->Post("/v1/experiments", R"({"spec": {"foraging": {"groupSize": [2]}}})", kJson),
              400, grpc::StatusCode::INVALID_ARGUMENT,
              "spec.foraging.groupSize: unknown field; did you mean groupSizes?");
  ExpectError(http_->Post("/v1/experiments", R"({"spec": {"foraging": {"policies": ["alliance"]}}})",
                          kJson),
              400, grpc::StatusCode::INVALID_ARGUMENT, "did you mean ALLIANCE?");
  // With body "*" everything is in the body: query parameters are refused.
  ExpectError(http_->Post("/v1/experiments?requestId=x", R"({"spec": {"name": "a"}})", kJson),
              400, grpc::StatusCode::INVALID_ARGUMENT, "query parameter");
  EXPECT_EQ(experiments_.submits, 0);
}

TEST_F(RestGatewayTest, PathVariablesAreTyped) {
  ExpectError(http_->Get("/v1/experiments/abc"), 400, grpc::StatusCode::INVALID_ARGUMENT,
              R"(path variable \"id\": \"abc\" is not a valid int64)");
  ExpectError(http_->Get("/v1/experiments/99999999999999999999"), 400,
              grpc::StatusCode::INVALID_ARGUMENT, "int64");
}

TEST_F(RestGatewayTest, QueryParametersBindInBothSpellings) {
  for (const char* q : {"/v1/experiments?pageSize=5&pageToken=abc",
                        "/v1/experiments?page_size=5&page_token=abc"}) {
    const Result r = http_->Get(q);
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    EXPECT_EQ(Parse<v1::ListExperimentsResponse>(r->body).next_page_token(), "size=5,token=abc")
        << q;
  }
  ExpectError(http_->Get("/v1/experiments?pageSize=5&page_size=6"), 400,
              grpc::StatusCode::INVALID_ARGUMENT, "given more than once");
  ExpectError(http_->Get("/v1/experiments?colour=red"), 400, grpc::StatusCode::INVALID_ARGUMENT,
              R"(query parameter \"colour\": no field \"colour\")");
  ExpectError(http_->Get("/v1/experiments?pageSize=many"), 400,
              grpc::StatusCode::INVALID_ARGUMENT, "is not a valid int32");
  // A path field cannot be set again from the query.
  ExpectError(http_->Get("/v1/experiments/3/runs?experimentId=4"), 400,
              grpc::StatusCode::INVALID_ARGUMENT, "set by the path");
}

TEST_F(RestGatewayTest, ListRunsBindsTheSnakeCaseTemplateVariable) {
  const Result r = http_->Get("/v1/experiments/3/runs?pageSize=10");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const v1::ListRunsResponse runs = Parse<v1::ListRunsResponse>(r->body);
  ASSERT_EQ(runs.runs_size(), 1);
  EXPECT_EQ(runs.runs(0).experiment_id(), 3);
  EXPECT_THAT(r->body, HasSubstr("\"speedFactors\":[0.5,1.5]"));
}

TEST_F(RestGatewayTest, CustomVerbRoutes) {
  // body "*" with an empty body is the request {} plus the path.
  const Result r = http_->Post("/v1/experiments/42:cancel", "", kJson);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(Parse<v1::Experiment>(r->body).state(), v1::CANCELLED);
  // Without any body or Content-Length (`curl -X POST URL`).
  const Result bare = http_->PostBare("/v1/experiments/42:cancel");
  ASSERT_TRUE(bare);
  EXPECT_EQ(bare->status, 200) << bare->body;
  ExpectError(http_->Post("/v1/experiments/8:cancel", "{}", kJson), 404,
              grpc::StatusCode::NOT_FOUND, "no such experiment");
  // The path exists for POST only.
  const Result get = http_->Get("/v1/experiments/42:cancel");
  ExpectError(get, 405, grpc::StatusCode::UNIMPLEMENTED, "allowed: POST");
  EXPECT_EQ(get->Header("allow"), "POST");
}

TEST_F(RestGatewayTest, UnknownRoutesAreJson404) {
  ExpectError(http_->Get("/v2/nothing"), 404, grpc::StatusCode::NOT_FOUND,
              "no route for GET /v2/nothing");
  ExpectError(http_->Get("/v1/experiments/42/"), 404, grpc::StatusCode::NOT_FOUND, "no route");
  ExpectError(http_->Send("DELETE", "/v1/experiments/42"), 405, grpc::StatusCode::UNIMPLEMENTED, "GET");
  ExpectError(http_->Post("/v1/experiments", std::string(17 << 20, ' '), kJson), 413,
              grpc::StatusCode::INVALID_ARGUMENT, "request body over 1048576 bytes");
}

TEST_F(RestGatewayTest, WatchStreamsNewlineDelimitedJson) {
  const Result r = http_->Get("/v1/experiments/42:watch");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(r->Header("content-type"), "application/x-ndjson");
  const std::vector<std::string> lines = Lines(r->body);
  ASSERT_EQ(lines.size(), 3u) << r->body;
  EXPECT_DOUBLE_EQ(Parse<v1::ExperimentEvent>(lines[0]).experiment().progress(), 0.5);
  EXPECT_EQ(Parse<v1::ExperimentEvent>(lines[2]).experiment().state(), v1::SUCCEEDED);
}

TEST_F(RestGatewayTest, WatchOfAnUnknownIdFailsWithItsCode) {
  ExpectError(http_->Get("/v1/experiments/5:watch"), 404, grpc::StatusCode::NOT_FOUND,
              "experiment not found");
}

TEST_F(RestGatewayTest, AnErrorMidStreamEndsWithAnErrorLine) {
  const Result r = http_->Get("/v1/experiments/13:watch");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  const std::vector<std::string> lines = Lines(r->body);
  ASSERT_EQ(lines.size(), 2u) << r->body;
  EXPECT_EQ(lines[1], R"({"error":{"code":10,"status":"ABORTED","message":"worker lost"}})");
}

TEST_F(RestGatewayTest, PlTraceBindsOptionalQueryFieldsAndMergesAsJson) {
  const Result nd = http_->Get("/v1/runs/9/pl?robot=3&fromS=10&to_s=20.5&stepS=0.5");
  ASSERT_TRUE(nd);
  ASSERT_EQ(nd->status, 200) << nd->body;
  const std::vector<std::string> lines = Lines(nd->body);
  ASSERT_EQ(lines.size(), 2u);
  const v1::PlTraceChunk first = Parse<v1::PlTraceChunk>(lines[0]);
  ASSERT_EQ(first.points_size(), 1);
  EXPECT_EQ(first.points(0).robot(), 3);
  EXPECT_DOUBLE_EQ(first.points(0).t_s(), 10);
  EXPECT_DOUBLE_EQ(first.points(0).pl(), 20.5);
  EXPECT_DOUBLE_EQ(first.points(0).tl_s(), 0.5);

  // Absent optional fields stay absent (the fake answers -1), robot 0 is present.
  const Result none = http_->Get("/v1/runs/9/pl?robot=0&format=json");
  ASSERT_TRUE(none);
  ASSERT_EQ(none->status, 200) << none->body;
  EXPECT_EQ(none->Header("content-type"), kJson);
  const v1::PlTraceChunk merged = Parse<v1::PlTraceChunk>(none->body);
  ASSERT_EQ(merged.points_size(), 3);
  EXPECT_EQ(merged.points(0).robot(), 0);
  EXPECT_DOUBLE_EQ(merged.points(0).t_s(), -1);
  EXPECT_EQ(merged.points(2).robot(), 2);
  EXPECT_EQ(merged.next_page_token(), "more");
  EXPECT_THAT(none->body, HasSubstr("\"nextPageToken\":\"more\""));
  // tl_s is optional: printed only where set.
  EXPECT_EQ(merged.points(1).has_tl_s(), false);

  ExpectError(http_->Get("/v1/runs/9/pl?format=xml"), 400, grpc::StatusCode::INVALID_ARGUMENT,
              "format");
  ExpectError(http_->Get("/v1/runs/10/pl?format=json"), 404, grpc::StatusCode::NOT_FOUND,
              "run not found");
}

TEST_F(RestGatewayTest, ExportTraceIsCsv) {
  const Result r = http_->Get("/v1/runs/9:export?kind=TRANSITIONS");
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(r->Header("content-type"), "text/csv");
  EXPECT_EQ(r->body, "robot,t_s,from,to\n0,0,0.5\n");
  // A failure mid-file cuts the response off rather than passing as a complete file.
  const Result cut = http_->Get("/v1/runs/13:export");
  ASSERT_TRUE(cut);
  EXPECT_EQ(cut->status, 200);
  EXPECT_FALSE(cut->complete);
}

TEST_F(RestGatewayTest, EnumsBindByNameOrNumber) {
  for (const char* q : {"/v1/experiments/1/pl-distribution?value=MEAN_REST_S&groupSize=4&"
                        "density=0.01&valueMin=0",
                        "/v1/experiments/1/pl-distribution?value=2&group_size=4&density=0.01&"
                        "value_min=0"}) {
    const Result r = http_->Get(q);
    ASSERT_TRUE(r);
    ASSERT_EQ(r->status, 200) << r->body;
    const v1::PlDistribution d = Parse<v1::PlDistribution>(r->body);
    EXPECT_EQ(d.runs(), 2);
    EXPECT_DOUBLE_EQ(d.time_edges_s(0), 0.01);
    EXPECT_DOUBLE_EQ(d.value_edges(0), 0);
    EXPECT_EQ(d.counts(0).counts(0), 4);
  }
  ExpectError(http_->Get("/v1/experiments/1/pl-distribution?value=MEDIAN"), 400,
              grpc::StatusCode::INVALID_ARGUMENT, "is not a Value; allowed");
}

TEST_F(RestGatewayTest, HealthzFollowsTheGrpcHealthService) {
  const Result ok = http_->Get("/healthz");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
  EXPECT_EQ(ok->body, R"({"status":"SERVING"})");
  server_->GetHealthCheckService()->SetServingStatus(false);
  const Result down = http_->Get("/healthz");
  ASSERT_TRUE(down);
  EXPECT_EQ(down->status, 503);
  EXPECT_EQ(down->body, R"({"status":"NOT_SERVING"})");
}

TEST_F(RestGatewayTest, AnUnreachableServerIs503) {
  server_->Shutdown(std::chrono::system_clock::now());
  server_.reset();
  ExpectError(http_->Get("/v1/experiments/42"), 503, grpc::StatusCode::UNAVAILABLE, "");
  const Result health = http_->Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 503);
}

TEST_F(RestGatewayTest, ShutdownEndsOpenStreams) {
  std::atomic<bool> got_response{false};
  std::thread watcher([&] {
    const Result r = http_->Get("/v1/experiments/77:watch");
    got_response = r && r->status == 200 && !r->body.empty();
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto start = std::chrono::steady_clock::now();
  gateway_->Shutdown();
  watcher.join();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(3));
  EXPECT_TRUE(got_response);
  gateway_->Shutdown();  // idempotent
}

// --- Bounded requests (issue 10, "Bounded resources") ---

// A valid JSON body of `bytes` bytes: a spec whose name is long.
std::string BigSubmitBody(size_t bytes) {
  const std::string head = R"({"spec": {"name": ")";
  const std::string tail = R"("}})";
  return head + std::string(bytes - head.size() - tail.size(), 'a') + tail;
}

TEST_F(RestGatewayTest, ATenMegabyteBodyIs413NotGrpcsResourceExhausted) {
  const int before = experiments_.submits.load();
  const Result r = http_->Post("/v1/experiments", BigSubmitBody(10 << 20), kJson);
  ExpectError(r, 413, grpc::StatusCode::INVALID_ARGUMENT, "request body over 1048576 bytes");
  EXPECT_THAT(r->body, Not(HasSubstr("larger than max")));
  EXPECT_EQ(experiments_.submits.load(), before);
  // Just under the limit is served.
  const Result ok = http_->Post("/v1/experiments", BigSubmitBody((1 << 20) - 64), kJson);
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200) << ok->body.substr(0, 300);
}

class RestGatewaySmallBodyTest : public RestGatewayTest {
 protected:
  RestGatewayOptions Options() override {
    RestGatewayOptions o;
    o.max_body_bytes = 16 << 10;
    return o;
  }
};

TEST_F(RestGatewaySmallBodyTest, ABodyWhoseEncodingIsOverTheLimitIs413) {
  // 4096 zeros are 8 kB of JSON but 32 kB as packed doubles: over the 16 kB the gRPC server takes.
  std::string body = R"({"spec": {"name": "x", "foraging": {"densities": [)";
  for (int i = 0; i < 4096; ++i) body += i == 0 ? "0" : ",0";
  body += "]}}}";
  ASSERT_LT(body.size(), 16u << 10);
  ExpectError(http_->Post("/v1/experiments", body, kJson), 413, grpc::StatusCode::INVALID_ARGUMENT,
              "request over 16384 bytes once encoded");
  EXPECT_EQ(experiments_.submits.load(), 0);
}

TEST_F(RestGatewayTest, StrictJsonRefusesWhatProtobufWouldAcceptNamingThePosition) {
  const int before = experiments_.submits.load();
  struct Case {
    std::string body;
    std::string message;
  };
  const std::vector<Case> cases = {
      {R"({"spec": {"name": "a", "seed": 1,}})", "line 1, column 34 (byte 33): trailing comma"},
      {"{\"spec\": {\"name\": \"a\",\n  \"foraging\": {\"groupSizes\": [1, 2,]}}}",
       "line 2, column 36 (byte 58): trailing comma"},
      {R"({"spec": {'name': "a"}})", "line 1, column 11 (byte 10): single quotes"},
      {R"({"spec": {"name": 'a'}})", "single quotes"},
      {R"({"spec": {name: "a"}})", "line 1, column 11 (byte 10): object keys must be double-quoted"},
      {R"({"spec": {"name": "a", "seed": 1, "seed": 2}})",
       "line 1, column 35 (byte 34): duplicate key \\\"seed\\\""},
      {"{\"spec\": {\"name\": \"a\xff\"}}", "invalid UTF-8"},
      {R"({"spec": {"name": "\udc00"}})", "lone surrogate"},
      {R"({"spec": {"name": "a"}} x)", "must not be followed by other values"},
      {std::string(40, '[') + std::string(40, ']'), "nested deeper than 32 levels"},
  };
  for (const Case& c : cases) {
    const Result r = http_->Post("/v1/experiments", c.body, kJson);
    ExpectError(r, 400, grpc::StatusCode::INVALID_ARGUMENT, c.message);
    EXPECT_THAT(r->body, HasSubstr("invalid JSON body at line")) << c.body;
  }
  // An array longer than 4096 elements is refused before it is parsed into the request.
  std::string long_array = R"({"spec": {"name": "a", "foraging": {"groupSizes": [)";
  for (int i = 0; i < 5000; ++i) long_array += i == 0 ? "1" : ",1";
  long_array += "]}}}";
  ExpectError(http_->Post("/v1/experiments", long_array, kJson), 400,
              grpc::StatusCode::INVALID_ARGUMENT, "array longer than 4096 elements");
  EXPECT_EQ(experiments_.submits.load(), before) << "a bad body reached the service";
}

TEST_F(RestGatewayTest, InvalidUtf8InAQueryParameterIs400NamingItAndTheBodyIsValidJson) {
  const Result r = http_->Get("/v1/experiments?pageToken=%ff");
  ExpectError(r, 400, grpc::StatusCode::INVALID_ARGUMENT,
              "query parameter \\\"pageToken\\\": not valid UTF-8");
  // A name that is not UTF-8 is echoed in the message: replaced, so the body stays JSON.
  const Result name = http_->Get("/v1/experiments?bad%ffname=1");
  ExpectError(name, 400, grpc::StatusCode::INVALID_ARGUMENT, "no field");
  google::protobuf::Struct parsed;
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(name->body, &parsed).ok()) << name->body;
  EXPECT_THAT(parsed.fields().at("message").string_value(), HasSubstr("bad\xEF\xBF\xBDname"));
}

TEST_F(RestGatewayTest, MutationsTakeOnlyJsonBodies) {
  const int before = experiments_.submits.load();
  for (const char* type : {"text/plain", "application/x-www-form-urlencoded",
                           "multipart/form-data; boundary=x", "application/jsonx"}) {
    const Result r = http_->Post("/v1/experiments", R"({"spec": {"name": "p"}})", type);
    ExpectError(r, 415, grpc::StatusCode::INVALID_ARGUMENT, "must be Content-Type: application/json");
    EXPECT_THAT(r->body, HasSubstr(type));
  }
  // A body without any Content-Type, and a bodiless cancel with a wrong one.
  ExpectError(http_->Post("/v1/experiments", R"({"spec": {"name": "p"}})", ""), 415,
              grpc::StatusCode::INVALID_ARGUMENT, "got none");
  ExpectError(http_->Post("/v1/experiments/42:cancel", "", "text/plain"), 415,
              grpc::StatusCode::INVALID_ARGUMENT, "text/plain");
  EXPECT_EQ(experiments_.submits.load(), before);
  // A bodiless POST without a type (curl -X POST) is still fine.
  const Result bare = http_->PostBare("/v1/experiments/42:cancel");
  ASSERT_TRUE(bare);
  EXPECT_EQ(bare->status, 200) << bare->body;
}

Result FetchWith(int port, test_http::HttpRequest request) { return test_http::Fetch(port, request); }

TEST_F(RestGatewayTest, HostAndOriginMustBeAllowed) {
  const int port = gateway_->port();
  const int before = experiments_.submits.load();
  test_http::HttpRequest submit{"POST", "/v1/experiments", R"({"spec": {"name": "h"}})", kJson};
  // DNS rebinding: the page's own name arrives as Host.
  submit.host = "evil.example:8080";
  ExpectError(FetchWith(port, submit), 403, grpc::StatusCode::PERMISSION_DENIED,
              "Host \\\"evil.example\\\" is not allowed");
  test_http::HttpRequest cancel{"POST", "/v1/experiments/42:cancel", "", ""};
  cancel.host = "evil.example";
  ExpectError(FetchWith(port, cancel), 403, grpc::StatusCode::PERMISSION_DENIED, "evil.example");
  submit.host = "";
  ExpectError(FetchWith(port, submit), 403, grpc::StatusCode::PERMISSION_DENIED,
              "a Host header is required");
  // A cross-site page: its Origin.
  submit.host = "127.0.0.1:8080";
  submit.headers = {{"Origin", "http://evil.example"}};
  ExpectError(FetchWith(port, submit), 403, grpc::StatusCode::PERMISSION_DENIED,
              "Origin \\\"http://evil.example\\\" is not allowed");
  submit.headers = {{"Origin", "null"}};
  ExpectError(FetchWith(port, submit), 403, grpc::StatusCode::PERMISSION_DENIED, "null");
  EXPECT_EQ(experiments_.submits.load(), before);
  // Loopback names in any spelling, with an allowed Origin that gets the CORS answer.
  for (const char* host : {"localhost", "LOCALHOST:1", "127.0.0.1", "[::1]:8080"}) {
    test_http::HttpRequest get{"GET", "/v1/experiments/42", "", ""};
    get.host = host;
    get.headers = {{"Origin", "http://localhost:3000"}};
    const Result r = FetchWith(port, get);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << host << ": " << r->body;
    EXPECT_EQ(r->Header("access-control-allow-origin"), "http://localhost:3000");
    EXPECT_EQ(r->Header("vary"), "Origin");
  }
}

TEST_F(RestGatewayTest, CorsPreflightIsAnsweredForAllowedOriginsOnly) {
  const int port = gateway_->port();
  test_http::HttpRequest preflight{"OPTIONS", "/v1/experiments", "", ""};
  preflight.content_length = false;
  preflight.headers = {{"Origin", "http://localhost:3000"},
                       {"Access-Control-Request-Method", "POST"},
                       {"Access-Control-Request-Headers", "content-type"}};
  const Result ok = FetchWith(port, preflight);
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 204) << ok->body;
  EXPECT_EQ(ok->Header("access-control-allow-origin"), "http://localhost:3000");
  EXPECT_THAT(ok->Header("access-control-allow-methods"), HasSubstr("POST"));
  EXPECT_THAT(ok->Header("access-control-allow-headers"), HasSubstr("Content-Type"));
  EXPECT_EQ(ok->Header("access-control-max-age"), "600");
  preflight.headers[0].second = "https://evil.example";
  const Result refused = FetchWith(port, preflight);
  ExpectError(refused, 403, grpc::StatusCode::PERMISSION_DENIED, "evil.example");
  EXPECT_EQ(refused->Header("access-control-allow-origin"), "");
}

class RestGatewayAllowedHostTest : public RestGatewayTest {
 protected:
  RestGatewayOptions Options() override {
    RestGatewayOptions o;
    o.allowed_hosts = {"Dolsim.Lab"};
    return o;
  }
};

TEST_F(RestGatewayAllowedHostTest, TheAllowListExtendsTheLoopbackNames) {
  test_http::HttpRequest get{"GET", "/v1/experiments/42", "", ""};
  get.host = "dolsim.lab:8080";
  get.headers = {{"Origin", "https://dolsim.lab"}};
  const Result r = FetchWith(gateway_->port(), get);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  get.host = "other.lab";
  EXPECT_EQ(FetchWith(gateway_->port(), get)->status, 403);
}

// Slow clients (slowloris) against a gateway with few threads and short deadlines.
class RestGatewaySlowClientTest : public RestGatewayTest {
 protected:
  RestGatewayOptions Options() override {
    RestGatewayOptions o;
    o.threads = 4;
    o.max_open_streams = 2;
    o.header_timeout = std::chrono::milliseconds(600);
    o.idle_timeout = std::chrono::milliseconds(400);
    o.max_waiting_connections = 64;
    return o;
  }

  static int Connect(int port) { return test_http::ConnectLoopback(port, 3); }
  static bool SendAll(int fd, const std::string& s) {
    return send(fd, s.data(), s.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(s.size());
  }
  // Reads until `until` appears in what arrived, EOF or the socket's timeout.
  static std::string ReadUntil(int fd, const std::string& until) {
    std::string got;
    char buf[4096];
    while (got.find(until) == std::string::npos) {
      const ssize_t n = recv(fd, buf, sizeof buf, 0);
      if (n <= 0) break;
      got.append(buf, static_cast<size_t>(n));
    }
    return got;
  }
};

TEST_F(RestGatewaySlowClientTest, SlowHeadersHoldNoThreadSoHealthzStaysFast) {
  const int port = gateway_->port();
  // Twelve connections (three times the threads) each send part of a header and then dribble.
  std::vector<int> slow;
  for (int i = 0; i < 12; ++i) {
    const int fd = Connect(port);
    ASSERT_GE(fd, 0);
    ASSERT_TRUE(SendAll(fd, "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n"));
    slow.push_back(fd);
  }
  for (int round = 0; round < 3; ++round) {
    for (int fd : slow) SendAll(fd, "X-Slow: 1\r\n");
    const auto start = std::chrono::steady_clock::now();
    const Result r = http_->Get("/healthz");
    const auto took = std::chrono::steady_clock::now() - start;
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << r->body;
    EXPECT_LT(took, std::chrono::milliseconds(300)) << "round " << round;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  // The header deadline (600 ms from the connection) has passed: each got 408 and was closed.
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  for (int fd : slow) {
    const std::string got = ReadUntil(fd, "\r\n\r\n");
    EXPECT_THAT(got, StartsWith("HTTP/1.1 408 ")) << got;
    close(fd);
  }
}

TEST_F(RestGatewaySlowClientTest, KeepAliveAndPipelinedRequestsAreServedThenIdleOnesClose) {
  const int fd = Connect(gateway_->port());
  ASSERT_GE(fd, 0);
  const std::string get = "GET /v1/experiments/42 HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
  const std::string post =
      "POST /v1/experiments HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
      "Content-Length: 21\r\n\r\n{\"spec\":{\"name\":\"k\"}}";
  // Two requests in one write (pipelined), then a third after the answers.
  ASSERT_TRUE(SendAll(fd, get + post));
  std::string got = ReadUntil(fd, "\"name\":\"k\"");
  EXPECT_THAT(got, StartsWith("HTTP/1.1 200 "));
  EXPECT_THAT(got, HasSubstr("\"runsTotal\":120"));
  EXPECT_THAT(got, HasSubstr("\"name\":\"k\""));
  ASSERT_TRUE(SendAll(fd, get));
  got = ReadUntil(fd, "\"runsTotal\":120");
  EXPECT_THAT(got, StartsWith("HTTP/1.1 200 "));
  // Idle longer than the idle timeout: closed (EOF) without an answer.
  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  char c;
  EXPECT_EQ(recv(fd, &c, 1, 0), 0);
  close(fd);
}

TEST(RestGatewayStartTest, RefusesBadListenAddresses) {
  auto channel = grpc::CreateChannel("127.0.0.1:1", grpc::InsecureChannelCredentials());
  EXPECT_EQ(RestGateway::Start(channel, "no-port").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(RestGateway::Start(channel, "127.0.0.1:99999").status().code(),
            absl::StatusCode::kInvalidArgument);
  absl::StatusOr<std::unique_ptr<RestGateway>> first = RestGateway::Start(channel, "127.0.0.1:0");
  ASSERT_TRUE(first.ok()) << first.status();
  const std::string taken = "127.0.0.1:" + std::to_string((*first)->port());
  EXPECT_EQ(RestGateway::Start(channel, taken).status().code(), absl::StatusCode::kUnavailable);
}

}  // namespace
}  // namespace dolsim::rest

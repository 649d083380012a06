// Bounded resources (issue 10): the real dolsimd against slow, large, hostile and numerous
// requests. Each finding of the issue is reproduced here; each test takes seconds.
#include <arpa/inet.h>
#include <dirent.h>
#include <gmock/gmock.h>

#include "tests/e2e/e2e_util.h"
#include "tests/rest/raw_http_client.h"

namespace dolsim::e2e {
namespace {

using ::testing::HasSubstr;

bool SendText(int fd, const std::string& s) {
  return send(fd, s.data(), s.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(s.size());
}

// The open descriptors of process `pid` whose target contains `part`.
int OpenFdsTo(pid_t pid, const std::string& part) {
  const std::string dir = "/proc/" + std::to_string(pid) + "/fd";
  int n = 0;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    std::error_code link_ec;
    const fs::path target = fs::read_symlink(entry.path(), link_ec);
    if (!link_ec && target.string().find(part) != std::string::npos) ++n;
  }
  return n;
}

// A field of /proc/PID/status in kB (VmHWM, VmRSS, Threads), -1 if absent.
int64_t ProcStatus(pid_t pid, const std::string& field) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(field + ":", 0) == 0) return std::strtoll(line.c_str() + field.size() + 1, nullptr, 10);
  }
  return -1;
}

class LimitsTest : public DolsimdTest {
 protected:
  ServerOptions Options() override {
    ServerOptions o = DolsimdTest::Options();
    o.workers = 0;  // experiments stay QUEUED: watches stay open, nothing runs
    o.extra_args = ExtraArgs();
    return o;
  }
  virtual std::vector<std::string> ExtraArgs() { return {"--http-header-timeout-s", "2"}; }

  int64_t SubmitQueued(const std::string& name = "held") {
    SpecBuilder spec;
    spec.name = name;
    v1::Experiment e;
    const grpc::Status s = rpc_.Submit(spec.Proto(), "", &e);
    EXPECT_TRUE(s.ok()) << Describe(s);
    return e.id();
  }
  int ExperimentCount() {
    v1::ListExperimentsRequest req;
    v1::ListExperimentsResponse resp;
    const grpc::Status s = rpc_.experiments->ListExperiments(Ctx().get(), req, &resp);
    EXPECT_TRUE(s.ok()) << Describe(s);
    return resp.experiments_size();
  }
};

// Issue: 140 connections sending one header line every 2-4 s made REST unavailable, /healthz
// included. Now they wait in the gateway's lobby without a thread, and time out after the header
// deadline (2 s here) with 408.
TEST_F(LimitsTest, SlowlorisDoesNotStarveHealthz) {
  const int port = server_.http_port();
  std::vector<int> slow;
  for (int i = 0; i < 140; ++i) {
    const int fd = rest::test_http::ConnectLoopback(port, 5);
    ASSERT_GE(fd, 0) << "connection " << i;
    ASSERT_TRUE(SendText(fd, "GET /v1/experiments HTTP/1.1\r\nHost: 127.0.0.1\r\n"));
    slow.push_back(fd);
  }
  std::vector<double> ms;
  const auto start = Clock::now();
  int round = 0;
  while (Clock::now() - start < std::chrono::milliseconds(1500)) {
    if (round++ % 5 == 0) {
      for (int fd : slow) SendText(fd, "X-Slow: " + std::to_string(round) + "\r\n");
    }
    const auto t0 = Clock::now();
    const std::optional<HttpResponse> r = http().Get("/healthz");
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    ASSERT_TRUE(r) << "no /healthz answer with 140 slow connections open";
    EXPECT_EQ(r->status, 200) << r->body;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::sort(ms.begin(), ms.end());
  std::printf("healthz with 140 slow connections: %zu calls, median %.2f ms, max %.2f ms\n",
              ms.size(), ms[ms.size() / 2], ms.back());
  // The < 100 ms figure is the load bench's; on a shared CI machine a second is the bound here.
  EXPECT_LT(ms.back(), 1000.0);
  // Past the 2 s header deadline every slow connection got 408 and was closed.
  std::this_thread::sleep_for(std::chrono::milliseconds(900));
  int answered_408 = 0;
  for (int fd : slow) {
    std::string got;
    char buf[512];
    for (ssize_t n; (n = recv(fd, buf, sizeof buf, 0)) > 0;) got.append(buf, static_cast<size_t>(n));
    if (got.rfind("HTTP/1.1 408 ", 0) == 0) ++answered_408;
    close(fd);
  }
  EXPECT_EQ(answered_408, 140);
}

// Issue: a 10 MB body gave 429 with gRPC's "larger than max" text.
TEST_F(LimitsTest, ATenMegabyteBodyIs413AndStoresNothing) {
  const std::string head = R"({"spec": {"name": ")";
  const std::string body = head + std::string((10 << 20) - head.size() - 4, 'a') + R"("}})";
  const std::optional<HttpResponse> r = http().Post("/v1/experiments", body, "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 413) << Tail(r->body, 300);
  EXPECT_THAT(ErrorMessage(*r), HasSubstr("request body over 1048576 bytes"));
  EXPECT_EQ(ExperimentCount(), 0);
}

// Issue: a 4 MB gRPC submit with 4 M repeated policies peaked at 528 MB (six: 2.65 GB).
TEST_F(LimitsTest, HugeRepeatedFieldsAreRefusedBeforeAnyExpansion) {
  v1::SubmitExperimentRequest req;
  *req.mutable_spec() = SpecBuilder().Proto();
  for (int i = 0; i < 4'000'000; ++i) req.mutable_spec()->mutable_foraging()->add_policies(v1::LI);
  v1::Experiment out;
  grpc::Status s = rpc_.experiments->SubmitExperiment(Ctx().get(), req, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << Describe(s);
  EXPECT_THAT(s.error_message(), HasSubstr("larger than max"));
  // Under the message limit (1 MiB): counted before validation or expansion.
  req.mutable_spec()->mutable_foraging()->mutable_policies()->Truncate(1'000'000);
  s = rpc_.experiments->SubmitExperiment(Ctx().get(), req, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  EXPECT_THAT(s.error_message(),
              HasSubstr("spec.foraging.policies: 1000000 elements; at most 4096 are allowed"));
  EXPECT_EQ(ExperimentCount(), 0);
  const int64_t peak_kb = ProcStatus(server_.pid(), "VmHWM");
  std::printf("dolsimd peak RSS after the huge submits: %lld kB\n", static_cast<long long>(peak_kb));
  EXPECT_LT(peak_kb, 200 * 1024) << "peak RSS";
}

// Issue: ?pageToken=%ff gave 500 with an empty message; a 400 body echoed invalid bytes.
TEST_F(LimitsTest, InvalidUtf8InAQueryParameterIs400NamingIt) {
  std::optional<HttpResponse> r = http().Get("/v1/experiments?pageToken=%ff");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
  EXPECT_THAT(ErrorMessage(*r), HasSubstr("query parameter \"pageToken\": not valid UTF-8"));
  r = http().Get("/v1/experiments?page%ffSize=1");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
  EXPECT_TRUE(ParseObject(r->body).has_value()) << "not JSON: " << r->body;
}

// Issue: the same invalid UTF-8 sent directly over gRPC gave INTERNAL with no message (the
// generated code refuses the request before any handler runs; request_parse_errors.h).
TEST_F(LimitsTest, InvalidUtf8OverGrpcIsInvalidArgumentNamingTheField) {
  v1::ListExperimentsRequest list;
  list.set_page_token("\xff\xfe");  // proto3 serializes it (and logs); the server must refuse it
  v1::ListExperimentsResponse listed;
  grpc::Status s = rpc_.experiments->ListExperiments(Ctx().get(), list, &listed);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  EXPECT_THAT(s.error_message(),
              HasSubstr("field dolsim.v1.ListExperimentsRequest.page_token is not valid UTF-8"));
  // Nested, in a submission: nothing is stored.
  v1::SubmitExperimentRequest submit;
  *submit.mutable_spec() = SpecBuilder().Proto();
  submit.mutable_spec()->set_name("bad \xc3\x28 name");
  v1::Experiment e;
  s = rpc_.experiments->SubmitExperiment(Ctx().get(), submit, &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  EXPECT_THAT(s.error_message(), HasSubstr("field dolsim.v1.ExperimentSpec.name is not valid UTF-8"));
  EXPECT_EQ(ExperimentCount(), 0);
  // A streaming method too, and valid calls are unchanged afterwards.
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(15));
  v1::GetPlTraceRequest pl;
  pl.set_run_id(1);
  pl.set_page_token("\x80");
  std::unique_ptr<grpc::ClientReader<v1::PlTraceChunk>> reader = rpc_.traces->GetPlTrace(&ctx, pl);
  v1::PlTraceChunk chunk;
  EXPECT_FALSE(reader->Read(&chunk));
  s = reader->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  EXPECT_THAT(s.error_message(), HasSubstr("page_token is not valid UTF-8"));
  list.set_page_token("");
  s = rpc_.experiments->ListExperiments(Ctx().get(), list, &listed);
  EXPECT_TRUE(s.ok()) << Describe(s);
}

// Issue: trailing commas, single quotes, unquoted and duplicate keys were accepted and stored.
TEST_F(LimitsTest, LenientJsonIsRefusedAndNothingIsStored) {
  const std::string spec = SpecBuilder().Json();
  const std::vector<std::string> bodies = {
      R"({"spec": )" + spec.substr(0, spec.size() - 1) + ",}}",
      R"({"spec": )" + spec + R"(, "requestId": 'x'})",
      R"({spec: )" + spec + "}",
      R"({"spec": )" + spec + R"(, "spec": )" + spec + "}",
  };
  for (const std::string& body : bodies) {
    const std::optional<HttpResponse> r = http().Post("/v1/experiments", body, "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << body << "\n" << r->body;
    EXPECT_THAT(ErrorMessage(*r), HasSubstr("invalid JSON body at line 1, column ")) << body;
  }
  EXPECT_EQ(ExperimentCount(), 0);
  // The same file through `dolsim sim` is exit code 2, with the position.
  const ProcessResult sim = RunCli({"sim", SpecFile("lenient.json", spec.substr(0, spec.size() - 1) + ",}"),
                                    "--db", dir_.File("local.db")});
  EXPECT_EQ(sim.exit_code, kExitBadInput) << sim.Describe();
  EXPECT_THAT(sim.err + sim.out, HasSubstr("trailing comma")) << sim.Describe();
}

// Issue: a page in a local browser could POST /v1/experiments as text/plain, or cancel with
// Host: evil.example.
TEST_F(LimitsTest, BrowserPagesCannotSubmitOrCancel) {
  const int64_t id = SubmitQueued();
  const int port = server_.http_port();
  rest::test_http::HttpRequest plain{"POST", "/v1/experiments",
                                     R"({"spec": )" + SpecBuilder().Json() + "}", "text/plain"};
  plain.headers = {{"Origin", "http://127.0.0.1:" + std::to_string(port)}};
  std::optional<HttpResponse> r = rest::test_http::Fetch(port, plain);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 415) << r->body;
  rest::test_http::HttpRequest cancel{"POST", "/v1/experiments/" + std::to_string(id) + ":cancel",
                                      "", ""};
  cancel.host = "evil.example";
  r = rest::test_http::Fetch(port, cancel);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403) << r->body;
  cancel.host = "127.0.0.1";
  cancel.headers = {{"Origin", "http://evil.example"}};
  r = rest::test_http::Fetch(port, cancel);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403) << r->body;
  // The preflight a page would need is refused for that origin.
  rest::test_http::HttpRequest preflight{"OPTIONS", cancel.target, "", ""};
  preflight.content_length = false;
  preflight.headers = {{"Origin", "http://evil.example"}, {"Access-Control-Request-Method", "POST"}};
  r = rest::test_http::Fetch(port, preflight);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403);
  EXPECT_EQ(r->Header("access-control-allow-origin"), "");
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Get(id, &e).ok());
  EXPECT_EQ(e.state(), v1::QUEUED) << "the experiment was cancelled";
  EXPECT_EQ(ExperimentCount(), 1);
}

class WatchLimitsTest : public LimitsTest {
 protected:
  std::vector<std::string> ExtraArgs() override {
    return {"--max-watch-streams-per-client", "3", "--max-db-readers", "4"};
  }
};

struct OpenWatch {
  std::unique_ptr<grpc::ClientContext> ctx;
  std::unique_ptr<grpc::ClientReader<v1::ExperimentEvent>> reader;
  v1::ExperimentEvent first;
  bool got_first = false;
};

OpenWatch StartWatch(v1::ExperimentService::Stub& stub, int64_t id) {
  OpenWatch w;
  w.ctx = Ctx(60);
  v1::WatchExperimentRequest req;
  req.set_id(id);
  w.reader = stub.WatchExperiment(w.ctx.get(), req);
  w.got_first = w.reader->Read(&w.first);
  return w;
}

TEST_F(WatchLimitsTest, WatchStreamsAreCappedPerClient) {
  const int64_t id = SubmitQueued();
  std::vector<OpenWatch> open;
  for (int i = 0; i < 3; ++i) {
    open.push_back(StartWatch(*rpc_.experiments, id));
    ASSERT_TRUE(open.back().got_first) << "watch " << i;
  }
  OpenWatch fourth = StartWatch(*rpc_.experiments, id);
  EXPECT_FALSE(fourth.got_first);
  grpc::Status s = fourth.reader->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << Describe(s);
  EXPECT_THAT(s.error_message(), HasSubstr("--max-watch-streams-per-client"));
  // Closing one frees its place.
  open.back().ctx->TryCancel();
  (void)open.back().reader->Finish();
  open.pop_back();
  bool reopened = false;
  for (int attempt = 0; attempt < 50 && !reopened; ++attempt) {
    OpenWatch again = StartWatch(*rpc_.experiments, id);
    if (again.got_first) {
      open.push_back(std::move(again));
      reopened = true;
    } else {
      (void)again.reader->Finish();
      std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the server notices the cancel
    }
  }
  EXPECT_TRUE(reopened);
  // The REST gateway passes on its client's address: the same host, so the same quota (429).
  const std::optional<HttpResponse> r = rest::test_http::Fetch(
      server_.http_port(), {"GET", "/v1/experiments/" + std::to_string(id) + ":watch", "", ""});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 429) << r->body;
  EXPECT_THAT(r->body, HasSubstr("--max-watch-streams-per-client"));
  for (OpenWatch& w : open) w.ctx->TryCancel();
  for (OpenWatch& w : open) (void)w.reader->Finish();
}

class TotalWatchLimitTest : public LimitsTest {
 protected:
  std::vector<std::string> ExtraArgs() override { return {"--max-watch-streams", "2"}; }
};

TEST_F(TotalWatchLimitTest, WatchStreamsAreCappedInAll) {
  const int64_t id = SubmitQueued();
  OpenWatch a = StartWatch(*rpc_.experiments, id);
  OpenWatch b = StartWatch(*rpc_.experiments, id);
  ASSERT_TRUE(a.got_first && b.got_first);
  OpenWatch c = StartWatch(*rpc_.experiments, id);
  EXPECT_FALSE(c.got_first);
  const grpc::Status s = c.reader->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << Describe(s);
  EXPECT_THAT(s.error_message(), HasSubstr("2 WatchExperiment streams are open (dolsimd --max-watch-streams)"));
  for (OpenWatch* w : {&a, &b}) {
    w->ctx->TryCancel();
    (void)w->reader->Finish();
  }
}

class ManyWatchesTest : public LimitsTest {
 protected:
  std::vector<std::string> ExtraArgs() override { return {"--max-db-readers", "8"}; }
};

// Issue: after 1,000 Watch streams about 950 read-only descriptors stayed open at idle.
TEST_F(ManyWatchesTest, ReadConnectionsStayUnderTheCeiling) {
  const int64_t id = SubmitQueued();
  const std::string db_name = "dolsim.db";
  const int before = OpenFdsTo(server_.pid(), db_name);
  // 300 streams over 4 channels, opened at once; each reads its first event at the same time.
  std::vector<std::unique_ptr<v1::ExperimentService::Stub>> channels;
  for (int c = 0; c < 4; ++c) {
    grpc::ChannelArguments args;
    args.SetInt("dolsim.test.channel", c);  // distinct arguments: a connection each
    channels.push_back(v1::ExperimentService::NewStub(grpc::CreateCustomChannel(
        server_.grpc_address(), grpc::InsecureChannelCredentials(), args)));
  }
  const auto t_open = Clock::now();
  std::vector<OpenWatch> open(300);
  std::vector<std::thread> openers;
  for (int t = 0; t < 10; ++t) {
    openers.emplace_back([&, t] {
      for (int i = t; i < 300; i += 10) open[i] = StartWatch(*channels[i % 4], id);
    });
  }
  for (std::thread& t : openers) t.join();
  int started = 0;
  for (const OpenWatch& w : open) started += w.got_first ? 1 : 0;
  EXPECT_EQ(started, 300);
  const double open_s = std::chrono::duration<double>(Clock::now() - t_open).count();
  const int during = OpenFdsTo(server_.pid(), db_name);
  const int64_t threads = ProcStatus(server_.pid(), "Threads");
  std::this_thread::sleep_for(std::chrono::milliseconds(700));  // a heartbeat each
  const auto t_close = Clock::now();
  for (OpenWatch& w : open) w.ctx->TryCancel();
  for (OpenWatch& w : open) (void)w.reader->Finish();
  const double close_s = std::chrono::duration<double>(Clock::now() - t_close).count();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const int after = OpenFdsTo(server_.pid(), db_name);
  std::printf("database descriptors: %d before, %d with 300 watches (%lld threads), %d after; "
              "opened in %.2f s, closed in %.2f s\n",
              before, during, static_cast<long long>(threads), after, open_s, close_s);
  // The writer's files (db, WAL, shm) plus at most 8 readers with their db and WAL descriptors.
  EXPECT_LE(during, before + 2 * 8 + 2);
  EXPECT_LE(after, before + 2 * 8 + 2);
}

}  // namespace
}  // namespace dolsim::e2e

namespace dolsim::e2e {
namespace {

// --grpc-max-concurrent-streams: calls beyond it on one connection wait for a free stream (HTTP/2
// SETTINGS_MAX_CONCURRENT_STREAMS), while another connection is served.
class ConcurrentStreamsTest : public LimitsTest {
 protected:
  std::vector<std::string> ExtraArgs() override { return {"--grpc-max-concurrent-streams", "2"}; }
};

TEST_F(ConcurrentStreamsTest, CallsBeyondTheCapWaitForAStreamOfTheirConnection) {
  const int64_t id = SubmitQueued();
  OpenWatch a = StartWatch(*rpc_.experiments, id);
  OpenWatch b = StartWatch(*rpc_.experiments, id);
  ASSERT_TRUE(a.got_first);
  ASSERT_TRUE(b.got_first);
  // Both streams of this connection are held: a third call cannot start within its deadline.
  v1::Experiment e;
  v1::GetExperimentRequest get;
  get.set_id(id);
  grpc::Status s = rpc_.experiments->GetExperiment(Ctx(1.5).get(), get, &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << Describe(s);
  // Another connection (its own subchannel) is served at once.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  auto other = v1::ExperimentService::NewStub(
      grpc::CreateCustomChannel(address(), grpc::InsecureChannelCredentials(), args));
  s = other->GetExperiment(Ctx().get(), get, &e);
  EXPECT_TRUE(s.ok()) << Describe(s);
  // Closing one stream lets this connection's calls through again.
  a.ctx->TryCancel();
  (void)a.reader->Finish();
  s = rpc_.experiments->GetExperiment(Ctx().get(), get, &e);
  EXPECT_TRUE(s.ok()) << Describe(s);
  b.ctx->TryCancel();
  (void)b.reader->Finish();
}

}  // namespace
}  // namespace dolsim::e2e

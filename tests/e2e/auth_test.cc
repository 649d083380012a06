// Service-level tests of issue 10, item 4 (authentication and authorization): dolsimd
// --auth-tokens over gRPC, REST and the CLI; roles; owner-only cancel; open mode refused on a
// non-loopback address. TLS: tls_test.cc.
#include <gtest/gtest.h>

#include <signal.h>

#include <chrono>
#include <cstdlib>
#include <thread>

#include "dolsim/v1/analysis_service.grpc.pb.h"
#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

// Tokens and the file dolsimd reads (hashes from `dolsim admin hash-token`, checked below to be
// SHA-256: the test writes them with the CLI, so the file never holds a token).
constexpr char kReaderToken[] = "reader-token-0123456789";
constexpr char kAliceToken[] = "alice-token-0123456789";
constexpr char kBobToken[] = "bob-token-0123456789abc";
constexpr char kAdminToken[] = "admin-token-0123456789";

std::string HashLine(const std::string& token, const std::string& principal,
                     const std::string& role) {
  const ProcessResult r =
      RunCli({"admin", "hash-token", token, "--principal", principal, "--role", role}, 30);
  EXPECT_EQ(r.exit_code, kExitOk) << r.Describe();
  return r.out;
}

std::unique_ptr<grpc::ClientContext> AuthCtx(const std::string& token, double timeout_s = 15) {
  auto ctx = Ctx(timeout_s);
  if (!token.empty()) ctx->AddMetadata("authorization", "Bearer " + token);
  return ctx;
}

class AuthTest : public DolsimdTest {
 protected:
  ServerOptions Options() override {
    const std::string path = dir_.File("tokens");
    if (!fs::exists(path)) {
      std::string file = "# dolsimd tokens (test)\n";
      file += HashLine(kReaderToken, "rita", "reader");
      file += HashLine(kAliceToken, "alice", "submitter");
      file += HashLine(kBobToken, "bob", "submitter");
      file += "\n" + HashLine(kAdminToken, "root", "admin");
      WriteFile(path, file);
    }
    ServerOptions o = DolsimdTest::Options();
    o.workers = 0;  // nothing runs: experiments stay QUEUED, so cancel has something to do
    o.extra_args = {"--auth-tokens", path};
    return o;
  }

  grpc::Status Submit(const std::string& token, v1::Experiment* out,
                      const std::string& request_id = "") {
    v1::SubmitExperimentRequest req;
    *req.mutable_spec() = SpecBuilder().Proto();
    req.set_request_id(request_id);
    return rpc_.experiments->SubmitExperiment(AuthCtx(token).get(), req, out);
  }
  grpc::Status Get(const std::string& token, int64_t id, v1::Experiment* out) {
    v1::GetExperimentRequest req;
    req.set_id(id);
    return rpc_.experiments->GetExperiment(AuthCtx(token).get(), req, out);
  }
  grpc::Status Cancel(const std::string& token, int64_t id, v1::Experiment* out) {
    v1::CancelExperimentRequest req;
    req.set_id(id);
    return rpc_.experiments->CancelExperiment(AuthCtx(token).get(), req, out);
  }

  rest::test_http::HttpRequest Rest(const std::string& method, const std::string& target,
                              const std::string& token, const std::string& body = "") {
    rest::test_http::HttpRequest r;
    r.method = method;
    r.target = target;
    r.body = body;
    if (!token.empty()) r.headers.push_back({"Authorization", "Bearer " + token});
    return r;
  }
  std::optional<HttpResponse> Fetch(const rest::test_http::HttpRequest& r) {
    return rest::test_http::Fetch(server_.http_port(), r);
  }
};

TEST(AuthHashTokenTest, PrintsSha256AndRefusesShortTokens) {
  // SHA-256("0123456789abcdef"), as `printf %s 0123456789abcdef | sha256sum` gives it.
  const ProcessResult r = RunCli({"admin", "hash-token", "0123456789abcdef"}, 30);
  EXPECT_EQ(r.exit_code, kExitOk) << r.Describe();
  EXPECT_EQ(r.out, "sha256:9f9f5111f7b27a781f1f1ddde5ebc2dd2b796bfc7365c9c28b548e564176929f\n");

  const ProcessResult line = RunCli(
      {"admin", "hash-token", "0123456789abcdef", "--principal", "alice", "--role", "admin"}, 30);
  EXPECT_EQ(line.out,
            "sha256:9f9f5111f7b27a781f1f1ddde5ebc2dd2b796bfc7365c9c28b548e564176929f alice "
            "admin\n");

  const ProcessResult shorter = RunCli({"admin", "hash-token", "short"}, 30);
  EXPECT_EQ(shorter.exit_code, kExitBadInput) << shorter.Describe();
  EXPECT_NE(shorter.err.find("at least 16"), std::string::npos) << shorter.err;

  const ProcessResult role =
      RunCli({"admin", "hash-token", "0123456789abcdef", "--principal", "a", "--role", "root"}, 30);
  EXPECT_EQ(role.exit_code, kExitBadInput);
  EXPECT_NE(role.err.find("--role 'root' is not one of reader, submitter, admin"),
            std::string::npos)
      << role.err;

  // --generate: a fresh token (first line) and its line, which hashes back to it.
  const ProcessResult gen =
      RunCli({"admin", "hash-token", "--generate", "--principal", "p", "--role", "reader"}, 30);
  ASSERT_EQ(gen.exit_code, kExitOk) << gen.Describe();
  const std::vector<std::string> lines = Lines(gen.out);
  ASSERT_EQ(lines.size(), 2u) << gen.out;
  EXPECT_GE(lines[0].size(), 40u);
  const ProcessResult again = RunCli({"admin", "hash-token", lines[0]}, 30);
  EXPECT_EQ(lines[1], FirstLine(again.out) + " p reader");
}

TEST(AuthStartupTest, BadTokenFilesAndOpenModeOnNonLoopbackAreRefused) {
  TempDir dir;
  const std::string db = dir.File("d.db");
  const auto run = [&](std::vector<std::string> args) {
    std::vector<std::string> all = {"--db", db, "--workers", "0", "--http-listen", ""};
    all.insert(all.end(), args.begin(), args.end());
    return RunProcess(DolsimdPath(), all, 30);
  };
  // A token in the file instead of its hash: line and value named.
  WriteFile(dir.File("plain"), "# comment\nmy-secret-token alice admin\n");
  ProcessResult r = run({"--grpc-listen", "127.0.0.1:0", "--auth-tokens", dir.File("plain")});
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("line 2: hash 'my-secret-token' is not a SHA-256"), std::string::npos)
      << r.err;
  const std::string hash(64, 'a');
  WriteFile(dir.File("role"), hash + " alice writer\n");
  r = run({"--grpc-listen", "127.0.0.1:0", "--auth-tokens", dir.File("role")});
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("line 1: role 'writer' is not one of reader, submitter, admin"),
            std::string::npos)
      << r.err;
  WriteFile(dir.File("dup"), hash + " alice admin\nsha256:" + hash + " bob reader\n");
  r = run({"--grpc-listen", "127.0.0.1:0", "--auth-tokens", dir.File("dup")});
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("line 2: the hash"), std::string::npos) << r.err;
  r = run({"--grpc-listen", "127.0.0.1:0", "--auth-tokens", dir.File("missing")});
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("cannot read the token file"), std::string::npos) << r.err;

  // Open mode on every interface: refused, naming the flag and the way out; nothing created.
  r = run({"--grpc-listen", "0.0.0.0:0"});
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("--grpc-listen '0.0.0.0:0' is not a loopback address"), std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("--insecure-open"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(db));
  r = RunProcess(DolsimdPath(), {"--db", db, "--workers", "0", "--grpc-listen", "127.0.0.1:0",
                                 "--http-listen", "[::]:0"},
                 30);
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("--http-listen '[::]:0' is not a loopback address"), std::string::npos)
      << r.err;
  r = run({"--grpc-listen", ":0"});
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();

  // With --insecure-open it serves (and says so in its log).
  ServerOptions o;
  o.db = db;
  o.workers = 0;
  o.grpc_listen = "0.0.0.0:0";
  o.extra_args = {"--insecure-open"};
  Dolsimd server;
  std::string error;
  ASSERT_TRUE(server.Start(o, dir.path(), "open", &error)) << error;
  EXPECT_NE(server.Stderr().find("event=insecure_open"), std::string::npos);
  const std::string port = server.grpc_address().substr(server.grpc_address().rfind(':'));
  Clients c("127.0.0.1" + port);
  std::vector<v1::Experiment> all;
  EXPECT_TRUE(c.AllExperiments(&all).ok());
  c = Clients();
  EXPECT_TRUE(server.Terminate().exited);
}

TEST_F(AuthTest, GrpcRefusesMissingAndInvalidTokens) {
  v1::Experiment e;
  grpc::Status s = Get("", 1, &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << Describe(s);
  EXPECT_NE(s.error_message().find("authorization: Bearer"), std::string::npos);
  s = Get("not-a-token", 1, &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << Describe(s);
  EXPECT_EQ(s.error_message(), "the bearer token is not valid");
  {
    auto ctx = Ctx();
    ctx->AddMetadata("authorization", std::string("Basic ") + kAdminToken);
    v1::GetExperimentRequest req;
    req.set_id(1);
    s = rpc_.experiments->GetExperiment(ctx.get(), req, &e);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << Describe(s);
  }
  // Every service: a trace stream, Watch, the analysis service.
  {
    v1::GetPlTraceRequest req;
    req.set_run_id(1);
    auto ctx = Ctx();
    auto reader = rpc_.traces->GetPlTrace(ctx.get(), req);
    v1::PlTraceChunk chunk;
    while (reader->Read(&chunk)) {
    }
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  {
    v1::WatchExperimentRequest req;
    req.set_id(1);
    auto ctx = Ctx();
    auto reader = rpc_.experiments->WatchExperiment(ctx.get(), req);
    v1::ExperimentEvent event;
    while (reader->Read(&event)) {
    }
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  {
    auto analysis = v1::AnalysisService::NewStub(rpc_.channel);
    v1::FitEfficiencyModelRequest req;
    req.set_experiment_id(1);
    v1::EfficiencyModel model;
    EXPECT_EQ(analysis->FitEfficiencyModel(Ctx().get(), req, &model).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_EQ(analysis->FitEfficiencyModel(AuthCtx(kReaderToken).get(), req, &model).error_code(),
              grpc::StatusCode::NOT_FOUND);
  }
  // Health stays open: RestRefusesMissingTokensAndChecksRoles (/healthz asks grpc.health.v1).
}

TEST_F(AuthTest, RolesAndOwnerOnlyCancel) {
  v1::Experiment e;
  // A reader reads but cannot submit or cancel.
  grpc::Status s = Submit(kReaderToken, &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED) << Describe(s);
  EXPECT_EQ(s.error_message(),
            "principal 'rita' has role reader; SubmitExperiment needs submitter or above");

  v1::Experiment alices;
  ASSERT_TRUE(Submit(kAliceToken, &alices, "alice-1").ok());
  EXPECT_EQ(alices.owner(), "alice");
  v1::Experiment read;
  ASSERT_TRUE(Get(kReaderToken, alices.id(), &read).ok());
  EXPECT_EQ(read.owner(), "alice");
  EXPECT_EQ(read.state(), v1::QUEUED);

  // Bob and the reader may not cancel it; unknown ids stay NOT_FOUND.
  s = Cancel(kBobToken, alices.id(), &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED) << Describe(s);
  EXPECT_NE(s.error_message().find("owned by 'alice'; only its owner or an admin may cancel"),
            std::string::npos)
      << s.error_message();
  EXPECT_EQ(Cancel(kReaderToken, alices.id(), &e).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Cancel(kBobToken, 999, &e).error_code(), grpc::StatusCode::NOT_FOUND);
  ASSERT_TRUE(Get(kAdminToken, alices.id(), &read).ok());
  EXPECT_EQ(read.state(), v1::QUEUED);

  // Bob reusing Alice's request id does not get her experiment.
  s = Submit(kBobToken, &e, "alice-1");
  EXPECT_EQ(s.error_code(), grpc::StatusCode::ALREADY_EXISTS) << Describe(s);
  // Alice resubmitting does (idempotent).
  ASSERT_TRUE(Submit(kAliceToken, &e, "alice-1").ok());
  EXPECT_EQ(e.id(), alices.id());

  // The owner cancels her own.
  ASSERT_TRUE(Cancel(kAliceToken, alices.id(), &e).ok());
  EXPECT_EQ(e.state(), v1::CANCELLED);
  // An admin cancels anyone's.
  v1::Experiment bobs;
  ASSERT_TRUE(Submit(kBobToken, &bobs).ok());
  EXPECT_EQ(bobs.owner(), "bob");
  ASSERT_TRUE(Cancel(kAdminToken, bobs.id(), &e).ok()) << "admin cancel";
  EXPECT_EQ(e.state(), v1::CANCELLED);
  // An admin submits too; the queue quota is keyed by the principal (the log names it).
  v1::Experiment roots;
  ASSERT_TRUE(Submit(kAdminToken, &roots).ok());
  EXPECT_EQ(roots.owner(), "root");
}

TEST_F(AuthTest, RestRefusesMissingTokensAndChecksRoles) {
  // /healthz stays open.
  std::optional<HttpResponse> r = Fetch(Rest("GET", "/healthz", ""));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;

  r = Fetch(Rest("GET", "/v1/experiments", ""));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401) << r->body;
  EXPECT_EQ(r->Header("www-authenticate"), "Bearer");
  EXPECT_NE(r->body.find("\"status\":\"UNAUTHENTICATED\""), std::string::npos) << r->body;
  r = Fetch(Rest("GET", "/v1/experiments", "wrong-token"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401) << r->body;
  {
    rest::test_http::HttpRequest bad = Rest("GET", "/v1/experiments", "");
    bad.headers.push_back({"Authorization", "Bearer \x01\x02"});
    r = Fetch(bad);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 401) << r->body;
  }
  r = Fetch(Rest("GET", "/v1/experiments", kReaderToken));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;

  const std::string body = R"({"spec": )" + SpecBuilder().Json() + "}";
  r = Fetch(Rest("POST", "/v1/experiments", kReaderToken, body));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403) << r->body;
  EXPECT_NE(r->body.find("needs submitter"), std::string::npos) << r->body;

  r = Fetch(Rest("POST", "/v1/experiments", kAliceToken, body));
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  EXPECT_NE(r->body.find("\"owner\":\"alice\""), std::string::npos) << r->body;
  const std::optional<google::protobuf::Struct> created = ParseObject(r->body);
  ASSERT_TRUE(created);
  const std::string id = created->fields().at("id").string_value();  // int64 is a JSON string
  ASSERT_FALSE(id.empty()) << r->body;

  r = Fetch(Rest("POST", "/v1/experiments/" + id + ":cancel", kBobToken, "{}"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403) << r->body;
  r = Fetch(Rest("GET", "/v1/experiments/" + id, kBobToken));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_NE(r->body.find("\"state\":\"QUEUED\""), std::string::npos) << r->body;
  // The export archive is a read like the others: 401 without a token, 200 for a reader.
  r = Fetch(Rest("GET", "/v1/experiments/" + id + ":export", ""));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401) << r->body;
  r = Fetch(Rest("GET", "/v1/experiments/" + id + ":export", kReaderToken));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_EQ(r->Header("content-type"), "application/zip");
  EXPECT_TRUE(r->body.starts_with("PK")) << r->body.substr(0, 200);
  r = Fetch(Rest("POST", "/v1/experiments/" + id + ":cancel", kAliceToken, "{}"));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  EXPECT_NE(r->body.find("\"state\":\"CANCELLED\""), std::string::npos) << r->body;
}

TEST_F(AuthTest, CliTakesTokenOptionAndEnvironment) {
  v1::Experiment e;
  ASSERT_TRUE(Submit(kAliceToken, &e).ok());
  const std::string id = std::to_string(e.id());
  ProcessResult r = RunCli({"status", id, "--server", address()}, 30);
  EXPECT_EQ(r.exit_code, 1) << r.Describe();
  EXPECT_NE(r.err.find("UNAUTHENTICATED"), std::string::npos) << r.err;

  r = RunCli({"--token", kReaderToken, "status", id, "--server", address()}, 30);
  EXPECT_EQ(r.exit_code, kExitOk) << r.Describe();
  EXPECT_NE(r.out.find("owner      alice"), std::string::npos) << r.out;
  // After the subcommand too.
  r = RunCli({"cancel", id, "--server", address(), "--token", kBobToken}, 30);
  EXPECT_EQ(r.exit_code, 1) << r.Describe();
  EXPECT_NE(r.err.find("PERMISSION_DENIED"), std::string::npos) << r.err;

  // DOLSIM_TOKEN (this process's environment is the child's; restored after).
  ASSERT_EQ(setenv("DOLSIM_TOKEN", kAliceToken, 1), 0);
  r = RunCli({"cancel", id, "--server", address()}, 30);
  unsetenv("DOLSIM_TOKEN");
  EXPECT_EQ(r.exit_code, kExitOk) << r.Describe();
  ASSERT_TRUE(Get(kReaderToken, e.id(), &e).ok());
  EXPECT_EQ(e.state(), v1::CANCELLED);

  // A token that cannot be sent is bad input, before any call.
  r = RunCli({"--token", "two words", "list", "--server", address()}, 30);
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("--token"), std::string::npos) << r.err;
}

// Token-file reload (docs/security.md, "Changing the tokens"): SIGHUP reads the file at once; a
// removed token is refused by the next call, a new one accepted; a bad file keeps the old tokens;
// a changed file is read without a signal too (mtime, within a second).
TEST_F(AuthTest, TokenFileReloadsOnSighupAndWhenItChanges) {
  const std::string path = dir_.File("tokens");
  v1::Experiment e;
  ASSERT_TRUE(Submit(kBobToken, &e).ok());
  const int64_t id = e.id();
  constexpr char kCarolToken[] = "carol-token-0123456789";
  // Bob removed, Carol added; SIGHUP.
  WriteFile(path, HashLine(kAliceToken, "alice", "submitter") + HashLine(kCarolToken, "carol", "reader"));
  ASSERT_EQ(kill(server_.pid(), SIGHUP), 0);
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (server_.Stderr().find("event=auth_reloaded") == std::string::npos &&
         std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  grpc::Status s = Get(kBobToken, id, &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << Describe(s);
  EXPECT_TRUE(Get(kCarolToken, id, &e).ok());
  EXPECT_TRUE(Get(kAliceToken, id, &e).ok());
  std::optional<HttpResponse> r = Fetch(Rest("GET", "/v1/experiments/" + std::to_string(id), kBobToken));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401) << r->body;

  // A malformed file: the old tokens stay, the log says why.
  WriteFile(path, "carol-token-0123456789 carol reader\n");
  ASSERT_EQ(kill(server_.pid(), SIGHUP), 0);
  while (server_.Stderr().find("event=auth_reload_failed") == std::string::npos &&
         std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_NE(server_.Stderr().find("is not a SHA-256"), std::string::npos) << server_.Stderr();
  EXPECT_TRUE(Get(kCarolToken, id, &e).ok());

  // Changed again without a signal: Bob is back once the server has looked at the file.
  WriteFile(path, HashLine(kBobToken, "bob", "submitter"));
  bool bob_back = false;
  while (!bob_back && std::chrono::steady_clock::now() < until) {
    bob_back = Get(kBobToken, id, &e).ok();
    // (each refused try is a failure against this address: not too many of them)
    if (!bob_back) std::this_thread::sleep_for(std::chrono::milliseconds(400));
  }
  EXPECT_TRUE(bob_back);
  EXPECT_EQ(Get(kCarolToken, id, &e).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(server_.Terminate().exited) << "SIGHUP must not stop the server";
}

// An open Watch stream of a principal whose token is removed ends with UNAUTHENTICATED (before
// its next message), as its next call would; other streams go on.
TEST_F(AuthTest, WatchOfARemovedTokenEnds) {
  v1::Experiment e;
  ASSERT_TRUE(Submit(kAliceToken, &e).ok());  // stays QUEUED (no workers): the stream stays open
  v1::WatchExperimentRequest req;
  req.set_id(e.id());
  auto bob_ctx = AuthCtx(kBobToken, 30);
  auto bob = rpc_.experiments->WatchExperiment(bob_ctx.get(), req);
  auto rita_ctx = AuthCtx(kReaderToken, 30);
  auto rita = rpc_.experiments->WatchExperiment(rita_ctx.get(), req);
  v1::ExperimentEvent event;
  ASSERT_TRUE(bob->Read(&event));
  ASSERT_TRUE(rita->Read(&event));
  WriteFile(dir_.File("tokens"), HashLine(kReaderToken, "rita", "reader"));
  ASSERT_EQ(kill(server_.pid(), SIGHUP), 0);
  const auto start = std::chrono::steady_clock::now();
  while (bob->Read(&event)) {
  }
  const grpc::Status s = bob->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << Describe(s);
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(10));
  EXPECT_TRUE(rita->Read(&event)) << "the reader's stream goes on";
  rita_ctx->TryCancel();
  while (rita->Read(&event)) {
  }
  rita->Finish();
}

// Failed authentications per peer address (--auth-failure-burst, --auth-failure-rate): after
// the burst of wrong tokens the address is refused, even with a valid token, with
// RESOURCE_EXHAUSTED (REST 429), and let in again once its budget refilled. A missing token is
// not counted.
class AuthFailureLimitTest : public AuthTest {
 protected:
  ServerOptions Options() override {
    ServerOptions o = AuthTest::Options();
    o.extra_args.insert(o.extra_args.end(),
                        {"--auth-failure-burst", "3", "--auth-failure-rate", "2"});
    return o;
  }
};

TEST_F(AuthFailureLimitTest, WrongTokensFromOneAddressAreSlowedNotLockedOut) {
  v1::Experiment e;
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(Get("", 1, &e).error_code(), grpc::StatusCode::UNAUTHENTICATED) << "no token " << i;
  }
  EXPECT_EQ(Get(kReaderToken, 1, &e).error_code(), grpc::StatusCode::NOT_FOUND);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(Get("guess-" + std::to_string(i), 1, &e).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  grpc::Status s = Get(kReaderToken, 1, &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << Describe(s);
  EXPECT_NE(s.error_message().find("too many failed authentications"), std::string::npos)
      << s.error_message();
  std::optional<HttpResponse> r = Fetch(Rest("GET", "/v1/experiments", kReaderToken));
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 429) << r->body;
  EXPECT_NE(server_.Stderr().find("event=auth_failed"), std::string::npos);
  // Let in again within 1 / rate = 0.5 s of the last failure (allow for a loaded machine).
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (Get(kReaderToken, 1, &e).error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED &&
         std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_EQ(Get(kReaderToken, 1, &e).error_code(), grpc::StatusCode::NOT_FOUND);
}

// Tokens without TLS on a non-loopback address: refused unless --allow-plaintext-tokens.
TEST(AuthStartupTest, PlaintextTokensOnANonLoopbackAddressNeedTheFlag) {
  TempDir dir;
  const std::string db = dir.File("d.db");
  WriteFile(dir.File("tokens"), HashLine(kAliceToken, "alice", "admin"));
  ProcessResult r = RunProcess(DolsimdPath(),
                               {"--db", db, "--workers", "0", "--http-listen", "", "--grpc-listen",
                                "0.0.0.0:0", "--auth-tokens", dir.File("tokens")},
                               30);
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("--grpc-listen '0.0.0.0:0' is not a loopback address"), std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("--allow-plaintext-tokens"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(db));
  r = RunProcess(DolsimdPath(),
                 {"--db", db, "--workers", "0", "--grpc-listen", "127.0.0.1:0", "--http-listen",
                  "[::]:0", "--auth-tokens", dir.File("tokens")},
                 30);
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("--http-listen '[::]:0'"), std::string::npos) << r.err;

  ServerOptions o;
  o.db = db;
  o.workers = 0;
  o.grpc_listen = "0.0.0.0:0";
  o.extra_args = {"--auth-tokens", dir.File("tokens"), "--allow-plaintext-tokens"};
  Dolsimd server;
  std::string error;
  ASSERT_TRUE(server.Start(o, dir.path(), "plain", &error)) << error;
  EXPECT_NE(server.Stderr().find("event=plaintext_tokens"), std::string::npos);
  EXPECT_TRUE(server.Terminate().exited);
}

}  // namespace
}  // namespace dolsim::e2e

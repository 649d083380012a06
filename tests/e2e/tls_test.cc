// Service-level tests of issue 10, item 4 (TLS): dolsimd --tls-cert/--tls-key for gRPC and HTTPS,
// --tls-client-ca (mutual TLS), the CLI's --tls-ca/--tls-cert/--tls-key, tokens over TLS. The
// certificates are made at test time with the openssl command (EC P-256, valid one day); no key
// is checked in.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <openssl/err.h>
#include <openssl/ssl.h>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

// A CA, a server certificate for localhost / 127.0.0.1 and a client certificate, in `dir`.
struct TestPki {
  std::string ca, ca_key, server, server_key, client, client_key, other_ca;
  std::string error;  // "" when every openssl call worked

  explicit TestPki(const TempDir& dir) {
    ca = dir.File("ca.pem");
    ca_key = dir.File("ca.key");
    server = dir.File("server.pem");
    server_key = dir.File("server.key");
    client = dir.File("client.pem");
    client_key = dir.File("client.key");
    other_ca = dir.File("other-ca.pem");
    const std::string ext = dir.File("server.ext");
    WriteFile(ext, "subjectAltName=DNS:localhost,IP:127.0.0.1\n");
    const std::vector<std::string> ec = {"-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                                         "-nodes"};
    const auto req = [&](std::vector<std::string> args) {
      std::vector<std::string> all = {"req"};
      all.insert(all.end(), ec.begin(), ec.end());
      all.insert(all.end(), args.begin(), args.end());
      return Openssl(all);
    };
    const auto sign = [&](const std::string& csr, const std::string& out, bool with_ext) {
      std::vector<std::string> args = {"x509", "-req", "-in", csr, "-CA", ca, "-CAkey", ca_key,
                                       "-CAcreateserial", "-out", out, "-days", "1"};
      if (with_ext) {
        args.push_back("-extfile");
        args.push_back(ext);
      }
      return Openssl(args);
    };
    (void)(req({"-x509", "-keyout", ca_key, "-out", ca, "-days", "1", "-subj", "/CN=dolsim test CA"}) &&
           req({"-keyout", server_key, "-out", dir.File("server.csr"), "-subj", "/CN=localhost"}) &&
           sign(dir.File("server.csr"), server, true) &&
           req({"-keyout", client_key, "-out", dir.File("client.csr"), "-subj", "/CN=dolsim-client"}) &&
           sign(dir.File("client.csr"), client, false) &&
           req({"-x509", "-keyout", dir.File("other-ca.key"), "-out", other_ca, "-days", "1",
                "-subj", "/CN=another CA"}));
  }

  bool Openssl(const std::vector<std::string>& args) {
    const ProcessResult r = RunProcess("/usr/bin/openssl", args, 60);
    if (r.exit_code != 0) error = "openssl " + args[0] + ": " + r.Describe();
    return r.exit_code == 0;
  }
};

// One HTTPS exchange over OpenSSL: `raw` is sent as it is (one or more requests); returns
// everything the server sent until it closed, or nullopt when the TLS connection failed
// (`*error` says how).
std::optional<std::string> HttpsExchange(int port, const std::string& raw, const std::string& ca,
                                         const std::string& cert, const std::string& key,
                                         std::string* error) {
  // OpenSSL writes with write(2): a server that refused the handshake and closed must not kill
  // the test with SIGPIPE. Restored on return (children inherit ignored signals).
  struct IgnorePipe {
    struct sigaction old {};
    IgnorePipe() {
      struct sigaction ign {};
      ign.sa_handler = SIG_IGN;
      sigaction(SIGPIPE, &ign, &old);
    }
    ~IgnorePipe() { sigaction(SIGPIPE, &old, nullptr); }
  } ignore_pipe;
  std::unique_ptr<SSL_CTX, decltype(&SSL_CTX_free)> ctx(SSL_CTX_new(TLS_client_method()),
                                                         SSL_CTX_free);
  SSL_CTX_set_verify(ctx.get(), SSL_VERIFY_PEER, nullptr);
  if (SSL_CTX_load_verify_locations(ctx.get(), ca.c_str(), nullptr) != 1 ||
      (!cert.empty() && (SSL_CTX_use_certificate_file(ctx.get(), cert.c_str(), SSL_FILETYPE_PEM) != 1 ||
                         SSL_CTX_use_PrivateKey_file(ctx.get(), key.c_str(), SSL_FILETYPE_PEM) != 1))) {
    *error = "client context";
    return std::nullopt;
  }
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  timeval tv{10, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    close(fd);
    *error = "connect";
    return std::nullopt;
  }
  SSL* ssl = SSL_new(ctx.get());
  SSL_set_fd(ssl, fd);
  SSL_set_tlsext_host_name(ssl, "localhost");
  SSL_set1_host(ssl, "localhost");
  std::optional<std::string> out;
  if (SSL_connect(ssl) != 1) {
    *error = "handshake";
  } else if (SSL_write(ssl, raw.data(), static_cast<int>(raw.size())) != static_cast<int>(raw.size())) {
    *error = "write";  // TLS 1.3: a refused client certificate shows here or at the first read
  } else {
    std::string got;
    char buf[16384];
    int n;
    while ((n = SSL_read(ssl, buf, sizeof buf)) > 0) got.append(buf, static_cast<size_t>(n));
    if (got.empty()) {
      *error = "no answer";
    } else {
      out = got;
    }
  }
  SSL_free(ssl);
  close(fd);
  return out;
}

std::string Get(const std::string& target, bool close_after = true,
                const std::string& token = "") {
  std::string r = "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n";
  if (!token.empty()) r += "Authorization: Bearer " + token + "\r\n";
  if (close_after) r += "Connection: close\r\n";
  return r + "\r\n";
}

int CountOf(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

std::shared_ptr<grpc::Channel> TlsChannel(const std::string& address, const TestPki& pki,
                                          bool client_cert) {
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = ReadFileOrEmpty(pki.ca);
  if (client_cert) {
    ssl.pem_cert_chain = ReadFileOrEmpty(pki.client);
    ssl.pem_private_key = ReadFileOrEmpty(pki.client_key);
  }
  return grpc::CreateChannel(address, grpc::SslCredentials(ssl));
}

grpc::Status ListOn(const std::shared_ptr<grpc::Channel>& channel, const std::string& token = "") {
  auto stub = v1::ExperimentService::NewStub(channel);
  v1::ListExperimentsRequest req;
  v1::ListExperimentsResponse resp;
  auto ctx = Ctx(10);
  if (!token.empty()) ctx->AddMetadata("authorization", "Bearer " + token);
  return stub->ListExperiments(ctx.get(), req, &resp);
}

class TlsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    pki_ = std::make_unique<TestPki>(dir_);
    ASSERT_EQ(pki_->error, "");
  }
  void TearDown() override {
    if (HasFailure() && server_.running()) std::printf("%s\n", Tail(server_.Stderr()).c_str());
    if (server_.running()) EXPECT_TRUE(server_.Terminate().exited);
  }
  void Start(std::vector<std::string> extra) {
    ServerOptions o;
    o.db = dir_.File("d.db");
    o.workers = 0;
    o.extra_args = {"--tls-cert", pki_->server, "--tls-key", pki_->server_key};
    o.extra_args.insert(o.extra_args.end(), extra.begin(), extra.end());
    std::string error;
    ASSERT_TRUE(server_.Start(o, dir_.path(), "tls", &error)) << error;
  }

  TempDir dir_;
  std::unique_ptr<TestPki> pki_;
  Dolsimd server_;
};

TEST_F(TlsTest, GrpcAndHttpsRoundTrip) {
  ASSERT_NO_FATAL_FAILURE(Start({}));
  // gRPC over TLS, verified against the test CA; a submit goes through.
  const auto channel = TlsChannel(server_.grpc_address(), *pki_, false);
  EXPECT_TRUE(ListOn(channel).ok()) << Describe(ListOn(channel));
  {
    auto stub = v1::ExperimentService::NewStub(channel);
    v1::SubmitExperimentRequest req;
    *req.mutable_spec() = SpecBuilder().Proto();
    v1::Experiment e;
    const grpc::Status s = stub->SubmitExperiment(Ctx().get(), req, &e);
    EXPECT_TRUE(s.ok()) << Describe(s);
  }
  // A plaintext client gets nowhere, and neither does one trusting another CA.
  EXPECT_FALSE(ListOn(grpc::CreateChannel(server_.grpc_address(),
                                          grpc::InsecureChannelCredentials()))
                   .ok());
  {
    grpc::SslCredentialsOptions other;
    other.pem_root_certs = ReadFileOrEmpty(pki_->other_ca);
    EXPECT_FALSE(ListOn(grpc::CreateChannel(server_.grpc_address(), grpc::SslCredentials(other)))
                     .ok());
  }

  // HTTPS: /healthz and a read; two requests on one connection (keep-alive through the lobby,
  // the second already decrypted when the first is answered).
  std::string error;
  std::optional<std::string> got =
      HttpsExchange(server_.http_port(), Get("/healthz"), pki_->ca, "", "", &error);
  ASSERT_TRUE(got) << error;
  EXPECT_EQ(got->rfind("HTTP/1.1 200", 0), 0u) << *got;
  got = HttpsExchange(server_.http_port(), Get("/healthz", false) + Get("/v1/experiments"),
                      pki_->ca, "", "", &error);
  ASSERT_TRUE(got) << error;
  EXPECT_EQ(CountOf(*got, "HTTP/1.1 200"), 2) << *got;
  EXPECT_NE(got->find("\"experiments\""), std::string::npos) << *got;
  // A POST over HTTPS.
  const std::string body = R"({"spec": )" + SpecBuilder().Json() + "}";
  got = HttpsExchange(server_.http_port(),
                      "POST /v1/experiments HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: "
                      "application/json\r\nConnection: close\r\nContent-Length: " +
                          std::to_string(body.size()) + "\r\n\r\n" + body,
                      pki_->ca, "", "", &error);
  ASSERT_TRUE(got) << error;
  EXPECT_EQ(got->rfind("HTTP/1.1 200", 0), 0u) << *got;

  // Plain HTTP to the HTTPS port: no HTTP answer (the handshake fails, the connection closes).
  const std::optional<HttpResponse> plain = RawHttpClient(server_.http_port()).Get("/healthz");
  EXPECT_TRUE(!plain || plain->status != 200);
  // The server is still there.
  got = HttpsExchange(server_.http_port(), Get("/healthz"), pki_->ca, "", "", &error);
  ASSERT_TRUE(got) << error;
  EXPECT_EQ(got->rfind("HTTP/1.1 200", 0), 0u) << *got;

  // The CLI with --tls-ca.
  const ProcessResult cli =
      RunCli({"--tls-ca", pki_->ca, "list", "--server", server_.grpc_address()}, 30);
  EXPECT_EQ(cli.exit_code, kExitOk) << cli.Describe();
  const ProcessResult plaintext = RunCli({"list", "--server", server_.grpc_address()}, 30);
  EXPECT_NE(plaintext.exit_code, kExitOk);
}

TEST_F(TlsTest, MutualTlsRefusesClientsWithoutCertificate) {
  ASSERT_NO_FATAL_FAILURE(Start({"--tls-client-ca", pki_->ca}));
  EXPECT_FALSE(ListOn(TlsChannel(server_.grpc_address(), *pki_, false)).ok());
  const grpc::Status with_cert = ListOn(TlsChannel(server_.grpc_address(), *pki_, true));
  EXPECT_TRUE(with_cert.ok()) << Describe(with_cert);

  std::string error;
  EXPECT_FALSE(HttpsExchange(server_.http_port(), Get("/healthz"), pki_->ca, "", "", &error));
  std::optional<std::string> got = HttpsExchange(server_.http_port(), Get("/healthz"), pki_->ca,
                                                 pki_->client, pki_->client_key, &error);
  ASSERT_TRUE(got) << error;
  EXPECT_EQ(got->rfind("HTTP/1.1 200", 0), 0u) << *got;

  ProcessResult cli = RunCli({"--tls-ca", pki_->ca, "--tls-cert", pki_->client, "--tls-key",
                              pki_->client_key, "list", "--server", server_.grpc_address()},
                             30);
  EXPECT_EQ(cli.exit_code, kExitOk) << cli.Describe();
  cli = RunCli({"--tls-ca", pki_->ca, "list", "--server", server_.grpc_address()}, 30);
  EXPECT_NE(cli.exit_code, kExitOk) << cli.Describe();
  cli = RunCli({"--tls-ca", pki_->ca, "--tls-cert", pki_->client, "list", "--server",
                server_.grpc_address()},
               30);
  EXPECT_EQ(cli.exit_code, kExitBadInput) << cli.Describe();
  EXPECT_NE(cli.err.find("--tls-cert and --tls-key go together"), std::string::npos) << cli.err;
}

TEST_F(TlsTest, TokensOverTls) {
  const ProcessResult line = RunCli(
      {"admin", "hash-token", "tls-token-0123456789", "--principal", "ada", "--role", "admin"}, 30);
  ASSERT_EQ(line.exit_code, kExitOk) << line.Describe();
  WriteFile(dir_.File("tokens"), line.out);
  ASSERT_NO_FATAL_FAILURE(Start({"--auth-tokens", dir_.File("tokens")}));
  const auto channel = TlsChannel(server_.grpc_address(), *pki_, false);
  EXPECT_EQ(ListOn(channel).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(ListOn(channel, "tls-token-0123456789").ok());
  std::string error;
  std::optional<std::string> got = HttpsExchange(server_.http_port(), Get("/v1/experiments"),
                                                 pki_->ca, "", "", &error);
  ASSERT_TRUE(got) << error;
  EXPECT_EQ(got->rfind("HTTP/1.1 401", 0), 0u) << *got;
  got = HttpsExchange(server_.http_port(), Get("/v1/experiments", true, "tls-token-0123456789"),
                      pki_->ca, "", "", &error);
  ASSERT_TRUE(got) << error;
  EXPECT_EQ(got->rfind("HTTP/1.1 200", 0), 0u) << *got;
  const ProcessResult cli = RunCli({"--tls-ca", pki_->ca, "--token", "tls-token-0123456789", "list",
                                    "--server", server_.grpc_address()},
                                   30);
  EXPECT_EQ(cli.exit_code, kExitOk) << cli.Describe();
}

TEST_F(TlsTest, BadTlsFilesAreRefusedAtStartup) {
  const auto run = [&](std::vector<std::string> args) {
    std::vector<std::string> all = {"--db", dir_.File("x.db"), "--workers", "0", "--grpc-listen",
                                    "127.0.0.1:0", "--http-listen", "127.0.0.1:0"};
    all.insert(all.end(), args.begin(), args.end());
    return RunProcess(DolsimdPath(), all, 30);
  };
  ProcessResult r = run({"--tls-cert", pki_->server});
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("--tls-cert and --tls-key go together"), std::string::npos) << r.err;
  r = run({"--tls-cert", pki_->server, "--tls-key", pki_->client_key});
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("does not match the certificate"), std::string::npos) << r.err;
  r = run({"--tls-cert", pki_->server_key, "--tls-key", pki_->server_key});
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("--tls-cert '" + pki_->server_key + "': not a PEM certificate"),
            std::string::npos)
      << r.err;
  r = run({"--tls-cert", pki_->server, "--tls-key", pki_->server_key, "--tls-client-ca",
           dir_.File("missing.pem")});
  EXPECT_EQ(r.exit_code, kExitBadInput) << r.Describe();
  EXPECT_NE(r.err.find("--tls-client-ca '" + dir_.File("missing.pem") + "': cannot be read"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(dir_.File("x.db")));
}

}  // namespace
}  // namespace dolsim::e2e

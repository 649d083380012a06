#include "rpc.h"

#include <charconv>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/support/channel_arguments.h>

#include "commands.h"

namespace dolsim::cli {

ClientSecurity& Security() {
  static ClientSecurity* const security = new ClientSecurity();
  return *security;
}

void AddSecurityOptions(CLI::App& app) {
  ClientSecurity& s = Security();
  app.add_option("--token", s.token,
                 "bearer token sent to dolsimd (--auth-tokens) with every call")
      ->envname("DOLSIM_TOKEN");
  app.add_flag("--tls", s.tls, "connect with TLS, trusting the system's CAs");
  app.add_option("--tls-ca", s.tls_ca, "connect with TLS, trusting the CA certificates in this "
                                       "PEM file (dolsimd --tls-cert's issuer)")
      ->envname("DOLSIM_TLS_CA");
  app.add_option("--tls-cert", s.tls_cert,
                 "client certificate (PEM) for mutual TLS (dolsimd --tls-client-ca)")
      ->envname("DOLSIM_TLS_CERT");
  app.add_option("--tls-key", s.tls_key, "the private key (PEM) of --tls-cert")
      ->envname("DOLSIM_TLS_KEY");
  app.fallthrough();  // `dolsim status 3 --token T` as well as `dolsim --token T status 3`
}

namespace {
bool ReadWhole(const std::string& path, const char* option, std::string* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    std::fprintf(stderr, "dolsim: %s '%s': cannot be read\n", option, path.c_str());
    return false;
  }
  std::ostringstream text;
  text << in.rdbuf();
  *out = text.str();
  if (out->find("-----BEGIN ") == std::string::npos) {
    std::fprintf(stderr, "dolsim: %s '%s': not a PEM file (no -----BEGIN line)\n", option,
                 path.c_str());
    return false;
  }
  return true;
}
}  // namespace

bool LoadClientSecurity() {
  ClientSecurity& s = Security();
  for (char c : s.token) {
    if (static_cast<unsigned char>(c) < 0x21 || static_cast<unsigned char>(c) > 0x7e) {
      std::fprintf(stderr,
                   "dolsim: --token (or DOLSIM_TOKEN) holds a space or a non-printable byte; a "
                   "token is printable ASCII\n");
      return false;
    }
  }
  if (s.tls_cert.empty() != s.tls_key.empty()) {
    std::fprintf(stderr, "dolsim: --tls-cert and --tls-key go together: give both or neither\n");
    return false;
  }
  if (!s.tls_ca.empty() && !ReadWhole(s.tls_ca, "--tls-ca", &s.ca_pem)) return false;
  if (!s.tls_cert.empty() && (!ReadWhole(s.tls_cert, "--tls-cert", &s.cert_pem) ||
                              !ReadWhole(s.tls_key, "--tls-key", &s.key_pem))) {
    return false;
  }
  return true;
}

void AddServerOption(CLI::App* sub, std::string* server) {
  *server = kDefaultServer;
  sub->add_option("--server", *server, "dolsimd's gRPC address, host:port")
      ->envname("DOLSIM_SERVER")
      ->capture_default_str();
}

void AddIdArgument(CLI::App* sub, const char* name, const char* description, int64_t* id) {
  const CLI::Validator positive(
      [](std::string& text) -> std::string {
        int64_t v = 0;
        const char* end = text.data() + text.size();
        const auto [ptr, ec] = std::from_chars(text.data(), end, v);
        if (ec == std::errc() && ptr == end && v > 0) return "";
        return "must be a positive integer, got '" + text + "'";
      },
      "ID");
  sub->add_option(name, *id, description)->required()->check(positive);
}

std::shared_ptr<grpc::Channel> Connect(const std::string& server) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);  // a page of 10000 runs is a few MB
  const ClientSecurity& s = Security();
  if (!s.tls && s.tls_ca.empty() && s.tls_cert.empty()) {
    return grpc::CreateCustomChannel(server, grpc::InsecureChannelCredentials(), args);
  }
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = s.ca_pem;  // "": gRPC's default roots
  ssl.pem_cert_chain = s.cert_pem;
  ssl.pem_private_key = s.key_pem;
  return grpc::CreateCustomChannel(server, grpc::SslCredentials(ssl), args);
}

std::unique_ptr<grpc::ClientContext> NewContext(std::chrono::seconds timeout) {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() + timeout);
  if (const std::string& token = Security().token; !token.empty()) {
    ctx->AddMetadata("authorization", "Bearer " + token);
  }
  return ctx;
}

int ExitCodeFor(const grpc::Status& status, grpc::Channel& channel) {
  switch (status.error_code()) {
    case grpc::StatusCode::OK:
      return kExitOk;
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::ALREADY_EXISTS:
    case grpc::StatusCode::OUT_OF_RANGE:
      return kExitBadInput;
    case grpc::StatusCode::NOT_FOUND:
      return kExitNotFound;
    case grpc::StatusCode::UNAVAILABLE:
      return kExitUnreachable;
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      // Out of time while still connecting is an unreachable server, not a slow answer.
      return channel.GetState(false) == GRPC_CHANNEL_READY ? kExitFailure : kExitUnreachable;
    default:
      return kExitFailure;
  }
}

int ReportRpcError(const char* command, const std::string& server, const grpc::Status& status,
                   grpc::Channel& channel) {
  const int code = ExitCodeFor(status, channel);
  if (code == kExitUnreachable) {
    std::fprintf(stderr, "dolsim %s: cannot reach the server at %s: %s\n", command,
                 server.c_str(), status.error_message().c_str());
  } else if (code == kExitBadInput || code == kExitNotFound) {
    std::fprintf(stderr, "dolsim %s: %s\n", command, status.error_message().c_str());
  } else {
    static const char* const kNames[] = {
        "OK", "CANCELLED", "UNKNOWN", "INVALID_ARGUMENT", "DEADLINE_EXCEEDED", "NOT_FOUND",
        "ALREADY_EXISTS", "PERMISSION_DENIED", "RESOURCE_EXHAUSTED", "FAILED_PRECONDITION",
        "ABORTED", "OUT_OF_RANGE", "UNIMPLEMENTED", "INTERNAL", "UNAVAILABLE", "DATA_LOSS",
        "UNAUTHENTICATED"};
    const int c = static_cast<int>(status.error_code());
    std::fprintf(stderr, "dolsim %s: %s: %s\n", command,
                 c >= 0 && c <= 16 ? kNames[c] : "UNKNOWN", status.error_message().c_str());
  }
  return code;
}

}  // namespace dolsim::cli

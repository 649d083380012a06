#include "rpc.h"

#include <charconv>
#include <cstdio>
#include <cstdlib>

#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/support/channel_arguments.h>

#include "commands.h"

namespace dolsim::cli {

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
  return grpc::CreateCustomChannel(server, grpc::InsecureChannelCredentials(), args);
}

std::unique_ptr<grpc::ClientContext> NewContext(std::chrono::seconds timeout) {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() + timeout);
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

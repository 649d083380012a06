// The REST/JSON gateway of dolsimd: HTTP/1.1 (cpp-httplib) in front of the gRPC services.
// Routes come from the google.api.http annotations of dolsim.v1.ExperimentService and
// TraceService; bodies are in protobuf's JSON mapping; every request becomes one gRPC call
// through `channel`, so REST and gRPC clients reach the same service implementation.
// Server-streaming methods answer newline-delimited JSON, one message a line (ExportTrace: its
// CSV bytes); `?format=json` merges the messages into one JSON object. A stream that fails after
// its first message ends with an {"error": {...}} line (a CSV is cut off instead).
// Errors: {"code": <gRPC code>, "status": "NOT_FOUND", "message": <the gRPC message>} with the
// standard HTTP status. GET /healthz reports the gRPC health service (grpc.health.v1).
#pragma once

#include <memory>
#include <string>

#include <grpcpp/channel.h>

#include "absl/status/statusor.h"

namespace dolsim::rest {

class RestGateway {
 public:
  // Serves REST/JSON on listen_addr ("host:port", port 0 = ephemeral) by calling the gRPC services through channel.
  static absl::StatusOr<std::unique_ptr<RestGateway>> Start(std::shared_ptr<grpc::Channel> channel, const std::string& listen_addr);
  // The bound port (the ephemeral one when listen_addr asked for port 0).
  int port() const;
  // Stops accepting, cancels the calls in flight (open streams end) and joins the HTTP threads.
  // Idempotent; the destructor calls it.
  void Shutdown();
  ~RestGateway();

 private:
  class Impl;
  explicit RestGateway(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace dolsim::rest

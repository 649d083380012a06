// The REST/JSON gateway of dolsimd: HTTP/1.1 (cpp-httplib) in front of the gRPC services.
// Routes come from the google.api.http annotations of dolsim.v1.ExperimentService and
// TraceService; bodies are in protobuf's JSON mapping; every request becomes one gRPC call
// through `channel`, so REST and gRPC clients reach the same service implementation.
// Server-streaming methods answer newline-delimited JSON, one message a line (ExportTrace: its
// CSV bytes); `?format=json` merges the messages into one JSON object. A stream that fails after
// its first message ends with an {"error": {...}} line (a CSV is cut off instead).
// Mutations (POST, PUT, PATCH, DELETE) take only application/json bodies (415 otherwise), so that
// a web page cannot send one as a CORS "simple request"; Host and Origin must name an allowed host
// (RestGatewayOptions::allowed_hosts), and OPTIONS answers CORS preflights for allowed origins.
// Errors: {"code": <gRPC code>, "status": "NOT_FOUND", "message": <the gRPC message>} with the
// standard HTTP status. GET /healthz reports the gRPC health service (grpc.health.v1).
#pragma once

#include <chrono>
#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <grpcpp/channel.h>

#include "absl/status/statusor.h"
#include "dolsim/auth/tls.h"

namespace dolsim::rest {

// The gateway's limits (dolsimd's --http-* and --max-request-bytes flags).
struct RestGatewayOptions {
  // Host names (without port) that the Host header and the Origin header may name, besides the
  // loopback names localhost, 127.0.0.1 and ::1 that are always allowed. Anything else is 403
  // before any call (DNS rebinding, cross-site pages). "*" allows every name.
  std::vector<std::string> allowed_hosts;
  // A request body over this is 413, and so is a request whose protobuf encoding is over it
  // (the gRPC server refuses messages over the same size).
  size_t max_body_bytes = 1 << 20;
  // A connection must deliver a whole request header within this (slowloris); a request's body
  // must then arrive within the same time again. Until its header is complete a connection holds
  // no HTTP thread, only a socket.
  std::chrono::milliseconds header_timeout{10'000};
  // An idle keep-alive connection is closed after this.
  std::chrono::milliseconds idle_timeout{5'000};
  // Connections waiting for a request (slow or idle) beyond this: the oldest is closed.
  size_t max_waiting_connections = 1024;
  // Threads serving complete requests; each open stream (a watch) holds one.
  int threads = 64;
  // Open REST streams beyond this get 429, so that unary calls and /healthz find a free thread.
  int max_open_streams = 48;
  // HTTPS with this certificate and key (and mTLS with client_ca_path); plain HTTP when unset.
  // The lobby terminates TLS (http_front.h), so slow TLS clients hold no thread either.
  std::optional<auth::TlsServerFiles> tls;
};

class RestGateway {
 public:
  // Serves REST/JSON on listen_addr ("host:port", port 0 = ephemeral) by calling the gRPC services through channel.
  static absl::StatusOr<std::unique_ptr<RestGateway>> Start(std::shared_ptr<grpc::Channel> channel, const std::string& listen_addr,
                                                            const RestGatewayOptions& options = {});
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

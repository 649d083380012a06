// gRPC requests that do not parse: INVALID_ARGUMENT naming the field, not INTERNAL.
//
// gRPC's generated server code deserializes a request before any handler runs; when protobuf
// refuses it (a string field holding invalid UTF-8, which proto3 forbids, or malformed wire
// bytes) the call ends with INTERNAL and an empty message, and no handler of ours sees it. This
// server interceptor notices the failed deserialization (no request message after
// POST_RECV_MESSAGE) and rewrites the status the call then sends (PRE_SEND_STATUS):
//   INVALID_ARGUMENT "request: field dolsim.v1.ListExperimentsRequest.page_token is not valid
//   UTF-8 (proto3 string fields hold UTF-8; the REST gateway gives 400 for the same)"
// The field comes from protobuf's own report of the failure (its log line "String field '...'
// contains invalid UTF-8 data when parsing ..."), caught by a log handler on the deserializing
// thread, which is the call's thread in gRPC's synchronous server; every other protobuf log line
// goes on to the handler that was installed before. Without that line (other malformed bytes)
// the message says the request is not a valid message of the method's request type.
#pragma once

#include <grpcpp/support/server_interceptor.h>

namespace dolsim::service {

class RequestParseErrorInterceptorFactory
    : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  // Installs the protobuf log handler (once per process).
  RequestParseErrorInterceptorFactory();
  grpc::experimental::Interceptor* CreateServerInterceptor(
      grpc::experimental::ServerRpcInfo* info) override;
};

}  // namespace dolsim::service

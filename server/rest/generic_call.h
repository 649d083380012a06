// Calls gRPC methods by name with serialized protobuf bytes (grpc::GenericStub), blocking, each
// call on its own completion queue. The gateway needs no generated stub, so any annotated method
// is callable.
#pragma once

#include <memory>
#include <string>

#include <grpcpp/client_context.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/support/status.h>

namespace dolsim::rest {

// One unary call. `method` is "/package.Service/Method". The context carries the deadline.
grpc::Status UnaryCall(grpc::GenericStub& stub, grpc::ClientContext* context,
                       const std::string& method, const std::string& request,
                       std::string* response);

// One server-streaming call: the request is sent at construction, then Read() until it returns
// false, then Finish(). Read/Finish from one thread; Cancel() from any.
class ServerStreamCall {
 public:
  // `context` must outlive the call.
  ServerStreamCall(grpc::GenericStub& stub, grpc::ClientContext* context,
                   const std::string& method, const std::string& request);
  ~ServerStreamCall();  // cancels a call that was not finished
  ServerStreamCall(const ServerStreamCall&) = delete;
  ServerStreamCall& operator=(const ServerStreamCall&) = delete;

  // The next message's bytes; false once the stream has ended (then call Finish()).
  bool Read(std::string* message);
  // The call's status. REQUIRES: Read() returned false, or the caller gives up (Cancel first).
  grpc::Status Finish();
  void Cancel() { context_->TryCancel(); }

 private:
  bool Wait();  // waits for the one outstanding operation; its ok flag

  grpc::ClientContext* context_;
  grpc::CompletionQueue cq_;
  std::unique_ptr<grpc::GenericClientAsyncReaderWriter> call_;
  bool finished_ = false;
  grpc::Status status_;
};

}  // namespace dolsim::rest

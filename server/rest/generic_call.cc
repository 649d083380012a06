#include "generic_call.h"

#include <cassert>
#include <vector>

#include <grpcpp/completion_queue.h>
#include <grpcpp/support/byte_buffer.h>
#include <grpcpp/support/slice.h>

namespace dolsim::rest {
namespace {

grpc::ByteBuffer ToByteBuffer(const std::string& bytes) {
  grpc::Slice slice(bytes);
  return grpc::ByteBuffer(&slice, 1);
}

bool ToString(const grpc::ByteBuffer& buffer, std::string* out) {
  std::vector<grpc::Slice> slices;
  if (!buffer.Dump(&slices).ok()) return false;
  out->clear();
  out->reserve(buffer.Length());
  for (const grpc::Slice& s : slices) {
    out->append(reinterpret_cast<const char*>(s.begin()), s.size());
  }
  return true;
}

void ShutdownAndDrain(grpc::CompletionQueue* cq) {
  cq->Shutdown();
  void* tag;
  bool ok;
  while (cq->Next(&tag, &ok)) {
  }
}

}  // namespace

grpc::Status UnaryCall(grpc::GenericStub& stub, grpc::ClientContext* context,
                       const std::string& method, const std::string& request,
                       std::string* response) {
  grpc::CompletionQueue cq;
  grpc::ByteBuffer reply;
  grpc::Status status;
  {
    std::unique_ptr<grpc::GenericClientAsyncResponseReader> rpc =
        stub.PrepareUnaryCall(context, method, ToByteBuffer(request), &cq);
    rpc->StartCall();
    rpc->Finish(&reply, &status, &reply);
    void* tag;
    bool ok = false;
    const bool got = cq.Next(&tag, &ok);
    assert(got && tag == &reply);
    (void)got;
  }
  ShutdownAndDrain(&cq);
  if (status.ok() && !ToString(reply, response)) {
    return grpc::Status(grpc::StatusCode::INTERNAL, "unreadable response");
  }
  return status;
}

ServerStreamCall::ServerStreamCall(grpc::GenericStub& stub, grpc::ClientContext* context,
                                   const std::string& method, const std::string& request)
    : context_(context), call_(stub.PrepareCall(context, method, &cq_)) {
  call_->StartCall(this);
  Wait();
  // Failure here means the call already ended; Read() then returns false and Finish() says why.
  call_->WriteLast(ToByteBuffer(request), grpc::WriteOptions(), this);
  Wait();
}

ServerStreamCall::~ServerStreamCall() {
  if (!finished_) {
    Cancel();
    Finish();
  }
  call_.reset();
  ShutdownAndDrain(&cq_);
}

bool ServerStreamCall::Wait() {
  void* tag;
  bool ok = false;
  const bool got = cq_.Next(&tag, &ok);
  assert(got && tag == this);
  (void)got;
  return ok;
}

bool ServerStreamCall::Read(std::string* message) {
  if (finished_) return false;
  grpc::ByteBuffer buffer;
  call_->Read(&buffer, this);
  if (!Wait()) return false;
  if (ToString(buffer, message)) return true;
  Cancel();  // cannot happen with a valid buffer; end the call rather than skip a message
  return false;
}

grpc::Status ServerStreamCall::Finish() {
  if (finished_) return status_;
  call_->Finish(&status_, this);
  Wait();
  finished_ = true;
  return status_;
}

}  // namespace dolsim::rest

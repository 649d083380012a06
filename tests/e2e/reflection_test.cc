// Service-level tests: what `grpcurl` needs without the proto files (server reflection), and
// health checking (grpc.health.v1 and GET /healthz).
//
// Debian's gRPC ships neither the reflection client (proto_reflection_descriptor_database.h) nor
// reflection.proto / health.proto, so the calls go through grpc::GenericStub with hand-encoded
// messages:
//   grpc.reflection.v1alpha.ServerReflectionRequest: host = 1, file_containing_symbol = 4,
//     list_services = 7.
//   ServerReflectionResponse: file_descriptor_response = 4 (FileDescriptorResponse:
//     repeated bytes file_descriptor_proto = 1), list_services_response = 6 (ListServiceResponse:
//     repeated ServiceResponse service = 1; ServiceResponse: name = 1), error_response = 7.
//   grpc.health.v1.HealthCheckRequest: service = 1. HealthCheckResponse: status = 1
//     (UNKNOWN 0, SERVING 1, NOT_SERVING 2, SERVICE_UNKNOWN 3).
#include <gtest/gtest.h>

#include <google/protobuf/descriptor.pb.h>
#include <google/protobuf/unknown_field_set.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/support/byte_buffer.h>

#include <set>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

constexpr char kReflectionMethod[] =
    "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo";

// One length-delimited field: tag, varint length, bytes.
std::string LengthDelimited(int field, const std::string& bytes) {
  std::string out;
  auto varint = [&out](uint64_t v) {
    while (v >= 0x80) {
      out.push_back(static_cast<char>((v & 0x7f) | 0x80));
      v >>= 7;
    }
    out.push_back(static_cast<char>(v));
  };
  varint((static_cast<uint64_t>(field) << 3) | 2);
  varint(bytes.size());
  out += bytes;
  return out;
}

grpc::ByteBuffer ToBuffer(const std::string& bytes) {
  grpc::Slice slice(bytes);
  return grpc::ByteBuffer(&slice, 1);
}

std::string FromBuffer(const grpc::ByteBuffer& buffer) {
  std::vector<grpc::Slice> slices;
  (void)buffer.Dump(&slices);
  std::string out;
  for (const grpc::Slice& s : slices) {
    out.append(reinterpret_cast<const char*>(s.begin()), s.size());
  }
  return out;
}

// The length-delimited values of `field` in a serialized message.
std::vector<std::string> Fields(const std::string& message, int field) {
  std::vector<std::string> out;
  google::protobuf::UnknownFieldSet set;
  if (!set.ParseFromString(message)) {
    ADD_FAILURE() << "not a protobuf message (" << message.size() << " bytes)";
    return out;
  }
  for (int i = 0; i < set.field_count(); ++i) {
    const google::protobuf::UnknownField& f = set.field(i);
    if (f.number() == field && f.type() == google::protobuf::UnknownField::TYPE_LENGTH_DELIMITED) {
      out.push_back(f.length_delimited());
    }
  }
  return out;
}

// Sends `requests` on one ServerReflectionInfo stream and returns the responses.
grpc::Status ReflectionCall(const std::shared_ptr<grpc::Channel>& channel, const std::vector<std::string>& requests,
                            std::vector<std::string>* responses) {
  grpc::GenericStub stub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(15));
  grpc::CompletionQueue cq;
  std::unique_ptr<grpc::GenericClientAsyncReaderWriter> call =
      stub.PrepareCall(&ctx, kReflectionMethod, &cq);
  auto wait = [&cq]() {
    void* tag = nullptr;
    bool ok = false;
    if (!cq.Next(&tag, &ok)) return false;
    return ok;
  };
  int tag = 0;
  call->StartCall(&tag);
  bool ok = wait();
  for (size_t i = 0; ok && i < requests.size(); ++i) {
    call->Write(ToBuffer(requests[i]), &tag);
    ok = wait();
    if (!ok) break;
    grpc::ByteBuffer reply;
    call->Read(&reply, &tag);
    ok = wait();
    if (ok) responses->push_back(FromBuffer(reply));
  }
  call->WritesDone(&tag);
  wait();
  grpc::Status status;
  call->Finish(&status, &tag);
  wait();
  cq.Shutdown();
  void* ignored_tag;
  bool ignored_ok;
  while (cq.Next(&ignored_tag, &ignored_ok)) {
  }
  return status;
}

using ReflectionTest = DolsimdTest;

TEST_F(ReflectionTest, ListsTheServices) {
  std::vector<std::string> responses;
  const grpc::Status s =
      ReflectionCall(rpc_.channel, {LengthDelimited(7, "")}, &responses);
  ASSERT_TRUE(s.ok()) << Describe(s);
  ASSERT_EQ(responses.size(), 1u);
  std::set<std::string> names;
  for (const std::string& list : Fields(responses[0], 6)) {
    for (const std::string& service : Fields(list, 1)) {
      for (const std::string& name : Fields(service, 1)) names.insert(name);
    }
  }
  for (const char* want : {"dolsim.v1.ExperimentService", "dolsim.v1.TraceService",
                           "grpc.health.v1.Health"}) {
    EXPECT_EQ(names.count(want), 1u) << want << " is not listed; listed: "
                                     << [&] {
                                          std::string all;
                                          for (const auto& n : names) all += n + " ";
                                          return all;
                                        }();
  }
}

// file_containing_symbol: the descriptors describe the services and their streaming methods,
// enough for `grpcurl describe` and for calls without the proto files.
TEST_F(ReflectionTest, DescribesTheServices) {
  std::vector<std::string> responses;
  const grpc::Status s = ReflectionCall(
      rpc_.channel,
      {LengthDelimited(4, "dolsim.v1.TraceService"),
       LengthDelimited(4, "dolsim.v1.ExperimentService"),
       LengthDelimited(4, "dolsim.v1.NoSuchService")},
      &responses);
  ASSERT_TRUE(s.ok()) << Describe(s);
  ASSERT_EQ(responses.size(), 3u);

  std::map<std::string, google::protobuf::ServiceDescriptorProto> services;
  std::set<std::string> files;
  for (int i = 0; i < 2; ++i) {
    const std::vector<std::string> fd_responses = Fields(responses[i], 4);
    ASSERT_EQ(fd_responses.size(), 1u) << "response " << i << " has no file_descriptor_response";
    for (const std::string& bytes : Fields(fd_responses[0], 1)) {
      google::protobuf::FileDescriptorProto file;
      ASSERT_TRUE(file.ParseFromString(bytes));
      files.insert(file.name());
      for (const auto& service : file.service()) services[file.package() + "." + service.name()] = service;
    }
  }
  EXPECT_EQ(files.count("dolsim/v1/service.proto"), 1u);
  ASSERT_EQ(services.count("dolsim.v1.TraceService"), 1u);
  ASSERT_EQ(services.count("dolsim.v1.ExperimentService"), 1u);
  std::map<std::string, bool> streaming;
  for (const auto& [name, service] : services) {
    for (const auto& m : service.method()) streaming[m.name()] = m.server_streaming();
  }
  for (const char* unary : {"SubmitExperiment", "GetExperiment", "ListExperiments",
                            "CancelExperiment", "ListRuns", "GetRunResult",
                            "GetExperimentSummary", "GetPlDistribution"}) {
    ASSERT_EQ(streaming.count(unary), 1u) << unary;
    EXPECT_FALSE(streaming[unary]) << unary;
  }
  for (const char* stream : {"WatchExperiment", "GetPlTrace", "ExportTrace"}) {
    ASSERT_EQ(streaming.count(stream), 1u) << stream;
    EXPECT_TRUE(streaming[stream]) << stream;
  }
  // An unknown symbol: an error_response, and the stream goes on.
  EXPECT_EQ(Fields(responses[2], 4).size(), 0u);
  EXPECT_EQ(Fields(responses[2], 7).size(), 1u) << "no error_response for an unknown symbol";
}

TEST_F(ReflectionTest, HealthCheckIsServing) {
  grpc::GenericStub stub(rpc_.channel);
  for (const std::string& service : {std::string(), std::string("dolsim.v1.ExperimentService")}) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    grpc::CompletionQueue cq;
    const grpc::ByteBuffer request =
        ToBuffer(service.empty() ? std::string() : LengthDelimited(1, service));
    auto call = stub.PrepareUnaryCall(&ctx, "/grpc.health.v1.Health/Check", request, &cq);
    call->StartCall();
    grpc::ByteBuffer reply;
    grpc::Status status;
    int tag = 0;
    call->Finish(&reply, &status, &tag);
    void* got = nullptr;
    bool ok = false;
    ASSERT_TRUE(cq.Next(&got, &ok));
    cq.Shutdown();
    void* t;
    bool o;
    while (cq.Next(&t, &o)) {
    }
    if (service.empty()) {
      ASSERT_TRUE(status.ok()) << Describe(status);
      google::protobuf::UnknownFieldSet fields;
      ASSERT_TRUE(fields.ParseFromString(FromBuffer(reply)));
      uint64_t serving = 0;
      for (int i = 0; i < fields.field_count(); ++i) {
        if (fields.field(i).number() == 1) serving = fields.field(i).varint();
      }
      EXPECT_EQ(serving, 1u) << "HealthCheckResponse.status is not SERVING";
    } else {
      // A named service: SERVING if registered, else NOT_FOUND (the default health service).
      if (status.ok()) {
        google::protobuf::UnknownFieldSet fields;
        ASSERT_TRUE(fields.ParseFromString(FromBuffer(reply)));
        uint64_t serving = 0;
        for (int i = 0; i < fields.field_count(); ++i) {
          if (fields.field(i).number() == 1) serving = fields.field(i).varint();
        }
        EXPECT_EQ(serving, 1u) << service;
      } else {
        EXPECT_EQ(status.error_code(), grpc::StatusCode::NOT_FOUND) << Describe(status);
      }
    }
  }

  std::optional<HttpResponse> r = http().Get("/healthz");
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  std::optional<google::protobuf::Struct> body = ParseObject(r->body);
  ASSERT_TRUE(body.has_value()) << r->body;
  EXPECT_EQ(body->fields().at("status").string_value(), "SERVING") << r->body;
}

}  // namespace
}  // namespace dolsim::e2e

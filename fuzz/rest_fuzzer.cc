// The REST gateway's request path without the network: route lookup (RouteTable over the
// google.api.http annotations of ExperimentService, TraceService and AnalysisService, with their
// path templates), the query-string parser and the request binder (body, query, path variables),
// then the error body. Input: "METHOD TARGET\n" then the body, e.g.
//   GET /v1/runs/17/pl?robot=2&stepS=10
//   POST /v1/experiments\n{"spec": {...}}
// The target text is also parsed as a path template and, when it is one, matched against the
// path. Properties checked besides "no crash, no leak, no UB":
// - every error body (ErrorJson of the message the gateway would send) is strict, valid JSON;
// - a bound request serializes to bytes that the gRPC server parses back (so a bad value is the
//   gateway's 400 naming the parameter, never the server's INTERNAL), and to the same message.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/strings/str_cat.h"
#include "dolsim/spec/strict_json.h"
#include "dolsim/v1/analysis_service.pb.h"
#include "dolsim/v1/service.pb.h"
#include "fuzz_check.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"
#include "server/rest/http_status.h"
#include "server/rest/path_template.h"
#include "server/rest/request_binder.h"
#include "server/rest/route_table.h"

namespace {

using dolsim::rest::RouteTable;

const RouteTable& Routes() {
  static const RouteTable* table = [] {
    // Naming one message of each file links its generated descriptors in.
    (void)dolsim::v1::Experiment::descriptor();
    (void)dolsim::v1::FitEfficiencyModelRequest::descriptor();
    std::vector<const google::protobuf::ServiceDescriptor*> services;
    for (const char* name : {"dolsim.v1.ExperimentService", "dolsim.v1.TraceService",
                             "dolsim.v1.AnalysisService"}) {
      const auto* s = google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(name);
      FUZZ_CHECK(s != nullptr, name);
      services.push_back(s);
    }
    absl::StatusOr<RouteTable> t = RouteTable::FromServices(services);
    FUZZ_CHECK(t.ok(), t.status().ToString());
    return new RouteTable(*std::move(t));
  }();
  return *table;
}

// What the gateway sends for an error: it must be a JSON document whatever the message holds.
void CheckErrorBody(grpc::StatusCode code, std::string_view message) {
  const std::string body = dolsim::rest::ErrorJson(code, message);
  const absl::Status s = dolsim::spec::CheckStrictJson(body);
  FUZZ_CHECK(s.ok(), s.ToString() + "\n  body: " + body);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  const size_t newline = input.find('\n');
  const std::string_view line = input.substr(0, newline);
  const std::string_view body =
      newline == std::string_view::npos ? std::string_view() : input.substr(newline + 1);
  const size_t space = line.find(' ');
  if (space == std::string_view::npos) return 0;
  const std::string_view method = line.substr(0, space);
  const std::string_view target = line.substr(space + 1);
  const size_t question = target.find('?');
  const std::string_view path = target.substr(0, question);

  // The target's path as a template (routes are built from annotations, but the parser must hold
  // against any text), matched against itself.
  if (absl::StatusOr<dolsim::rest::PathTemplate> t = dolsim::rest::PathTemplate::Parse(path);
      t.ok()) {
    std::vector<std::string> segments, without_verb;
    std::string verb;
    if (dolsim::rest::SplitRequestPath(path, &segments, &without_verb, &verb)) {
      dolsim::rest::PathBindings bindings;
      (void)t->Match(t->verb().empty() ? segments : without_verb, &bindings);
    }
  } else {
    CheckErrorBody(grpc::StatusCode::INTERNAL, std::string(t.status().message()));
  }

  dolsim::rest::RouteMatch match;
  std::string allowed;
  switch (Routes().Match(method, path, &match, &allowed)) {
    case RouteTable::Outcome::kNotFound:
      CheckErrorBody(grpc::StatusCode::NOT_FOUND,
                     absl::StrCat("no route for ", std::string(method), " ", std::string(path)));
      return 0;
    case RouteTable::Outcome::kMethodNotAllowed:
      FUZZ_CHECK(!allowed.empty(), "405 without Allow");
      CheckErrorBody(grpc::StatusCode::UNIMPLEMENTED,
                     absl::StrCat(std::string(method), " is not allowed on ", std::string(path),
                                  "; allowed: ", allowed));
      return 0;
    case RouteTable::Outcome::kMatched:
      break;
  }
  FUZZ_CHECK(match.route != nullptr, "matched without a route");
  const google::protobuf::MethodDescriptor& m = *match.route->method;
  const dolsim::rest::QueryParams query =
      question == std::string_view::npos
          ? dolsim::rest::QueryParams()
          : dolsim::rest::ParseQueryString(target.substr(question + 1));
  std::unique_ptr<google::protobuf::Message> request(
      google::protobuf::MessageFactory::generated_factory()->GetPrototype(m.input_type())->New());
  const absl::Status bound =
      dolsim::rest::BindRequest(match.route->body, body, query, match.bindings, request.get());
  if (!bound.ok()) {
    FUZZ_CHECK(bound.code() == absl::StatusCode::kInvalidArgument, bound.ToString());
    CheckErrorBody(grpc::StatusCode::INVALID_ARGUMENT, std::string(bound.message()));
    return 0;
  }
  // What the gRPC server receives must parse (proto3 refuses invalid UTF-8 in string fields).
  const std::string bytes = request->SerializeAsString();
  std::unique_ptr<google::protobuf::Message> received(request->New());
  FUZZ_CHECK(received->ParseFromString(bytes), m.full_name() + ": " + request->ShortDebugString());
  FUZZ_CHECK(received->SerializeAsString() == bytes, request->ShortDebugString());
  return 0;
}

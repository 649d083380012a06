#include "http_status.h"

#include <cstdio>

#include "absl/strings/str_cat.h"
#include "dolsim/common/json.h"
#include "google/protobuf/stubs/common.h"

namespace dolsim::rest {

int HttpStatusFor(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK: return 200;
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::OUT_OF_RANGE:
    case grpc::StatusCode::FAILED_PRECONDITION: return 400;
    case grpc::StatusCode::UNAUTHENTICATED: return 401;
    case grpc::StatusCode::PERMISSION_DENIED: return 403;
    case grpc::StatusCode::NOT_FOUND: return 404;
    case grpc::StatusCode::ALREADY_EXISTS:
    case grpc::StatusCode::ABORTED: return 409;
    case grpc::StatusCode::RESOURCE_EXHAUSTED: return 429;
    case grpc::StatusCode::CANCELLED: return 499;
    case grpc::StatusCode::UNIMPLEMENTED: return 501;
    case grpc::StatusCode::UNAVAILABLE: return 503;
    case grpc::StatusCode::DEADLINE_EXCEEDED: return 504;
    default: return 500;
  }
}

const char* StatusCodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK: return "OK";
    case grpc::StatusCode::CANCELLED: return "CANCELLED";
    case grpc::StatusCode::UNKNOWN: return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT: return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED: return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND: return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS: return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED: return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED: return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION: return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED: return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE: return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED: return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL: return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE: return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS: return "DATA_LOSS";
    case grpc::StatusCode::UNAUTHENTICATED: return "UNAUTHENTICATED";
    default: return "UNKNOWN";
  }
}

std::string JsonQuote(std::string_view text) {
  // Bytes that are not UTF-8 (a message echoing a client's raw value) become U+FFFD, so that the
  // document stays valid JSON.
  std::string valid;
  if (!google::protobuf::internal::IsStructurallyValidUTF8(text.data(),
                                                           static_cast<int>(text.size()))) {
    std::string_view rest = text;
    while (!rest.empty()) {
      const int ok = google::protobuf::internal::UTF8SpnStructurallyValid(
          google::protobuf::StringPiece(rest.data(), rest.size()));
      valid.append(rest.data(), static_cast<size_t>(ok));
      rest.remove_prefix(static_cast<size_t>(ok));
      if (!rest.empty()) {
        valid += "\xEF\xBF\xBD";
        rest.remove_prefix(1);
      }
    }
    text = valid;
  }
  return dolsim::JsonQuote(text);
}

std::string ErrorJson(grpc::StatusCode code, std::string_view message) {
  return absl::StrCat("{\"code\":", static_cast<int>(code), ",\"status\":",
                      JsonQuote(StatusCodeName(code)), ",\"message\":", JsonQuote(message), "}");
}

}  // namespace dolsim::rest

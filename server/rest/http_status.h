// gRPC status codes at the HTTP edge: the standard mapping to HTTP status codes
// (google.rpc.Code's documented HTTP equivalents) and the JSON error body.
#pragma once

#include <string>
#include <string_view>

#include <grpcpp/support/status.h>

namespace dolsim::rest {

// OK 200; INVALID_ARGUMENT, OUT_OF_RANGE, FAILED_PRECONDITION 400; UNAUTHENTICATED 401;
// PERMISSION_DENIED 403; NOT_FOUND 404; ALREADY_EXISTS, ABORTED 409; RESOURCE_EXHAUSTED 429;
// CANCELLED 499; UNIMPLEMENTED 501; UNAVAILABLE 503; DEADLINE_EXCEEDED 504; others 500.
int HttpStatusFor(grpc::StatusCode code);

// "INVALID_ARGUMENT", ...; "UNKNOWN" for a value that is no code.
const char* StatusCodeName(grpc::StatusCode code);

// {"code":3,"status":"INVALID_ARGUMENT","message":"..."} with the gRPC message unchanged.
std::string ErrorJson(grpc::StatusCode code, std::string_view message);

// `text` as a JSON string literal, quotes included (dolsim::JsonQuote after bytes that are not
// UTF-8 became U+FFFD).
std::string JsonQuote(std::string_view text);

}  // namespace dolsim::rest

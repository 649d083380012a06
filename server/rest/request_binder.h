// Fills a gRPC request message from an HTTP request, per google.api.http's rules: the body (in
// protobuf's JSON mapping) into the whole request or one field, query parameters into the fields
// not bound by the body, then path variables. Works on any message through reflection.
#pragma once

#include <map>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "google/protobuf/message.h"
#include "path_template.h"

namespace dolsim::rest {

// Query parameters as parsed (decoded), in order; repeated names keep their order.
using QueryParams = std::multimap<std::string, std::string>;

// Parses a URL's query string ("a=1&b=x%20y&c"; no '?'): '+' is a space, %XX is decoded, a
// name without '=' has the empty value, empty pieces are skipped.
QueryParams ParseQueryString(std::string_view query);

// `body_field` is the rule's body: "*" parses `body` into the whole request (an empty body is
// `{}`), a field name parses it into that field, "" ignores it. Unknown JSON fields, unknown query
// parameters, a singular field given twice and unparsable values are InvalidArgument naming the
// field. Query names may use the proto (snake_case) or JSON (lowerCamelCase) spelling, dotted for
// nested fields; repeated fields take the parameter once per element.
absl::Status BindRequest(std::string_view body_field, std::string_view body,
                         const QueryParams& query, const PathBindings& path,
                         google::protobuf::Message* request);

}  // namespace dolsim::rest

// The REST routes of gRPC services, read from their methods' google.api.http annotations
// (primary binding and additional_bindings), and the lookup of a request's route.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "google/protobuf/descriptor.h"
#include "path_template.h"

namespace dolsim::rest {

struct Route {
  const google::protobuf::MethodDescriptor* method = nullptr;
  std::string http_method;  // "GET", "POST", ... (custom kinds as written)
  PathTemplate path;
  std::string body;           // "" (none), "*" (the whole request) or a top-level field name
  std::string response_body;  // "" (the whole response) or a singular message field
};

struct RouteMatch {
  const Route* route = nullptr;
  PathBindings bindings;
};

class RouteTable {
 public:
  // Every annotated method of `services`; methods without an annotation get no route.
  // InvalidArgument for a malformed template, or a body/response_body that names no field (or,
  // for response_body, no singular message field).
  static absl::StatusOr<RouteTable> FromServices(
      const std::vector<const google::protobuf::ServiceDescriptor*>& services);

  enum class Outcome { kMatched, kMethodNotAllowed, kNotFound };

  // A path whose last segment ends in ":verb" naming a route's verb only matches routes with that
  // verb; otherwise the whole segment is a value. kMethodNotAllowed when the path matches routes
  // of other HTTP methods only; *allowed lists them ("GET, POST").
  Outcome Match(std::string_view http_method, std::string_view raw_path, RouteMatch* match,
                std::string* allowed) const;

  const std::vector<Route>& routes() const { return routes_; }

 private:
  std::vector<Route> routes_;
};

}  // namespace dolsim::rest

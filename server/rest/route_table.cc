#include "route_table.h"

#include <algorithm>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "google/api/annotations.pb.h"
#include "google/api/http.pb.h"

namespace dolsim::rest {
namespace {

using google::protobuf::MethodDescriptor;

absl::Status CheckTopLevelField(const MethodDescriptor& m, const google::protobuf::Descriptor& type,
                                const std::string& name, std::string_view what) {
  if (name.empty() || name == "*") return absl::OkStatus();
  if (type.FindFieldByName(name) == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(m.full_name(), ": ", std::string(what), " \"",
                                                   name, "\" is not a field of ",
                                                   type.full_name()));
  }
  return absl::OkStatus();
}

absl::Status AddRule(const MethodDescriptor& m, const google::api::HttpRule& rule,
                     std::vector<Route>* routes) {
  Route r;
  r.method = &m;
  std::string path;
  switch (rule.pattern_case()) {
    case google::api::HttpRule::kGet: r.http_method = "GET"; path = rule.get(); break;
    case google::api::HttpRule::kPut: r.http_method = "PUT"; path = rule.put(); break;
    case google::api::HttpRule::kPost: r.http_method = "POST"; path = rule.post(); break;
    case google::api::HttpRule::kDelete: r.http_method = "DELETE"; path = rule.delete_(); break;
    case google::api::HttpRule::kPatch: r.http_method = "PATCH"; path = rule.patch(); break;
    case google::api::HttpRule::kCustom:
      r.http_method = rule.custom().kind();
      path = rule.custom().path();
      break;
    case google::api::HttpRule::PATTERN_NOT_SET:
      return absl::InvalidArgumentError(absl::StrCat(m.full_name(), ": http rule without a path"));
  }
  absl::StatusOr<PathTemplate> t = PathTemplate::Parse(path);
  if (!t.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(m.full_name(), ": ", t.status().message()));
  }
  r.path = *std::move(t);
  r.body = rule.body();
  r.response_body = rule.response_body();
  absl::Status s = CheckTopLevelField(m, *m.input_type(), r.body, "body");
  if (s.ok()) s = CheckTopLevelField(m, *m.output_type(), r.response_body, "response_body");
  if (!s.ok()) return s;
  if (!r.response_body.empty()) {
    const google::protobuf::FieldDescriptor* f =
        m.output_type()->FindFieldByName(r.response_body);
    if (f->cpp_type() != google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE || f->is_repeated()) {
      return absl::InvalidArgumentError(absl::StrCat(
          m.full_name(), ": response_body \"", r.response_body, "\" must be a message field"));
    }
  }
  routes->push_back(std::move(r));
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<RouteTable> RouteTable::FromServices(
    const std::vector<const google::protobuf::ServiceDescriptor*>& services) {
  RouteTable table;
  for (const google::protobuf::ServiceDescriptor* service : services) {
    for (int i = 0; i < service->method_count(); ++i) {
      const MethodDescriptor& m = *service->method(i);
      if (!m.options().HasExtension(google::api::http)) continue;
      const google::api::HttpRule& rule = m.options().GetExtension(google::api::http);
      absl::Status s = AddRule(m, rule, &table.routes_);
      for (const google::api::HttpRule& extra : rule.additional_bindings()) {
        if (s.ok()) s = AddRule(m, extra, &table.routes_);
      }
      if (!s.ok()) return s;
    }
  }
  return table;
}

RouteTable::Outcome RouteTable::Match(std::string_view http_method, std::string_view raw_path,
                                      RouteMatch* match, std::string* allowed) const {
  std::vector<std::string> segments, without_verb;
  std::string verb;
  if (!SplitRequestPath(raw_path, &segments, &without_verb, &verb)) return Outcome::kNotFound;
  // Structural matches, ignoring the HTTP method: verb routes first, as they are the specific ones.
  std::vector<RouteMatch> matches;
  if (!verb.empty()) {
    for (const Route& r : routes_) {
      RouteMatch m{&r, {}};
      if (r.path.verb() == verb && r.path.Match(without_verb, &m.bindings)) {
        matches.push_back(std::move(m));
      }
    }
  }
  if (matches.empty()) {
    for (const Route& r : routes_) {
      RouteMatch m{&r, {}};
      if (r.path.verb().empty() && r.path.Match(segments, &m.bindings)) {
        matches.push_back(std::move(m));
      }
    }
  }
  if (matches.empty()) return Outcome::kNotFound;
  // HEAD is served by the GET route (cpp-httplib sends the headers only).
  const std::string_view wanted = http_method == "HEAD" ? "GET" : http_method;
  for (RouteMatch& m : matches) {
    if (m.route->http_method == wanted) {
      *match = std::move(m);
      return Outcome::kMatched;
    }
  }
  std::vector<std::string> methods;
  for (const RouteMatch& m : matches) {
    if (std::find(methods.begin(), methods.end(), m.route->http_method) == methods.end()) {
      methods.push_back(m.route->http_method);
    }
  }
  *allowed = absl::StrJoin(methods, ", ");
  return Outcome::kMethodNotAllowed;
}

}  // namespace dolsim::rest

#include "request_binder.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/strict_json.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/stubs/common.h"
#include "google/protobuf/util/json_util.h"

namespace dolsim::rest {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

// "query parameter \"robot\"" or "path variable \"id\"": how errors name a binding.
std::string Where(std::string_view kind, std::string_view name) {
  return absl::StrCat(std::string(kind), " \"", std::string(name), "\"");
}

const FieldDescriptor* FindField(const Descriptor& type, std::string_view name) {
  for (int i = 0; i < type.field_count(); ++i) {
    const FieldDescriptor* f = type.field(i);
    if (f->name() == name || f->json_name() == name) return f;
  }
  return nullptr;
}

// Resolves a dotted field path on `root`, creating the intermediate messages. On success sets
// *owner and *field, and *canonical to the path in proto names.
absl::Status ResolveField(Message* root, std::string_view path, const std::string& where,
                          Message** owner, const FieldDescriptor** field, std::string* canonical) {
  Message* m = root;
  canonical->clear();
  size_t start = 0;
  while (true) {
    const size_t dot = path.find('.', start);
    const std::string_view name =
        path.substr(start, dot == std::string_view::npos ? dot : dot - start);
    const FieldDescriptor* f = FindField(*m->GetDescriptor(), name);
    if (f == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": no field \"", std::string(name),
                                                     "\" in ", m->GetDescriptor()->full_name(),
                                                     spec::DidYouMeanField(*m->GetDescriptor(), name)));
    }
    if (!canonical->empty()) *canonical += '.';
    *canonical += f->name();
    if (dot == std::string_view::npos) {
      *owner = m;
      *field = f;
      return absl::OkStatus();
    }
    if (f->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE || f->is_repeated()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": \"", f->name(), "\" is not a message field"));
    }
    m = m->GetReflection()->MutableMessage(m, f);
    start = dot + 1;
  }
}

template <typename T>
bool ParseInteger(std::string_view text, T* out) {
  const char* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(text.data(), end, *out);
  return ec == std::errc() && ptr == end && !text.empty();
}

bool ParseDouble(std::string_view text, double* out) {
  // The JSON mapping's spellings of the special values.
  if (text == "NaN") {
    *out = std::numeric_limits<double>::quiet_NaN();
    return true;
  }
  if (text == "Infinity" || text == "-Infinity") {
    *out = text[0] == '-' ? -HUGE_VAL : HUGE_VAL;
    return true;
  }
  const char* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(text.data(), end, *out);
  return ec == std::errc() && ptr == end && !text.empty();
}

std::string AllowedEnumNames(const google::protobuf::EnumDescriptor& type) {
  std::vector<std::string> names;
  for (int i = 0; i < type.value_count(); ++i) names.push_back(type.value(i)->name());
  return absl::StrJoin(names, ", ");
}

// Sets (singular) or appends (repeated) `text` as the value of `f` in `m`.
absl::Status SetScalar(Message* m, const FieldDescriptor* f, std::string_view text,
                       const std::string& where) {
  const Reflection& r = *m->GetReflection();
  const bool rep = f->is_repeated();
  auto bad = [&](std::string_view type) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": \"", std::string(text), "\" is not a valid ", std::string(type)));
  };
  switch (f->cpp_type()) {
    case FieldDescriptor::CPPTYPE_INT32: {
      int32_t v;
      if (!ParseInteger(text, &v)) return bad("int32");
      rep ? r.AddInt32(m, f, v) : r.SetInt32(m, f, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_INT64: {
      int64_t v;
      if (!ParseInteger(text, &v)) return bad("int64");
      rep ? r.AddInt64(m, f, v) : r.SetInt64(m, f, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_UINT32: {
      uint32_t v;
      if (!ParseInteger(text, &v)) return bad("uint32");
      rep ? r.AddUInt32(m, f, v) : r.SetUInt32(m, f, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_UINT64: {
      uint64_t v;
      if (!ParseInteger(text, &v)) return bad("uint64");
      rep ? r.AddUInt64(m, f, v) : r.SetUInt64(m, f, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_DOUBLE: {
      double v;
      if (!ParseDouble(text, &v)) return bad("double");
      rep ? r.AddDouble(m, f, v) : r.SetDouble(m, f, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_FLOAT: {
      double v;
      if (!ParseDouble(text, &v)) return bad("float");
      const float fv = static_cast<float>(v);
      rep ? r.AddFloat(m, f, fv) : r.SetFloat(m, f, fv);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_BOOL: {
      bool v;
      if (text == "true" || text == "1") {
        v = true;
      } else if (text == "false" || text == "0") {
        v = false;
      } else {
        return bad("bool");
      }
      rep ? r.AddBool(m, f, v) : r.SetBool(m, f, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_ENUM: {
      const google::protobuf::EnumDescriptor& e = *f->enum_type();
      const google::protobuf::EnumValueDescriptor* v = e.FindValueByName(std::string(text));
      int number;
      if (v == nullptr && ParseInteger(text, &number)) v = e.FindValueByNumber(number);
      if (v == nullptr) {
        return absl::InvalidArgumentError(absl::StrCat(where, ": \"", std::string(text),
                                                       "\" is not a ", e.name(), "; allowed ",
                                                       AllowedEnumNames(e),
                                                       spec::DidYouMeanEnum(e, text)));
      }
      rep ? r.AddEnum(m, f, v) : r.SetEnum(m, f, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_STRING: {
      std::string v(text);
      // A string field holds UTF-8 (protobuf refuses to parse it otherwise, which the server
      // would answer with INTERNAL): say which parameter is wrong instead.
      if (f->type() == FieldDescriptor::TYPE_STRING &&
          !google::protobuf::internal::IsStructurallyValidUTF8(v.data(),
                                                               static_cast<int>(v.size()))) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, ": not valid UTF-8 (percent-decoded)"));
      }
      if (f->type() == FieldDescriptor::TYPE_BYTES) {  // base64, standard or URL-safe
        std::string decoded;
        if (!absl::Base64Unescape(v, &decoded) && !absl::WebSafeBase64Unescape(v, &decoded)) {
          return bad("base64 bytes value");
        }
        v = std::move(decoded);
      }
      rep ? r.AddString(m, f, std::move(v)) : r.SetString(m, f, std::move(v));
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_MESSAGE:
      break;
  }
  return absl::InvalidArgumentError(
      absl::StrCat(where, ": \"", f->name(), "\" is a message; send it in a JSON body"));
}

absl::Status BindBody(std::string_view body_field, std::string_view body, Message* request) {
  if (body_field.empty()) return absl::OkStatus();
  const bool blank = body.find_first_not_of(" \t\r\n") == std::string_view::npos;
  // protobuf's JSON parser is lenient (trailing commas, single quotes, bare and duplicate keys)
  // and unbounded (depth, array lengths): the body's syntax is checked strictly first.
  if (!blank) {
    if (absl::Status strict = spec::CheckStrictJson(body); !strict.ok()) {
      std::string message(strict.message());
      constexpr std::string_view kPrefix = "JSON at ";
      if (message.starts_with(kPrefix)) message.replace(0, kPrefix.size(), "invalid JSON body at ");
      return absl::InvalidArgumentError(message);
    }
  }
  std::string json;
  if (body_field == "*") {
    json = blank ? "{}" : std::string(body);
  } else {
    if (blank) return absl::OkStatus();
    const FieldDescriptor* f = request->GetDescriptor()->FindFieldByName(std::string(body_field));
    if (f == nullptr) return absl::InternalError("body field not in the request");
    // The body is that field's JSON value: wrap it so the JSON mapping parses it in place.
    json = absl::StrCat("{\"", f->json_name(), "\":", std::string(body), "}");
  }
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(json, request, options);
  if (!status.ok()) {
    // Named as the CLI names them (spec files): "spec.foraging.groupSize: unknown field; did
    // you mean groupSizes?".
    const std::string message(status.message());
    std::string explained = spec::ExplainParseError(message, *request->GetDescriptor());
    if (explained.starts_with("spec JSON: ")) explained = absl::StrCat("invalid JSON body: ", message);
    return absl::InvalidArgumentError(explained);
  }
  return absl::OkStatus();
}

}  // namespace

QueryParams ParseQueryString(std::string_view query) {
  QueryParams params;
  auto decode = [](std::string_view text) {
    std::string plus(text);
    for (char& c : plus) {
      if (c == '+') c = ' ';
    }
    return PercentDecode(plus);
  };
  size_t start = 0;
  while (start <= query.size()) {
    size_t amp = query.find('&', start);
    if (amp == std::string_view::npos) amp = query.size();
    const std::string_view piece = query.substr(start, amp - start);
    if (!piece.empty()) {
      const size_t eq = piece.find('=');
      params.emplace(decode(piece.substr(0, eq)),
                     eq == std::string_view::npos ? "" : decode(piece.substr(eq + 1)));
    }
    start = amp + 1;
  }
  return params;
}

absl::Status BindRequest(std::string_view body_field, std::string_view body,
                         const QueryParams& query, const PathBindings& path, Message* request) {
  RETURN_IF_ERROR(BindBody(body_field, body, request));

  std::set<std::string> path_fields;
  for (const auto& [field_path, value] : path) {
    Message* owner;
    const FieldDescriptor* f;
    std::string canonical;
    const std::string where = Where("path variable", field_path);
    absl::Status s = ResolveField(request, field_path, where, &owner, &f, &canonical);
    if (s.ok() && f->is_repeated()) {
      s = absl::InvalidArgumentError(absl::StrCat(where, ": is a repeated field"));
    }
    if (s.ok()) s = SetScalar(owner, f, value, where);
    if (!s.ok()) return s;
    path_fields.insert(canonical);
  }

  std::set<std::string> seen;
  for (const auto& [name, value] : query) {
    const std::string where = Where("query parameter", name);
    if (body_field == "*") {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": not allowed, the JSON body is the whole request"));
    }
    Message* owner;
    const FieldDescriptor* f;
    std::string canonical;
    RETURN_IF_ERROR(ResolveField(request, name, where, &owner, &f, &canonical));
    const std::string top = canonical.substr(0, canonical.find('.'));
    if (!body_field.empty() && top == body_field) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": is set by the JSON body"));
    }
    if (path_fields.count(canonical) != 0) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": is set by the path"));
    }
    if (!f->is_repeated() && !seen.insert(canonical).second) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": given more than once"));
    }
    RETURN_IF_ERROR(SetScalar(owner, f, value, where));
  }
  return absl::OkStatus();
}

}  // namespace dolsim::rest

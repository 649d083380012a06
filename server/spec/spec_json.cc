#include "dolsim/spec/spec_json.h"

#include <cassert>
#include <cmath>
#include <regex>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "dolsim/spec/strict_json.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"
#include "google/protobuf/util/json_util.h"

namespace dolsim::spec {
namespace {

// Protobuf's error paths use proto field names ("density_changes[0]"); ours use JSON names.
// Same rule as protobuf's json_name: drop each '_' and upper-case the letter after it.
std::string ToJsonPath(const std::string& proto_path) {
  std::string out;
  out.reserve(proto_path.size());
  bool upper = false;
  for (char c : proto_path) {
    if (c == '_') {
      upper = true;
      continue;
    }
    out += upper && c >= 'a' && c <= 'z' ? static_cast<char>(c - 'a' + 'A') : c;
    upper = false;
  }
  return out;
}

std::string JoinPath(const std::string& parent, const std::string& name) {
  return parent.empty() ? name : absl::StrCat(parent, ".", name);
}

// The allowed names of an enum, without its *_UNSPECIFIED zero value.
std::string AllowedEnumNames(const google::protobuf::EnumDescriptor& type) {
  std::vector<std::string> names;
  for (int i = 0; i < type.value_count(); ++i) {
    if (type.value(i)->number() != 0) names.push_back(type.value(i)->name());
  }
  return absl::StrJoin(names, ", ");
}

// Rewrites protobuf 3.21's JSON parser messages into "path: problem" with JSON field names.
// Anything not recognised is passed through unchanged behind "spec JSON: ", so a different
// protobuf version degrades to its own (still field-naming) wording.
std::string ExplainParseError(const std::string& message) {
  static const std::regex kUnknownField(R"(^(?:\(([^)]*)\) )?([^ :]+): Cannot find field\.$)");
  static const std::regex kBadValue(R"(^\(([^)]*)\): invalid value (.*) for type (\S+)$)");
  std::smatch m;
  if (std::regex_match(message, m, kUnknownField)) {
    return absl::StrCat(JoinPath(ToJsonPath(m[1].str()), m[2].str()), ": unknown field");
  }
  if (std::regex_match(message, m, kBadValue)) {
    const std::string path = ToJsonPath(m[1].str());
    const std::string value = m[2].str();
    std::string type = m[3].str();
    static constexpr std::string_view kTypeUrlPrefix = "type.googleapis.com/";
    if (type.starts_with(kTypeUrlPrefix)) {
      type.erase(0, kTypeUrlPrefix.size());
      const google::protobuf::EnumDescriptor* e =
          google::protobuf::DescriptorPool::generated_pool()->FindEnumTypeByName(type);
      if (e != nullptr) {
        return absl::StrCat(path, ": ", value, " is not a ", e->name(), "; allowed ",
                            AllowedEnumNames(*e));
      }
      return absl::StrCat(path, ": ", value, " is not a ", type);
    }
    if (type.starts_with("TYPE_")) type = absl::AsciiStrToLower(type.substr(5));  // TYPE_INT32
    return absl::StrCat(path, ": ", value, " is not a valid ", type);
  }
  return absl::StrCat("spec JSON: ", message);
}

// -0 becomes 0 in every double and float field. protobuf prints -0.0 as `-0`, which it parses
// back as the integer 0, so a stored spec would read back with the other sign (found by
// fuzz_spec's round-trip property); the sign of a zero can matter (atan2, 1/x), and a spec must
// run the same before and after it is stored.
void ZeroNegativeZeros(google::protobuf::Message* m) {
  using FD = google::protobuf::FieldDescriptor;
  const google::protobuf::Reflection* r = m->GetReflection();
  std::vector<const FD*> fields;
  r->ListFields(*m, &fields);
  for (const FD* f : fields) {
    const int n = f->is_repeated() ? r->FieldSize(*m, f) : 1;
    for (int i = 0; i < n; ++i) {
      switch (f->cpp_type()) {
        case FD::CPPTYPE_MESSAGE:
          ZeroNegativeZeros(f->is_repeated() ? r->MutableRepeatedMessage(m, f, i)
                                             : r->MutableMessage(m, f));
          break;
        case FD::CPPTYPE_DOUBLE:
          if (const double v = f->is_repeated() ? r->GetRepeatedDouble(*m, f, i) : r->GetDouble(*m, f);
              v == 0 && std::signbit(v)) {
            f->is_repeated() ? r->SetRepeatedDouble(m, f, i, 0.0) : r->SetDouble(m, f, 0.0);
          }
          break;
        case FD::CPPTYPE_FLOAT:
          if (const float v = f->is_repeated() ? r->GetRepeatedFloat(*m, f, i) : r->GetFloat(*m, f);
              v == 0 && std::signbit(v)) {
            f->is_repeated() ? r->SetRepeatedFloat(m, f, i, 0.0f) : r->SetFloat(m, f, 0.0f);
          }
          break;
        default:
          break;
      }
    }
  }
}

}  // namespace

absl::StatusOr<dolsim::v1::ExperimentSpec> ParseSpecJson(std::string_view json) {
  // protobuf's parser is lenient (trailing commas, single quotes, bare and duplicate keys): the
  // syntax is checked strictly first, with the position of the first problem.
  if (absl::Status strict = CheckStrictJson(json); !strict.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("spec ", strict.message()));
  }
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  options.case_insensitive_enum_parsing = false;
  dolsim::v1::ExperimentSpec spec;
  const auto status = google::protobuf::util::JsonStringToMessage(
      google::protobuf::StringPiece(json.data(), json.size()), &spec, options);
  if (!status.ok()) {
    return absl::InvalidArgumentError(ExplainParseError(std::string(status.message())));
  }
  ZeroNegativeZeros(&spec);
  return spec;
}

std::string CanonicalSpecJson(const dolsim::v1::ExperimentSpec& spec) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = false;
  options.always_print_primitive_fields = false;
  options.always_print_enums_as_ints = false;
  options.preserve_proto_field_names = false;
  std::string out;
  const auto status = google::protobuf::util::MessageToJsonString(spec, &out, options);
  // Printing fails only for messages that cannot exist here (Any with an unknown type).
  assert(status.ok());
  (void)status;
  return out;
}

}  // namespace dolsim::spec

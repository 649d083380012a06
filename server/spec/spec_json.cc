#include "dolsim/spec/spec_json.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <regex>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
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

// Levenshtein distance, case-insensitive (names here are short).
size_t EditDistance(std::string_view a, std::string_view b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      const bool same = absl::ascii_tolower(static_cast<unsigned char>(a[i - 1])) ==
                        absl::ascii_tolower(static_cast<unsigned char>(b[j - 1]));
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (same ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

// The closest candidate within max(2, a third of its length) edits, ties to the first.
std::string Closest(std::string_view name, const std::vector<std::string>& candidates) {
  std::string best;
  size_t best_distance = std::numeric_limits<size_t>::max();
  for (const std::string& c : candidates) {
    const size_t d = EditDistance(name, c);
    const size_t limit = std::max<size_t>(2, c.size() / 3);
    if (d <= limit && d < best_distance) {
      best = c;
      best_distance = d;
    }
  }
  return best;
}

// The message type at `proto_path` ("foraging.density_changes[0]") under `root`, or null.
const google::protobuf::Descriptor* TypeAt(const google::protobuf::Descriptor& root,
                                           const std::string& proto_path) {
  const google::protobuf::Descriptor* type = &root;
  if (proto_path.empty()) return type;
  const std::vector<std::string> pieces = absl::StrSplit(proto_path, '.');
  for (std::string piece : pieces) {
    piece = piece.substr(0, piece.find('['));
    const google::protobuf::FieldDescriptor* f = type->FindFieldByName(piece);
    if (f == nullptr) f = type->FindFieldByCamelcaseName(piece);
    if (f == nullptr || f->message_type() == nullptr) return nullptr;
    type = f->message_type();
    if (f->is_map()) type = type->map_value()->message_type();  // "map_field[key]"
    if (type == nullptr) return nullptr;
  }
  return type;
}

}  // namespace

std::string DidYouMeanField(const google::protobuf::Descriptor& type, std::string_view name) {
  std::vector<std::string> names;
  for (int i = 0; i < type.field_count(); ++i) names.push_back(type.field(i)->json_name());
  const std::string best = Closest(name, names);
  if (best.empty()) return "";
  return absl::StrCat("; did you mean ", best, "?",
                      absl::EqualsIgnoreCase(best, std::string(name)) ? " (names are case-sensitive)" : "");
}

std::string DidYouMeanEnum(const google::protobuf::EnumDescriptor& type, std::string_view name) {
  std::vector<std::string> names;
  for (int i = 0; i < type.value_count(); ++i) {
    if (type.value(i)->number() != 0) names.push_back(type.value(i)->name());
  }
  const std::string best = Closest(name, names);
  if (best.empty()) return "";
  return absl::StrCat("; did you mean ", best, "?",
                      absl::EqualsIgnoreCase(best, std::string(name)) ? " (names are case-sensitive)" : "");
}

// Rewrites protobuf 3.21's JSON parser messages into "path: problem" with JSON field names.
// Anything not recognised is passed through unchanged behind "spec JSON: ", so a different
// protobuf version degrades to its own (still field-naming) wording.
std::string ExplainParseError(const std::string& message,
                              const google::protobuf::Descriptor& root) {
  static const std::regex kUnknownField(R"(^(?:\(([^)]*)\) )?([^ :]+): Cannot find field\.$)");
  static const std::regex kBadValue(R"(^\(([^)]*)\): invalid value (.*) for type (\S+)$)");
  std::smatch m;
  if (std::regex_match(message, m, kUnknownField)) {
    const google::protobuf::Descriptor* parent = TypeAt(root, m[1].str());
    return absl::StrCat(JoinPath(ToJsonPath(m[1].str()), m[2].str()), ": unknown field",
                        parent != nullptr ? DidYouMeanField(*parent, m[2].str()) : "");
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
        std::string bare = value;  // the parser quotes the value: "alliance"
        if (bare.size() >= 2 && bare.front() == '"' && bare.back() == '"') {
          bare = bare.substr(1, bare.size() - 2);
        }
        return absl::StrCat(path, ": ", value, " is not a ", e->name(), "; allowed ",
                            AllowedEnumNames(*e), DidYouMeanEnum(*e, bare));
      }
      return absl::StrCat(path, ": ", value, " is not a ", type);
    }
    if (type.starts_with("TYPE_")) type = absl::AsciiStrToLower(type.substr(5));  // TYPE_INT32
    return absl::StrCat(path, ": ", value, " is not a valid ", type);
  }
  return absl::StrCat("spec JSON: ", message);
}

namespace {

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
    return absl::InvalidArgumentError(
        ExplainParseError(std::string(status.message()), *spec.GetDescriptor()));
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

#include "dolsim/spec/checks.h"

#include <optional>
#include <span>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace dolsim::spec {

using google::protobuf::FieldDescriptor;

absl::Status Errors::ToStatus() const {
  if (errors_.empty()) return absl::OkStatus();
  std::string message;
  if (errors_.size() <= kMaxListedErrors) {
    message = absl::StrJoin(errors_, "; ");
  } else {
    message = absl::StrCat(absl::StrJoin(std::span(errors_).first(kMaxListedErrors), "; "),
                           "; and ", errors_.size() - kMaxListedErrors, " more");
  }
  return absl::InvalidArgumentError(message);
}

std::string Index(const std::string& path, int i) { return absl::StrCat(path, "[", i, "]"); }

std::string AllowedNames(const google::protobuf::EnumDescriptor& type) {
  std::vector<std::string> names;
  for (int i = 0; i < type.value_count(); ++i) {
    if (type.value(i)->number() != 0) names.push_back(type.value(i)->name());
  }
  return absl::StrJoin(names, ", ");
}

void CheckEnum(Errors& errors, const std::string& path, int value,
               const google::protobuf::EnumDescriptor& type, ZeroValue zero) {
  const google::protobuf::EnumValueDescriptor* v = type.FindValueByNumber(value);
  if (v == nullptr) {
    errors.Add(absl::StrCat(path, ": ", value, " is not a ", type.name(), "; allowed ",
                            AllowedNames(type)));
  } else if (value == 0 && zero == ZeroValue::kMissing) {
    errors.Add(absl::StrCat(path, ": missing; allowed ", AllowedNames(type)));
  } else if (value == 0 && zero == ZeroValue::kRefused) {
    errors.Add(absl::StrCat(path, ": ", v->name(), " is not allowed; allowed ",
                            AllowedNames(type)));
  }
}

void CheckRange(Errors& errors, const std::string& path, double value, const Range& range) {
  if (!range.Contains(value)) {
    errors.Add(absl::StrCat(path, ": ", FormatNumber(value), " is out of range; allowed ",
                            range.ToString()));
  }
}

void CheckOverrideRanges(Errors& errors, const google::protobuf::Message& message,
                         const std::string& path) {
  const google::protobuf::Descriptor& type = *message.GetDescriptor();
  const google::protobuf::Reflection& reflection = *message.GetReflection();
  for (int i = 0; i < type.field_count(); ++i) {
    const FieldDescriptor& field = *type.field(i);
    if (field.cpp_type() == FieldDescriptor::CPPTYPE_BOOL) continue;  // any value is allowed
    if (!reflection.HasField(message, &field)) continue;
    const std::string field_path = absl::StrCat(path, ".", field.json_name());
    if (field.cpp_type() == FieldDescriptor::CPPTYPE_ENUM) {  // a known value; 0 = the default
      CheckEnum(errors, field_path, reflection.GetEnumValue(message, &field), *field.enum_type(),
                ZeroValue::kAllowed);
      continue;
    }
    double value = 0;
    switch (field.cpp_type()) {
      case FieldDescriptor::CPPTYPE_DOUBLE:
        value = reflection.GetDouble(message, &field);
        break;
      case FieldDescriptor::CPPTYPE_INT32:
        value = reflection.GetInt32(message, &field);
        break;
      default:
        errors.Add(absl::StrCat(field_path, ": internal error: unsupported field type"));
        continue;
    }
    const std::optional<ParamInfo> param = ParamOf(field);
    if (!param) {
      errors.Add(absl::StrCat(field_path, ": internal error: no allowed range declared"));
      continue;
    }
    CheckRange(errors, field_path, value, param->range);
  }
}

bool OverridesInRange(const google::protobuf::Message& overrides) {
  Errors scratch;
  CheckOverrideRanges(scratch, overrides, "");
  return scratch.size() == 0;
}

std::string Effective::ToString() const {
  return absl::StrCat(name, " ", FormatNumber(value), is_default ? " (default)" : "");
}

void CheckOrdered(Errors& errors, const std::string& path, std::initializer_list<Effective> chain,
                  bool strict) {
  const Effective* prev = nullptr;
  bool ok = true;
  for (const Effective& e : chain) {
    if (prev != nullptr && (strict ? !(prev->value < e.value) : !(prev->value <= e.value))) {
      ok = false;
    }
    prev = &e;
  }
  if (ok) return;
  std::vector<std::string> names, values;
  for (const Effective& e : chain) {
    names.push_back(e.name);
    values.push_back(e.ToString());
  }
  errors.Add(absl::StrCat(path, ": requires ", absl::StrJoin(names, strict ? " < " : " <= "),
                          "; got ", absl::StrJoin(values, ", ")));
}

}  // namespace dolsim::spec

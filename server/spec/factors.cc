#include "dolsim/spec/factors.h"

#include <rapidjson/document.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "dolsim/spec/spec_json.h"
#include "google/protobuf/message.h"

namespace dolsim::spec {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

// Shortest round-trip form; whole numbers without exponent or decimals.
std::string NumberText(double v) {
  if (v == std::trunc(v) && std::abs(v) < 1e15) {
    return absl::StrCat(static_cast<int64_t>(v + 0.0));  // + 0.0 folds -0 into 0
  }
  char buf[32];
  const auto result = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, result.ptr);
}

// The override messages of each kind (by proto field name): what a factor may reach into.
bool IsOverrideMessage(const Descriptor& kind, const FieldDescriptor& field) {
  if (kind.name() == "ForagingSpec") {
    return field.name() == "policy_overrides" || field.name() == "robot_overrides" ||
           field.name() == "arena_overrides" || field.name() == "timing";
  }
  return field.name() == "scenario" || field.name() == "radio" || field.name() == "network" ||
         field.name() == "filter" || field.name() == "app" || field.name() == "robot" ||
         field.name() == "measurement";
}

std::string OverrideMessages(const Descriptor& kind) {
  std::vector<std::string> names;
  for (int i = 0; i < kind.field_count(); ++i) {
    if (IsOverrideMessage(kind, *kind.field(i))) names.push_back(kind.field(i)->json_name());
  }
  return absl::StrJoin(names, ", ");
}

const FieldDescriptor* FindByJsonName(const Descriptor& type, std::string_view name) {
  for (int i = 0; i < type.field_count(); ++i) {
    if (type.field(i)->json_name() == name) return type.field(i);
  }
  return nullptr;
}

std::string TypeName(const FieldDescriptor& f) {
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE: return "a number";
    case FieldDescriptor::CPPTYPE_INT32: return "a whole number";
    case FieldDescriptor::CPPTYPE_BOOL: return "true or false";
    case FieldDescriptor::CPPTYPE_ENUM: {
      std::vector<std::string> names;
      const auto& type = *f.enum_type();
      for (int i = 0; i < type.value_count(); ++i) {
        if (type.value(i)->number() != 0) names.push_back(type.value(i)->name());
      }
      return absl::StrCat("one of ", absl::StrJoin(names, ", "));
    }
    default: return "a scalar";
  }
}

bool IsSupportedScalar(const FieldDescriptor& f) {
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
    case FieldDescriptor::CPPTYPE_INT32:
    case FieldDescriptor::CPPTYPE_BOOL:
    case FieldDescriptor::CPPTYPE_ENUM:
      return true;
    default:
      return false;
  }
}

const google::protobuf::Value& LevelOf(const dolsim::v1::ExperimentSpec& spec, int factor,
                                       int level) {
  return spec.factors(factor).values(level);
}

}  // namespace

absl::StatusOr<FactorField> ResolveFactorPath(const dolsim::v1::ExperimentSpec& spec,
                                              std::string_view path_view) {
  const bool sanet = spec.has_sanet();
  const Descriptor& kind = sanet ? *dolsim::v1::SanetSpec::descriptor()
                                 : *dolsim::v1::ForagingSpec::descriptor();
  const std::string kind_name = sanet ? "sanet" : "foraging";
  const std::string path(path_view);  // Debian's Abseil has its own absl::string_view
  std::string rest = path;
  if (rest.rfind(kind_name + ".", 0) == 0) rest = rest.substr(kind_name.size() + 1);
  if (rest.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "empty; give the JSON path of an override field of ", kind_name, " (in ",
        OverrideMessages(kind), "), e.g. ",
        sanet ? "radio.rangeM" : "policyOverrides.variableDelta.delta"));
  }
  const std::vector<std::string> parts = absl::StrSplit(rest, '.');
  FactorField out;
  const Descriptor* type = &kind;
  std::string walked = kind_name;
  for (size_t i = 0; i < parts.size(); ++i) {
    const FieldDescriptor* f = FindByJsonName(*type, parts[i]);
    if (f == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat("\"", path, "\": ", walked, " has no field \"",
                                                     parts[i], "\"",
                                                     DidYouMeanField(*type, parts[i])));
    }
    walked = absl::StrCat(walked, ".", f->json_name());
    out.chain.push_back(f);
    if (i == 0) {
      if (f->is_repeated() && type == &kind) {
        return absl::InvalidArgumentError(absl::StrCat(
            "\"", path, "\": ", walked, " is a list; ",
            f->name() == "density_changes" || f->name() == "speed_factor_pool"
                ? "lists cannot be factors"
                : "it is a built-in factor: give its levels there"));
      }
      if (f->name() == "class_thresholds") {
        return absl::InvalidArgumentError(absl::StrCat(
            "\"", path, "\": classThresholds cannot be a factor: the classes are read with one "
            "set of thresholds per experiment (give them in classThresholds, or ask the analysis "
            "for others); allowed: fields of ", OverrideMessages(kind)));
      }
      if (f->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE || !IsOverrideMessage(kind, *f)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "\"", path, "\": ", walked, " is not an override field; allowed: the fields of ",
            OverrideMessages(kind)));
      }
    }
    if (i + 1 < parts.size()) {
      if (f->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE || f->is_repeated()) {
        return absl::InvalidArgumentError(
            absl::StrCat("\"", path, "\": ", walked, " is a scalar; it has no field \"",
                         parts[i + 1], "\""));
      }
      type = f->message_type();
      continue;
    }
    // The last part: an optional scalar.
    if (f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
      std::vector<std::string> names;
      for (int j = 0; j < f->message_type()->field_count(); ++j) {
        names.push_back(f->message_type()->field(j)->json_name());
      }
      return absl::InvalidArgumentError(absl::StrCat(
          "\"", path, "\": ", walked, " is a message, not a scalar; name one of its fields (",
          absl::StrJoin(names, ", "), ")"));
    }
    if (f->is_repeated() || !f->has_presence() || !IsSupportedScalar(*f)) {
      return absl::InvalidArgumentError(
          absl::StrCat("\"", path, "\": ", walked, " is not an optional scalar override field"));
    }
  }
  std::vector<std::string> names;
  for (const FieldDescriptor* f : out.chain) names.push_back(f->json_name());
  out.path = absl::StrJoin(names, ".");
  return out;
}

absl::StatusOr<LevelValue> CheckLevelType(const FactorField& field,
                                          const google::protobuf::Value& value) {
  const FieldDescriptor& f = field.field();
  const auto wrong = [&](std::string got) {
    return absl::InvalidArgumentError(
        absl::StrCat(got, " is not ", TypeName(f), " (", field.path, " is ",
                     f.cpp_type() == FieldDescriptor::CPPTYPE_ENUM ? f.enum_type()->name()
                                                                    : f.cpp_type_name(),
                     ")"));
  };
  const auto shown = [](const google::protobuf::Value& v) -> std::string {
    switch (v.kind_case()) {
      case google::protobuf::Value::kNumberValue: return NumberText(v.number_value());
      case google::protobuf::Value::kStringValue: return absl::StrCat("\"", v.string_value(), "\"");
      case google::protobuf::Value::kBoolValue: return v.bool_value() ? "true" : "false";
      case google::protobuf::Value::kNullValue: return "null";
      case google::protobuf::Value::kListValue: return "a list";
      case google::protobuf::Value::kStructValue: return "an object";
      default: return "nothing";
    }
  };
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
      if (value.kind_case() != google::protobuf::Value::kNumberValue ||
          !std::isfinite(value.number_value())) {
        return wrong(shown(value));
      }
      return LevelValue{NumberText(value.number_value()), value.number_value() + 0.0};
    case FieldDescriptor::CPPTYPE_INT32: {
      if (value.kind_case() != google::protobuf::Value::kNumberValue) return wrong(shown(value));
      const double v = value.number_value();
      if (!(v == std::trunc(v)) || v < std::numeric_limits<int32_t>::min() ||
          v > std::numeric_limits<int32_t>::max()) {
        return wrong(shown(value));
      }
      return LevelValue{NumberText(v), v + 0.0};
    }
    case FieldDescriptor::CPPTYPE_BOOL:
      if (value.kind_case() != google::protobuf::Value::kBoolValue) return wrong(shown(value));
      return LevelValue{value.bool_value() ? "true" : "false", value.bool_value() ? 1.0 : 0.0};
    case FieldDescriptor::CPPTYPE_ENUM: {
      if (value.kind_case() != google::protobuf::Value::kStringValue) return wrong(shown(value));
      const google::protobuf::EnumValueDescriptor* v =
          f.enum_type()->FindValueByName(value.string_value());
      if (v == nullptr || v->number() == 0) {
        return absl::InvalidArgumentError(absl::StrCat(
            wrong(shown(value)).message(), DidYouMeanEnum(*f.enum_type(), value.string_value())));
      }
      return LevelValue{v->name(), static_cast<double>(v->number())};
    }
    default:
      return wrong(shown(value));
  }
}

void SetLevel(Message& kind, const FactorField& field, const google::protobuf::Value& value) {
  Message* m = &kind;
  for (size_t i = 0; i + 1 < field.chain.size(); ++i) {
    m = m->GetReflection()->MutableMessage(m, field.chain[i]);
  }
  const FieldDescriptor& f = field.field();
  const Reflection& r = *m->GetReflection();
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
      r.SetDouble(m, &f, value.number_value() + 0.0);
      break;
    case FieldDescriptor::CPPTYPE_INT32:
      r.SetInt32(m, &f, static_cast<int32_t>(value.number_value()));
      break;
    case FieldDescriptor::CPPTYPE_BOOL:
      r.SetBool(m, &f, value.bool_value());
      break;
    case FieldDescriptor::CPPTYPE_ENUM:
      r.SetEnum(m, &f, f.enum_type()->FindValueByName(value.string_value()));
      break;
    default:
      break;
  }
}

int64_t FactorCells(const dolsim::v1::ExperimentSpec& spec) {
  int64_t cells = 1;
  for (const dolsim::v1::Factor& factor : spec.factors()) {
    cells *= factor.values_size();
    if (cells > kMaxFactorCells * kMaxFactorValues) break;  // no overflow; already too many
  }
  return cells;
}

std::vector<std::vector<int>> FactorCombinations(const dolsim::v1::ExperimentSpec& spec) {
  std::vector<std::vector<int>> out(1);
  for (const dolsim::v1::Factor& factor : spec.factors()) {
    std::vector<std::vector<int>> next;
    next.reserve(out.size() * factor.values_size());
    for (const std::vector<int>& prefix : out) {
      for (int j = 0; j < factor.values_size(); ++j) {
        next.push_back(prefix);
        next.back().push_back(j);
      }
    }
    out = std::move(next);
  }
  return out;
}

dolsim::v1::ExperimentSpec SpecAtLevels(const dolsim::v1::ExperimentSpec& spec,
                                        std::span<const int> levels) {
  dolsim::v1::ExperimentSpec out = spec;
  out.clear_factors();
  Message& kind = spec.has_sanet() ? static_cast<Message&>(*out.mutable_sanet())
                                   : static_cast<Message&>(*out.mutable_foraging());
  for (int i = 0; i < spec.factors_size() && i < static_cast<int>(levels.size()); ++i) {
    absl::StatusOr<FactorField> field = ResolveFactorPath(spec, spec.factors(i).path());
    if (!field.ok()) continue;  // REQUIRES valid: never taken
    SetLevel(kind, *field, LevelOf(spec, i, levels[i]));
  }
  return out;
}

std::vector<dolsim::v1::FactorLevel> FactorLevelsAt(const dolsim::v1::ExperimentSpec& spec,
                                                    std::span<const int> levels) {
  std::vector<dolsim::v1::FactorLevel> out;
  for (int i = 0; i < spec.factors_size() && i < static_cast<int>(levels.size()); ++i) {
    absl::StatusOr<FactorField> field = ResolveFactorPath(spec, spec.factors(i).path());
    if (!field.ok()) continue;
    absl::StatusOr<LevelValue> value = CheckLevelType(*field, LevelOf(spec, i, levels[i]));
    if (!value.ok()) continue;
    dolsim::v1::FactorLevel& level = out.emplace_back();
    level.set_path(field->path);
    level.set_value(value->text);
    level.set_number(value->number);
  }
  return out;
}

std::string FactorLevelsJson(std::span<const dolsim::v1::FactorLevel> levels) {
  std::string out = "[";
  const auto quote = [](std::string_view s) {
    std::string q = "\"";
    for (char c : s) {
      if (c == '"' || c == '\\') q += '\\';
      if (static_cast<unsigned char>(c) < 0x20) {
        char buf[8];
        std::snprintf(buf, sizeof buf, "\\u%04x", c);
        q += buf;
        continue;
      }
      q += c;
    }
    return q + "\"";
  };
  for (size_t i = 0; i < levels.size(); ++i) {
    if (i > 0) out += ",";
    const double n = levels[i].number();
    absl::StrAppend(&out, "{\"path\":", quote(levels[i].path()), ",\"value\":",
                    quote(levels[i].value()), ",\"number\":",
                    std::isfinite(n) ? NumberText(n) : std::string("0"), "}");
  }
  return out + "]";
}

std::vector<dolsim::v1::FactorLevel> ParseFactorLevelsJson(std::string_view json) {
  std::vector<dolsim::v1::FactorLevel> out;
  rapidjson::Document doc;
  doc.Parse(json.data(), json.size());
  if (doc.HasParseError() || !doc.IsArray()) return out;
  for (const rapidjson::Value& item : doc.GetArray()) {
    if (!item.IsObject()) continue;
    dolsim::v1::FactorLevel& level = out.emplace_back();
    if (auto it = item.FindMember("path"); it != item.MemberEnd() && it->value.IsString()) {
      level.set_path(it->value.GetString(), it->value.GetStringLength());
    }
    if (auto it = item.FindMember("value"); it != item.MemberEnd() && it->value.IsString()) {
      level.set_value(it->value.GetString(), it->value.GetStringLength());
    }
    if (auto it = item.FindMember("number"); it != item.MemberEnd() && it->value.IsNumber()) {
      level.set_number(it->value.GetDouble());
    }
  }
  return out;
}

std::string FactorLevelsLabel(std::span<const dolsim::v1::FactorLevel> levels) {
  std::vector<std::string> parts;
  for (const dolsim::v1::FactorLevel& l : levels) parts.push_back(l.path() + "=" + l.value());
  return absl::StrJoin(parts, ", ");
}

absl::StatusOr<std::vector<int>> LevelIndices(const dolsim::v1::ExperimentSpec& spec,
                                              std::span<const dolsim::v1::FactorLevel> levels) {
  std::vector<int> out;
  for (int i = 0; i < spec.factors_size(); ++i) {
    absl::StatusOr<FactorField> field = ResolveFactorPath(spec, spec.factors(i).path());
    if (!field.ok()) return field.status();
    const dolsim::v1::FactorLevel* stored = nullptr;
    for (const dolsim::v1::FactorLevel& l : levels) {
      if (l.path() == field->path) stored = &l;
    }
    if (stored == nullptr) {
      return absl::InvalidArgumentError(
          absl::StrCat("no level of factor ", field->path, " in the run's factor levels"));
    }
    int index = -1;
    for (int j = 0; j < spec.factors(i).values_size(); ++j) {
      absl::StatusOr<LevelValue> v = CheckLevelType(*field, LevelOf(spec, i, j));
      if (v.ok() && v->text == stored->value()) index = j;
    }
    if (index < 0) {
      return absl::InvalidArgumentError(absl::StrCat("factor ", field->path, ": level ",
                                                     stored->value(), " is not one of its values"));
    }
    out.push_back(index);
  }
  return out;
}


namespace {

// The canonical paths of the spec's factors, in its order ("" for a path that does not resolve).
std::vector<std::string> FactorPaths(const dolsim::v1::ExperimentSpec& spec) {
  std::vector<std::string> out;
  for (const dolsim::v1::Factor& f : spec.factors()) {
    absl::StatusOr<FactorField> field = ResolveFactorPath(spec, f.path());
    out.push_back(field.ok() ? field->path : std::string());
  }
  return out;
}

// The levels of factor i as text, in the spec's order ("" for a value of the wrong type).
std::vector<std::string> LevelTexts(const dolsim::v1::ExperimentSpec& spec, int i,
                                    const FactorField& field) {
  std::vector<std::string> out;
  for (int j = 0; j < spec.factors(i).values_size(); ++j) {
    absl::StatusOr<LevelValue> v = CheckLevelType(field, LevelOf(spec, i, j));
    out.push_back(v.ok() ? v->text : std::string());
  }
  return out;
}

}  // namespace

std::string FactorValuesText(const dolsim::v1::ExperimentSpec& spec, int factor) {
  absl::StatusOr<FactorField> field = ResolveFactorPath(spec, spec.factors(factor).path());
  if (!field.ok()) return "[]";
  return absl::StrCat("[", absl::StrJoin(LevelTexts(spec, factor, *field), ", "), "]");
}

absl::StatusOr<std::vector<int>> MatchFactorLevels(const dolsim::v1::ExperimentSpec& spec,
                                                   std::span<const std::string> named,
                                                   std::string_view field_view) {
  const std::string field(field_view);
  const std::vector<std::string> paths = FactorPaths(spec);
  std::vector<int> out(paths.size(), -1);
  const std::string kind_prefix = spec.has_sanet() ? "sanet." : "foraging.";
  for (size_t n = 0; n < named.size(); ++n) {
    const std::string where = absl::StrCat(field, "[", n, "]");
    const std::string& text = named[n];
    const size_t eq = text.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == text.size()) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, ": '", text, "' is not path=value (e.g. policyOverrides.variableDelta.delta=0.005)"));
    }
    std::string path = text.substr(0, eq);
    const std::string value = text.substr(eq + 1);
    if (path.rfind(kind_prefix, 0) == 0) path = path.substr(kind_prefix.size());
    const auto it = std::find(paths.begin(), paths.end(), path);
    if (it == paths.end()) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, ": ", path, " is not a factor of the experiment; allowed ",
          paths.empty() ? "none (the experiment has no factors)"
                        : absl::StrCat("[", absl::StrJoin(paths, ", "), "]")));
    }
    const int i = static_cast<int>(it - paths.begin());
    if (out[static_cast<size_t>(i)] >= 0) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": ", path, " is named twice"));
    }
    absl::StatusOr<FactorField> resolved = ResolveFactorPath(spec, spec.factors(i).path());
    if (!resolved.ok()) return resolved.status();
    const std::vector<std::string> levels = LevelTexts(spec, i, *resolved);
    int index = -1;
    for (size_t j = 0; j < levels.size() && index < 0; ++j) {
      if (levels[j] == value) index = static_cast<int>(j);
    }
    const FieldDescriptor::CppType type = resolved->field().cpp_type();
    if (index < 0 && (type == FieldDescriptor::CPPTYPE_DOUBLE ||
                      type == FieldDescriptor::CPPTYPE_INT32)) {
      double number = 0;
      const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), number);
      if (ec == std::errc() && end == value.data() + value.size()) {
        for (size_t j = 0; j < levels.size() && index < 0; ++j) {
          absl::StatusOr<LevelValue> v = CheckLevelType(*resolved, LevelOf(spec, i, j));
          if (v.ok() && v->number == number) index = static_cast<int>(j);
        }
      }
    }
    if (index < 0) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": ", value, " is not a level of ",
                                                     path, "; allowed ",
                                                     FactorValuesText(spec, i)));
    }
    out[static_cast<size_t>(i)] = index;
  }
  return out;
}

absl::Status RequireEveryFactor(const dolsim::v1::ExperimentSpec& spec,
                                std::span<const int> indices, std::string_view field) {
  const std::vector<std::string> paths = FactorPaths(spec);
  for (size_t i = 0; i < paths.size(); ++i) {
    if (i < indices.size() && indices[i] >= 0) continue;
    return absl::InvalidArgumentError(absl::StrCat(
        std::string(field), ": no level of factor ", paths[i],
        " given; a cell has one level of every factor: add ", paths[i], "=V with V in ",
        FactorValuesText(spec, static_cast<int>(i))));
  }
  return absl::OkStatus();
}

bool HasFactorLevels(const dolsim::v1::ExperimentSpec& spec, std::span<const int> indices,
                     std::span<const dolsim::v1::FactorLevel> levels) {
  for (size_t i = 0; i < indices.size() && static_cast<int>(i) < spec.factors_size(); ++i) {
    if (indices[i] < 0) continue;
    const int factor = static_cast<int>(i);
    absl::StatusOr<FactorField> field = ResolveFactorPath(spec, spec.factors(factor).path());
    if (!field.ok()) return false;
    absl::StatusOr<LevelValue> v = CheckLevelType(*field, LevelOf(spec, factor, indices[i]));
    if (!v.ok()) return false;
    bool found = false;
    for (const dolsim::v1::FactorLevel& l : levels) {
      found |= l.path() == field->path && l.value() == v->text;
    }
    if (!found) return false;
  }
  return true;
}

}  // namespace dolsim::spec

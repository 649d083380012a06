// ParameterReference(): docs/parameters.md from the spec's descriptors.
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "dolsim/spec/params.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::spec {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;

std::string TypeName(const FieldDescriptor& f) {
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE: return "number";
    case FieldDescriptor::CPPTYPE_INT32: return "integer";
    case FieldDescriptor::CPPTYPE_BOOL: return "bool";
    case FieldDescriptor::CPPTYPE_ENUM: return "enum";
    default: return f.type_name();
  }
}

// An enum's names without its *_UNSPECIFIED zero value, and what the zero value means.
std::string EnumNames(const google::protobuf::EnumDescriptor& type) {
  std::vector<std::string> names;
  for (int i = 0; i < type.value_count(); ++i) {
    if (type.value(i)->number() != 0) names.push_back(type.value(i)->name());
  }
  return absl::StrJoin(names, ", ");
}

std::string Escape(std::string text) {  // a table cell: no bare '|'
  std::string out;
  for (char c : text) {
    if (c == '|') out += '\\';
    out += c;
  }
  return out;
}

struct Section {
  std::string path;
  const Descriptor* type;
};

// The messages under a kind, depth first in field order, with their JSON paths.
void Collect(const Descriptor& type, const std::string& path, std::vector<Section>& out) {
  bool has_scalar = false;
  for (int i = 0; i < type.field_count(); ++i) {
    const FieldDescriptor& f = *type.field(i);
    if (!f.is_repeated() && f.cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE && f.has_presence()) {
      has_scalar = true;
    }
  }
  if (has_scalar) out.push_back({path, &type});
  for (int i = 0; i < type.field_count(); ++i) {
    const FieldDescriptor& f = *type.field(i);
    if (f.is_repeated() || f.cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE) continue;
    Collect(*f.message_type(), path.empty() ? f.json_name() : absl::StrCat(path, ".", f.json_name()),
            out);
  }
}

}  // namespace

std::string ParameterReference() {
  // The engine's defaults by field, robot constants per model.
  std::map<const FieldDescriptor*, std::vector<std::pair<std::string, double>>> engine;
  for (const EngineDefault& d : EngineDefaults()) engine[d.field].push_back({d.context, d.value});

  std::string out =
      "# Model parameters\n\n"
      "Generated from the `(dolsim.v1.param)` options of `proto/dolsim/v1/spec.proto` "
      "(`proto/dolsim/v1/param.proto`) by `cmake --build build --target parameters_md`; "
      "`ParamsTest.ReferenceIsCurrent` fails when this file is stale. Do not edit by hand.\n\n"
      "Every field below is optional: unset means the default, which is the engine's "
      "(`ParamsTest.EngineDefaultsEqualDeclared` checks that they agree). A value outside the "
      "allowed range is refused naming the field, the value and the range; `[a, b]` is closed, "
      "`(a, b)` open. Rules between fields (\"requires pMin <= pInit <= pMax\") are in the "
      "comments of spec.proto and in each kind's `server/tasks/<kind>/<kind>_model.cc`. A path is "
      "relative to its kind (`foraging.` or `sanet.` in a spec), as a factor's path is.\n";
  const dolsim::v1::ExperimentSpec& root = dolsim::v1::ExperimentSpec::default_instance();
  for (const char* kind : {"foraging", "sanet"}) {
    const FieldDescriptor& kind_field = *root.GetDescriptor()->FindFieldByName(kind);
    absl::StrAppend(&out, "\n## ", kind, " (`", kind_field.message_type()->full_name(), "`)\n");
    std::vector<Section> sections;
    for (int i = 0; i < kind_field.message_type()->field_count(); ++i) {
      const FieldDescriptor& f = *kind_field.message_type()->field(i);
      if (f.is_repeated() || f.cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE) continue;
      Collect(*f.message_type(), f.json_name(), sections);
    }
    for (const Section& section : sections) {
      absl::StrAppend(&out, "\n### ", section.path, " (`", section.type->name(), "`)\n\n",
                      "| path | type | unit | allowed | default |\n|---|---|---|---|---|\n");
      for (int i = 0; i < section.type->field_count(); ++i) {
        const FieldDescriptor& f = *section.type->field(i);
        if (f.is_repeated() || f.cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) continue;
        const std::optional<ParamInfo> param = ParamOf(f);
        std::string allowed, unit, def;
        if (param) {
          unit = param->unit;
          allowed = param->range.ToString();
          if (param->default_value) def = FormatNumber(*param->default_value);
          if (!param->default_note.empty()) {
            def = def.empty() ? param->default_note : absl::StrCat(def, " (", param->default_note, ")");
          }
        } else if (f.cpp_type() == FieldDescriptor::CPPTYPE_BOOL) {
          allowed = "true, false";
        } else if (f.cpp_type() == FieldDescriptor::CPPTYPE_ENUM) {
          allowed = EnumNames(*f.enum_type());
          def = absl::StrCat("unset = ", f.enum_type()->value(0)->name(), " (see spec.proto)");
        }
        if (auto it = engine.find(&f); it != engine.end() && (!param || !param->default_value)) {
          std::vector<std::string> values;
          for (const auto& [context, value] : it->second) {
            const std::string v = f.cpp_type() == FieldDescriptor::CPPTYPE_BOOL
                                      ? (value != 0 ? "true" : "false")
                                      : FormatNumber(value);
            values.push_back(context.empty() ? v : absl::StrCat(context, " ", v));
          }
          const std::string from_engine = absl::StrJoin(values, ", ");
          def = def.empty() || f.cpp_type() == FieldDescriptor::CPPTYPE_BOOL
                    ? from_engine
                    : absl::StrCat(from_engine, "; ", def);
        }
        absl::StrAppend(&out, "| `", section.path, ".", f.json_name(), "` | ", TypeName(f), " | ",
                        unit, " | ", Escape(allowed), " | ", Escape(def), " |\n");
      }
    }
  }
  return out;
}

}  // namespace dolsim::spec

// The declared parameters (server/spec/params.h, proto/dolsim/v1/param.proto): the engine's
// defaults equal the declared ones, every numeric override field is declared and mapped by an
// adapter, and docs/parameters.md is the generator's current output.
#include "dolsim/spec/params.h"

#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "dolsim/spec/validate.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::spec {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;

// Every optional scalar field below the two kinds (the override messages' fields).
void OverrideFields(const Descriptor& type, int depth, std::vector<const FieldDescriptor*>& out) {
  for (int i = 0; i < type.field_count(); ++i) {
    const FieldDescriptor& f = *type.field(i);
    if (f.is_repeated()) continue;
    if (f.cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
      OverrideFields(*f.message_type(), depth + 1, out);
    } else if (depth > 0 && f.has_presence()) {
      out.push_back(&f);
    }
  }
}

std::vector<const FieldDescriptor*> AllOverrideFields() {
  std::vector<const FieldDescriptor*> out;
  for (const char* kind : {"foraging", "sanet"}) {
    const FieldDescriptor* f = dolsim::v1::ExperimentSpec::descriptor()->FindFieldByName(kind);
    OverrideFields(*f->message_type(), 0, out);
  }
  return out;
}

bool Numeric(const FieldDescriptor& f) {
  return f.cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE ||
         f.cpp_type() == FieldDescriptor::CPPTYPE_INT32;
}

TEST(ParamsTest, EveryNumericOverrideFieldIsDeclared) {
  const std::vector<const FieldDescriptor*> fields = AllOverrideFields();
  ASSERT_GT(fields.size(), 150u);
  int numeric = 0;
  for (const FieldDescriptor* f : fields) {
    const std::optional<ParamInfo> p = ParamOf(*f);
    if (!Numeric(*f)) {
      EXPECT_FALSE(p.has_value()) << f->full_name() << ": only numbers have ranges";
      continue;
    }
    ++numeric;
    ASSERT_TRUE(p.has_value()) << f->full_name() << " has no (dolsim.v1.param) option";
    EXPECT_LE(p->range.lo, p->range.hi) << f->full_name();
    EXPECT_TRUE(p->default_value.has_value() || !p->default_note.empty())
        << f->full_name() << ": declare default_value, or say in default_note where it comes from";
    // A default outside the range is a sentinel ("0 = T_L"), which default_note must explain.
    if (p->default_value && !p->range.Contains(*p->default_value)) {
      EXPECT_FALSE(p->default_note.empty())
          << f->full_name() << ": default " << *p->default_value << " is outside "
          << p->range.ToString() << " without a note";
    }
  }
  EXPECT_EQ(numeric, 162);
}

TEST(ParamsTest, EngineDefaultsEqualDeclared) {
  const std::vector<EngineDefault> defaults = EngineDefaults();
  std::set<const FieldDescriptor*> mapped;
  int compared = 0;
  for (const EngineDefault& d : defaults) {
    ASSERT_NE(d.field, nullptr) << "an adapter line names a field spec.proto does not have";
    mapped.insert(d.field);
    const std::optional<ParamInfo> p = ParamOf(*d.field);
    if (!p || !p->default_value) continue;
    EXPECT_EQ(d.value, *p->default_value)
        << d.field->full_name() << ": the engine's default is " << FormatNumber(d.value)
        << ", spec.proto declares " << FormatNumber(*p->default_value);
    EXPECT_TRUE(d.context.empty()) << d.field->full_name();
    ++compared;
  }
  EXPECT_GT(compared, 120);
  // Every declared number reaches the engine through an adapter line, and a model-dependent
  // default (no default_value) is read once per robot model.
  for (const FieldDescriptor* f : AllOverrideFields()) {
    if (!Numeric(*f)) continue;
    EXPECT_TRUE(mapped.count(f)) << f->full_name() << " is declared but no adapter maps it";
    const std::optional<ParamInfo> p = ParamOf(*f);
    if (p && !p->default_value) {
      int models = 0;
      for (const EngineDefault& d : defaults) models += d.field == f && !d.context.empty();
      EXPECT_EQ(models, 2) << f->full_name();
    }
  }
}

// A changed declaration changes what validation accepts: the range comes from the option.
TEST(ParamsTest, ValidationReadsTheDeclaredRange) {
  const FieldDescriptor* delta =
      dolsim::v1::VariableDeltaOverrides::descriptor()->FindFieldByName("delta");
  ASSERT_NE(delta, nullptr);
  const std::optional<ParamInfo> p = ParamOf(*delta);
  ASSERT_TRUE(p.has_value());
  EXPECT_EQ(p->range.ToString(), "[0, 1]");
  EXPECT_EQ(p->unit, "1/s");
  EXPECT_EQ(AllowedRange(*delta), "[0, 1] 1/s");
  const std::string spec = R"({"instances": 1, "foraging": {"robot": "SBOT", "groupSizes": [2],
      "densities": [0.01], "policies": ["VARIABLE_DELTA"], "durationS": 100,
      "policyOverrides": {"variableDelta": {"delta": 1.5}}}})";
  absl::StatusOr<dolsim::v1::ExperimentSpec> parsed = ParseSpecJson(spec);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  const absl::Status s = ValidateSpec(*parsed);
  EXPECT_EQ(s.message(),
            "foraging.policyOverrides.variableDelta.delta: 1.5 is out of range; allowed [0, 1]");
  const FieldDescriptor* low = dolsim::v1::AllianceOverrides::descriptor()->FindFieldByName("low_s");
  EXPECT_EQ(ParamOf(*low)->range.ToString(), "(-inf, 1000000]");
  const FieldDescriptor* flag =
      dolsim::v1::ArenaOverrides::descriptor()->FindFieldByName("spread_rest_points");
  EXPECT_FALSE(ParamOf(*flag).has_value());
  EXPECT_EQ(AllowedRange(*flag), "");
}

TEST(ParamsTest, ReferenceIsCurrent) {
  const std::string path = std::string(DOLSIM_SOURCE_DIR_PATH) + "/docs/parameters.md";
  std::ifstream in(path, std::ios::binary);
  ASSERT_TRUE(in.good()) << path << " is missing: cmake --build build --target parameters_md";
  std::stringstream text;
  text << in.rdbuf();
  const std::string want = ParameterReference();
  EXPECT_TRUE(text.str() == want)
      << "docs/parameters.md is stale: run `cmake --build build --target parameters_md` and "
         "commit it";
  EXPECT_NE(want.find("| `policyOverrides.variableDelta.delta` | number | 1/s | [0, 1] | 0.005 |"),
            std::string::npos);
}

}  // namespace
}  // namespace dolsim::spec

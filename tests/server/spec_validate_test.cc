// ValidateSpec (server/spec/validate.cc): each class of error is InvalidArgument naming the field
// in JSON spelling, the value and the allowed range.
#include "dolsim/spec/validate.h"

#include <cmath>
#include <limits>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "dolsim/spec/spec_json.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"

namespace dolsim::spec {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

// A valid spec; each test breaks one thing. `foraging_patch` and `top_patch` are JSON members
// ("key": value, ...) that replace or add keys of the foraging object and of the top level.
std::string SpecJson(const std::string& foraging_patch = "", const std::string& top_patch = "") {
  const auto parse = [](const std::string& json) {
    google::protobuf::Struct s;
    const auto status = google::protobuf::util::JsonStringToMessage(json, &s);
    EXPECT_TRUE(status.ok()) << status.ToString() << "\n" << json;
    return s;
  };
  google::protobuf::Struct spec = parse(R"({
    "name": "t", "seed": 1, "instances": 5,
    "foraging": {"robot": "SBOT", "groupSizes": [2, 4], "densities": [0.005, 0.01],
                 "policies": ["VARIABLE_DELTA", "ALWAYS_OUT"], "durationS": 2400}})");
  const google::protobuf::Struct top = parse("{" + top_patch + "}");
  for (const auto& [key, value] : top.fields()) (*spec.mutable_fields())[key] = value;
  const google::protobuf::Struct patch = parse("{" + foraging_patch + "}");
  google::protobuf::Struct& foraging = *(*spec.mutable_fields())["foraging"].mutable_struct_value();
  for (const auto& [key, value] : patch.fields()) (*foraging.mutable_fields())[key] = value;
  std::string json;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(spec, &json).ok());
  return json;
}

v1::ExperimentSpec Parse(const std::string& json) {
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status() << "\n" << json;
  return spec.ok() ? *spec : v1::ExperimentSpec();
}

// The validation message of a spec that must be refused.
std::string Refusal(const v1::ExperimentSpec& spec) {
  const absl::Status status = ValidateSpec(spec);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  return std::string(status.message());
}
std::string Refusal(const std::string& json) { return Refusal(Parse(json)); }

TEST(ValidateSpecTest, BaseSpecIsValid) {
  const absl::Status status = ValidateSpec(Parse(SpecJson()));
  EXPECT_TRUE(status.ok()) << status;
}

TEST(ValidateSpecTest, NegativeDensity) {
  EXPECT_EQ(Refusal(SpecJson(R"("densities": [0.01, -0.01])")),
            "foraging.densities[1]: -0.01 is out of range; allowed [0, 1]");
}

TEST(ValidateSpecTest, DensityAboveOne) {
  EXPECT_EQ(Refusal(SpecJson(R"("densities": [1.5])")),
            "foraging.densities[0]: 1.5 is out of range; allowed [0, 1]");
}

TEST(ValidateSpecTest, NotANumberIsOutOfRange) {
  // Protobuf's JSON mapping accepts "NaN" and "Infinity" for doubles.
  EXPECT_EQ(Refusal(SpecJson(R"("densities": ["NaN"])")),
            "foraging.densities[0]: NaN is out of range; allowed [0, 1]");
  EXPECT_EQ(Refusal(SpecJson(R"("durationS": "Infinity")")),
            "foraging.durationS: inf is out of range; allowed (0, 1000000]");
}

TEST(ValidateSpecTest, EmptyFactorLists) {
  EXPECT_EQ(Refusal(SpecJson(R"("groupSizes": [])")),
            "foraging.groupSizes: empty; give at least one group size in [1, 20]");
  EXPECT_EQ(Refusal(SpecJson(R"("densities": [])")),
            "foraging.densities: empty; give at least one prey density (1/s) in [0, 1]");
  EXPECT_EQ(Refusal(SpecJson(R"("policies": [])")),
            "foraging.policies: empty; give at least one of VARIABLE_DELTA, FIXED_DELTA, "
            "ALLIANCE, LI, ALWAYS_OUT");
}

TEST(ValidateSpecTest, GroupSizeZeroNegativeOrTooBig) {
  EXPECT_EQ(Refusal(SpecJson(R"("groupSizes": [0])")),
            "foraging.groupSizes[0]: 0 is out of range; allowed [1, 20]");
  EXPECT_EQ(Refusal(SpecJson(R"("groupSizes": [2, -3])")),
            "foraging.groupSizes[1]: -3 is out of range; allowed [1, 20]");
  EXPECT_EQ(Refusal(SpecJson(R"("groupSizes": [21])")),
            "foraging.groupSizes[0]: 21 is out of range; allowed [1, 20] (the nest holds 20 "
            "robots: floor(pi N_T^2 / ((sqrt(3) / 2) (2.2 r)^2)) with N_T = nestRadiusM "
            "0.3 (default), r = robotOverrides.bodyRadiusM 0.058 (the robot model's))");
  EXPECT_EQ(Refusal(SpecJson(R"("groupSizes": [201], "arenaOverrides": {"nestRadiusM": 1.1})")),
            "foraging.groupSizes[0]: 201 is out of range; allowed [1, 200]");
}

// The nest's capacity follows from its radius and the robot's (arena_geometry.h), not a constant.
TEST(ValidateSpecTest, GroupSizesUpToWhatTheNestHolds) {
  // A wider nest holds more: 0.6 m holds 80 s-bots.
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(
                               R"("groupSizes": [80], "arenaOverrides": {"nestRadiusM": 0.6})")))
                  .ok());
  EXPECT_EQ(Refusal(SpecJson(R"("groupSizes": [81], "arenaOverrides": {"nestRadiusM": 0.6})")),
            "foraging.groupSizes[0]: 81 is out of range; allowed [1, 80] (the nest holds 80 "
            "robots: floor(pi N_T^2 / ((sqrt(3) / 2) (2.2 r)^2)) with N_T = nestRadiusM "
            "0.6, r = robotOverrides.bodyRadiusM 0.058 (the robot model's))");
  // A smaller robot too; a smaller nest holds fewer.
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(
                               R"("groupSizes": [30], "robotOverrides": {"bodyRadiusM": 0.04})")))
                  .ok());
  EXPECT_NE(Refusal(SpecJson(R"("groupSizes": [4], "arenaOverrides": {"nestRadiusM": 0.1})"))
                .find("allowed [1, 2] (the nest holds 2 robots:"),
            std::string::npos);
  // The thesis's Chapter 5 groups of 6 MindS-bots fit; 7 do not.
  const std::string mindsbots = R"({"instances": 1, "foraging": {"robot": "MINDSBOT",
      "groupSizes": [6], "densities": [0.01], "policies": ["ALLIANCE"], "durationS": 100}})";
  EXPECT_TRUE(ValidateSpec(Parse(mindsbots)).ok());
  std::string seven = mindsbots;
  seven.replace(seven.find("[6]"), 3, "[7]");
  EXPECT_NE(Refusal(seven).find("foraging.groupSizes[0]: 7 is out of range; allowed [1, 6] (the "
                                "nest holds 6 robots:"),
            std::string::npos);
}

TEST(ValidateSpecTest, ScaleArenaWithGroupAllowsUpTo200) {
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(
                               R"("groupSizes": [8, 21, 100, 200],
                                  "arenaOverrides": {"scaleArenaWithGroup": true})")))
                  .ok());
  EXPECT_EQ(Refusal(SpecJson(
                R"("groupSizes": [201], "arenaOverrides": {"scaleArenaWithGroup": true})")),
            "foraging.groupSizes[0]: 201 is out of range; allowed [1, 200]");
  // A nest that holds fewer than 8 at G = 8 holds fewer than G at every G > 8: of robots of
  // radius 0.1 m it holds 6, and scaled for 9 robots (N_T x sqrt(9 / 8)) 7.
  EXPECT_EQ(Refusal(SpecJson(R"("groupSizes": [4, 9], "robotOverrides": {"bodyRadiusM": 0.1},
                                "arenaOverrides": {"scaleArenaWithGroup": true})")),
            "foraging.groupSizes[1]: 9 is out of range; allowed [1, 6] (the nest scaled for 9 "
            "robots holds 7 robots: floor(pi N_T^2 / ((sqrt(3) / 2) (2.2 r)^2)) with N_T = "
            "nestRadiusM 0.3 (default) x sqrt(9 / 8) = 0.31819805153394637 "
            "(scaleArenaWithGroup), r = robotOverrides.bodyRadiusM 0.1)");
}

TEST(ValidateSpecTest, DuplicateFactorValues) {
  EXPECT_EQ(Refusal(SpecJson(R"("groupSizes": [2, 4, 2])")),
            "foraging.groupSizes[2]: 2 duplicates foraging.groupSizes[0]");
  EXPECT_EQ(Refusal(SpecJson(R"("densities": [0.01, 0.01])")),
            "foraging.densities[1]: 0.01 duplicates foraging.densities[0]");
  EXPECT_EQ(Refusal(SpecJson(R"("policies": ["LI", "ALLIANCE", "LI"])")),
            "foraging.policies[2]: LI duplicates foraging.policies[0]");
}

TEST(ValidateSpecTest, UnspecifiedOrUnknownPolicy) {
  // Unknown names are refused by the parser (spec_json_test.cc); numbers get through it.
  EXPECT_EQ(Refusal(SpecJson(R"("policies": ["VARIABLE_DELTA", 0])")),
            "foraging.policies[1]: REST_POLICY_UNSPECIFIED is not allowed; allowed "
            "VARIABLE_DELTA, FIXED_DELTA, ALLIANCE, LI, ALWAYS_OUT");
  EXPECT_EQ(Refusal(SpecJson(R"("policies": [42])")),
            "foraging.policies[0]: 42 is not a RestPolicy; allowed VARIABLE_DELTA, FIXED_DELTA, "
            "ALLIANCE, LI, ALWAYS_OUT");
}

TEST(ValidateSpecTest, RobotMustBeNamed) {
  v1::ExperimentSpec spec = Parse(SpecJson());
  spec.mutable_foraging()->clear_robot();
  EXPECT_EQ(Refusal(spec), "foraging.robot: missing; allowed SBOT, MINDSBOT");
  EXPECT_EQ(Refusal(SpecJson(R"("robot": 9)")),
            "foraging.robot: 9 is not a RobotModel; allowed SBOT, MINDSBOT");
}

TEST(ValidateSpecTest, PhysicsDefaultsToPlanarButMustBeKnown) {
  v1::ExperimentSpec spec = Parse(SpecJson());
  ASSERT_EQ(spec.foraging().physics(), v1::PHYSICS_UNSPECIFIED);
  EXPECT_TRUE(ValidateSpec(spec).ok());
  EXPECT_EQ(Refusal(SpecJson(R"("physics": 3)")),
            "foraging.physics: 3 is not a Physics; allowed PLANAR, WHEELED");
}

TEST(ValidateSpecTest, InstancesAndKind) {
  EXPECT_EQ(Refusal(R"({"instances": 0, "foraging": {"robot": "SBOT", "groupSizes": [1],
                       "densities": [0.01], "policies": ["LI"], "durationS": 10}})"),
            "instances: 0 is out of range; allowed [1, 100000]");
  EXPECT_EQ(Refusal(R"({"instances": 100001, "foraging": {"robot": "SBOT", "groupSizes": [1],
                       "densities": [0.01], "policies": ["LI"], "durationS": 10}})"),
            "instances: 100001 is out of range; allowed [1, 100000]");
  EXPECT_EQ(Refusal(R"({"name": "no task", "instances": 1})"),
            "foraging: missing; a spec needs its task (allowed: foraging, sanet)");
}

TEST(ValidateSpecTest, NameLength) {
  v1::ExperimentSpec spec = Parse(SpecJson());
  spec.set_name(std::string(kMaxNameBytes + 1, 'n'));
  EXPECT_EQ(Refusal(spec), "name: 257 bytes is too long; allowed at most 256");
}

TEST(ValidateSpecTest, Duration) {
  EXPECT_EQ(Refusal(SpecJson(R"("durationS": 0)")),
            "foraging.durationS: 0 is out of range; allowed (0, 1000000]");
  EXPECT_EQ(Refusal(SpecJson(R"("durationS": 2e6)")),
            "foraging.durationS: 2000000 is out of range; allowed (0, 1000000]");
}

TEST(ValidateSpecTest, BadDensityChanges) {
  EXPECT_EQ(Refusal(SpecJson(R"("densityChanges": [{"atS": 2400, "density": 0.04}])")),
            "foraging.densityChanges[0].atS: 2400 is out of range; allowed (0, 2400)");
  EXPECT_EQ(Refusal(SpecJson(R"("densityChanges": [{"density": 0.04}])")),
            "foraging.densityChanges[0].atS: 0 is out of range; allowed (0, 2400)");
  EXPECT_EQ(Refusal(SpecJson(R"("densityChanges": [{"atS": 100, "density": -0.5}])")),
            "foraging.densityChanges[0].density: -0.5 is out of range; allowed [0, 1]");
  EXPECT_EQ(Refusal(SpecJson(R"("densityChanges": [{"atS": 100, "density": 0.1},
                                                   {"atS": 100, "density": 0.2}])")),
            "foraging.densityChanges[1].atS: 100 is not after densityChanges[0].atS 100; changes "
            "must be in strictly increasing time");
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(R"("densityChanges": [{"atS": 100, "density": 0.1},
                                                                {"atS": 200}])")))
                  .ok());
}

TEST(ValidateSpecTest, SpeedFactorPool) {
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(R"("groupSizes": [4], "speedFactorPool": [1, 1, 1, 1])")))
                  .ok());
  EXPECT_EQ(Refusal(SpecJson(R"("speedFactorPool": [0.5, 0.7, 0.9])")),
            "foraging.groupSizes: 2 sizes given; with speedFactorPool give exactly one");
  EXPECT_EQ(Refusal(SpecJson(R"("groupSizes": [4], "speedFactorPool": [0.5, 0.7, 0.9])")),
            "foraging.groupSizes[0]: 4 is larger than speedFactorPool (3 robots); allowed [1, 3]");
  EXPECT_EQ(Refusal(SpecJson(R"("groupSizes": [1], "speedFactorPool": [0.5, 0])")),
            "foraging.speedFactorPool[1]: 0 is out of range; allowed (0, 10]");
  EXPECT_THAT(Refusal(SpecJson(R"("groupSizes": [1], "speedFactorPool": [
                 1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1])")),
              HasSubstr("foraging.speedFactorPool: 21 robots is too many; allowed at most 20"));
}

TEST(ValidateSpecTest, TooManyRuns) {
  // 2 sizes x 2 densities x 2 policies x 100000 instances = 800000: allowed; C(20,10) groups not.
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson("", R"("instances": 100000)"))).ok());
  const std::string message = Refusal(SpecJson(R"("groupSizes": [10], "speedFactorPool": [
      1,2,3,4,5,6,7,8,9,10,1,2,3,4,5,6,7,8,9,10])"));
  EXPECT_EQ(message,
            "instances: the spec expands into 3695120 runs (1 group sizes x 184756 speed groups x "
            "2 densities x 2 policies x 5 instances); allowed at most 1000000");
}

TEST(ValidateSpecTest, CollectsEveryError) {
  EXPECT_EQ(Refusal(SpecJson(R"("groupSizes": [0], "densities": [2])")),
            "foraging.groupSizes[0]: 0 is out of range; allowed [1, 20]; "
            "foraging.densities[0]: 2 is out of range; allowed [0, 1]");
}

TEST(ValidateSpecTest, BadOverrideRanges) {
  EXPECT_EQ(Refusal(SpecJson(R"("policyOverrides": {"variableDelta": {"pMax": 1.2}})")),
            "foraging.policyOverrides.variableDelta.pMax: 1.2 is out of range; allowed [0, 1]");
  EXPECT_EQ(Refusal(SpecJson(R"("policyOverrides": {"li": {"offsetMinusInit": 5}})")),
            "foraging.policyOverrides.li.offsetMinusInit: 5 is out of range; allowed [-1000000, "
            "0)");
  EXPECT_EQ(Refusal(SpecJson(R"("robotOverrides": {"searchTimeoutS": -1})")),
            "foraging.robotOverrides.searchTimeoutS: -1 is out of range; allowed (0, 100000]");
  EXPECT_EQ(Refusal(SpecJson(R"("arenaOverrides": {"preyFrictionMu": -0.1})")),
            "foraging.arenaOverrides.preyFrictionMu: -0.1 is out of range; allowed [0, 10]");
  EXPECT_EQ(Refusal(SpecJson(R"("classThresholds": {"foragerPl": 1.1})")),
            "foraging.classThresholds.foragerPl: 1.1 is out of range; allowed [0, 1]");
  EXPECT_EQ(Refusal(SpecJson(R"("classThresholds": {"loaferTlS": -1})")),
            "foraging.classThresholds.loaferTlS: -1 is out of range; allowed [0, 100000]");
  EXPECT_EQ(Refusal(SpecJson(R"("classThresholds": {"allianceMostActiveMaxS": 2e5})")),
            "foraging.classThresholds.allianceMostActiveMaxS: 200000 is out of range; allowed "
            "[0, 100000]");
  EXPECT_EQ(Refusal(SpecJson(R"("timing": {"solverIterations": 0})")),
            "foraging.timing.solverIterations: 0 is out of range; allowed [1, 1000]");
  EXPECT_EQ(Refusal(SpecJson(R"("timing": {"physicsStepS": 0})")),
            "foraging.timing.physicsStepS: 0 is out of range; allowed [1e-05, 1]");
}

// Every numeric field of every overrides message has a range: set each alone to NaN (or an
// out-of-range integer) and expect an error naming it. Catches a field added to spec.proto
// without a range in validate.cc.
TEST(ValidateSpecTest, EveryOverrideFieldIsRangeChecked) {
  const v1::ExperimentSpec base = Parse(SpecJson());
  struct Target {
    std::string path;
    google::protobuf::Message* (*get)(v1::ForagingSpec&);
  };
  const Target targets[] = {
      {"foraging.policyOverrides.variableDelta",
       [](v1::ForagingSpec& f) -> google::protobuf::Message* {
         return f.mutable_policy_overrides()->mutable_variable_delta();
       }},
      {"foraging.policyOverrides.fixedDelta",
       [](v1::ForagingSpec& f) -> google::protobuf::Message* {
         return f.mutable_policy_overrides()->mutable_fixed_delta();
       }},
      {"foraging.policyOverrides.alliance",
       [](v1::ForagingSpec& f) -> google::protobuf::Message* {
         return f.mutable_policy_overrides()->mutable_alliance();
       }},
      {"foraging.policyOverrides.li",
       [](v1::ForagingSpec& f) -> google::protobuf::Message* {
         return f.mutable_policy_overrides()->mutable_li();
       }},
      {"foraging.robotOverrides",
       [](v1::ForagingSpec& f) -> google::protobuf::Message* {
         return f.mutable_robot_overrides();
       }},
      {"foraging.arenaOverrides",
       [](v1::ForagingSpec& f) -> google::protobuf::Message* {
         return f.mutable_arena_overrides();
       }},
      {"foraging.classThresholds",
       [](v1::ForagingSpec& f) -> google::protobuf::Message* {
         return f.mutable_class_thresholds();
       }},
      {"foraging.timing",
       [](v1::ForagingSpec& f) -> google::protobuf::Message* { return f.mutable_timing(); }},
  };
  int checked = 0;
  for (const Target& target : targets) {
    const google::protobuf::Descriptor& type =
        *target.get(*v1::ExperimentSpec().mutable_foraging())->GetDescriptor();
    for (int i = 0; i < type.field_count(); ++i) {
      const google::protobuf::FieldDescriptor& field = *type.field(i);
      EXPECT_TRUE(field.has_presence()) << field.full_name() << " must be `optional`";
      v1::ExperimentSpec spec = base;
      google::protobuf::Message* m = target.get(*spec.mutable_foraging());
      const google::protobuf::Reflection& r = *m->GetReflection();
      switch (field.cpp_type()) {
        case google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE:
          r.SetDouble(m, &field, std::numeric_limits<double>::quiet_NaN());
          break;
        case google::protobuf::FieldDescriptor::CPPTYPE_INT32:
          r.SetInt32(m, &field, std::numeric_limits<int32_t>::min());
          break;
        case google::protobuf::FieldDescriptor::CPPTYPE_ENUM:
          r.SetEnumValue(m, &field, 99);  // not a value of the enum
          break;
        case google::protobuf::FieldDescriptor::CPPTYPE_BOOL:
          continue;  // any value is allowed
        default:
          ADD_FAILURE() << field.full_name() << ": unexpected field type";
          continue;
      }
      const std::string path = target.path + "." + field.json_name();
      EXPECT_THAT(Refusal(spec), HasSubstr(path + ": ")) << path;
      EXPECT_THAT(Refusal(spec), Not(HasSubstr("internal error"))) << path;
      ++checked;
    }
  }
  EXPECT_EQ(checked, 4 + 5 + 8 + 19 + 28 + 10 + 7 + 3);
}

TEST(ValidateSpecTest, ProbabilityBoundsMustBeOrdered) {
  EXPECT_EQ(Refusal(SpecJson(R"("policyOverrides": {"variableDelta": {"pInit": 0.001}})")),
            "foraging.policyOverrides.variableDelta: requires pMin <= pInit <= pMax; got pMin "
            "0.0015 (default), pInit 0.001, pMax 0.05 (default)");
  EXPECT_EQ(Refusal(SpecJson(R"("policyOverrides": {"variableDelta": {"pMin": 0.1,
                                                                     "pMax": 0.2}})")),
            "foraging.policyOverrides.variableDelta: requires pMin <= pInit <= pMax; got pMin "
            "0.1, pInit 0.033 (default), pMax 0.2");
  // Cross-field checks of a policy run only when it is listed; ranges are checked always.
  const std::string fd = R"("policyOverrides": {"fixedDelta": {"pInit": 0.5, "pMax": 0.4}})";
  EXPECT_EQ(Refusal(SpecJson(fd)),
            "foraging.policyOverrides.fixedDelta: overrides FIXED_DELTA, which the experiment does "
            "not run (foraging.policies: VARIABLE_DELTA, ALWAYS_OUT)");
  EXPECT_EQ(Refusal(SpecJson(std::string(R"("policies": ["FIXED_DELTA"], )") + fd)),
            "foraging.policyOverrides.fixedDelta: requires pMin <= pInit <= pMax; got pMin "
            "0.0015 (default), pInit 0.5, pMax 0.4");
}

// issue 13, item 5: overrides of a policy the experiment does not run are refused, naming the
// policies it runs; an empty object overrides nothing.
TEST(ValidateSpecTest, OverridesOfAPolicyNotRunAreRefused) {
  EXPECT_EQ(Refusal(SpecJson(R"("policyOverrides": {"alliance": {"minDelayS": 1}})")),
            "foraging.policyOverrides.alliance: overrides ALLIANCE, which the experiment does not "
            "run (foraging.policies: VARIABLE_DELTA, ALWAYS_OUT)");
  EXPECT_EQ(Refusal(SpecJson(R"("policies": ["ALWAYS_OUT"],
                               "policyOverrides": {"variableDelta": {"delta": 0.01},
                                                   "li": {"tInitS": 20}})")),
            "foraging.policyOverrides.variableDelta: overrides VARIABLE_DELTA, which the "
            "experiment does not run (foraging.policies: ALWAYS_OUT); "
            "foraging.policyOverrides.li: overrides LI, which the experiment does not run "
            "(foraging.policies: ALWAYS_OUT)");
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(R"("policyOverrides": {"alliance": {}})"))).ok());
  EXPECT_TRUE(
      ValidateSpec(Parse(SpecJson(R"("policyOverrides": {"variableDelta": {"delta": 0.01}})"))).ok());
}

TEST(ValidateSpecTest, LiBoundsMustBeOrdered) {
  const std::string li = R"("policies": ["LI"], "policyOverrides": {"li": )";
  EXPECT_EQ(Refusal(SpecJson(li + R"({"tMinS": 40}})")),
            "foraging.policyOverrides.li: requires tMinS <= tInitS <= tMaxS; got tMinS 40, tInitS "
            "30 (default), tMaxS 667 (default)");
  EXPECT_EQ(Refusal(SpecJson(li + R"({"factorMinusMin": 0.95}})")),
            "foraging.policyOverrides.li: requires factorMinusMin <= factorMinusInit <= "
            "factorMinusMax; got factorMinusMin 0.95, factorMinusInit 0.5 (default), "
            "factorMinusMax 0.9 (default)");
  EXPECT_EQ(Refusal(SpecJson(li + R"({"offsetPlusInit": 31}})")),
            "foraging.policyOverrides.li: requires offsetPlusMin <= offsetPlusInit <= "
            "offsetPlusMax; got offsetPlusMin 2 (default), offsetPlusInit 31, offsetPlusMax 30 "
            "(default)");
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(li + R"({"tMinS": 2, "tInitS": 2}})"))).ok());
}

TEST(ValidateSpecTest, AllianceTaskTimeMustBeKnown) {
  const std::string al = R"("policies": ["ALLIANCE"], )";
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(
                  al + R"("policyOverrides": {"alliance": {"taskTime": "TRIP_TIME"}})")))
                  .ok());
  EXPECT_EQ(Refusal(SpecJson(al + R"("policyOverrides": {"alliance": {"taskTime": 7}})")),
            "foraging.policyOverrides.alliance.taskTime: 7 is not a AllianceTaskTime; allowed "
            "SEARCH_TIME, TRIP_TIME");
}

TEST(ValidateSpecTest, WheeledDriveMustBeKnown) {
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(
                  R"("physics": "WHEELED", "robotOverrides": {"wheeledDrive": "HINGED_WHEELS"})")))
                  .ok());
  EXPECT_EQ(Refusal(SpecJson(R"("robotOverrides": {"wheeledDrive": 3})")),
            "foraging.robotOverrides.wheeledDrive: 3 is not a WheeledDrive; allowed "
            "DRIVEN_CONTACTS, HINGED_WHEELS");
}

TEST(ValidateSpecTest, AllianceDelaysUseTheRobotsSearchTimeout) {
  const std::string al = R"("policies": ["ALLIANCE"], )";
  // min_delay must not exceed max_delay, which defaults to T_L (71.2 s for the s-bot).
  EXPECT_EQ(Refusal(SpecJson(al + R"("policyOverrides": {"alliance": {"minDelayS": 80}})")),
            "foraging.policyOverrides.alliance: requires minDelayS <= maxDelayS (= "
            "searchTimeoutS); got minDelayS 80, maxDelayS (= searchTimeoutS) 71.2 (default); "
            "foraging.policyOverrides.alliance: requires lowS (= minDelayS) < highS (= "
            "maxDelayS); got lowS (= minDelayS) 80 (default), highS (= maxDelayS) 71.2 (default)");
  // A longer search timeout makes room for it.
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(al + R"("robotOverrides": {"searchTimeoutS": 100},
      "policyOverrides": {"alliance": {"minDelayS": 80}})")))
                  .ok());
  EXPECT_EQ(Refusal(SpecJson(al + R"("policyOverrides": {"alliance": {"lowS": 30, "highS": 30}})")),
            "foraging.policyOverrides.alliance: requires lowS < highS; got lowS 30, highS 30");
}

// Found by fuzz_engine (fuzz/corpus/engine/alliance-max-delay-below-min.json): minDelayS 0 (its
// default) is the robot's measured value (s-bot 1.9 s, MindS-bot 6.3 s), so a maxDelayS below it
// passed validation and failed the engine's assertion high > low in AlliancePolicy.
TEST(ValidateSpecTest, AllianceMaxDelayBelowTheRobotsMinimumDelayIsRefused) {
  const std::string al = R"("policies": ["ALLIANCE"], )";
  const std::string refusal =
      Refusal(SpecJson(al + R"("policyOverrides": {"alliance": {"maxDelayS": 1}})"));
  EXPECT_NE(refusal.find("foraging.policyOverrides.alliance: requires minDelayS (= the robot "
                         "model's) <= maxDelayS; got minDelayS (= the robot model's) 1.9 "
                         "(default), maxDelayS 1"),
            std::string::npos)
      << refusal;
  EXPECT_NE(refusal.find("requires lowS (= minDelayS) < highS (= maxDelayS)"), std::string::npos)
      << refusal;
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(
                  al + R"("policyOverrides": {"alliance": {"maxDelayS": 2}})")))
                  .ok());
  // An explicit minDelayS below it is the user's choice and stands.
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(
                  al + R"("policyOverrides": {"alliance": {"minDelayS": 0.5, "maxDelayS": 1}})")))
                  .ok());
}

// Found by fuzz_engine (fuzz/corpus/engine/wheeled-body-lighter-than-wheels.json): a WHEELED
// s-bot of bodyMassKg 0.033 (allowed from 0.01) left its chassis a negative mass, and ODE's
// dMassCheck aborted the run.
TEST(ValidateSpecTest, WheeledBodyMustOutweighItsWheels) {
  EXPECT_EQ(Refusal(SpecJson(R"("physics": "WHEELED", "robotOverrides": {"bodyMassKg": 0.05})")),
            "foraging.robotOverrides.bodyMassKg: 0.05 is not above the mass of the WHEELED "
            "robot's 4 wheels (0.08 kg)");
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(
                  R"("physics": "WHEELED", "robotOverrides": {"bodyMassKg": 0.1})")))
                  .ok());
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(
                  R"("physics": "PLANAR", "robotOverrides": {"bodyMassKg": 0.05})")))
                  .ok());
}

TEST(ValidateSpecTest, RobotArenaThresholdAndTimingCrossChecks) {
  EXPECT_EQ(Refusal(SpecJson(R"("robotOverrides": {"avoidTurnMinRad": 3})")),
            "foraging.robotOverrides: requires avoidTurnMinRad <= avoidTurnMaxRad; got "
            "avoidTurnMinRad 3, avoidTurnMaxRad 2.4 (default)");
  EXPECT_EQ(Refusal(SpecJson(R"("arenaOverrides": {"radiusM": 1.0})")),
            "foraging.arenaOverrides: requires preyMaxRM + preyRadiusM <= radiusM (prey inside "
            "the wall); got preyMaxRM 1.1 (default), preyRadiusM 0.03 (default), radiusM 1");
  EXPECT_EQ(Refusal(SpecJson(R"("arenaOverrides": {"nestRadiusM": 1.5})")),
            "foraging.arenaOverrides: requires nestRadiusM < radiusM; got nestRadiusM 1.5, "
            "radiusM 1.2 (default)");
  EXPECT_EQ(Refusal(SpecJson(R"("classThresholds": {"loaferPl": 0.05})")),
            "foraging.classThresholds: requires loaferPl <= foragerPl; got loaferPl 0.05, "
            "foragerPl 0.042 (default)");
  EXPECT_EQ(Refusal(SpecJson(R"("classThresholds": {"foragerTlS": 400})")),
            "foraging.classThresholds: requires foragerTlS <= loaferTlS; got foragerTlS 400, "
            "loaferTlS 300 (default)");
  EXPECT_EQ(Refusal(SpecJson(R"("classThresholds": {"allianceMostActiveMinS": 350})")),
            "foraging.classThresholds: requires allianceMostActiveMinS <= "
            "allianceMostActiveMaxS; got allianceMostActiveMinS 350, allianceMostActiveMaxS 300 "
            "(default)");
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(
                  R"("classThresholds": {"foragerTlS": 250, "loaferTlS": 250,
                                         "mostActiveMaxS": 50})"))).ok());
  EXPECT_EQ(Refusal(SpecJson(R"("timing": {"controlStepS": 0.05, "physicsStepS": 0.02})")),
            "foraging.timing: requires controlStepS to be a whole multiple (>= 1) of "
            "physicsStepS; got controlStepS 0.05, physicsStepS 0.02");
  EXPECT_EQ(Refusal(SpecJson(R"("timing": {"controlStepS": 0.01})")),
            "foraging.timing: requires controlStepS to be a whole multiple (>= 1) of "
            "physicsStepS; got controlStepS 0.01, physicsStepS 0.03333333333333333 (default)");
  // WHEELED's default physics step is 0.02 s (PLANAR's 1/30 s).
  EXPECT_EQ(Refusal(SpecJson(R"("physics": "WHEELED", "timing": {"controlStepS": 0.01})")),
            "foraging.timing: requires controlStepS to be a whole multiple (>= 1) of "
            "physicsStepS; got controlStepS 0.01, physicsStepS 0.02 (default)");
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(R"("timing": {"controlStepS": 0.2, "physicsStepS": 0.01,
                                                        "solverIterations": 5})")))
                  .ok());
}

TEST(ValidateSpecTest, ManyErrorsAreCapped) {
  std::string sizes;
  for (int i = 0; i < 30; ++i) sizes += (i ? ", " : "") + std::to_string(100 + i);
  const std::string message = Refusal(SpecJson(R"("groupSizes": [)" + sizes + "]"));
  EXPECT_THAT(message, HasSubstr("foraging.groupSizes[19]: 119 is out of range"));
  EXPECT_THAT(message, Not(HasSubstr("foraging.groupSizes[20]")));
  EXPECT_THAT(message, ::testing::EndsWith("; and 10 more"));
}

// Specs that crashed the engine (issue 10) are refused with the field, the value and the range.
TEST(ValidateSpecTest, RefusesWhatCannotRun) {
  // llround(1 / controlStepS) was 0 for a control step above 2 s: SIGFPE in the rest decision.
  EXPECT_EQ(Refusal(SpecJson(R"("timing": {"controlStepS": 4})")),
            "foraging.timing.controlStepS: 4 is out of range; allowed [0.001, 1]");
  // A control cycle that does not divide a second breaks the once-per-second rest decision.
  EXPECT_EQ(Refusal(SpecJson(R"("timing": {"controlStepS": 0.3, "physicsStepS": 0.01})")),
            "foraging.timing.controlStepS: 0.3 does not divide 1 s (the rest policies decide once "
            "per second); allowed 1 / n s for a whole n in [1, 1000], e.g. 1, 0.5, 0.1");
  EXPECT_TRUE(ValidateSpec(Parse(SpecJson(R"("timing": {"controlStepS": 1, "physicsStepS": 0.02})")))
                  .ok());
  // 10^8 physics steps a control cycle.
  EXPECT_EQ(Refusal(SpecJson(R"("timing": {"physicsStepS": 1e-9})")),
            "foraging.timing.physicsStepS: 1e-09 is out of range; allowed [1e-05, 1]");
  // A denormal wheel base gave an infinite turn rate: SIGABRT in ODE's dxNormalize4 (PLANAR).
  EXPECT_EQ(Refusal(SpecJson(R"("physics": "PLANAR", "robotOverrides": {"wheelBaseM": 5e-324})")),
            "foraging.robotOverrides.wheelBaseM: 5e-324 is out of range; allowed [0.01, 0.5]");
  EXPECT_EQ(Refusal(SpecJson(R"("robotOverrides": {"bodyMassKg": 1e-300})")),
            "foraging.robotOverrides.bodyMassKg: 1e-300 is out of range; allowed [0.01, 100]");
  EXPECT_EQ(Refusal(SpecJson(R"("arenaOverrides": {"preyMassKg": 5e-324})")),
            "foraging.arenaOverrides.preyMassKg: 5e-324 is out of range; allowed [0.001, 100]");
}

TEST(ValidateSpecTest, RefusesSanetSpecsThatCannotRun) {
  const auto sanet = [](const std::string& member) {
    return Parse(R"({"instances": 1, "sanet": {)" + member + "}}");
  };
  // A denormal wheel mass: SIGABRT in ODE's dMassCheck.
  EXPECT_EQ(Refusal(sanet(R"("robot": {"wheelMassKg": 5e-324})")),
            "sanet.robot.wheelMassKg: 5e-324 is out of range; allowed [0.001, 100]");
  EXPECT_EQ(Refusal(sanet(R"("robot": {"bodyMassKg": 0.001})")),
            "sanet.robot.bodyMassKg: 0.001 is out of range; allowed [0.01, 1000]");
  EXPECT_EQ(Refusal(sanet(R"("robot": {"physicsStepS": 1e-9, "controlPeriodS": 1e-9})")),
            "sanet.robot.physicsStepS: 1e-09 is out of range; allowed [1e-05, 1]; "
            "sanet.robot.controlPeriodS: 1e-09 is out of range; allowed [0.001, 1]");
  // Periods of 1 ns.
  EXPECT_EQ(Refusal(sanet(R"("network": {"helloPeriodMoteS": 1e-9})")),
            "sanet.network.helloPeriodMoteS: 1e-09 is out of range; allowed [0.001, 1000000]");
  EXPECT_EQ(Refusal(sanet(R"("app": {"taskPeriodS": 1e-9, "streamChunkIntervalS": 1e-9})")),
            "sanet.app.taskPeriodS: 1e-09 is out of range; allowed [0.001, 1000000]; "
            "sanet.app.streamChunkIntervalS: 1e-09 is out of range; allowed [0.001, 10000]");
  EXPECT_TRUE(ValidateSpec(sanet(R"("robot": {"wheelMassKg": 0.001, "physicsStepS": 0.01})")).ok());
}

}  // namespace
}  // namespace dolsim::spec

// ParseSpecJson / CanonicalSpecJson (server/spec/spec_json.cc).
#include "dolsim/spec/spec_json.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

namespace dolsim::spec {
namespace {

using ::testing::HasSubstr;

constexpr char kMinimal[] = R"({
  "name": "minimal", "seed": 7, "instances": 3,
  "foraging": {"robot": "SBOT", "groupSizes": [2], "densities": [0.01],
               "policies": ["VARIABLE_DELTA"], "durationS": 100}
})";

TEST(ParseSpecJsonTest, ReadsJsonNames) {
  const absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecJson(R"({
    "name": "x", "seed": "18446744073709551615", "instances": 50,
    "foraging": {
      "robot": "MINDSBOT", "physics": "WHEELED", "groupSizes": [2, 4], "densities": [0.005],
      "densityChanges": [{"atS": 3600, "density": 0.02}],
      "policies": ["VARIABLE_DELTA", "ALLIANCE", "LI", "FIXED_DELTA", "ALWAYS_OUT"],
      "durationS": 7200, "speedFactorPool": [0.5, 1.5],
      "policyOverrides": {"variableDelta": {"pMin": 0.002}, "li": {"tInitS": 20}},
      "robotOverrides": {"searchTimeoutS": 100, "obstaclesByContact": false},
      "arenaOverrides": {"radiusM": 1.5}, "classThresholds": {"foragerPl": 0.025},
      "timing": {"controlStepS": 0.1, "physicsStepS": 0.01, "solverIterations": 20}
    }
  })");
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->name(), "x");
  EXPECT_EQ(spec->seed(), 18446744073709551615ull);
  EXPECT_EQ(spec->instances(), 50);
  const v1::ForagingSpec& f = spec->foraging();
  EXPECT_EQ(f.robot(), v1::MINDSBOT);
  EXPECT_EQ(f.physics(), v1::WHEELED);
  EXPECT_THAT(f.group_sizes(), ::testing::ElementsAre(2, 4));
  ASSERT_EQ(f.density_changes_size(), 1);
  EXPECT_EQ(f.density_changes(0).at_s(), 3600);
  EXPECT_EQ(f.density_changes(0).density(), 0.02);
  EXPECT_EQ(f.policies_size(), 5);
  EXPECT_EQ(f.duration_s(), 7200);
  EXPECT_EQ(f.speed_factor_pool_size(), 2);
  EXPECT_TRUE(f.policy_overrides().variable_delta().has_p_min());
  EXPECT_FALSE(f.policy_overrides().variable_delta().has_p_max());
  EXPECT_EQ(f.policy_overrides().li().t_init_s(), 20);
  EXPECT_TRUE(f.robot_overrides().has_obstacles_by_contact());  // set, even though false
  EXPECT_EQ(f.arena_overrides().radius_m(), 1.5);
  EXPECT_EQ(f.class_thresholds().forager_pl(), 0.025);
  EXPECT_EQ(f.timing().solver_iterations(), 20);
}

// Found by fuzz_spec (fuzz/corpus/spec/negative-zero.json): -0 was kept as -0.0, printed as `-0`
// in the canonical JSON that is stored, and read back as +0.0, so the stored spec was not the
// submitted one (and a zero's sign can change a result: atan2, 1/x).
TEST(ParseSpecJsonTest, NegativeZeroIsReadAsZeroSoTheStoredSpecReadsBackTheSame) {
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecJson(
      R"({"foraging": {"densities": [-0, 0.01, -1e-400], "robotOverrides": {"rangeNoiseSdM": -0.0},
          "densityChanges": [{"atS": -0, "density": 0.02}]}})");
  ASSERT_TRUE(spec.ok()) << spec.status();
  ASSERT_EQ(spec->foraging().densities_size(), 3);
  EXPECT_FALSE(std::signbit(spec->foraging().densities(0)));
  EXPECT_FALSE(std::signbit(spec->foraging().densities(2))) << "underflow to -0";
  EXPECT_TRUE(spec->foraging().robot_overrides().has_range_noise_sd_m()) << "still set";
  EXPECT_FALSE(std::signbit(spec->foraging().robot_overrides().range_noise_sd_m()));
  EXPECT_FALSE(std::signbit(spec->foraging().density_changes(0).at_s()));
  absl::StatusOr<v1::ExperimentSpec> again = ParseSpecJson(CanonicalSpecJson(*spec));
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->SerializeAsString(), spec->SerializeAsString());
}

TEST(ParseSpecJsonTest, UnknownTopLevelFieldIsNamed) {
  const auto spec = ParseSpecJson(R"({"name": "x", "instancez": 3})");
  ASSERT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(spec.status().message(), "instancez: unknown field; did you mean instances?");
}

TEST(ParseSpecJsonTest, UnknownNestedFieldIsNamedWithJsonPath) {
  const auto spec = ParseSpecJson(
      R"({"foraging": {"densityChanges": [{"atS": 1, "density": 0.1}, {"atS": 2, "dens": 0.2}]}})");
  ASSERT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(spec.status().message(), "foraging.densityChanges[1].dens: unknown field");

  const auto deep =
      ParseSpecJson(R"({"foraging": {"policyOverrides": {"variableDelta": {"p_mim": 0.1}}}})");
  ASSERT_EQ(deep.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(deep.status().message(),
            "foraging.policyOverrides.variableDelta.p_mim: unknown field; did you mean pMin?");
}

TEST(ParseSpecJsonTest, UnknownFieldsAndEnumNamesSuggestTheClosest) {
  // issue 13, item 5: the field the user meant, when one is close; none when nothing is.
  auto spec = ParseSpecJson(R"({"foraging": {"groupSize": [2]}})");
  EXPECT_EQ(spec.status().message(), "foraging.groupSize: unknown field; did you mean groupSizes?");
  spec = ParseSpecJson(R"({"foraging": {"Densities": [0.1]}})");
  EXPECT_EQ(spec.status().message(),
            "foraging.Densities: unknown field; did you mean densities? (names are case-sensitive)");
  spec = ParseSpecJson(R"({"foraging": {"preyColour": "red"}})");
  EXPECT_EQ(spec.status().message(), "foraging.preyColour: unknown field");
  // Enum names are case-sensitive (docs/model.md, "Names"): the right spelling is named.
  spec = ParseSpecJson(R"({"foraging": {"policies": ["alliance"]}})");
  EXPECT_THAT(std::string(spec.status().message()),
              testing::StartsWith("foraging.policies[0]: \"alliance\" is not a RestPolicy; allowed "));
  EXPECT_THAT(std::string(spec.status().message()),
              testing::EndsWith("; did you mean ALLIANCE? (names are case-sensitive)"));
  spec = ParseSpecJson(R"({"foraging": {"robot": "SBOTT"}})");
  EXPECT_THAT(std::string(spec.status().message()), testing::EndsWith("; did you mean SBOT?"));
}

TEST(ParseSpecJsonTest, MalformedJsonIsInvalidArgument) {
  for (const char* doc : {R"({"name": "x",)", R"({"foraging": {"densities": [0.1}})", "", "[1]",
                          R"({"densities": [1e400]})"}) {
    const auto spec = ParseSpecJson(doc);
    EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument) << doc;
    EXPECT_THAT(spec.status().message(), HasSubstr("spec JSON")) << doc;
  }
}

TEST(ParseSpecJsonTest, UnknownEnumNameListsTheAllowedNames) {
  const auto policy = ParseSpecJson(R"({"foraging": {"policies": ["VARIABLE_DELTA", "ANTS"]}})");
  ASSERT_EQ(policy.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(policy.status().message(),
            "foraging.policies[1]: \"ANTS\" is not a RestPolicy; allowed VARIABLE_DELTA, "
            "FIXED_DELTA, ALLIANCE, LI, ALWAYS_OUT");

  const auto robot = ParseSpecJson(R"({"foraging": {"robot": "sbot"}})");
  ASSERT_EQ(robot.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(robot.status().message(),
            "foraging.robot: \"sbot\" is not a RobotModel; allowed SBOT, MINDSBOT; did you mean "
            "SBOT? (names are case-sensitive)");

  const auto physics = ParseSpecJson(R"({"foraging": {"physics": "ODE"}})");
  EXPECT_EQ(physics.status().message(),
            "foraging.physics: \"ODE\" is not a Physics; allowed PLANAR, WHEELED");
}

TEST(ParseSpecJsonTest, WrongValueTypeNamesTheField) {
  const auto density = ParseSpecJson(R"({"foraging": {"densities": [0.1, "high"]}})");
  ASSERT_EQ(density.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(density.status().message(), "foraging.densities[1]: \"high\" is not a valid double");

  const auto seed = ParseSpecJson(R"({"seed": -1})");
  EXPECT_EQ(seed.status().message(), "seed: -1 is not a valid uint64");

  const auto instances = ParseSpecJson(R"({"instances": 2.5})");
  EXPECT_EQ(instances.status().message(), "instances: 2.5 is not a valid int32");

  const auto iterations = ParseSpecJson(R"({"foraging": {"timing": {"solverIterations": "x"}}})");
  EXPECT_EQ(iterations.status().message(),
            "foraging.timing.solverIterations: \"x\" is not a valid int32");
}

TEST(ParseSpecJsonTest, ProtoFieldNamesAreAlsoAccepted) {
  // Protobuf's JSON parser takes both spellings; the canonical form uses the JSON one.
  const auto spec = ParseSpecJson(R"({"foraging": {"group_sizes": [3], "duration_s": 10}})");
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(spec->foraging().group_sizes(0), 3);
  EXPECT_EQ(CanonicalSpecJson(*spec), R"({"foraging":{"groupSizes":[3],"durationS":10}})");
}

TEST(CanonicalSpecJsonTest, CompactAndRoundTrips) {
  const auto spec = ParseSpecJson(kMinimal);
  ASSERT_TRUE(spec.ok()) << spec.status();
  const std::string json = CanonicalSpecJson(*spec);
  EXPECT_EQ(json,
            R"({"name":"minimal","seed":"7","instances":3,"foraging":{"robot":"SBOT",)"
            R"("groupSizes":[2],"densities":[0.01],"policies":["VARIABLE_DELTA"],)"
            R"("durationS":100}})");
  const auto again = ParseSpecJson(json);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->SerializeAsString(), spec->SerializeAsString());
  EXPECT_EQ(CanonicalSpecJson(*again), json);
}

TEST(CanonicalSpecJsonTest, KeepsOverridesThatAreSetToZero) {
  // `optional` fields: an override set to 0 is not the same as no override.
  const auto spec = ParseSpecJson(
      R"({"foraging": {"robotOverrides": {"scanRatePerS": 0, "obstaclesByContact": false}}})");
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(CanonicalSpecJson(*spec),
            R"({"foraging":{"robotOverrides":{"obstaclesByContact":false,"scanRatePerS":0}}})");
}

// protobuf's parser alone accepts all of these (the last duplicate wins); `dolsim sim` and the
// server read specs through ParseSpecJson, so each is refused with its position.
TEST(ParseSpecJsonTest, IsStrictAboutSyntaxAndNamesThePosition) {
  struct Case {
    std::string json;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"{\"name\": \"a\",\n \"seed\": 1,\n}", "spec JSON at line 3, column 1 (byte 26): trailing comma"},
      {R"({"name": "a", "foraging": {"groupSizes": [2,]}})", "column 45 (byte 44): trailing comma"},
      {R"({'name': "a"})", "line 1, column 2 (byte 1): single quotes"},
      {R"({name: "a"})", "object keys must be double-quoted strings"},
      {R"({"seed": 1, "name": "a", "seed": 2})", "line 1, column 26 (byte 25): duplicate key \"seed\""},
      {R"({"foraging": {"policies": ["LI"], "policies": ["ALLIANCE"]}})", "duplicate key \"policies\""},
      {"{\"name\": \"caf\xe9\"}", "invalid UTF-8"},
      {R"({"name": "a"} {"name": "b"})", "must not be followed by other values"},
      {R"({"name": "a")", "the document ends early"},
      {"", "empty document"},
      {std::string(33, '[') + std::string(33, ']'), "nested deeper than 32 levels"},
  };
  for (const Case& c : cases) {
    const absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecJson(c.json);
    ASSERT_FALSE(spec.ok()) << c.json;
    EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(spec.status().message()), HasSubstr(c.message)) << c.json;
    EXPECT_THAT(std::string(spec.status().message()), ::testing::StartsWith("spec JSON at line ")) << c.json;
  }
  // Escapes and non-ASCII UTF-8 are fine, and so is the canonical form.
  const absl::StatusOr<v1::ExperimentSpec> ok = ParseSpecJson(R"({"name": "caf\u00e9 \"\u00e9\" é"})");
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->name(), "caf\u00e9 \"\u00e9\" \u00e9");
  EXPECT_TRUE(ParseSpecJson(CanonicalSpecJson(*ParseSpecJson(kMinimal))).ok());
}

}  // namespace
}  // namespace dolsim::spec

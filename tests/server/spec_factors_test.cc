// Factors over override fields (server/spec/factors.h, issue 11 item 7): paths, levels, the
// validation of every level, the expansion with paired instances, the adapters and the cost.
#include "dolsim/spec/factors.h"

#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "dolsim/foraging/foraging_run.h"
#include "dolsim/ode/ode_thread.h"
#include "dolsim/spec/cost.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/sanet_adapter.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"

namespace dolsim::spec {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

v1::ExperimentSpec Parse(const std::string& json) {
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status();
  return spec.ok() ? *spec : v1::ExperimentSpec();
}

std::string Foraging(const std::string& factors, const std::string& extra = "") {
  return R"({"seed": 5, "instances": 2, "factors": )" + factors +
         R"(, "foraging": {"robot": "SBOT", "groupSizes": [2, 4], "densities": [0.01],
             "policies": ["VARIABLE_DELTA", "ALWAYS_OUT"], "durationS": 60)" +
         extra + "}}";
}

constexpr char kDeltaSweep[] =
    R"([{"path": "policyOverrides.variableDelta.delta", "values": [0.001, 0.005, 0.02]}])";

std::string Refusal(const std::string& json) {
  const absl::Status st = ValidateSpec(Parse(json));
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << json;
  return std::string(st.message());
}

TEST(FactorsTest, ExpandsInsideTheBuiltInFactorsAndOutsideTheInstances) {
  const v1::ExperimentSpec spec = Parse(Foraging(kDeltaSweep));
  ASSERT_TRUE(ValidateSpec(spec).ok()) << ValidateSpec(spec);
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  ASSERT_EQ(runs.size(), 2u * 1 * 2 * 3 * 2);  // groups x densities x policies x levels x k
  const char* levels[] = {"0.001", "0.005", "0.02"};
  for (size_t i = 0; i < runs.size(); ++i) {
    const RunPlan& r = runs[i];
    EXPECT_EQ(r.run_index, static_cast<int>(i));
    EXPECT_EQ(r.instance, static_cast<int>(i % 2));
    ASSERT_EQ(r.factor_levels.size(), 1u);
    ASSERT_EQ(r.factor_level_indices.size(), 1u);
    EXPECT_EQ(r.factor_level_indices[0], static_cast<int>((i / 2) % 3));
    EXPECT_EQ(r.factor_levels[0].path(), "policyOverrides.variableDelta.delta");
    EXPECT_EQ(r.factor_levels[0].value(), levels[(i / 2) % 3]);
  }
  EXPECT_EQ(runs[0].foraging().policy_name, "VARIABLE_DELTA");
  EXPECT_EQ(runs[6].foraging().policy_name, "ALWAYS_OUT");
  EXPECT_EQ(runs[12].foraging().group_size, 4);
  EXPECT_DOUBLE_EQ(runs[4].factor_levels[0].number(), 0.02);
}

TEST(FactorsTest, NoLevelChangesASeed) {
  const v1::ExperimentSpec spec = Parse(Foraging(kDeltaSweep));
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  // Within a built-in cell (6 runs: 3 levels x 2 instances), instance k has the same seeds at
  // every level, and they are those of the same spec without the factor.
  v1::ExperimentSpec plain = spec;
  plain.clear_factors();
  const std::vector<RunPlan> unfactored = ExpandRuns(plain);
  ASSERT_EQ(unfactored.size() * 3, runs.size());
  for (size_t i = 0; i < runs.size(); ++i) {
    const RunPlan& u = unfactored[(i / 6) * 2 + i % 2];
    EXPECT_EQ(runs[i].instance_seed, u.instance_seed) << i;
    EXPECT_EQ(runs[i].run_seed, u.run_seed) << i;
    EXPECT_EQ(runs[i].foraging().group_size, u.foraging().group_size);
    EXPECT_EQ(runs[i].foraging().policy_name, u.foraging().policy_name);
  }
}

TEST(FactorsTest, TheAdapterAppliesTheLevelAsAnOverride) {
  const v1::ExperimentSpec spec = Parse(Foraging(kDeltaSweep));
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  const foraging::ForagingRunConfig c = ToForagingRunConfig(spec, runs[4]);  // delta 0.02, k 0
  EXPECT_DOUBLE_EQ(c.policy.variable_delta.delta, 0.02);
  // The same as the spec without the factor and with the override set.
  v1::ExperimentSpec plain = Parse(Foraging("[]"));
  plain.mutable_foraging()->mutable_policy_overrides()->mutable_variable_delta()->set_delta(0.02);
  const RunPlan p = ExpandRuns(plain)[0];
  const foraging::ForagingRunConfig d = ToForagingRunConfig(plain, p);
  EXPECT_DOUBLE_EQ(d.policy.variable_delta.delta, 0.02);
  EXPECT_EQ(c.instance_seed, d.instance_seed);
  EXPECT_EQ(c.run_seed, d.run_seed);
  EXPECT_EQ(c.group_size, d.group_size);
  EXPECT_DOUBLE_EQ(c.policy.variable_delta.p_max, d.policy.variable_delta.p_max);
}

// The run at a level is bit-identical to the run of the spec without the factor and with the
// override at that level: same seeds, same streams, same results.
TEST(FactorsTest, ARunAtALevelIsTheRunOfThatOverride) {
  ode::GlobalInit();
  ode::ThreadInit();
  const v1::ExperimentSpec spec = Parse(Foraging(kDeltaSweep));
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  v1::ExperimentSpec plain = Parse(Foraging("[]"));
  plain.mutable_foraging()->mutable_policy_overrides()->mutable_variable_delta()->set_delta(0.02);
  const std::vector<RunPlan> plain_runs = ExpandRuns(plain);
  for (int k = 0; k < 2; ++k) {
    const foraging::RunResult a = foraging::RunForaging(ToForagingRunConfig(spec, runs[4 + k]), nullptr);
    const foraging::RunResult b =
        foraging::RunForaging(ToForagingRunConfig(plain, plain_runs[k]), nullptr);
    EXPECT_EQ(a.prey_appeared, b.prey_appeared);
    EXPECT_EQ(a.prey_retrieved, b.prey_retrieved);
    EXPECT_EQ(a.group_duty_time_s, b.group_duty_time_s);
    ASSERT_EQ(a.robots.size(), b.robots.size());
    for (size_t i = 0; i < a.robots.size(); ++i) {
      EXPECT_EQ(a.robots[i].final_pl, b.robots[i].final_pl);
      EXPECT_EQ(a.robots[i].duty_time_s, b.robots[i].duty_time_s);
    }
  }
  // Levels share the prey schedule: the same prey appear at delta 0.001 and 0.02 (instance 0).
  const foraging::RunResult low = foraging::RunForaging(ToForagingRunConfig(spec, runs[0]), nullptr);
  const foraging::RunResult high = foraging::RunForaging(ToForagingRunConfig(spec, runs[4]), nullptr);
  EXPECT_EQ(low.prey_appeared, high.prey_appeared);
  ode::ThreadCleanup();
}

TEST(FactorsTest, SanetFactorsOfEveryScalarType) {
  const v1::ExperimentSpec spec = Parse(R"({"seed": 1, "instances": 2, "factors": [
      {"path": "radio.rangeM", "values": [120, 160]},
      {"path": "sanet.scenario.moteGridN", "values": [3, 4]},
      {"path": "filter.enabled", "values": [true, false]},
      {"path": "measurement.entropyMethod", "values": ["BALCH_CU"]}],
      "sanet": {"robots": [4], "helpDensities": [5e-5], "durationS": 60}})");
  ASSERT_TRUE(ValidateSpec(spec).ok()) << ValidateSpec(spec);
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  ASSERT_EQ(runs.size(), 2u * 2 * 2 * 1 * 2);
  EXPECT_EQ(runs[0].factor_levels[1].path(), "scenario.moteGridN");  // prefix dropped
  EXPECT_EQ(runs[0].factor_levels[2].value(), "true");
  EXPECT_EQ(runs[0].factor_levels[3].value(), "BALCH_CU");
  EXPECT_EQ(runs[0].factor_levels[3].number(), 2);
  // runs[11]: rangeM 160, grid 3, filter off, k 1.
  const sanet::SanetRunConfig c = ToSanetRunConfig(spec, runs[11]);
  EXPECT_DOUBLE_EQ(c.radio.range_m, 160);
  EXPECT_EQ(c.scenario.mote_grid_n, 3);
  EXPECT_FALSE(c.filter.enabled);
  EXPECT_EQ(c.measurement.entropy_method, sanet::EntropyMethod::kBalchCu);
  EXPECT_EQ(runs[11].instance, 1);
  EXPECT_EQ(runs[11].instance_seed, runs[1].instance_seed);
  EXPECT_EQ(runs[11].run_seed, runs[1].run_seed);
}

TEST(FactorsTest, LevelsRoundTripThroughTheirStoredJson) {
  const v1::ExperimentSpec spec = Parse(Foraging(
      R"([{"path": "policyOverrides.variableDelta.delta", "values": [0.001, 0.02]},
          {"path": "arenaOverrides.restingRobotsInWorld", "values": [false, true]}])"));
  ASSERT_TRUE(ValidateSpec(spec).ok()) << ValidateSpec(spec);
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  const std::string json = FactorLevelsJson(runs[2].factor_levels);
  EXPECT_EQ(json,
            R"([{"path":"policyOverrides.variableDelta.delta","value":"0.001","number":0.001},)"
            R"({"path":"arenaOverrides.restingRobotsInWorld","value":"true","number":1}])");
  const std::vector<v1::FactorLevel> back = ParseFactorLevelsJson(json);
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[1].value(), "true");
  EXPECT_EQ(*LevelIndices(spec, back), (std::vector<int>{0, 1}));
  EXPECT_EQ(FactorLevelsJson({}), "[]");
  EXPECT_TRUE(ParseFactorLevelsJson("[]").empty());
  EXPECT_EQ(FactorLevelsLabel(back),
            "policyOverrides.variableDelta.delta=0.001, arenaOverrides.restingRobotsInWorld=true");
  back[0].value();
  std::vector<v1::FactorLevel> wrong = back;
  wrong[0].set_value("0.5");
  EXPECT_FALSE(LevelIndices(spec, wrong).ok());
}

TEST(FactorsTest, RequestsNameLevelsByPathAndValue) {
  const v1::ExperimentSpec spec = Parse(Foraging(
      R"([{"path": "policyOverrides.variableDelta.delta", "values": [0.001, 0.02]},
          {"path": "arenaOverrides.restingRobotsInWorld", "values": [false, true]}])"));
  ASSERT_TRUE(ValidateSpec(spec).ok()) << ValidateSpec(spec);
  using Named = std::vector<std::string>;
  // By text, by number ("2e-2"), with the kind's prefix; a factor not named is -1.
  EXPECT_EQ(*MatchFactorLevels(spec, Named{"policyOverrides.variableDelta.delta=0.02"}, "f"),
            (std::vector<int>{1, -1}));
  EXPECT_EQ(*MatchFactorLevels(spec, Named{"foraging.arenaOverrides.restingRobotsInWorld=true",
                                           "policyOverrides.variableDelta.delta=1e-3"},
                               "f"),
            (std::vector<int>{0, 1}));
  EXPECT_EQ(*MatchFactorLevels(spec, Named{}, "f"), (std::vector<int>{-1, -1}));
  // Refusals name the field, the text and what is allowed.
  auto error = [&](const Named& named) {
    absl::StatusOr<std::vector<int>> r = MatchFactorLevels(spec, named, "groups[0].factor_levels");
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(r.status().message());
  };
  EXPECT_THAT(error({"policyOverrides.variableDelta.delta=0.005"}),
              HasSubstr("groups[0].factor_levels[0]: 0.005 is not a level of "
                        "policyOverrides.variableDelta.delta; allowed [0.001, 0.02]"));
  EXPECT_THAT(error({"policyOverrides.variableDelta.delta=0.02", "timing.stepS=0.1"}),
              AllOf(HasSubstr("groups[0].factor_levels[1]: timing.stepS is not a factor"),
                    HasSubstr("allowed [policyOverrides.variableDelta.delta, "
                              "arenaOverrides.restingRobotsInWorld]")));
  EXPECT_THAT(error({"delta"}), HasSubstr("'delta' is not path=value"));
  EXPECT_THAT(error({"arenaOverrides.restingRobotsInWorld=1"}),
              HasSubstr("1 is not a level of arenaOverrides.restingRobotsInWorld; allowed "
                        "[false, true]"));
  EXPECT_THAT(error({"policyOverrides.variableDelta.delta=0.02",
                     "policyOverrides.variableDelta.delta=0.001"}),
              HasSubstr("[1]: policyOverrides.variableDelta.delta is named twice"));
  // A cell needs every factor; the run's stored levels match by path and text.
  const std::vector<int> partial = *MatchFactorLevels(
      spec, Named{"policyOverrides.variableDelta.delta=0.02"}, "f");
  EXPECT_THAT(std::string(RequireEveryFactor(spec, partial, "factor_levels").message()),
              HasSubstr("factor_levels: no level of factor arenaOverrides.restingRobotsInWorld "
                        "given; a cell has one level of every factor: add "
                        "arenaOverrides.restingRobotsInWorld=V with V in [false, true]"));
  EXPECT_TRUE(RequireEveryFactor(spec, std::vector<int>{1, 0}, "factor_levels").ok());
  const std::vector<RunPlan> runs = ExpandRuns(spec);  // delta outer, resting inner, 2 instances
  EXPECT_FALSE(HasFactorLevels(spec, partial, runs[0].factor_levels));  // delta 0.001
  EXPECT_TRUE(HasFactorLevels(spec, partial, runs[4].factor_levels));   // delta 0.02
  EXPECT_TRUE(HasFactorLevels(spec, std::vector<int>{-1, -1}, runs[0].factor_levels));
  EXPECT_EQ(FactorValuesText(spec, 0), "[0.001, 0.02]");
  // Without factors nothing can be named.
  const v1::ExperimentSpec plain = Parse(Foraging("[]"));
  EXPECT_THAT(std::string(MatchFactorLevels(plain, Named{"timing.stepS=0.1"}, "f")
                              .status().message()),
              HasSubstr("allowed none (the experiment has no factors)"));
}

TEST(FactorsTest, BadPathsAreRefusedNamingThePath) {
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "policyOverrides.variableDelta.delt", "values": [1]}])")),
              AllOf(HasSubstr("factors[0].path"), HasSubstr("policyOverrides.variableDelta.delt"),
                    HasSubstr("did you mean delta?")));
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "policyOverrides.variableDelta", "values": [1]}])")),
              HasSubstr("is a message, not a scalar"));
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "groupSizes", "values": [1]}])")),
              HasSubstr("built-in factor"));
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "durationS", "values": [10]}])")),
              HasSubstr("is not an override field"));
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "classThresholds.foragerPl", "values": [0.1]}])")),
              HasSubstr("classThresholds cannot be a factor"));
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "", "values": [1]}])")), HasSubstr("factors[0].path: empty"));
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "radio.rangeM", "values": [1]}])")),
              HasSubstr("foraging has no field \"radio\""));
  EXPECT_THAT(
      Refusal(Foraging(R"([{"path": "timing.controlStepS", "values": [0.1]},
                          {"path": "foraging.timing.controlStepS", "values": [0.05]}])")),
      HasSubstr("factors[1].path: timing.controlStepS duplicates factors[0].path"));
  EXPECT_THAT(Refusal(Foraging(kDeltaSweep,
                               R"(, "policyOverrides": {"variableDelta": {"delta": 0.01}})")),
              HasSubstr("is also set in the spec"));
}

TEST(FactorsTest, BadValuesAreRefusedNamingPathValueAndRange) {
  EXPECT_THAT(
      Refusal(Foraging(R"([{"path": "policyOverrides.variableDelta.delta", "values": [0.01, 2]}])")),
      HasSubstr("factors[0].values[1]: foraging.policyOverrides.variableDelta.delta: 2 is out of "
                "range; allowed [0, 1]"));
  EXPECT_THAT(
      Refusal(Foraging(R"([{"path": "policyOverrides.variableDelta.delta", "values": ["a"]}])")),
      HasSubstr("factors[0].values[0]: \"a\" is not a number"));
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "timing.solverIterations", "values": [2.5]}])")),
              HasSubstr("factors[0].values[0]: 2.5 is not a whole number"));
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "timing.solverIterations", "values": [0]}])")),
              HasSubstr("foraging.timing.solverIterations: 0 is out of range; allowed [1, 1000]"));
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "arenaOverrides.restingRobotsInWorld", "values": [1]}])")),
              HasSubstr("is not true or false"));
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "policyOverrides.alliance.taskTime", "values": ["TRIP"]}])",
                               "")),
              HasSubstr("is not one of SEARCH_TIME, TRIP_TIME"));
  EXPECT_THAT(
      Refusal(Foraging(R"([{"path": "policyOverrides.variableDelta.delta", "values": [0.01, 0.01]}])")),
      HasSubstr("factors[0].values[1]: 0.01 duplicates factors[0].values[0]"));
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "policyOverrides.variableDelta.delta", "values": []}])")),
              HasSubstr("factors[0].values: empty"));
  // With several factors, a level out of its field's declared range is named by its own index
  // (not by a combination), once.
  const std::string two = Refusal(Foraging(
      R"([{"path": "policyOverrides.variableDelta.delta", "values": [0.001, 0.02]},
          {"path": "policyOverrides.variableDelta.pMax", "values": [0.05, 1.5]}])"));
  EXPECT_THAT(two, HasSubstr("factors[1].values[1]: foraging.policyOverrides.variableDelta.pMax: "
                             "1.5 is out of range; allowed [0, 1]"));
  EXPECT_THAT(two, ::testing::Not(HasSubstr("factors at")));
  // A policy that is not run: its override is refused as usual.
  EXPECT_THAT(Refusal(Foraging(R"([{"path": "policyOverrides.li.e", "values": [2]}])")),
              HasSubstr("which the experiment does not run"));
}

TEST(FactorsTest, EveryCombinationIsValidated) {
  // Each level alone is fine; pMin 0.04 with pMax 0.03 is not (pMin <= pInit <= pMax).
  const std::string json = Foraging(
      R"([{"path": "policyOverrides.variableDelta.pMin", "values": [0.001, 0.04]},
          {"path": "policyOverrides.variableDelta.pMax", "values": [0.05, 0.03]},
          {"path": "policyOverrides.variableDelta.pInit", "values": [0.035]}])");
  EXPECT_THAT(Refusal(json),
              AllOf(HasSubstr("factors at policyOverrides.variableDelta.pMin=0.001, "
                              "policyOverrides.variableDelta.pMax=0.03"),
                    HasSubstr("requires pMin <= pInit <= pMax")));
  // An error of the spec itself is listed once, without a combination.
  const std::string message = Refusal(Foraging(kDeltaSweep, R"(, "timing": {"controlStepS": 5})"));
  EXPECT_THAT(message, HasSubstr("foraging.timing.controlStepS: 5 is out of range"));
  EXPECT_THAT(message, ::testing::Not(HasSubstr("factors")));
}

TEST(FactorsTest, TheLevelsMultiplyTheRuns) {
  v1::ExperimentSpec spec = Parse(Foraging(kDeltaSweep));
  spec.set_instances(100000);
  EXPECT_THAT(std::string(ValidateSpec(spec).message()),
              HasSubstr("2 group sizes x 1 densities x 2 policies x 3 factor levels x 100000 "
                        "instances); allowed at most 1000000"));
  spec.set_instances(10);
  EXPECT_EQ(EstimateCost(spec).runs, 2 * 2 * 3 * 10);
  CostLimits limits;
  limits.max_runs_per_experiment = 100;
  EXPECT_THAT(std::string(CheckCost(spec, limits).message()),
              HasSubstr("120 runs (10 instances of 12 factor cells, 3 of them combinations of "
                        "factor levels)"));
}

TEST(FactorsTest, TheCostIsTheCostliestLevels) {
  const v1::ExperimentSpec spec =
      Parse(Foraging(R"([{"path": "timing.physicsStepS", "values": [0.02, 0.0001]}])",
                     R"(, "timing": {"controlStepS": 0.1})"));
  ASSERT_TRUE(ValidateSpec(spec).ok()) << ValidateSpec(spec);
  EXPECT_DOUBLE_EQ(EstimateCost(spec).physics_steps_per_run, 60 / 0.0001);
  CostLimits limits;
  limits.max_physics_steps_per_run = 1e5;
  EXPECT_THAT(std::string(CheckCost(spec, limits).message()),
              AllOf(HasSubstr("foraging.timing.physicsStepS: 0.0001 gives 600000 physics steps"),
                    HasSubstr("at factor levels timing.physicsStepS=1e-04")));
  limits.max_physics_steps_per_run = 1e6;
  EXPECT_TRUE(CheckCost(spec, limits).ok());
}

TEST(FactorsTest, TooManyCombinationsAreRefused) {
  std::string values = "[";
  for (int i = 0; i < 40; ++i) values += (i ? "," : "") + std::to_string(0.001 * (i + 1));
  values += "]";
  const std::string f = R"([{"path": "policyOverrides.variableDelta.delta", "values": )" + values +
                        R"(}, {"path": "robotOverrides.maxSpeedMps", "values": )" + values + "}]";
  EXPECT_THAT(Refusal(Foraging(f)),
              HasSubstr("factors: 40 x 40 = 1600 combinations of levels; allowed at most 1000"));
}

}  // namespace
}  // namespace dolsim::spec

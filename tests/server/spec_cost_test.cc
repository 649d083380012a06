// The cost estimate and its ceilings (server/spec/cost.cc, issue 10).
#include "dolsim/spec/cost.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/validate.h"

namespace dolsim::spec {
namespace {

using ::testing::HasSubstr;

v1::ExperimentSpec Parse(const std::string& json) {
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status() << "\n" << json;
  EXPECT_TRUE(spec.ok() && ValidateSpec(*spec).ok()) << json;
  return spec.ok() ? *spec : v1::ExperimentSpec();
}

std::string Foraging(const std::string& extra, int instances = 1) {
  return R"({"instances": )" + std::to_string(instances) +
         R"(, "foraging": {"robot": "SBOT", "groupSizes": [2, 4], "densities": [0.01, 0.02],
             "policies": ["VARIABLE_DELTA", "ALWAYS_OUT"], "durationS": 10000)" +
         (extra.empty() ? "" : ", " + extra) + "}}";
}

TEST(CostTest, RunsAreCountedWithoutExpanding) {
  const v1::ExperimentSpec spec = Parse(Foraging("", 7));
  EXPECT_EQ(EstimateCost(spec).runs, 2 * 2 * 2 * 7);
  EXPECT_EQ(EstimateCost(spec).runs, static_cast<int64_t>(ExpandRuns(spec).size()));
  const v1::ExperimentSpec pool = Parse(R"({"instances": 3, "foraging": {"robot": "SBOT",
      "groupSizes": [2], "densities": [0.01], "policies": ["ALWAYS_OUT"], "durationS": 100,
      "speedFactorPool": [0.5, 0.7, 0.9, 1.1, 1.3]}})");
  EXPECT_EQ(EstimateCost(pool).runs, 10 * 3);
  EXPECT_EQ(EstimateCost(pool).runs, static_cast<int64_t>(ExpandRuns(pool).size()));
  const v1::ExperimentSpec sanet = Parse(R"({"instances": 40, "sanet": {}})");
  EXPECT_EQ(EstimateCost(sanet).runs, 3 * 3 * 40);  // the thesis's levels
}

// Above the thesis's 20 robots a step counts G / 20 steps (the cost per robot-second is flat,
// bench/large_groups_bench.cc), so a large group cannot pass a ceiling set for 20 robots.
TEST(CostTest, LargeGroupsCountTheirRobots) {
  const std::string big = R"({"instances": 1, "foraging": {"robot": "SBOT",
      "groupSizes": [8, 200], "densities": [0.01], "policies": ["ALWAYS_OUT"], "durationS": 10000,
      "arenaOverrides": {"scaleArenaWithGroup": true}}})";
  EXPECT_DOUBLE_EQ(EstimateCost(Parse(big)).physics_steps_per_run, 10000 / (0.1 / 3) * 10);
  const std::string g20 = R"({"instances": 1, "foraging": {"robot": "SBOT",
      "groupSizes": [20], "densities": [0.01], "policies": ["ALWAYS_OUT"], "durationS": 10000}})";
  EXPECT_DOUBLE_EQ(EstimateCost(Parse(g20)).physics_steps_per_run, 10000 / (0.1 / 3));
  const absl::Status refused = CheckCost(Parse(big), {.max_physics_steps_per_run = 1e6});
  EXPECT_TRUE(absl::IsInvalidArgument(refused));
  EXPECT_THAT(std::string(refused.message()),
              HasSubstr("(durationS 10000 / physicsStepS x 200 / 20 for the largest group, "
                        "foraging.groupSizes 200); allowed at most 1000000"));
}

TEST(CostTest, PhysicsStepsAreDurationOverStep) {
  EXPECT_DOUBLE_EQ(EstimateCost(Parse(Foraging(""))).physics_steps_per_run, 10000 / (0.1 / 3));
  EXPECT_DOUBLE_EQ(
      EstimateCost(Parse(Foraging(R"("timing": {"physicsStepS": 0.001})"))).physics_steps_per_run,
      1e7);
  EXPECT_DOUBLE_EQ(EstimateCost(Parse(R"({"instances": 1, "sanet": {}})")).physics_steps_per_run,
                   3600 / 0.05);
}

TEST(CostTest, TheThesisExperimentsPassTheDefaultCeilings) {
  EXPECT_TRUE(CheckCost(Parse(Foraging("", 50)), CostLimits{}).ok());
  EXPECT_TRUE(CheckCost(Parse(R"({"instances": 40, "sanet": {}})"), CostLimits{}).ok());
  // The longest allowed runs at the default steps.
  EXPECT_TRUE(CheckCost(Parse(R"({"instances": 1, "foraging": {"robot": "SBOT",
      "groupSizes": [20], "densities": [0.01], "policies": ["ALWAYS_OUT"], "durationS": 1e6}})"),
                        CostLimits{})
                  .ok());
  EXPECT_TRUE(
      CheckCost(Parse(R"({"instances": 1, "sanet": {"durationS": 1e6}})"), CostLimits{}).ok());
}

// The shipped experiments (the thesis's, which `dolsim reproduce` submits) pass the defaults.
TEST(CostTest, EveryExamplePassesTheDefaultCeilings) {
  const char* source = std::getenv("DOLSIM_SOURCE_DIR");
  const std::filesystem::path dir =
      source != nullptr && *source != '\0'
          ? std::filesystem::path(source) / "examples"
          : std::filesystem::path(__FILE__).parent_path().parent_path().parent_path() / "examples";
  int checked = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() != ".json") continue;
    std::ifstream in(entry.path());
    std::stringstream text;
    text << in.rdbuf();
    const v1::ExperimentSpec spec = Parse(text.str());
    const absl::Status s = CheckCost(spec, CostLimits{});
    EXPECT_TRUE(s.ok()) << entry.path() << ": " << s;
    ++checked;
  }
  EXPECT_GE(checked, 5);
}

TEST(CostTest, SanetEventsGrowWithThePeriodsAndAgents) {
  const double base = EstimateCost(Parse(R"({"instances": 1, "sanet": {}})")).events_per_run;
  // Within an order of magnitude above the 1.53e6 events measured for 12 robots, 3600 s.
  EXPECT_GT(base, 1.53e6);
  EXPECT_LT(base, 1.53e7 * 2);
  const double fast_hello = EstimateCost(Parse(R"({"instances": 1, "sanet": {
      "network": {"helloPeriodMoteS": 0.01}}})"))
                                .events_per_run;
  EXPECT_GT(fast_hello, base + 3600 * 25 / 0.01 * 2);
  const double bigger_grid = EstimateCost(Parse(R"({"instances": 1, "sanet": {
      "scenario": {"moteGridN": 10}}})"))
                                 .events_per_run;
  EXPECT_GT(bigger_grid, 3 * base);
  EXPECT_EQ(EstimateCost(Parse(Foraging(""))).events_per_run, 0);
}

// Found by fuzz_engine (fuzz/corpus/engine/sanet-mote-grid-20.json): moteGridN 20 (allowed up to
// 100) passed every check, and the run's AntHocNet tables asked for 5.3 GB at once (405 nodes:
// 4 x 405^3 tuples of 20 bytes). The tables' size is now estimated and has a ceiling.
TEST(CostTest, SanetRoutingTablesHaveACeiling) {
  // The thesis's 5 x 5 grid with its most robots: 38 nodes, 4.4 MB.
  const CostEstimate thesis = EstimateCost(Parse(R"({"instances": 1, "sanet": {}})"));
  EXPECT_GT(thesis.table_bytes_per_run, 4e6);
  EXPECT_LT(thesis.table_bytes_per_run, 1e7);
  EXPECT_EQ(EstimateCost(Parse(Foraging(""))).table_bytes_per_run, 0);
  const absl::Status big = CheckCost(
      Parse(R"({"instances": 1, "sanet": {"scenario": {"moteGridN": 20}}})"), CostLimits{});
  EXPECT_EQ(big.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(big.message().find("sanet.scenario.moteGridN: 20 (20 x 20 motes, "), std::string::npos)
      << big.message();
  EXPECT_NE(big.message().find("allowed at most 1.07e+09 (--max-table-bytes-per-run)"),
            std::string::npos)
      << big.message();
  EXPECT_TRUE(CheckCost(Parse(R"({"instances": 1, "sanet": {"scenario": {"moteGridN": 12}}})"),
                        CostLimits{})
                  .ok());
}

TEST(CostTest, EachCeilingNamesTheEstimateAndTheCeiling) {
  CostLimits limits;
  limits.max_runs_per_experiment = 100;
  const absl::Status runs = CheckCost(Parse(Foraging("", 13)), limits);
  EXPECT_EQ(runs.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(runs.message(),
            "instances: the spec expands into 104 runs (13 instances of 8 factor cells); allowed "
            "at most 100 runs per experiment (--max-runs-per-experiment)");
  const absl::Status steps =
      CheckCost(Parse(Foraging(R"("timing": {"physicsStepS": 1e-5})")), CostLimits{});
  EXPECT_EQ(steps.message(),
            "foraging.timing.physicsStepS: 1e-05 gives 1e+09 physics steps per run "
            "(durationS 10000 / physicsStepS); allowed at most 50000000 "
            "(--max-physics-steps-per-run)");
  const absl::Status default_step = CheckCost(Parse(Foraging("")), {.max_physics_steps_per_run = 1e5});
  EXPECT_THAT(default_step.message(),
              HasSubstr("foraging.timing.physicsStepS: 0.0333 (default) gives 300000 physics"))
      << default_step.message();
  const absl::Status sanet_steps = CheckCost(
      Parse(R"({"instances": 1, "sanet": {"durationS": 1e6, "robot": {"physicsStepS": 1e-4}}})"),
      CostLimits{});
  EXPECT_THAT(sanet_steps.message(),
              HasSubstr("sanet.robot.physicsStepS: 0.0001 gives 1e+10 physics steps"));
  const absl::Status events = CheckCost(Parse(R"({"instances": 1, "sanet": {"durationS": 1e5,
      "network": {"helloPeriodMoteS": 0.001, "helloPeriodRobotS": 0.001}}})"),
                                        CostLimits{});
  EXPECT_THAT(events.message(), HasSubstr("sanet: the estimated cost is "));
  EXPECT_THAT(events.message(), HasSubstr("simulation events per run"));
  EXPECT_THAT(events.message(), HasSubstr("allowed at most 5e+09 (--max-events-per-run)"));
}

}  // namespace
}  // namespace dolsim::spec

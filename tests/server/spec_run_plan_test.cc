// ExpandRuns (server/spec/run_plan.cc): counts, order, paired instance seeds, unique run seeds.
#include "dolsim/spec/run_plan.h"

#include <map>
#include <set>
#include <string>
#include <tuple>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "dolsim/core/random.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"

namespace dolsim::spec {
namespace {

using ::testing::ElementsAre;

v1::ExperimentSpec ValidSpec(const std::string& json) {
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status();
  if (!spec.ok()) return {};
  const absl::Status valid = ValidateSpec(*spec);
  EXPECT_TRUE(valid.ok()) << valid;
  return *spec;
}

const char kSmall[] = R"({"seed": 11, "instances": 3, "foraging": {
    "robot": "MINDSBOT", "groupSizes": [4, 2], "densities": [0.01, 0.005],
    "policies": ["LI", "VARIABLE_DELTA"], "durationS": 60}})";

TEST(ExpandRunsTest, OrderIsGroupSizeDensityPolicyInstance) {
  const std::vector<RunPlan> runs = ExpandRuns(ValidSpec(kSmall));
  ASSERT_EQ(runs.size(), 2u * 2 * 2 * 3);
  std::vector<std::tuple<int, double, std::string, int>> got;
  for (size_t i = 0; i < runs.size(); ++i) {
    EXPECT_EQ(runs[i].run_index, static_cast<int>(i));
    got.emplace_back(runs[i].foraging().group_size, runs[i].foraging().density, runs[i].foraging().policy_name, runs[i].instance);
  }
  // Factor levels in the order the spec lists them, instance innermost.
  EXPECT_EQ(got[0], std::make_tuple(4, 0.01, std::string("LI"), 0));
  EXPECT_EQ(got[1], std::make_tuple(4, 0.01, std::string("LI"), 1));
  EXPECT_EQ(got[2], std::make_tuple(4, 0.01, std::string("LI"), 2));
  EXPECT_EQ(got[3], std::make_tuple(4, 0.01, std::string("VARIABLE_DELTA"), 0));
  EXPECT_EQ(got[6], std::make_tuple(4, 0.005, std::string("LI"), 0));
  EXPECT_EQ(got[12], std::make_tuple(2, 0.01, std::string("LI"), 0));
  EXPECT_EQ(got[23], std::make_tuple(2, 0.005, std::string("VARIABLE_DELTA"), 2));
  for (const RunPlan& r : runs) {
    EXPECT_EQ(r.foraging().robot, v1::MINDSBOT);
    EXPECT_EQ(r.foraging().robot_name, "MINDSBOT");
    EXPECT_EQ(r.foraging().physics, v1::PLANAR);  // unspecified -> PLANAR
    EXPECT_EQ(r.foraging().fidelity_name, "PLANAR");
    EXPECT_EQ(r.foraging().speed_group, -1);
    EXPECT_TRUE(r.foraging().speed_factors.empty());
    EXPECT_TRUE(r.foraging().speed_pool_indices.empty());
  }
}

TEST(ExpandRunsTest, IsDeterministic) {
  const std::vector<RunPlan> a = ExpandRuns(ValidSpec(kSmall));
  const std::vector<RunPlan> b = ExpandRuns(ValidSpec(kSmall));
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].instance_seed, b[i].instance_seed);
    EXPECT_EQ(a[i].run_seed, b[i].run_seed);
  }
}

TEST(ExpandRunsTest, InstanceSeedIsPairedAcrossCellsAndDiffersAcrossInstances) {
  const std::vector<RunPlan> runs = ExpandRuns(ValidSpec(kSmall));
  std::map<int, std::set<uint64_t>> seeds_of_instance;
  for (const RunPlan& r : runs) seeds_of_instance[r.instance].insert(r.instance_seed);
  ASSERT_EQ(seeds_of_instance.size(), 3u);
  std::set<uint64_t> distinct;
  for (const auto& [k, seeds] : seeds_of_instance) {
    EXPECT_EQ(seeds.size(), 1u) << "instance " << k << " must share one prey schedule";
    distinct.insert(*seeds.begin());
  }
  EXPECT_EQ(distinct.size(), 3u);
  EXPECT_EQ(runs[0].instance_seed, MixSeed({11, 0, kInstanceSeedTag}));
}

TEST(ExpandRunsTest, RunSeedsAreUniqueAndIndependentOfPosition) {
  const v1::ExperimentSpec spec = ValidSpec(kSmall);
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  std::set<uint64_t> seeds;
  for (const RunPlan& r : runs) {
    seeds.insert(r.run_seed);
    EXPECT_NE(r.run_seed, r.instance_seed);
  }
  EXPECT_EQ(seeds.size(), runs.size());

  // Adding a level to every factor (and more instances) leaves the existing runs' seeds alone.
  v1::ExperimentSpec bigger = spec;
  bigger.set_instances(5);
  bigger.mutable_foraging()->mutable_group_sizes()->Add(6);
  bigger.mutable_foraging()->mutable_densities()->Add(0.02);
  bigger.mutable_foraging()->mutable_policies()->Add(v1::ALLIANCE);
  ASSERT_TRUE(ValidateSpec(bigger).ok());
  std::map<std::tuple<int, double, int, int>, std::pair<uint64_t, uint64_t>> by_factors;
  for (const RunPlan& r : ExpandRuns(bigger)) {
    by_factors[{r.foraging().group_size, r.foraging().density, r.foraging().policy, r.instance}] = {r.instance_seed, r.run_seed};
  }
  EXPECT_EQ(by_factors.size(), 3u * 3 * 3 * 5);
  for (const RunPlan& r : runs) {
    const auto it = by_factors.find({r.foraging().group_size, r.foraging().density, r.foraging().policy, r.instance});
    ASSERT_NE(it, by_factors.end());
    EXPECT_EQ(it->second.first, r.instance_seed);
    EXPECT_EQ(it->second.second, r.run_seed);
  }
}

TEST(ExpandRunsTest, SeedDependsOnTheSpecSeed) {
  v1::ExperimentSpec spec = ValidSpec(kSmall);
  const std::vector<RunPlan> a = ExpandRuns(spec);
  spec.set_seed(12);
  const std::vector<RunPlan> b = ExpandRuns(spec);
  EXPECT_NE(a[0].instance_seed, b[0].instance_seed);
  EXPECT_NE(a[0].run_seed, b[0].run_seed);
}

TEST(ExpandRunsTest, InstancesOverride) {
  const v1::ExperimentSpec spec = ValidSpec(kSmall);
  const std::vector<RunPlan> full = ExpandRuns(spec);
  const std::vector<RunPlan> quick = ExpandRuns(spec, 1);
  ASSERT_EQ(quick.size(), 2u * 2 * 2);
  for (const RunPlan& r : quick) EXPECT_EQ(r.instance, 0);
  // Instance 0 of the quick look is instance 0 of the full experiment.
  EXPECT_EQ(quick[1].run_seed, full[3].run_seed);
  EXPECT_EQ(quick[1].instance_seed, full[3].instance_seed);
  EXPECT_EQ(ExpandRuns(spec, 10).size(), 2u * 2 * 2 * 10);
}

TEST(ExpandRunsTest, SpeedFactorGroupsInLexicographicOrder) {
  const std::vector<RunPlan> runs = ExpandRuns(ValidSpec(R"({"seed": 3, "instances": 2,
      "foraging": {"robot": "SBOT", "groupSizes": [2], "speedFactorPool": [0.5, 1.0, 1.5],
                   "densities": [0.01], "policies": ["VARIABLE_DELTA"], "durationS": 60}})"));
  ASSERT_EQ(runs.size(), 3u * 2);  // C(3,2) groups x 2 instances
  EXPECT_EQ(runs[0].foraging().speed_group, 0);
  EXPECT_THAT(runs[0].foraging().speed_pool_indices, ElementsAre(0, 1));
  EXPECT_THAT(runs[0].foraging().speed_factors, ElementsAre(0.5, 1.0));
  EXPECT_EQ(runs[1].foraging().speed_group, 0);
  EXPECT_EQ(runs[1].instance, 1);
  EXPECT_THAT(runs[2].foraging().speed_pool_indices, ElementsAre(0, 2));
  EXPECT_THAT(runs[2].foraging().speed_factors, ElementsAre(0.5, 1.5));
  EXPECT_EQ(runs[4].foraging().speed_group, 2);
  EXPECT_THAT(runs[4].foraging().speed_pool_indices, ElementsAre(1, 2));
  EXPECT_THAT(runs[4].foraging().speed_factors, ElementsAre(1.0, 1.5));
  // Every group sees the same instances (Sec. 4.10: "tested in the same fifty instances").
  EXPECT_EQ(runs[0].instance_seed, runs[2].instance_seed);
  EXPECT_EQ(runs[0].instance_seed, runs[4].instance_seed);
  EXPECT_NE(runs[0].run_seed, runs[2].run_seed);
}

TEST(ExpandRunsTest, AppendingToThePoolKeepsExistingGroupsSeeds) {
  const char kPool[] = R"({"seed": 3, "instances": 2,
      "foraging": {"robot": "SBOT", "groupSizes": [2], "speedFactorPool": [0.5, 1.0, 1.5],
                   "densities": [0.01], "policies": ["VARIABLE_DELTA"], "durationS": 60}})";
  v1::ExperimentSpec spec = ValidSpec(kPool);
  const std::vector<RunPlan> before = ExpandRuns(spec);
  spec.mutable_foraging()->mutable_speed_factor_pool()->Add(2.0);
  std::map<std::pair<std::vector<int>, int>, uint64_t> after;
  for (const RunPlan& r : ExpandRuns(spec)) after[{r.foraging().speed_pool_indices, r.instance}] = r.run_seed;
  EXPECT_EQ(after.size(), 6u * 2);
  for (const RunPlan& r : before) {
    EXPECT_EQ((after[{r.foraging().speed_pool_indices, r.instance}]), r.run_seed);
  }
}

TEST(ExpandRunsTest, DuplicateSpeedFactorsStillGiveDistinctRuns) {
  const std::vector<RunPlan> runs = ExpandRuns(ValidSpec(R"({"instances": 1,
      "foraging": {"robot": "SBOT", "groupSizes": [2], "speedFactorPool": [1, 1, 2],
                   "densities": [0.01], "policies": ["VARIABLE_DELTA"], "durationS": 60}})"));
  ASSERT_EQ(runs.size(), 3u);
  EXPECT_EQ(runs[1].foraging().speed_factors, runs[2].foraging().speed_factors);  // (1, 2) twice, different robots
  EXPECT_NE(runs[1].run_seed, runs[2].run_seed);
}

}  // namespace
}  // namespace dolsim::spec

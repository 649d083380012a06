// The samples of a comparison from plain run records (dolsim/foraging/samples.h): the value each
// run or robot gives for every metric, the pairing keys, and the robots' pool positions.
#include "dolsim/foraging/samples.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace dolsim::foraging {
namespace {

RunRecord MakeRun(int32_t instance, std::string policy, int32_t g, double d) {
  RunRecord r;
  r.instance = instance;
  r.policy = std::move(policy);
  r.group_size = g;
  r.density = d;
  r.speed_factors = "";
  r.efficiency = 0.001 * instance;
  r.prey_appeared = 10;
  r.prey_retrieved = instance;
  r.group_duty_time_s = 100.0 * instance;
  r.robots = {{0, 0.05, 20}, {1, 0.001, 1000}};
  return r;
}

TEST(SampleOf, PerRunMetrics) {
  std::vector<RunRecord> runs = {MakeRun(1, "VARIABLE_DELTA", 4, 0.01), MakeRun(2, "VARIABLE_DELTA", 4, 0.01)};
  runs[1].prey_appeared = 0;  // no relative performance for it
  const FreeFactors free;
  EXPECT_EQ(stats::ValuesOf(SampleOf(runs, Metric::kEfficiency, 0.025, free)),
            (std::vector<double>{0.001, 0.002}));
  EXPECT_EQ(stats::ValuesOf(SampleOf(runs, Metric::kPreyRetrieved, 0.025, free)),
            (std::vector<double>{1, 2}));
  EXPECT_EQ(stats::ValuesOf(SampleOf(runs, Metric::kRelativePerformance, 0.025, free)),
            (std::vector<double>{0.1}));
  EXPECT_EQ(stats::ValuesOf(SampleOf(runs, Metric::kGroupDutyTime, 0.025, free)),
            (std::vector<double>{100, 200}));
  // One forager (P_l 0.05 > 0.025) per run; none above 0.1.
  EXPECT_EQ(stats::ValuesOf(SampleOf(runs, Metric::kForagers, 0.025, free)),
            (std::vector<double>{1, 1}));
  EXPECT_EQ(stats::ValuesOf(SampleOf(runs, Metric::kForagers, 0.1, free)),
            (std::vector<double>{0, 0}));
}

TEST(SampleOf, PerRobotMetricsKeyTheRobot) {
  const std::vector<RunRecord> runs = {MakeRun(1, "ALLIANCE", 2, 0.02)};
  const stats::Sample pl = SampleOf(runs, Metric::kFinalPl, 0.025, {});
  ASSERT_EQ(pl.size(), 2u);
  EXPECT_EQ(pl[0].key.robot, 0);
  EXPECT_EQ(pl[1].key.robot, 1);
  EXPECT_DOUBLE_EQ(pl[1].value, 0.001);
  EXPECT_EQ(stats::ValuesOf(SampleOf(runs, Metric::kFinalMeanRest, 0.025, {})),
            (std::vector<double>{20, 1000}));
  EXPECT_TRUE(PerRobot(Metric::kFinalPl));
  EXPECT_FALSE(PerRobot(Metric::kForagers));
  EXPECT_TRUE(ReadsRobots(Metric::kForagers));
}

TEST(SampleOf, OnlyFreeFactorsTellPairsApart) {
  // Two policies compared at G = 4: the policy is fixed per group, the density left free.
  const std::vector<RunRecord> a = {MakeRun(1, "VARIABLE_DELTA", 4, 0.01), MakeRun(1, "VARIABLE_DELTA", 4, 0.02)};
  const std::vector<RunRecord> b = {MakeRun(1, "ALWAYS_OUT", 4, 0.02), MakeRun(1, "ALWAYS_OUT", 4, 0.01)};
  FreeFactors free;
  free.density = true;
  const std::vector<stats::Sample> samples = {SampleOf(a, Metric::kEfficiency, 0.025, free),
                                              SampleOf(b, Metric::kEfficiency, 0.025, free)};
  const stats::PairedSamples p = stats::PairByKey(samples);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p.keys.size(), 2u);  // (instance 1, D 0.01) and (instance 1, D 0.02)
  // Without the density free, the two runs of a group share a key: they cannot be paired.
  const std::vector<stats::Sample> fixed = {SampleOf(a, Metric::kEfficiency, 0.025, {}),
                                            SampleOf(b, Metric::kEfficiency, 0.025, {})};
  const stats::PairedSamples q = stats::PairByKey(fixed);
  EXPECT_FALSE(q.ok());
  EXPECT_EQ(q.duplicate_sample, 0);
  EXPECT_EQ(q.duplicate.instance, 1);
}

TEST(SampleOf, SweptFactorsPairAtEqualLevels) {
  // A sweep of VD's delta: each instance runs at both levels. VD vs AO with delta free pairs
  // instance k at delta 0.001 with instance k at 0.001 only, never across levels.
  auto at = [](RunRecord r, const std::string& level, double efficiency) {
    r.factor_levels = {{"policyOverrides.variableDelta.delta", level}};
    r.efficiency = efficiency;
    return r;
  };
  const std::vector<RunRecord> vd = {at(MakeRun(0, "VARIABLE_DELTA", 4, 0.01), "0.001", 1),
                                     at(MakeRun(0, "VARIABLE_DELTA", 4, 0.01), "0.02", 2),
                                     at(MakeRun(1, "VARIABLE_DELTA", 4, 0.01), "0.001", 3)};
  const std::vector<RunRecord> ao = {at(MakeRun(0, "ALWAYS_OUT", 4, 0.01), "0.02", 20),
                                     at(MakeRun(0, "ALWAYS_OUT", 4, 0.01), "0.001", 10),
                                     at(MakeRun(1, "ALWAYS_OUT", 4, 0.01), "0.02", 40)};
  FreeFactors free;
  free.factors = {"policyOverrides.variableDelta.delta"};
  const std::vector<stats::Sample> samples = {SampleOf(vd, Metric::kEfficiency, 0.025, free),
                                              SampleOf(ao, Metric::kEfficiency, 0.025, free)};
  const stats::PairedSamples p = stats::PairByKey(samples);
  ASSERT_TRUE(p.ok());
  ASSERT_EQ(p.keys.size(), 2u);  // (0, 0.001) and (0, 0.02); instance 1 has no common level
  EXPECT_EQ(p.values[0], (std::vector<double>{1, 2}));
  EXPECT_EQ(p.values[1], (std::vector<double>{10, 20}));
  // Pooled over the levels (the factor not free), instance 0 is twice in each group.
  const std::vector<stats::Sample> pooled = {SampleOf(vd, Metric::kEfficiency, 0.025, {}),
                                             SampleOf(ao, Metric::kEfficiency, 0.025, {})};
  EXPECT_FALSE(stats::PairByKey(pooled).ok());
  // A run without a level of a free factor (another experiment) keys it as "".
  RunRecord plain = MakeRun(0, "ALWAYS_OUT", 4, 0.01);
  const std::vector<RunRecord> one = {plain};
  const stats::Sample s = SampleOf(one, Metric::kEfficiency, 0.025, free);
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s[0].key.factors.back(), stats::FactorValue(std::string()));
}

TEST(PoolPositions, EqualSpeedsStayApart) {
  const std::vector<double> pool = {0.8, 1.0, 1.0, 1.2};
  EXPECT_EQ(PoolPositions(pool, std::vector<double>{1.0, 1.0}), (std::vector<int>{1, 2}));
  EXPECT_EQ(PoolPositions(pool, std::vector<double>{0.8, 1.2}), (std::vector<int>{0, 3}));
  EXPECT_TRUE(PoolPositions(pool, std::vector<double>{1.2, 0.8}).empty());  // not in pool order
  EXPECT_TRUE(PoolPositions(pool, std::vector<double>{1.5}).empty());
}

}  // namespace
}  // namespace dolsim::foraging

// Sweeps (issue 11 item 7) through the service's plain functions: a factor over VD's delta and a
// SANET factor over the mote grid, run by a JobManager. The analysis (fit, compare, division of
// labour) and the distributions group by every factor level: a fit or cell at one level equals
// the fit of the same spec without the factor and with that override; pairs are runs of one
// instance at equal levels; groups of two experiments pair when both have the same seed and
// instances. GetTaskSnapshots reads the run's own mote grid.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

#include "dolsim/analysis_service/analysis.h"
#include "dolsim/service/traces.h"
#include "tests/service/service_test_util.h"

namespace dolsim::service {
namespace {

using ::testing::HasSubstr;
using storage::RunState;

constexpr char kDelta[] = "policyOverrides.variableDelta.delta";

// Groups of 1 and 3, D 0.02 and 0.05, VD vs always-out, 2 instances of 600 s (Eq. 4.5 can be
// fitted per policy): `factors` and `overrides` are JSON or "".
dolsim::v1::ExperimentSpec ForagingSpec(uint64_t seed, const std::string& factors,
                                        const std::string& overrides) {
  const std::string json =
      R"({"name": "sweep", "seed": )" + std::to_string(seed) + R"(, "instances": 2, )" +
      (factors.empty() ? "" : R"("factors": )" + factors + ", ") +
      R"("foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [1, 3],
          "densities": [0.02, 0.05], "policies": ["VARIABLE_DELTA", "ALWAYS_OUT"],
          "durationS": 600)" +
      (overrides.empty() ? "" : ", " + overrides) + "}}";
  absl::StatusOr<dolsim::v1::ExperimentSpec> spec = spec::ParseSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status() << json;
  return spec.ok() ? *spec : dolsim::v1::ExperimentSpec();
}

class SweepsAnalysisTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto suite = testing::SuiteJobManager::Start("sweeps_analysis");
    ASSERT_TRUE(suite.ok()) << suite.status();
    suite_ = suite->release();
    jobs_ = &suite_->jobs();
    auto submit = [](const dolsim::v1::ExperimentSpec& spec) -> int64_t {
      auto submitted = jobs_->Submit(spec, "");
      EXPECT_TRUE(submitted.ok()) << submitted.status();
      return submitted.ok() ? submitted->experiment_id : 0;
    };
    sweep_ = submit(ForagingSpec(
        21, std::string(R"([{"path": ")") + kDelta + R"(", "values": [0.001, 0.02]}])", ""));
    plain_ = submit(
        ForagingSpec(21, "", R"("policyOverrides": {"variableDelta": {"delta": 0.02}})"));
    other_seed_ = submit(ForagingSpec(22, "", ""));
    absl::StatusOr<dolsim::v1::ExperimentSpec> sanet = spec::ParseSpecJson(
        R"({"name": "grid sweep", "seed": 3, "instances": 1,
            "factors": [{"path": "scenario.moteGridN", "values": [3, 6]}],
            "sanet": {"robots": [4], "helpDensities": [50e-6], "durationS": 300}})");
    ASSERT_TRUE(sanet.ok()) << sanet.status();
    sanet_ = submit(*sanet);
    for (int64_t id : {sweep_, plain_, other_seed_, sanet_}) {
      ASSERT_EQ(testing::WaitForEnd(*jobs_, id, std::chrono::seconds(600)), RunState::kSucceeded);
    }
  }
  static void TearDownTestSuite() { delete suite_; }

  static absl::StatusOr<dolsim::v1::EfficiencyModel> Fit(int64_t id,
                                                         std::vector<std::string> levels = {}) {
    dolsim::v1::FitEfficiencyModelRequest r;
    r.set_experiment_id(id);
    r.set_outlier_passes(0);
    for (const std::string& l : levels) r.add_factor_levels(l);
    return analysis_service::FitEfficiencyModel(jobs_->readers(), r);
  }

  // One comparison of two groups given as GroupSelector text protos.
  static absl::StatusOr<dolsim::v1::GroupComparisons> Compare(
      int64_t id, dolsim::v1::StatisticalTest test, const dolsim::v1::GroupSelector& a,
      const dolsim::v1::GroupSelector& b) {
    dolsim::v1::CompareGroupsRequest r;
    r.set_experiment_id(id);
    dolsim::v1::Comparison* c = r.add_comparisons();
    c->set_test(test);
    *c->add_groups() = a;
    *c->add_groups() = b;
    return analysis_service::CompareGroups(jobs_->readers(), r);
  }

  static dolsim::v1::GroupSelector Sel(const std::string& policy,
                                       std::vector<std::string> levels = {},
                                       int64_t experiment = 0) {
    dolsim::v1::GroupSelector s;
    s.set_policy(policy);
    for (const std::string& l : levels) s.add_factor_levels(l);
    if (experiment > 0) s.set_experiment_id(experiment);
    return s;
  }

  static testing::SuiteJobManager* suite_;
  static JobManager* jobs_;
  static int64_t sweep_, plain_, other_seed_, sanet_;
};

testing::SuiteJobManager* SweepsAnalysisTest::suite_ = nullptr;
JobManager* SweepsAnalysisTest::jobs_ = nullptr;
int64_t SweepsAnalysisTest::sweep_ = 0;
int64_t SweepsAnalysisTest::plain_ = 0;
int64_t SweepsAnalysisTest::other_seed_ = 0;
int64_t SweepsAnalysisTest::sanet_ = 0;

const std::string kLow = std::string(kDelta) + "=0.001";
const std::string kHigh = std::string(kDelta) + "=0.02";

TEST_F(SweepsAnalysisTest, FitsPerPolicyAndLevelEqualTheFitOfThatOverride) {
  auto sweep = Fit(sweep_);
  ASSERT_TRUE(sweep.ok()) << sweep.status();
  // VD and always-out at each level: 8 runs each, not 16 pooled.
  ASSERT_EQ(sweep->fits_size(), 4);
  for (const auto& f : sweep->fits()) {
    EXPECT_EQ(f.n_input(), 8) << f.policy();
    ASSERT_EQ(f.factor_levels_size(), 1);
    EXPECT_EQ(f.factor_levels(0).path(), kDelta);
  }
  EXPECT_EQ(sweep->fits(0).policy(), "VARIABLE_DELTA");
  EXPECT_EQ(sweep->fits(0).factor_levels(0).value(), "0.001");
  EXPECT_EQ(sweep->fits(1).factor_levels(0).value(), "0.02");
  // The level 0.02 is the spec with delta = 0.02 and no factor, bit for bit.
  auto plain = Fit(plain_);
  ASSERT_TRUE(plain.ok()) << plain.status();
  ASSERT_EQ(plain->fits_size(), 2);
  EXPECT_EQ(plain->fits(0).factor_levels_size(), 0);
  EXPECT_EQ(sweep->fits(1).alpha().value(), plain->fits(0).alpha().value());
  EXPECT_EQ(sweep->fits(1).gamma().value(), plain->fits(0).gamma().value());
  EXPECT_EQ(sweep->fits(3).beta().value(), plain->fits(1).beta().value());
  // Always-out does not read delta: its fits at both levels are the same.
  EXPECT_EQ(sweep->fits(2).alpha().value(), sweep->fits(3).alpha().value());
  // One crossover per level (VD vs always-out); `crossover` only with one cell.
  EXPECT_FALSE(sweep->has_crossover());
  for (const auto& x : sweep->crossovers()) {
    ASSERT_EQ(x.factor_levels_size(), 1);
    EXPECT_THAT(x.description(), HasSubstr(" at " + std::string(kDelta) + "="));
  }
  if (plain->crossovers_size() == 1) {
    EXPECT_TRUE(plain->has_crossover());
    EXPECT_EQ(plain->crossover().c(), plain->crossovers(0).c());
  }
  // factor_levels keeps the cells at a level.
  auto high = Fit(sweep_, {kHigh});
  ASSERT_TRUE(high.ok()) << high.status();
  ASSERT_EQ(high->fits_size(), 2);
  EXPECT_EQ(high->fits(0).alpha().value(), plain->fits(0).alpha().value());
  auto bad = Fit(sweep_, {std::string(kDelta) + "=0.3"});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.status().message()),
              HasSubstr("factor_levels[0]: 0.3 is not a level of " + std::string(kDelta) +
                        "; allowed [0.001, 0.02]"));
}

TEST_F(SweepsAnalysisTest, PairsAreOneInstanceAtEqualLevels) {
  // VD vs always-out, delta free: one pair per (G, D, instance, level).
  auto free = Compare(sweep_, dolsim::v1::WILCOXON_SIGNED_RANK, Sel("VARIABLE_DELTA"),
                      Sel("ALWAYS_OUT"));
  ASSERT_TRUE(free.ok()) << free.status();
  EXPECT_EQ(free->results(0).pairs(), 2 * 2 * 2 * 2);
  // Levels fixed: the groups name them, and pair over G, D and instance.
  auto levels = Compare(sweep_, dolsim::v1::WILCOXON_SIGNED_RANK, Sel("VARIABLE_DELTA", {kLow}),
                        Sel("VARIABLE_DELTA", {kHigh}));
  ASSERT_TRUE(levels.ok()) << levels.status();
  const dolsim::v1::TestOutcome& o = levels->results(0);
  EXPECT_EQ(o.pairs(), 8);
  EXPECT_EQ(o.groups(0).label(), "VARIABLE_DELTA " + kLow);
  ASSERT_EQ(o.groups(1).factor_levels_size(), 1);
  EXPECT_EQ(o.groups(1).factor_levels(0).value(), "0.02");
  EXPECT_EQ(o.groups(1).experiment_id(), sweep_);
  auto bad = Compare(sweep_, dolsim::v1::SIGN, Sel("VARIABLE_DELTA", {"timing.stepS=0.1"}),
                     Sel("ALWAYS_OUT"));
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.status().message()),
              HasSubstr("comparisons[0].groups[0].factor_levels[0]: timing.stepS is not a factor"));
}

TEST_F(SweepsAnalysisTest, GroupsOfTwoExperimentsPairByInstance) {
  // VD at delta 0.001 (the sweep) against always-out of the plain experiment (same seed and
  // instances): the same test as against the sweep's always-out at 0.001, which has the same
  // runs.
  auto across = Compare(sweep_, dolsim::v1::WILCOXON_SIGNED_RANK, Sel("VARIABLE_DELTA", {kLow}),
                        Sel("ALWAYS_OUT", {}, plain_));
  ASSERT_TRUE(across.ok()) << across.status();
  auto within = Compare(sweep_, dolsim::v1::WILCOXON_SIGNED_RANK, Sel("VARIABLE_DELTA", {kLow}),
                        Sel("ALWAYS_OUT", {kLow}));
  ASSERT_TRUE(within.ok()) << within.status();
  EXPECT_EQ(across->results(0).pairs(), 8);
  EXPECT_EQ(across->results(0).statistic(), within->results(0).statistic());
  EXPECT_EQ(across->results(0).p_value(), within->results(0).p_value());
  EXPECT_EQ(across->results(0).groups(1).label(),
            "experiment " + std::to_string(plain_) + ": ALWAYS_OUT");
  EXPECT_EQ(across->results(0).groups(1).experiment_id(), plain_);
  // Another seed: refused, naming both designs.
  auto seeds = Compare(sweep_, dolsim::v1::RANK_SUM, Sel("VARIABLE_DELTA", {kLow}),
                       Sel("ALWAYS_OUT", {}, other_seed_));
  EXPECT_EQ(seeds.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(seeds.status().message()),
              HasSubstr("comparisons[0].groups[1].experiment_id: experiment " +
                        std::to_string(other_seed_) + " was run with seed 22 and 2 instances, "
                        "experiment " + std::to_string(sweep_) + " with seed 21 and 2"));
  auto missing = Compare(sweep_, dolsim::v1::RANK_SUM, Sel("VARIABLE_DELTA"),
                         Sel("ALWAYS_OUT", {}, 999));
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()),
              HasSubstr("comparisons[0].groups[1].experiment_id: experiment 999 not found"));
}

TEST_F(SweepsAnalysisTest, DivisionOfLabourCellsAreLevelsToo) {
  dolsim::v1::GetDivisionOfLabourRequest r;
  r.set_experiment_id(sweep_);
  auto all = analysis_service::GetDivisionOfLabour(jobs_->readers(), r);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->cells_size(), 2 * 2 * 2 * 2);  // G x D x policy x level
  for (const auto& c : all->cells()) {
    EXPECT_EQ(c.runs(), 2);
    ASSERT_EQ(c.factor_levels_size(), 1);
  }
  r.add_factor_levels(kHigh);
  auto high = analysis_service::GetDivisionOfLabour(jobs_->readers(), r);
  ASSERT_TRUE(high.ok()) << high.status();
  ASSERT_EQ(high->cells_size(), 8);
  // The cells at 0.02 are the plain experiment's, proportion for proportion.
  dolsim::v1::GetDivisionOfLabourRequest p;
  p.set_experiment_id(plain_);
  auto plain = analysis_service::GetDivisionOfLabour(jobs_->readers(), p);
  ASSERT_TRUE(plain.ok()) << plain.status();
  ASSERT_EQ(plain->cells_size(), 8);
  for (int i = 0; i < 8; ++i) {
    EXPECT_EQ(high->cells(i).policy(), plain->cells(i).policy());
    EXPECT_EQ(high->cells(i).factor_levels(0).value(), "0.02");
    ASSERT_EQ(high->cells(i).proportions_size(), plain->cells(i).proportions_size());
    for (int t = 0; t < high->cells(i).proportions_size(); ++t) {
      EXPECT_EQ(high->cells(i).proportions(t).foragers(), plain->cells(i).proportions(t).foragers());
    }
    EXPECT_EQ(high->cells(i).most_active_size(), plain->cells(i).most_active_size());
  }
}

TEST_F(SweepsAnalysisTest, PlDistributionIsOneCellOfTheSweep) {
  dolsim::v1::GetPlDistributionRequest r;
  r.set_experiment_id(sweep_);
  r.set_policy("VARIABLE_DELTA");
  r.set_group_size(3);
  r.set_density(0.02);
  r.set_time_bin_s(100);
  // Without levels, every level's runs (the answer before sweeps could be asked); with them,
  // the cell's.
  auto pooled = GetPlDistribution(*jobs_, r);
  ASSERT_TRUE(pooled.ok()) << pooled.status();
  EXPECT_EQ(pooled->runs(), 4);
  r.add_factor_levels(kHigh);
  auto high = GetPlDistribution(*jobs_, r);
  ASSERT_TRUE(high.ok()) << high.status();
  EXPECT_EQ(high->runs(), 2);
  int pooled_total = 0, high_total = 0;
  for (int c : pooled->counts(0).counts()) pooled_total += c;
  for (int c : high->counts(0).counts()) high_total += c;
  EXPECT_EQ(pooled_total, 2 * high_total);
  dolsim::v1::GetPlDistributionRequest p = r;
  p.set_experiment_id(plain_);
  p.clear_factor_levels();
  auto plain = GetPlDistribution(*jobs_, p);
  ASSERT_TRUE(plain.ok()) << plain.status();
  ASSERT_EQ(high->counts_size(), plain->counts_size());
  for (int t = 0; t < high->counts_size(); ++t) {
    for (int v = 0; v < high->counts(t).counts_size(); ++v) {
      EXPECT_EQ(high->counts(t).counts(v), plain->counts(t).counts(v)) << t << " " << v;
    }
  }
  p.add_factor_levels(kHigh);  // the plain experiment has no factors
  EXPECT_THAT(std::string(GetPlDistribution(*jobs_, p).status().message()),
              HasSubstr("factor_levels[0]: " + std::string(kDelta) +
                        " is not a factor of the experiment"));
}

TEST_F(SweepsAnalysisTest, TaskSnapshotsAndDistributionsReadTheRunsMoteGrid) {
  auto reader = jobs_->readers().Acquire();
  ASSERT_TRUE(reader.ok());
  auto runs = (*reader)->ListRuns(sanet_);
  ASSERT_TRUE(runs.ok());
  ASSERT_EQ(runs->size(), 2u);  // grid 3 (9 motes), then grid 6 (36 motes); 4 robots each
  dolsim::v1::GetTaskSnapshotsRequest r;
  r.set_run_id((*runs)[1].id);
  r.set_agent(36 + 4 - 1);  // the last robot of the 6 x 6 grid's run
  auto last = GetTaskSnapshots(*jobs_, r);
  ASSERT_TRUE(last.ok()) << last.status();
  ASSERT_GT(last->snapshots_size(), 0);
  EXPECT_EQ(last->snapshots(0).agent(), 39);
  EXPECT_EQ(last->snapshots(0).kind(), "ROBOT");
  r.set_run_id((*runs)[0].id);
  r.set_agent(9 + 4);  // one past the 3 x 3 grid's run
  auto past = GetTaskSnapshots(*jobs_, r);
  EXPECT_EQ(past.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(past.status().message()), HasSubstr("allowed [0, 12]"));

  dolsim::v1::GetTaskDistributionRequest d;
  d.set_experiment_id(sanet_);
  d.set_robots(4);
  d.set_help_density(50e-6);
  d.set_time_bin_s(300);
  auto pooled = GetTaskDistribution(*jobs_, d);
  ASSERT_TRUE(pooled.ok()) << pooled.status();
  EXPECT_EQ(pooled->runs(), 2);
  d.add_factor_levels("sanet.scenario.moteGridN=3");
  auto small = GetTaskDistribution(*jobs_, d);
  ASSERT_TRUE(small.ok()) << small.status();
  EXPECT_EQ(small->runs(), 1);
  d.set_factor_levels(0, "scenario.moteGridN=6");
  auto large = GetTaskDistribution(*jobs_, d);
  ASSERT_TRUE(large.ok()) << large.status();
  // Every snapshot of every agent: 13 agents a snapshot time against 40.
  int small_total = 0, large_total = 0;
  for (int c : small->tasks(0).counts(0).counts()) small_total += c;
  for (int c : large->tasks(0).counts(0).counts()) large_total += c;
  ASSERT_GT(small_total, 0);
  EXPECT_EQ(small_total * 40, large_total * 13);
}

}  // namespace
}  // namespace dolsim::service

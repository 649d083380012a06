#include "dolsim/foraging/division_of_labour.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <vector>

namespace dolsim::foraging {
namespace {

using foraging::ClassThresholds;
using foraging::MostActive;
using foraging::PolicyKind;
using foraging::RobotClass;

std::vector<RobotClass> ClassesOf(PolicyKind kind, const std::vector<double>& pl,
                                  const std::vector<double>& tl, const ClassThresholds& t = {}) {
  std::vector<RobotClass> out;
  for (size_t i = 0; i < pl.size(); ++i) out.push_back(Classify(kind, pl[i], tl[i], t));
  return out;
}

TEST(DivisionOfLabourTest, ProbabilityRulesAreClassifiedByPl) {
  const std::vector<double> pl = {0.001, 0.007, 0.02, 0.042, 0.043, 0.05};
  // T_l is ignored for probability rules: these would be foragers by T_l.
  const std::vector<double> tl(pl.size(), 1.0);
  for (PolicyKind kind :
       {PolicyKind::kVariableDelta, PolicyKind::kFixedDelta, PolicyKind::kAlwaysOut}) {
    const ActivityProportions a = CountClasses(ClassesOf(kind, pl, tl));
    EXPECT_EQ(a.n, 6);
    EXPECT_EQ(a.loafers, 1);    // < 0.007
    EXPECT_EQ(a.undecided, 3);  // 0.007, 0.02, 0.042
    EXPECT_EQ(a.foragers, 2);   // > 0.042
    EXPECT_NEAR(a.forager_fraction + a.undecided_fraction + a.loafer_fraction, 1.0, 1e-15);
  }
  EXPECT_EQ(CountClasses({}).forager_fraction, 0.0);
  ClassThresholds t;
  t.forager_pl = 0.025;  // Sec. 4.10
  EXPECT_EQ(Classify(PolicyKind::kVariableDelta, 0.03, 33.3, t), RobotClass::kForager);
  EXPECT_EQ(Classify(PolicyKind::kVariableDelta, 0.03, 33.3, {}), RobotClass::kUndecided);
}

TEST(DivisionOfLabourTest, TimeBasedRulesAreClassifiedByTl) {
  // Defaults: forager T_l <= 100 s, loafer T_l > 300 s, whatever P_l = 1 / T_l says.
  const std::vector<double> tl = {1, 100, 100.5, 228, 300, 300.5, 667};
  std::vector<double> pl;
  for (double v : tl) pl.push_back(1 / v);
  for (PolicyKind kind : {PolicyKind::kAlliance, PolicyKind::kLi}) {
    const std::vector<RobotClass> c = ClassesOf(kind, pl, tl);
    EXPECT_EQ(c, (std::vector<RobotClass>{RobotClass::kForager, RobotClass::kForager,
                                          RobotClass::kUndecided, RobotClass::kUndecided,
                                          RobotClass::kUndecided, RobotClass::kLoafer,
                                          RobotClass::kLoafer}));
  }
  // The defect this replaces: ALLIANCE's peak at T_l ~ 228 s is P_l ~ 0.0044, a loafer by P_l.
  EXPECT_EQ(Classify(PolicyKind::kVariableDelta, 1 / 228.0, 228, {}), RobotClass::kLoafer);
  EXPECT_EQ(Classify(PolicyKind::kAlliance, 1 / 228.0, 228, {}), RobotClass::kUndecided);
  ClassThresholds t;
  t.forager_tl_s = 250;
  t.loafer_tl_s = 250;
  EXPECT_EQ(Classify(PolicyKind::kAlliance, 0, 228, t), RobotClass::kForager);
  EXPECT_EQ(Classify(PolicyKind::kLi, 0, 250, t), RobotClass::kForager);
  EXPECT_EQ(Classify(PolicyKind::kLi, 0, 251, t), RobotClass::kLoafer);
}

TEST(DivisionOfLabourTest, MostActiveRangesOfFigure511) {
  // Sec. 5.8: [0, 100] s for VD and Li, (200, 300] s for ALLIANCE.
  for (PolicyKind kind : {PolicyKind::kVariableDelta, PolicyKind::kLi}) {
    EXPECT_TRUE(MostActive(kind, 0, {}));
    EXPECT_TRUE(MostActive(kind, 100, {}));
    EXPECT_FALSE(MostActive(kind, 100.01, {}));
    EXPECT_FALSE(MostActive(kind, 250, {}));
  }
  EXPECT_FALSE(MostActive(PolicyKind::kAlliance, 100, {}));
  EXPECT_FALSE(MostActive(PolicyKind::kAlliance, 200, {}));
  EXPECT_TRUE(MostActive(PolicyKind::kAlliance, 200.5, {}));
  EXPECT_TRUE(MostActive(PolicyKind::kAlliance, 300, {}));
  EXPECT_FALSE(MostActive(PolicyKind::kAlliance, 300.5, {}));
  ClassThresholds t;
  t.most_active_max_s = 50;
  t.alliance_most_active_min_s = 100;
  t.alliance_most_active_max_s = 150;
  EXPECT_FALSE(MostActive(PolicyKind::kLi, 60, t));
  EXPECT_TRUE(MostActive(PolicyKind::kAlliance, 120, t));
  EXPECT_FALSE(MostActive(PolicyKind::kAlliance, 250, t));
}

TEST(DivisionOfLabourTest, HistogramOf100SecondBins) {
  // Right-closed bins as Fig. 5.8's "(600, 700]"; 0 falls in the first bin, [0, 100].
  const std::vector<double> tl = {-5, 0, 99.9, 100, 100.1, 250, 999};
  const Histogram h = FixedWidthHistogram(tl);
  EXPECT_EQ(h.below, 1);
  ASSERT_EQ(h.counts.size(), 10u);
  EXPECT_EQ(h.counts[0], 3);
  EXPECT_EQ(h.counts[1], 1);
  EXPECT_EQ(h.counts[2], 1);
  EXPECT_EQ(h.counts[9], 1);
}

// Table 4.5 (MindS-bots): experiments and times each robot was a forager, as records in one
// "group" (the pooled test ignores groups).
std::vector<ForagerRecord> Table45() {
  const int total[6] = {6, 3, 9, 9, 3, 10};
  const int foragers[6] = {5, 2, 1, 4, 0, 4};
  std::vector<ForagerRecord> recs;
  for (int r = 0; r < 6; ++r)
    for (int k = 0; k < total[r]; ++k) recs.push_back({0, r + 1, k < foragers[r]});
  return recs;
}

TEST(DivisionOfLabourTest, Table45ChiSquaredHandComputed) {
  const ForagerMatrix m = ForagerCountsByGroupAndRobot(Table45());
  ASSERT_EQ(m.robots.size(), 6u);
  ASSERT_EQ(m.groups.size(), 1u);
  EXPECT_EQ(m.at(0, 2), 1);
  const stats::TestResult r = ForagerHomogeneityTest(m);
  ASSERT_TRUE(r.ok()) << r.error;
  // By hand: 16 foragers of 40 (p = 0.4); E = 0.4 n and 0.6 n per robot;
  // X^2 = sum over robots of (f - 0.4 n)^2 / (0.4 n) + (f - 0.4 n)^2 / (0.6 n)
  //     = sum (f - 0.4 n)^2 / (0.24 n).
  const double n[6] = {6, 3, 9, 9, 3, 10}, f[6] = {5, 2, 1, 4, 0, 4};
  double x2 = 0;
  for (int i = 0; i < 6; ++i) x2 += (f[i] - 0.4 * n[i]) * (f[i] - 0.4 * n[i]) / (0.24 * n[i]);
  EXPECT_NEAR(r.statistic, x2, 1e-12);
  EXPECT_EQ(r.df, 5);
  EXPECT_EQ(r.n, 40);
  std::printf("Table 4.5 chi-squared: X^2 = %.4f, df = 5, p = %.4f\n", r.statistic, r.p_value);
}

// Table 4.6: forager counts of 6 s-bots (columns) in the 15 groups of 4 (rows), 50 runs each;
// -1 = robot not in the group.
const int kTable46[15][6] = {
    {6, 19, 14, 26, -1, -1}, {5, 10, 21, -1, 20, -1}, {7, 11, -1, 26, 23, -1},
    {10, 12, 19, -1, -1, 24}, {5, 8, -1, 19, -1, 26}, {6, -1, 16, 12, 25, -1},
    {4, 8, -1, -1, 31, 24},  {4, -1, 11, 18, -1, 19}, {-1, 14, 17, 18, 17, -1},
    {3, -1, 16, -1, 17, 21}, {-1, 7, 16, 11, -1, 25}, {3, -1, -1, 12, 20, 19},
    {-1, 13, 12, -1, 17, 21}, {-1, 8, -1, 17, 15, 20}, {-1, -1, 11, 9, 11, 23}};

TEST(DivisionOfLabourTest, Table46MatrixAndAnova) {
  std::vector<ForagerRecord> recs;
  for (int g = 0; g < 15; ++g)
    for (int r = 0; r < 6; ++r) {
      if (kTable46[g][r] < 0) continue;
      for (int k = 0; k < 50; ++k) recs.push_back({g + 1, r + 1, k < kTable46[g][r]});
    }
  const ForagerMatrix m = ForagerCountsByGroupAndRobot(recs);
  ASSERT_EQ(m.groups.size(), 15u);
  ASSERT_EQ(m.robots.size(), 6u);
  for (int g = 0; g < 15; ++g)
    for (int r = 0; r < 6; ++r) {
      EXPECT_EQ(m.trials[g * 6 + r], kTable46[g][r] < 0 ? 0 : 50);
      if (kTable46[g][r] >= 0) {
        EXPECT_EQ(m.at(g, r), kTable46[g][r]);
      }
    }
  const stats::TwoWayAnovaResult a = ForagerCountAnova(m);
  ASSERT_TRUE(a.ok()) << a.error;
  EXPECT_EQ(a.n, 60);
  ASSERT_EQ(a.effects.size(), 2u);
  EXPECT_EQ(a.effects[0].name, "group");
  EXPECT_EQ(a.effects[0].df, 14);
  EXPECT_EQ(a.effects[1].df, 5);
  EXPECT_EQ(a.residual_df, 60 - 1 - 14 - 5);
  // Footnote 13's conclusion: robots differ (here overwhelmingly: speed 0.5 vs 1.5).
  EXPECT_LT(a.effects[1].p_value, 0.05);
  std::printf("Table 4.6 ANOVA: group F = %.3f p = %.4g; robot F = %.3f p = %.4g\n", a.effects[0].f,
              a.effects[0].p_value, a.effects[1].f, a.effects[1].p_value);
}

}  // namespace
}  // namespace dolsim::foraging

// Reference values: R outputs recorded as literals (the R call is named beside each), textbook
// examples reproduced in R's help pages, or small cases computed by hand (the count is shown).
#include "dolsim/stats/statistical_tests.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace dolsim::stats {
namespace {

using A = Alternative;

// R's built-in `sleep` (Cushny & Peebles 1905): extra hours of sleep, 10 patients, two drugs.
const std::vector<double> kSleep1 = {0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0};
const std::vector<double> kSleep2 = {1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4};

// Relative tolerance for values R prints with 4 significant digits.
void ExpectR(double actual, double r_printed, double rel = 6e-4) {
  EXPECT_NEAR(actual, r_printed, std::fabs(r_printed) * rel) << "R printed " << r_printed;
}

TEST(SignTestTest, HandComputedBinomialTails) {
  // 8 of 10 non-zero differences positive: P(S >= 8) = (45 + 10 + 1) / 1024; two-sided doubles it
  // (R: binom.test(8, 10) -> p-value = 0.1094).
  const std::vector<double> x = {2, 2, 2, 2, 2, 2, 2, 2, 0, 0, 1};
  const std::vector<double> y = {1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1};  // last pair is a zero
  const TestResult two = SignTest(x, y);
  ASSERT_TRUE(two.ok()) << two.error;
  EXPECT_EQ(two.n, 10);
  EXPECT_EQ(two.statistic, 8);
  EXPECT_NEAR(two.p_value, 112.0 / 1024, 1e-12);
  EXPECT_NEAR(SignTest(x, y, A::kGreater).p_value, 56.0 / 1024, 1e-12);
  EXPECT_NEAR(SignTest(x, y, A::kLess).p_value, 1013.0 / 1024, 1e-12);  // 1 - P(S >= 9)
  EXPECT_NEAR(two.effect_size, 0.6, 1e-12);
  EXPECT_EQ(two.alternative, A::kTwoSided);
}

TEST(SignTestTest, SleepAllNegative) {
  // 9 non-zero differences, all negative: two-sided p = 2 / 2^9.
  const TestResult r = SignTest(kSleep1, kSleep2);
  EXPECT_EQ(r.n, 9);
  EXPECT_EQ(r.statistic, 0);
  EXPECT_NEAR(r.p_value, 2.0 / 512, 1e-12);
  EXPECT_NEAR(SignTest(kSleep1, kSleep2, A::kLess).p_value, 1.0 / 512, 1e-12);
  EXPECT_EQ(r.effect_size, -1.0);
}

TEST(WilcoxonSignedRankTest, HollanderWolfeDepressionExact) {
  // R ?wilcox.test (Hollander & Wolfe 1973, p. 29, Hamilton depression scale):
  // wilcox.test(x, y, paired = TRUE, alternative = "greater") -> V = 40, p-value = 0.01953.
  // By hand: P(V >= 40) = #{subsets of 1..9 with sum <= 5} / 2^9 = 10 / 512.
  const std::vector<double> x = {1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06, 1.30};
  const std::vector<double> y = {0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14, 1.29};
  const TestResult r = WilcoxonSignedRank(x, y, A::kGreater);
  ASSERT_TRUE(r.ok()) << r.error;
  EXPECT_EQ(r.statistic, 40);
  EXPECT_EQ(r.method, "exact");
  EXPECT_NEAR(r.p_value, 10.0 / 512, 1e-12);
  EXPECT_NEAR(WilcoxonSignedRank(x, y).p_value, 20.0 / 512, 1e-12);
  EXPECT_NEAR(r.effect_size, (40.0 - 5.0) / 45.0, 1e-12);
}

TEST(WilcoxonSignedRankTest, SleepNormalApproximation) {
  // R: wilcox.test(sleep$extra[1:10], sleep$extra[11:20], paired = TRUE) -> V = 0,
  // p-value = 0.009091 (ties and a zero: normal approximation). By hand: n = 9, one tie pair,
  // sigma^2 = 9*10*19/24 - 6/48 = 71.125, z = (0 - 22.5 + 0.5) / sqrt(71.125).
  const TestResult r = WilcoxonSignedRank(kSleep1, kSleep2);
  ASSERT_TRUE(r.ok()) << r.error;
  EXPECT_EQ(r.statistic, 0);
  EXPECT_EQ(r.n, 9);
  EXPECT_NE(r.method, "exact");
  ExpectR(r.p_value, 0.009091);
  EXPECT_EQ(r.effect_size, -1.0);
}

TEST(WilcoxonRankSumTest, HandComputedExact) {
  // x = {1, 2}, y = {3, 4, 5}: W = 0, the single most extreme of C(5, 2) = 10 arrangements.
  const std::vector<double> x = {1, 2}, y = {3, 4, 5};
  const TestResult r = WilcoxonRankSum(x, y, A::kLess);
  EXPECT_EQ(r.statistic, 0);
  EXPECT_EQ(r.method, "exact");
  EXPECT_NEAR(r.p_value, 0.1, 1e-12);
  EXPECT_NEAR(WilcoxonRankSum(x, y).p_value, 0.2, 1e-12);
  EXPECT_NEAR(WilcoxonRankSum(x, y, A::kGreater).p_value, 1.0, 1e-12);
  // W = 1 (x = {1, 3}): P(W <= 1) = 2 / 10.
  EXPECT_NEAR(WilcoxonRankSum(std::vector<double>{1, 3}, std::vector<double>{2, 4, 5}, A::kLess).p_value,
              0.2, 1e-12);
  EXPECT_EQ(r.effect_size, -1.0);
}

TEST(WilcoxonRankSumTest, HollanderWolfeExact) {
  // R ?wilcox.test (Hollander & Wolfe 1973, p. 69, permeability constants):
  // wilcox.test(x, y, alternative = "g") -> W = 35, p-value = 0.1272.
  const std::vector<double> x = {0.80, 0.83, 1.89, 1.04, 1.45, 1.38, 1.91, 1.64, 0.73, 1.46};
  const std::vector<double> y = {1.15, 0.88, 0.90, 0.74, 1.21};
  const TestResult r = WilcoxonRankSum(x, y, A::kGreater);
  EXPECT_EQ(r.statistic, 35);
  EXPECT_EQ(r.method, "exact");
  ExpectR(r.p_value, 0.1272);
}

TEST(WilcoxonRankSumTest, SleepNormalApproximation) {
  // R: wilcox.test(extra ~ group, data = sleep) -> W = 25.5, p-value = 0.06933 (ties).
  const TestResult r = WilcoxonRankSum(kSleep1, kSleep2);
  EXPECT_EQ(r.statistic, 25.5);
  EXPECT_NE(r.method, "exact");
  ExpectR(r.p_value, 0.06933);
}

TEST(PermutationTestTest, ApproachesTheExactPermutationP) {
  // x = {1, 2, 3}, y = {4, 5, 6}: only 2 of the C(6, 3) = 20 splits have |mean diff| >= 3,
  // so the exact two-sided p is 0.1 and the one-sided (less) p is 0.05.
  const std::vector<double> x = {1, 2, 3}, y = {4, 5, 6};
  PermutationOptions opt;
  opt.permutations = 40000;
  opt.seed = 7;
  const TestResult two = PermutationTest(x, y, A::kTwoSided, opt);
  ASSERT_TRUE(two.ok()) << two.error;
  EXPECT_EQ(two.statistic, -3.0);
  EXPECT_NEAR(two.p_value, 0.1, 0.006);  // ~4 binomial standard errors
  EXPECT_NEAR(PermutationTest(x, y, A::kLess, opt).p_value, 0.05, 0.005);
  EXPECT_NEAR(PermutationTest(x, y, A::kGreater, opt).p_value, 1.0, 1e-9);
  // Medians: splits {1,2,3}|{4,5,6} and {1,2,4}|{3,5,6} and their mirrors reach |T| = 3: 4 / 20.
  opt.statistic = PermutationStatistic::kMedianDifference;
  EXPECT_NEAR(PermutationTest(x, y, A::kTwoSided, opt).p_value, 0.2, 0.008);
}

TEST(PermutationTestTest, PairedSignFlips) {
  // d = {1, 2, 3, 4}: only the all-positive of 2^4 sign patterns has mean >= 2.5.
  const std::vector<double> x = {2, 4, 6, 8}, y = {1, 2, 3, 4};
  PermutationOptions opt;
  opt.paired = true;
  opt.permutations = 40000;
  const TestResult r = PermutationTest(x, y, A::kGreater, opt);
  EXPECT_EQ(r.statistic, 2.5);
  EXPECT_NEAR(r.p_value, 1.0 / 16, 0.005);
}

TEST(PermutationTestTest, DeterministicForASeed) {
  const std::vector<double> x = {1.1, 2.3, 0.4, 5.0, 2.2}, y = {3.1, 2.9, 4.4, 6.1};
  PermutationOptions opt;
  opt.permutations = 999;
  opt.seed = 3;
  const double p1 = PermutationTest(x, y, A::kTwoSided, opt).p_value;
  EXPECT_EQ(PermutationTest(x, y, A::kTwoSided, opt).p_value, p1);
  opt.seed = 4;
  EXPECT_NE(PermutationTest(x, y, A::kTwoSided, opt).p_value, p1);
  EXPECT_GT(p1, 0.0);  // (1 + extreme) / (1 + permutations) is never 0
}

TEST(FriedmanTestTest, RoundingTimes) {
  // R ?friedman.test (Hollander & Wolfe 1973, p. 140): times to round first base by three
  // methods, 22 players. friedman.test(RoundingTimes) -> Friedman chi-squared = 11.143, df = 2,
  // p-value = 0.003805.
  const std::vector<double> y = {
      5.40, 5.50, 5.55, 5.85, 5.70, 5.75, 5.20, 5.60, 5.50, 5.55, 5.50, 5.40, 5.90, 5.85, 5.70,
      5.45, 5.55, 5.60, 5.40, 5.40, 5.35, 5.45, 5.50, 5.35, 5.25, 5.15, 5.00, 5.85, 5.80, 5.70,
      5.25, 5.20, 5.10, 5.65, 5.55, 5.45, 5.60, 5.35, 5.45, 5.05, 5.00, 4.95, 5.50, 5.50, 5.40,
      5.45, 5.55, 5.50, 5.55, 5.55, 5.35, 5.45, 5.50, 5.55, 5.50, 5.45, 5.25, 5.65, 5.60, 5.40,
      5.70, 5.65, 5.55, 6.30, 6.30, 6.25};
  const TestResult r = FriedmanTest(y, 22, 3);
  ASSERT_TRUE(r.ok()) << r.error;
  ExpectR(r.statistic, 11.143, 1e-4);
  EXPECT_EQ(r.df, 2);
  ExpectR(r.p_value, 0.003805);
  EXPECT_NEAR(r.effect_size, r.statistic / (22 * 2), 1e-12);
}

TEST(FriedmanTestTest, HandComputedNoTies) {
  // 3 blocks all ranking the groups 1 < 2 < 3: rank sums 3, 6, 9; statistic
  // 12 * (9 + 0 + 9) / (3 * 3 * 4) = 6, p = exp(-3) (chi-squared, 2 df); Kendall's W = 1.
  const std::vector<double> y = {1, 2, 3, 10, 20, 30, 0.1, 0.2, 0.3};
  const TestResult r = FriedmanTest(y, 3, 3);
  EXPECT_NEAR(r.statistic, 6.0, 1e-12);
  EXPECT_NEAR(r.p_value, std::exp(-3.0), 1e-12);
  EXPECT_NEAR(r.effect_size, 1.0, 1e-12);
}

TEST(KolmogorovSmirnovTest, HandComputedExact) {
  // R: ks.test(1:3, 4:6) -> D = 1, p-value = 0.1 (2 of C(6, 3) = 20 orderings reach D = 1);
  // ks.test(1:5, 6:10) -> D = 1, p-value = 0.007937 (= 2 / C(10, 5) = 2 / 252).
  const TestResult a = TwoSampleKolmogorovSmirnov(std::vector<double>{1, 2, 3}, std::vector<double>{4, 5, 6});
  ASSERT_TRUE(a.ok()) << a.error;
  EXPECT_EQ(a.statistic, 1.0);
  EXPECT_NEAR(a.p_value, 0.1, 1e-12);
  EXPECT_EQ(a.method, "exact (lattice-path count)");
  const TestResult b = TwoSampleKolmogorovSmirnov(std::vector<double>{1, 2, 3, 4, 5},
                                                  std::vector<double>{6, 7, 8, 9, 10});
  EXPECT_NEAR(b.p_value, 2.0 / 252, 1e-12);
  // One-sided: x below y means F_x above F_y, i.e. x stochastically smaller: kLess, 1 / 20.
  EXPECT_NEAR(TwoSampleKolmogorovSmirnov(std::vector<double>{1, 2, 3}, std::vector<double>{4, 5, 6},
                                         A::kLess).p_value,
              0.05, 1e-12);
  EXPECT_NEAR(TwoSampleKolmogorovSmirnov(std::vector<double>{1, 2, 3}, std::vector<double>{4, 5, 6},
                                         A::kGreater).p_value,
              1.0, 1e-12);
}

TEST(KolmogorovSmirnovTest, HandComputedInterleaved) {
  // x = {1, 3}, y = {2, 4}: D = 1/2; orderings (of C(4, 2) = 6) with D < 1/2: none (every path
  // leaves the origin with |F_x - F_y| = 1/2), so p = 1. x = {1, 4}, y = {2, 3}: D = 1/2, p = 1.
  EXPECT_NEAR(TwoSampleKolmogorovSmirnov(std::vector<double>{1, 3}, std::vector<double>{2, 4}).p_value, 1.0, 1e-12);
  // x = {1, 2}, y = {3, 4}: D = 1, two orderings of 6 reach it: p = 1/3.
  const TestResult r = TwoSampleKolmogorovSmirnov(std::vector<double>{1, 2}, std::vector<double>{3, 4});
  EXPECT_EQ(r.statistic, 1.0);
  EXPECT_NEAR(r.p_value, 1.0 / 3, 1e-12);
}

TEST(KolmogorovSmirnovTest, KolmogorovDistributionCriticalValues) {
  // Classical critical values of the limiting distribution: 1.22385 (0.10), 1.35810 (0.05),
  // 1.62762 (0.01) (e.g. Smirnov 1948's table).
  EXPECT_NEAR(KolmogorovSurvival(1.22385), 0.10, 2e-5);
  EXPECT_NEAR(KolmogorovSurvival(1.35810), 0.05, 2e-5);
  EXPECT_NEAR(KolmogorovSurvival(1.62762), 0.01, 2e-5);
  // Both series agree where they switch.
  EXPECT_NEAR(KolmogorovSurvival(1.18 - 1e-9), KolmogorovSurvival(1.18 + 1e-9), 1e-8);
  EXPECT_EQ(KolmogorovSurvival(0.0), 1.0);
  EXPECT_NEAR(KolmogorovSurvival(0.2), 1.0, 1e-12);
}

TEST(KolmogorovSmirnovTest, TiesUseTheAsymptoticDistribution) {
  const std::vector<double> x = {1, 2, 2, 3}, y = {2, 3, 4, 5, 5};
  const TestResult r = TwoSampleKolmogorovSmirnov(x, y);
  EXPECT_NE(r.method.find("asymptotic"), std::string::npos);
  // F_x - F_y is largest after 3: 4/4 - 2/5 = 0.6.
  EXPECT_NEAR(r.statistic, 0.6, 1e-12);
  EXPECT_NEAR(r.p_value, KolmogorovSurvival(std::sqrt(20.0 / 9) * 0.6), 1e-12);
}

TEST(ChiSquaredTest, GoodnessOfFitHandComputed) {
  // R ?chisq.test: x <- c(A = 20, B = 15, C = 25); chisq.test(x) -> X-squared = 2.5, df = 2,
  // p-value = 0.2865 (= exp(-1.25) for 2 df).
  const TestResult r = ChiSquaredGoodnessOfFit(std::vector<double>{20, 15, 25});
  ASSERT_TRUE(r.ok()) << r.error;
  EXPECT_NEAR(r.statistic, 2.5, 1e-12);
  EXPECT_EQ(r.df, 2);
  EXPECT_NEAR(r.p_value, std::exp(-1.25), 1e-12);
  EXPECT_NEAR(r.effect_size, std::sqrt(2.5 / 60), 1e-12);
  // Non-uniform expectation, rescaled: p = (1, 1, 2) / 4 -> E = 15, 15, 30.
  const TestResult w = ChiSquaredGoodnessOfFit(std::vector<double>{20, 15, 25}, std::vector<double>{1, 1, 2});
  EXPECT_NEAR(w.statistic, 25.0 / 15 + 0 + 25.0 / 30, 1e-12);
}

TEST(ChiSquaredTest, IndependenceAgrestiPartyByGender) {
  // R ?chisq.test (Agresti 2007, p. 39): M <- as.table(rbind(c(762, 327, 468), c(484, 239, 477)));
  // chisq.test(M) -> X-squared = 30.07, df = 2, p-value = 2.954e-07.
  const std::vector<double> m = {762, 327, 468, 484, 239, 477};
  const TestResult r = ChiSquaredIndependence(m, 2, 3);
  ASSERT_TRUE(r.ok()) << r.error;
  ExpectR(r.statistic, 30.07, 2e-4);
  EXPECT_EQ(r.df, 2);
  ExpectR(r.p_value, 2.954e-07);
}

TEST(ChiSquaredTest, YatesOnTwoByTwo) {
  // Hand: table {10, 20; 30, 40}: E = {12, 18; 28, 42}, |O - E| = 2 everywhere;
  // uncorrected X^2 = 4 (1/12 + 1/18 + 1/28 + 1/42); Yates: 2.25 (same sum).
  const std::vector<double> t = {10, 20, 30, 40};
  const double s = 1.0 / 12 + 1.0 / 18 + 1.0 / 28 + 1.0 / 42;
  EXPECT_NEAR(ChiSquaredIndependence(t, 2, 2, false).statistic, 4 * s, 1e-12);
  EXPECT_NEAR(ChiSquaredIndependence(t, 2, 2, true).statistic, 2.25 * s, 1e-12);
}

// R's built-in `warpbreaks` (Tippett 1950): breaks per loom, wool A/B x tension L/M/H, 9 each.
struct Warpbreaks {
  std::vector<double> breaks;
  std::vector<int> wool, tension;
};
Warpbreaks MakeWarpbreaks() {
  const double cells[6][9] = {{26, 30, 54, 25, 70, 52, 51, 26, 67},  // A L
                              {18, 21, 29, 17, 12, 18, 35, 30, 36},  // A M
                              {36, 21, 24, 18, 10, 43, 28, 15, 26},  // A H
                              {27, 14, 29, 19, 29, 31, 41, 20, 44},  // B L
                              {42, 26, 19, 16, 39, 28, 21, 39, 29},  // B M
                              {20, 21, 24, 17, 13, 15, 15, 16, 28}}; // B H
  Warpbreaks w;
  for (int c = 0; c < 6; ++c)
    for (double b : cells[c]) {
      w.breaks.push_back(b);
      w.wool.push_back(c / 3);
      w.tension.push_back(c % 3);
    }
  return w;
}

TEST(TwoWayAnovaTest, WarpbreaksAdditive) {
  // R: anova(lm(breaks ~ wool + tension, data = warpbreaks)):
  //   wool 1 df, Sum Sq 450.7, F 3.3393, p 0.073614; tension 2 df, 2034.3, F 7.5367,
  //   p 0.001378; Residuals 50 df, 6747.9.
  const Warpbreaks w = MakeWarpbreaks();
  const TwoWayAnovaResult r = TwoWayAnova(w.breaks, w.wool, w.tension, false, "wool", "tension");
  ASSERT_TRUE(r.ok()) << r.error;
  ASSERT_EQ(r.effects.size(), 2u);
  EXPECT_EQ(r.effects[0].name, "wool");
  EXPECT_EQ(r.effects[0].df, 1);
  ExpectR(r.effects[0].sum_sq, 450.7, 2e-4);
  ExpectR(r.effects[0].f, 3.3393, 1e-4);
  ExpectR(r.effects[0].p_value, 0.073614, 1e-4);
  EXPECT_EQ(r.effects[1].df, 2);
  ExpectR(r.effects[1].sum_sq, 2034.3, 1e-4);
  ExpectR(r.effects[1].f, 7.5367, 1e-4);
  ExpectR(r.effects[1].p_value, 0.001378, 5e-4);
  EXPECT_EQ(r.residual_df, 50);
  ExpectR(r.residual_sum_sq, 6747.9, 1e-4);
}

TEST(TwoWayAnovaTest, WarpbreaksWithInteraction) {
  // R: anova(lm(breaks ~ wool * tension, data = warpbreaks)):
  //   wool F 3.7653 p 0.0582130; tension F 8.4980 p 0.0006926; wool:tension 2 df, Sum Sq
  //   1002.8, F 4.1891, p 0.0210442; Residuals 48 df, 5745.1.
  const Warpbreaks w = MakeWarpbreaks();
  const TwoWayAnovaResult r = TwoWayAnova(w.breaks, w.wool, w.tension, true);
  ASSERT_TRUE(r.ok()) << r.error;
  ASSERT_EQ(r.effects.size(), 3u);
  EXPECT_EQ(r.effects[2].name, "A:B");
  ExpectR(r.effects[0].f, 3.7653, 1e-4);
  ExpectR(r.effects[0].p_value, 0.0582130, 1e-4);
  ExpectR(r.effects[1].f, 8.4980, 1e-4);
  ExpectR(r.effects[1].p_value, 0.0006926, 2e-4);
  EXPECT_EQ(r.effects[2].df, 2);
  ExpectR(r.effects[2].sum_sq, 1002.8, 1e-4);
  ExpectR(r.effects[2].f, 4.1891, 1e-4);
  ExpectR(r.effects[2].p_value, 0.0210442, 1e-4);
  EXPECT_EQ(r.residual_df, 48);
  ExpectR(r.residual_sum_sq, 5745.1, 1e-4);
  const auto tests = r.AsTests();
  ASSERT_EQ(tests.size(), 3u);
  EXPECT_EQ(tests[2].df2, 48);
}

TEST(TwoWayAnovaTest, RejectsInestimableInteraction) {
  const std::vector<double> y = {1, 2, 3, 4};
  const std::vector<int> a = {0, 0, 1, 1}, b = {0, 1, 0, 1};
  EXPECT_FALSE(TwoWayAnova(y, a, b, true).ok());
  EXPECT_TRUE(TwoWayAnova(std::vector<double>{1, 2, 3, 5}, a, b, false).ok());
}

TEST(BonferroniTest, MultipliesAndCaps) {
  const std::vector<double> p = {0.01, 0.2, 0.5};
  const auto adj = BonferroniAdjust(p);
  EXPECT_NEAR(adj[0], 0.03, 1e-15);
  EXPECT_NEAR(adj[1], 0.6, 1e-15);
  EXPECT_EQ(adj[2], 1.0);
  std::vector<TestResult> results(2);
  results[0].p_value = 0.02;
  results[1].p_value = 0.7;
  BonferroniAdjust(results);
  EXPECT_NEAR(results[0].p_value, 0.04, 1e-15);
  EXPECT_EQ(results[1].p_value, 1.0);
}

TEST(StatisticalTestsTest, ErrorsAreReported) {
  EXPECT_FALSE(SignTest(std::vector<double>{1, 2}, std::vector<double>{1}).ok());
  EXPECT_FALSE(WilcoxonSignedRank(std::vector<double>{1, 2}, std::vector<double>{1, 2}).ok());
  EXPECT_FALSE(WilcoxonRankSum(std::vector<double>{}, std::vector<double>{1}).ok());
  EXPECT_FALSE(FriedmanTest(std::vector<double>{1, 2, 3}, 2, 3).ok());
  EXPECT_FALSE(ChiSquaredIndependence(std::vector<double>{1, 0, 2, 0}, 2, 2).ok());
  EXPECT_EQ(ToString(A::kGreater), "greater");
}

}  // namespace
}  // namespace dolsim::stats

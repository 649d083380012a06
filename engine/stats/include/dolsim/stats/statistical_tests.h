// The statistical tests the thesis uses (footnotes of Sec. 4.8-4.11 and 5.6), as plain functions.
// Conventions follow R (wilcox.test, binom.test, friedman.test, ks.test, chisq.test, anova(lm()))
// so that results can be checked against it. Distribution functions come from Boost.Math; the one
// exception is the Kolmogorov(-Smirnov) distribution, which Boost 1.74 (Debian 12) lacks: its
// exact two-sample null distribution is counted by lattice paths and its limit is the Kolmogorov
// series (see TwoSampleKolmogorovSmirnov). This header includes neither Eigen nor Boost.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace dolsim::stats {

// The alternative hypothesis, about the first sample (x) relative to the second (y): kGreater
// means "x tends to be larger than y" (for paired tests: the differences x - y are positive).
enum class Alternative : uint8_t { kTwoSided, kLess, kGreater };
std::string_view ToString(Alternative a);  // "two.sided", "less", "greater" (R's names)

struct TestResult {
  std::string error;  // empty on success (e.g. "need at least 2 groups")
  bool ok() const { return error.empty(); }

  std::string test;     // e.g. "Wilcoxon signed-rank"
  std::string method;   // how p was computed, e.g. "exact", "normal approximation with tie and
                        // continuity correction", "Monte Carlo, 10000 permutations"
  double statistic = 0;  // named by statistic_name
  std::string statistic_name;
  double p_value = 1;
  int n = 0;  // observations used (pairs with non-zero difference for the paired rank tests)
  Alternative alternative = Alternative::kTwoSided;
  double df = 0;   // degrees of freedom (chi-squared, F numerator), 0 if none
  double df2 = 0;  // F denominator, 0 if none
  double effect_size = 0;
  std::string effect_size_name;
};

// Sign test (paired): S = #(x_i > y_i) among the n pairs with x_i != y_i; binomial(n, 1/2).
// Effect size: (n+ - n-) / n. Two-sided p as binom.test (2 min tail, capped at 1).
TestResult SignTest(std::span<const double> x, std::span<const double> y,
                    Alternative alternative = Alternative::kTwoSided);

// Wilcoxon signed-rank (paired), as wilcox.test(x, y, paired = TRUE): zero differences dropped,
// average ranks for ties, V = sum of ranks of positive differences. Exact null distribution if
// n < 50, no ties and no zero differences (R's rule); otherwise normal approximation with tie and continuity correction.
// Effect size: matched-pairs rank-biserial correlation (V+ - V-) / (V+ + V-).
TestResult WilcoxonSignedRank(std::span<const double> x, std::span<const double> y,
                              Alternative alternative = Alternative::kTwoSided);

// Wilcoxon rank-sum / Mann-Whitney, as wilcox.test(x, y): W = rank sum of x - n_x (n_x + 1) / 2.
// Exact if n_x < 50, n_y < 50 and no ties; otherwise normal approximation with tie and
// continuity correction. Effect size: rank-biserial correlation 2 W / (n_x n_y) - 1.
TestResult WilcoxonRankSum(std::span<const double> x, std::span<const double> y,
                           Alternative alternative = Alternative::kTwoSided);

// Random permutation test on the difference of a location statistic (x minus y).
enum class PermutationStatistic : uint8_t { kMeanDifference, kMedianDifference };
struct PermutationOptions {
  int permutations = 10000;  // random relabellings (Monte Carlo; not exhaustive)
  uint64_t seed = 1;         // dolsim::Rng stream
  PermutationStatistic statistic = PermutationStatistic::kMeanDifference;
  bool paired = false;  // true: permute signs of the paired differences x_i - y_i
};
// p = (1 + #{T* at least as extreme as T}) / (permutations + 1), which is never 0 (Phipson &
// Smyth 2010). Two-sided: |T*| >= |T|. Effect size: the observed T (in the data's unit).
TestResult PermutationTest(std::span<const double> x, std::span<const double> y,
                           Alternative alternative = Alternative::kTwoSided,
                           const PermutationOptions& options = {});

// Friedman rank sum test, as friedman.test(y): y is blocks x groups, row-major (blocks = problem
// instances, groups = policies, k >= 3 in the thesis; k >= 2 accepted). Ranks within each block,
// average for ties, tie-corrected statistic, chi-squared with k - 1 df. Effect size: Kendall's
// W = statistic / (blocks (k - 1)).
TestResult FriedmanTest(std::span<const double> y, int blocks, int groups);

// Two-sample Kolmogorov-Smirnov: D = sup |F_x - F_y| (two-sided). One-sided alternatives keep
// this header's convention (about x): kGreater ("x tends to be larger", F_x below F_y) uses
// D = sup (F_y - F_x), which is R's ks.test(x, y, alternative = "less"); kLess uses sup (F_x - F_y)
// (R's "greater"). Exact if n_x n_y < 10000 and no ties (the null distribution counted by lattice
// paths, in integers of n_x n_y D, as R's psmirnov); otherwise the asymptotic Kolmogorov
// distribution (two-sided) or exp(-2 n_x n_y / (n_x + n_y) D^2) (one-sided). Effect size: D.
TestResult TwoSampleKolmogorovSmirnov(std::span<const double> x, std::span<const double> y,
                                      Alternative alternative = Alternative::kTwoSided);
// Kolmogorov's limiting distribution P(sqrt(n) D_n > lambda) = 2 sum (-1)^(k-1) exp(-2 k^2 lambda^2).
double KolmogorovSurvival(double lambda);

// Chi-squared goodness of fit, as chisq.test(observed, p = expected_probabilities): expected
// probabilities default to uniform (empty span) and are rescaled to sum 1. df = cells - 1.
// Effect size: Cohen's w = sqrt(X^2 / N).
TestResult ChiSquaredGoodnessOfFit(std::span<const double> observed,
                                   std::span<const double> expected_probabilities = {});
// Chi-squared test of independence / homogeneity of a rows x cols contingency table (row-major),
// as chisq.test(table, correct = yates): e.g. robots x {forager, not forager} (Table 4.5, Sec.
// 4.10). Yates' continuity correction only applies to 2 x 2 tables. Effect size: Cramer's V.
TestResult ChiSquaredIndependence(std::span<const double> table, int rows, int cols,
                                  bool yates = false);

// Two-way ANOVA of y on two factors (e.g. group and robot, Table 4.6), by least squares on
// treatment-coded dummies: each effect's sum of squares is the increase in residual SS when it
// is removed from the full model (Type II; equal to R's sequential anova(lm()) for balanced
// designs), so it works for unbalanced and incomplete designs such as 4 robots of 6 per group.
// The interaction term needs replicated cells; if requested without them it is rejected.
struct AnovaEffect {
  std::string name;  // "A", "B", "A:B" (or the names passed in)
  double df = 0;
  double sum_sq = 0;
  double mean_sq = 0;
  double f = 0;
  double p_value = 1;
  double partial_eta_squared = 0;  // SS / (SS + SS_residual): the effect size
};
struct TwoWayAnovaResult {
  std::string error;
  bool ok() const { return error.empty(); }
  std::vector<AnovaEffect> effects;  // A, B, then A:B if requested
  double residual_df = 0;
  double residual_sum_sq = 0;
  int n = 0;
  // The same effects as TestResults (statistic F, df/df2), for Bonferroni and reporting.
  std::vector<TestResult> AsTests() const;
};
TwoWayAnovaResult TwoWayAnova(std::span<const double> y, std::span<const int> factor_a,
                              std::span<const int> factor_b, bool interaction = false,
                              std::string_view name_a = "A", std::string_view name_b = "B");

// Bonferroni: p_i * m, capped at 1 (m = number of p-values).
std::vector<double> BonferroniAdjust(std::span<const double> p_values);
// Applies it in place to results' p_value (m = results.size()) and notes it in `method`.
void BonferroniAdjust(std::vector<TestResult>& results);

}  // namespace dolsim::stats

#include "dolsim/stats/efficiency_model.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "dolsim/core/random.h"

namespace dolsim::stats {
namespace {

struct Truth {
  double alpha, beta, gamma;
};

// The Sec. 4.8.2 design: D in {0.005, 0.01, 0.02, 0.04}, G in {2, 4, 6, 8}, `reps` runs each,
// ln nu = ln gamma + alpha ln D - beta ln G + N(0, sd^2).
std::vector<EfficiencyPoint> Synthetic(const Truth& t, int reps, double sd, uint64_t seed) {
  Rng rng(seed);
  std::vector<EfficiencyPoint> pts;
  for (double d : {0.005, 0.01, 0.02, 0.04})
    for (double g : {2.0, 4.0, 6.0, 8.0})
      for (int r = 0; r < reps; ++r) {
        const double ln_nu = std::log(t.gamma) + t.alpha * std::log(d) - t.beta * std::log(g) +
                             sd * rng.Normal();
        pts.push_back({d, g, std::exp(ln_nu)});
      }
  return pts;
}

bool Covers(const ParameterEstimate& e, double truth) { return e.lower <= truth && truth <= e.upper; }

TEST(EfficiencyModelTest, NoiseFreeDataAreRecoveredExactly) {
  const Truth t{0.65, 0.78, 0.33};  // Table 4.4, learning group
  const auto pts = Synthetic(t, 2, 0.0, 1);
  const EfficiencyModelFit fit = FitEfficiencyModel(pts);
  ASSERT_TRUE(fit.ok()) << fit.error;
  EXPECT_NEAR(fit.alpha.value, t.alpha, 1e-10);
  EXPECT_NEAR(fit.beta.value, t.beta, 1e-10);
  EXPECT_NEAR(fit.gamma.value, t.gamma, 1e-10);
  EXPECT_NEAR(fit.r_squared, 1.0, 1e-12);
  EXPECT_NEAR(PredictEfficiency(fit, 0.01, 4), t.gamma * std::pow(0.01, t.alpha) / std::pow(4, t.beta),
              1e-12);
}

TEST(EfficiencyModelTest, NoisyDataAreRecoveredWithinTheirIntervals) {
  // 800 points like the thesis's (16 cells x 50 runs); noise sd 0.3 in ln nu. One data set: a 95%
  // interval misses by chance 5% of the time, so this fixed seed is one where it does not;
  // IntervalsHaveNominalCoverage checks the rate.
  const Truth t{0.97, 0.95, 0.85};  // Table 4.4, control group
  const auto pts = Synthetic(t, 50, 0.3, 1);
  const EfficiencyModelFit fit = FitEfficiencyModel(pts);
  ASSERT_TRUE(fit.ok()) << fit.error;
  EXPECT_EQ(fit.n_input, 800u);
  EXPECT_EQ(fit.n_used + fit.n_outliers, 800u);
  EXPECT_LE(fit.n_outliers, 3u);
  EXPECT_EQ(fit.degrees_of_freedom, static_cast<int>(fit.n_used) - 3);
  EXPECT_TRUE(Covers(fit.alpha, t.alpha)) << fit.alpha.lower << " " << fit.alpha.upper;
  EXPECT_TRUE(Covers(fit.beta, t.beta)) << fit.beta.lower << " " << fit.beta.upper;
  EXPECT_TRUE(Covers(fit.gamma, t.gamma)) << fit.gamma.lower << " " << fit.gamma.upper;
  EXPECT_LT(fit.alpha.lower, fit.alpha.value);
  EXPECT_LT(fit.beta.value, fit.beta.upper);
  EXPECT_NEAR(fit.gamma.lower, std::exp(fit.delta.lower), 1e-12);
  EXPECT_NEAR(fit.residual_std_error, 0.3, 0.03);
  EXPECT_GT(fit.r_squared, 0.8);
  EXPECT_EQ(fit.residuals.size(), fit.n_used);
  EXPECT_EQ(fit.qq.size(), fit.n_used);
  // Q-Q points: sorted samples, theoretical quantiles symmetric about 0.
  for (size_t i = 1; i < fit.qq.size(); ++i) EXPECT_LE(fit.qq[i - 1].sample, fit.qq[i].sample);
  EXPECT_NEAR(fit.qq.front().theoretical, -fit.qq.back().theoretical, 1e-12);
  double sum = 0;
  for (double r : fit.residuals) sum += r;
  EXPECT_NEAR(sum, 0.0, 1e-9);  // OLS with an intercept
}

TEST(EfficiencyModelTest, IntervalsHaveNominalCoverage) {
  // Over 200 independent data sets of 160 points, the 95% interval of alpha covers the truth in
  // about 95% of them (binomial sd 1.5%); outlier rejection off so the intervals are exact.
  const Truth t{0.70, 0.58, 0.16};  // Table 5.5, VD
  EfficiencyFitOptions opt;
  opt.outlier_passes = 0;
  int covered_alpha = 0, covered_beta = 0, covered_gamma = 0;
  const int sets = 200;
  for (int s = 0; s < sets; ++s) {
    const auto fit = FitEfficiencyModel(Synthetic(t, 10, 0.4, 1000 + s), opt);
    ASSERT_TRUE(fit.ok());
    covered_alpha += Covers(fit.alpha, t.alpha);
    covered_beta += Covers(fit.beta, t.beta);
    covered_gamma += Covers(fit.gamma, t.gamma);
  }
  for (int c : {covered_alpha, covered_beta, covered_gamma}) {
    EXPECT_GE(c, 0.90 * sets);
    EXPECT_LE(c, 0.99 * sets);
  }
}

TEST(EfficiencyModelTest, OutliersAndZeroEfficienciesAreCounted) {
  const Truth t{0.65, 0.78, 0.33};
  auto pts = Synthetic(t, 20, 0.1, 5);
  // Three gross outliers (nu divided by e^3 = 30 sd) and two runs without any retrieval.
  for (size_t i : {10u, 100u, 200u}) pts[i].efficiency *= std::exp(-3.0);
  pts[50].efficiency = 0;
  pts[60].efficiency = 0;
  pts[70].group_size = -1;  // invalid
  const EfficiencyModelFit fit = FitEfficiencyModel(pts);
  ASSERT_TRUE(fit.ok()) << fit.error;
  EXPECT_EQ(fit.n_zero_efficiency, 2u);
  EXPECT_EQ(fit.n_invalid, 1u);
  ASSERT_GE(fit.n_outliers, 3u);
  EXPECT_LE(fit.n_outliers, 5u);
  for (size_t i : {10u, 100u, 200u})
    EXPECT_NE(std::find(fit.outlier_indices.begin(), fit.outlier_indices.end(), i),
              fit.outlier_indices.end());
  EXPECT_EQ(fit.n_used + fit.n_outliers + fit.n_zero_efficiency + fit.n_invalid, pts.size());
  EXPECT_TRUE(Covers(fit.alpha, t.alpha));
  EXPECT_TRUE(Covers(fit.beta, t.beta));
  // Without rejection the outliers bias the fit and widen the intervals.
  EfficiencyFitOptions off;
  off.outlier_passes = 0;
  const auto raw = FitEfficiencyModel(pts, off);
  EXPECT_EQ(raw.n_outliers, 0u);
  EXPECT_GT(raw.residual_std_error, fit.residual_std_error);
}

TEST(EfficiencyModelTest, RejectsUnidentifiableDesigns) {
  // One group size only: beta and gamma are confounded.
  std::vector<EfficiencyPoint> pts = {{0.01, 4, 0.1}, {0.02, 4, 0.2}, {0.04, 4, 0.3}, {0.005, 4, 0.05}};
  EXPECT_FALSE(FitEfficiencyModel(pts).ok());
  EXPECT_FALSE(FitEfficiencyModel(std::vector<EfficiencyPoint>{}).ok());
}

TEST(EfficiencyModelTest, CrossoverOfTable44IsEq46) {
  // Table 4.4: learning <0.65, 0.78, 0.33>, control <0.97, 0.95, 0.85>. Eq. 4.6 gives
  // D < c G^k with k = 0.17 / 0.32 = 0.53 and c = (0.33 / 0.85)^(1 / 0.32) = 0.0519 (the thesis
  // prints 0.52, which we read as a typo: with c = 0.52 learning would win at every D <= 1 s^-1
  // for G >= 2, contradicting the narrowing gap of Fig. 4.7).
  EfficiencyModelFit learning, control;
  learning.alpha.value = 0.65;
  learning.beta.value = 0.78;
  learning.gamma.value = 0.33;
  control.alpha.value = 0.97;
  control.beta.value = 0.95;
  control.gamma.value = 0.85;
  const EfficiencyCrossover c = CrossoverOf(learning, control);
  ASSERT_TRUE(c.ok()) << c.error;
  EXPECT_NEAR(c.k, 0.53125, 1e-12);
  EXPECT_NEAR(c.c, std::pow(0.33 / 0.85, 1 / 0.32), 1e-12);
  EXPECT_NEAR(c.c, 0.0519, 5e-4);
  EXPECT_TRUE(c.a_better_below);
  // At the boundary both predict the same efficiency.
  const double g = 4, d = c.c * std::pow(g, c.k);
  EXPECT_NEAR(PredictEfficiency(learning, d, g), PredictEfficiency(control, d, g), 1e-12);
  EXPECT_GT(PredictEfficiency(learning, d / 2, g), PredictEfficiency(control, d / 2, g));
  EXPECT_FALSE(CrossoverOf(control, control).ok());
  EXPECT_FALSE(CrossoverOf(control, learning).a_better_below);
}

}  // namespace
}  // namespace dolsim::stats

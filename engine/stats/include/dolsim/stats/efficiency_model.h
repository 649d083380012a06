// The analytical model of the efficiency (thesis Sec. 4.8.4, Eq. 4.5): nu = gamma D^alpha / G^beta,
// fitted by least squares on ln nu = alpha ln D - beta ln G + delta, gamma = e^delta, and the
// crossover of two fitted policies (Eq. 4.6). The implementation uses Eigen and Boost.Math; this
// header includes neither (cpp-httplib's <resolv.h> breaks Eigen in the server's TUs).
#pragma once

#include <cstddef>
#include <span>
#include <string>
#include <vector>

namespace dolsim::stats {

// One run: prey density D (s^-1), group size G (robots) and efficiency nu (Eq. 4.4, prey per
// second of group duty time).
struct EfficiencyPoint {
  double density_per_s = 0;
  double group_size = 0;
  double efficiency = 0;
};

struct EfficiencyFitOptions {
  // Two-sided confidence level of the parameter intervals. Default: 0.95 (Table 4.4).
  double confidence = 0.95;
  // Outlier rejection: after a fit, points whose internally studentised residual
  // r_i = e_i / (s sqrt(1 - h_ii)) has |r_i| > outlier_threshold are dropped and the model is
  // refitted; this is repeated outlier_passes times (0 disables). Default: 3.5, one pass (the
  // thesis dropped 3 of 800 points without saying how; 3.5 drops ~0.05% of Gaussian residuals).
  double outlier_threshold = 3.5;
  int outlier_passes = 1;
};

struct ParameterEstimate {
  double value = 0;
  double lower = 0;  // confidence interval
  double upper = 0;
  double std_error = 0;  // of the linear coefficient (for gamma: of delta)
};

// One normal Q-Q point (Fig. 4.10): theoretical N(0,1) quantile at R's ppoints() position and the
// sorted standardised residual.
struct QQPoint {
  double theoretical = 0;
  double sample = 0;
};

struct EfficiencyModelFit {
  std::string error;  // empty on success; otherwise nothing below is meaningful
  bool ok() const { return error.empty(); }

  ParameterEstimate alpha;
  ParameterEstimate beta;
  ParameterEstimate delta;  // ln gamma
  ParameterEstimate gamma;  // e^delta; interval = e^(delta interval) (not symmetric)

  // Counts: every input point is in exactly one of used / zero / invalid / outliers.
  size_t n_input = 0;
  size_t n_used = 0;
  // nu == 0 (no prey retrieved): ln 0 is undefined, so these runs are excluded and counted.
  size_t n_zero_efficiency = 0;
  // D <= 0, G <= 0, nu < 0 or non-finite values: excluded and counted.
  size_t n_invalid = 0;
  size_t n_outliers = 0;
  std::vector<size_t> outlier_indices;  // into the input, in input order
  std::vector<size_t> used_indices;     // into the input, in input order

  int degrees_of_freedom = 0;  // n_used - 3
  double r_squared = 0;        // of ln nu
  double adjusted_r_squared = 0;
  double residual_std_error = 0;  // s, in ln nu units
  std::vector<double> fitted;     // ln nu predicted, per used point (used_indices order)
  std::vector<double> residuals;  // ln nu - fitted, per used point
  std::vector<double> standardised_residuals;  // internally studentised, per used point
  std::vector<QQPoint> qq;        // of standardised_residuals, sorted
};

EfficiencyModelFit FitEfficiencyModel(std::span<const EfficiencyPoint> points,
                                      const EfficiencyFitOptions& options = {});

// Predicted nu at (D, G) for a fit: gamma D^alpha / G^beta.
double PredictEfficiency(const EfficiencyModelFit& fit, double density_per_s, double group_size);

// Eq. 4.6: where policy a is more efficient than policy b. From ln nu_a > ln nu_b:
//   (alpha_a - alpha_b) ln D > ln(gamma_b / gamma_a) + (beta_a - beta_b) ln G,
// i.e. with c = (gamma_a / gamma_b)^(1 / (alpha_b - alpha_a)) and
// k = (beta_b - beta_a) / (alpha_b - alpha_a): a wins where D < c G^k if alpha_a < alpha_b
// (a_better_below = true), where D > c G^k if alpha_a > alpha_b. (With Table 4.4's rounded values
// this gives c = 0.052, k = 0.53; the thesis prints 0.52.)
struct EfficiencyCrossover {
  std::string error;  // non-empty if alpha_a == alpha_b (no crossover in D) or a fit failed
  bool ok() const { return error.empty(); }
  double c = 0;
  double k = 0;
  bool a_better_below = true;
};
EfficiencyCrossover CrossoverOf(const EfficiencyModelFit& a, const EfficiencyModelFit& b);

}  // namespace dolsim::stats

// Eq. 4.5 by ordinary least squares (Eigen, column-pivoting QR) with Student-t intervals
// (Boost.Math), stated outlier rejection, R^2, residuals and normal Q-Q points (Fig. 4.10).
#include "dolsim/stats/efficiency_model.h"

#include <Eigen/Dense>
#include <algorithm>
#include <boost/math/distributions/normal.hpp>
#include <boost/math/distributions/students_t.hpp>
#include <cmath>
#include <numeric>

namespace dolsim::stats {
namespace {

namespace bm = boost::math;

struct OlsResult {
  Eigen::Vector3d coef;  // [alpha, -beta, delta]
  Eigen::Matrix3d cov;   // s^2 (X'X)^-1
  Eigen::VectorXd fitted, residuals, studentised;
  double rss = 0, tss = 0, s = 0;
  int dof = 0;
  bool ok = false;
};

// ln nu = alpha ln D + b ln G + delta on the rows `rows` of (lnD, lnG, lnNu).
OlsResult Ols(const std::vector<double>& ln_d, const std::vector<double>& ln_g,
              const std::vector<double>& ln_nu, const std::vector<size_t>& rows) {
  OlsResult r;
  const auto n = static_cast<Eigen::Index>(rows.size());
  Eigen::MatrixXd x(n, 3);
  Eigen::VectorXd y(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const size_t k = rows[static_cast<size_t>(i)];
    x(i, 0) = ln_d[k];
    x(i, 1) = ln_g[k];
    x(i, 2) = 1.0;
    y(i) = ln_nu[k];
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(x);
  if (n < 4 || qr.rank() < 3) return r;  // needs >= 2 distinct D and G, and dof >= 1
  r.coef = qr.solve(y);
  r.fitted = x * r.coef;
  r.residuals = y - r.fitted;
  r.rss = r.residuals.squaredNorm();
  r.tss = (y.array() - y.mean()).square().sum();
  r.dof = static_cast<int>(n) - 3;
  r.s = std::sqrt(r.rss / r.dof);
  const Eigen::Matrix3d xtx_inv = (x.transpose() * x).inverse();
  r.cov = r.s * r.s * xtx_inv;
  r.studentised.resize(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double h = x.row(i) * xtx_inv * x.row(i).transpose();
    const double denom = r.s * std::sqrt(std::max(0.0, 1.0 - h));
    r.studentised(i) = denom > 0 ? r.residuals(i) / denom : 0.0;
  }
  r.ok = true;
  return r;
}

// R's ppoints(n): (i - a) / (n + 1 - 2a), a = 3/8 if n <= 10 else 1/2.
double PlottingPosition(size_t i, size_t n) {
  const double a = n <= 10 ? 0.375 : 0.5;
  return (static_cast<double>(i + 1) - a) / (static_cast<double>(n) + 1 - 2 * a);
}

}  // namespace

EfficiencyModelFit FitEfficiencyModel(std::span<const EfficiencyPoint> points,
                                      const EfficiencyFitOptions& options) {
  EfficiencyModelFit fit;
  fit.n_input = points.size();
  if (!(options.confidence > 0 && options.confidence < 1)) {
    fit.error = "confidence must be in (0, 1)";
    return fit;
  }
  std::vector<double> ln_d(points.size()), ln_g(points.size()), ln_nu(points.size());
  std::vector<size_t> rows;
  for (size_t i = 0; i < points.size(); ++i) {
    const auto& p = points[i];
    const bool finite = std::isfinite(p.density_per_s) && std::isfinite(p.group_size) &&
                        std::isfinite(p.efficiency);
    if (!finite || p.density_per_s <= 0 || p.group_size <= 0 || p.efficiency < 0) {
      ++fit.n_invalid;
      continue;
    }
    if (p.efficiency == 0) {
      ++fit.n_zero_efficiency;
      continue;
    }
    ln_d[i] = std::log(p.density_per_s);
    ln_g[i] = std::log(p.group_size);
    ln_nu[i] = std::log(p.efficiency);
    rows.push_back(i);
  }
  OlsResult ols = Ols(ln_d, ln_g, ln_nu, rows);
  for (int pass = 0; ols.ok && pass < options.outlier_passes && options.outlier_threshold > 0;
       ++pass) {
    std::vector<size_t> kept;
    for (size_t i = 0; i < rows.size(); ++i) {
      if (std::fabs(ols.studentised(static_cast<Eigen::Index>(i))) > options.outlier_threshold) {
        fit.outlier_indices.push_back(rows[i]);
      } else {
        kept.push_back(rows[i]);
      }
    }
    if (kept.size() == rows.size()) break;
    rows = std::move(kept);
    ols = Ols(ln_d, ln_g, ln_nu, rows);
  }
  std::sort(fit.outlier_indices.begin(), fit.outlier_indices.end());
  fit.n_outliers = fit.outlier_indices.size();
  if (!ols.ok) {
    fit.error = "not enough usable points: need >= 4 with nu > 0 and >= 2 distinct densities "
                "and group sizes (" + std::to_string(rows.size()) + " usable)";
    return fit;
  }
  fit.used_indices = rows;
  fit.n_used = rows.size();
  fit.degrees_of_freedom = ols.dof;
  const double t = bm::quantile(bm::complement(bm::students_t(ols.dof), (1 - options.confidence) / 2));
  auto estimate = [&](double value, double se) {
    return ParameterEstimate{value, value - t * se, value + t * se, se};
  };
  fit.alpha = estimate(ols.coef(0), std::sqrt(ols.cov(0, 0)));
  const ParameterEstimate minus_beta = estimate(ols.coef(1), std::sqrt(ols.cov(1, 1)));
  fit.beta = ParameterEstimate{-minus_beta.value, -minus_beta.upper, -minus_beta.lower,
                               minus_beta.std_error};
  fit.delta = estimate(ols.coef(2), std::sqrt(ols.cov(2, 2)));
  fit.gamma = ParameterEstimate{std::exp(fit.delta.value), std::exp(fit.delta.lower),
                                std::exp(fit.delta.upper), fit.delta.std_error};
  fit.r_squared = ols.tss > 0 ? 1 - ols.rss / ols.tss : 1.0;
  const double n = static_cast<double>(fit.n_used);
  fit.adjusted_r_squared = 1 - (1 - fit.r_squared) * (n - 1) / ols.dof;
  fit.residual_std_error = ols.s;
  fit.fitted.assign(ols.fitted.data(), ols.fitted.data() + ols.fitted.size());
  fit.residuals.assign(ols.residuals.data(), ols.residuals.data() + ols.residuals.size());
  fit.standardised_residuals.assign(ols.studentised.data(),
                                    ols.studentised.data() + ols.studentised.size());
  std::vector<double> sorted = fit.standardised_residuals;
  std::sort(sorted.begin(), sorted.end());
  fit.qq.resize(sorted.size());
  for (size_t i = 0; i < sorted.size(); ++i) {
    fit.qq[i] = QQPoint{bm::quantile(bm::normal(), PlottingPosition(i, sorted.size())), sorted[i]};
  }
  return fit;
}

double PredictEfficiency(const EfficiencyModelFit& fit, double density_per_s, double group_size) {
  return fit.gamma.value * std::pow(density_per_s, fit.alpha.value) /
         std::pow(group_size, fit.beta.value);
}

EfficiencyCrossover CrossoverOf(const EfficiencyModelFit& a, const EfficiencyModelFit& b) {
  EfficiencyCrossover out;
  if (!a.ok() || !b.ok()) {
    out.error = "both fits must have succeeded";
    return out;
  }
  const double dalpha = b.alpha.value - a.alpha.value;
  if (dalpha == 0) {
    out.error = "equal alpha: the ratio of efficiencies does not depend on D";
    return out;
  }
  out.c = std::pow(a.gamma.value / b.gamma.value, 1.0 / dalpha);
  out.k = (b.beta.value - a.beta.value) / dalpha;
  out.a_better_below = dalpha > 0;
  return out;
}

}  // namespace dolsim::stats

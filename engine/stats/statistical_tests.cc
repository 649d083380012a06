// The thesis's statistical tests (see statistical_tests.h). R's code paths are followed where a
// choice exists (exactness rules, continuity corrections, two-sided p of discrete statistics), so
// that results can be compared with R literally.
#include "dolsim/stats/statistical_tests.h"

#include <Eigen/Dense>
#include <algorithm>
#include <boost/math/distributions/binomial.hpp>
#include <boost/math/distributions/chi_squared.hpp>
#include <boost/math/distributions/fisher_f.hpp>
#include <boost/math/distributions/normal.hpp>
#include <cmath>
#include <map>
#include <numeric>

#include "dolsim/core/random.h"

namespace dolsim::stats {
namespace {

namespace bm = boost::math;

TestResult Error(std::string test, std::string message) {
  TestResult r;
  r.test = std::move(test);
  r.error = std::move(message);
  return r;
}

bool AllFinite(std::span<const double> v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

// Average ranks (1-based) of v, and the sizes of its tie groups (only groups of size > 1).
std::vector<double> AverageRanks(std::span<const double> v, std::vector<int>* tie_sizes) {
  const size_t n = v.size();
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return v[a] < v[b]; });
  std::vector<double> ranks(n);
  if (tie_sizes != nullptr) tie_sizes->clear();
  for (size_t i = 0; i < n;) {
    size_t j = i;
    while (j + 1 < n && v[order[j + 1]] == v[order[i]]) ++j;
    const double r = 0.5 * static_cast<double>(i + j) + 1.0;
    for (size_t k = i; k <= j; ++k) ranks[order[k]] = r;
    if (tie_sizes != nullptr && j > i) tie_sizes->push_back(static_cast<int>(j - i + 1));
    i = j + 1;
  }
  return ranks;
}

double TieSum(const std::vector<int>& ties) {  // sum (t^3 - t)
  double s = 0;
  for (int t : ties) s += static_cast<double>(t) * t * t - t;
  return s;
}

double NormalCdf(double z) { return bm::cdf(bm::normal(), z); }
double NormalSf(double z) { return bm::cdf(bm::complement(bm::normal(), z)); }

// p of a continuity-corrected normal approximation, R's wilcox.test way.
double NormalApproxP(double centred, double sigma, Alternative alt) {
  if (sigma <= 0) return 1.0;
  double correction = 0.5;
  if (alt == Alternative::kTwoSided) correction = centred > 0 ? 0.5 : (centred < 0 ? -0.5 : 0.0);
  if (alt == Alternative::kLess) correction = -0.5;
  const double z = (centred - correction) / sigma;
  switch (alt) {
    case Alternative::kGreater: return NormalSf(z);
    case Alternative::kLess: return NormalCdf(z);
    case Alternative::kTwoSided: return std::min(1.0, 2 * std::min(NormalCdf(z), NormalSf(z)));
  }
  return 1.0;
}

// Exact p for an integer-valued statistic with null probabilities prob[0..max] (symmetric about
// max / 2), R's convention for the two-sided case.
double DiscreteP(const std::vector<double>& prob, int observed, Alternative alt) {
  auto lower = [&](int s) {  // P(X <= s)
    double p = 0;
    for (int i = 0; i <= std::min<int>(s, static_cast<int>(prob.size()) - 1); ++i) p += prob[i];
    return std::min(1.0, p);
  };
  auto upper = [&](int s) {  // P(X >= s), summed directly to keep small tails accurate
    double p = 0;
    for (int i = std::max(0, s); i < static_cast<int>(prob.size()); ++i) p += prob[i];
    return std::min(1.0, p);
  };
  const int max = static_cast<int>(prob.size()) - 1;
  switch (alt) {
    case Alternative::kGreater: return upper(observed);
    case Alternative::kLess: return lower(observed);
    case Alternative::kTwoSided: {
      const double p = 2.0 * observed > max ? upper(observed) : lower(observed);
      return std::min(1.0, 2 * p);
    }
  }
  return 1.0;
}

// Null distribution of the signed-rank statistic V for n untied pairs: counts of subsets of
// {1..n} by sum, divided by 2^n.
std::vector<double> SignedRankDistribution(int n) {
  const int max = n * (n + 1) / 2;
  std::vector<double> c(max + 1, 0.0);
  c[0] = 1;
  for (int k = 1; k <= n; ++k)
    for (int s = max; s >= k; --s) c[s] += c[s - k];
  const double total = std::ldexp(1.0, n);
  for (double& x : c) x /= total;
  return c;
}

// Null distribution of the Mann-Whitney W for sizes m, n without ties: W = (rank sum of a size-m
// subset of {1..m+n}) - m (m + 1) / 2, counted by dynamic programming over elements.
std::vector<double> RankSumDistribution(int m, int n) {
  const int max = m * n;
  // dp[k][w]: subsets of size k of the elements seen so far with W-contribution w, where adding
  // element i (1-based) to a subset of size k contributes i - (k + 1).
  std::vector<std::vector<double>> dp(m + 1, std::vector<double>(max + 1, 0.0));
  dp[0][0] = 1;
  for (int i = 1; i <= m + n; ++i) {
    for (int k = std::min(m, i); k >= 1; --k) {
      const int add = i - k;  // element i as the k-th smallest chosen: i - k unchosen below it
      if (add < 0 || add > n) continue;
      for (int w = max; w >= add; --w) dp[k][w] += dp[k - 1][w - add];
    }
  }
  std::vector<double> prob = dp[m];
  const double total = std::accumulate(prob.begin(), prob.end(), 0.0);
  for (double& x : prob) x /= total;
  return prob;
}

double Median(std::vector<double>& v) {  // reorders v
  const size_t n = v.size();
  const size_t mid = n / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  const double hi = v[mid];
  if (n % 2 == 1) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + mid));
}

double Location(std::vector<double>& v, PermutationStatistic s) {
  if (s == PermutationStatistic::kMedianDifference) return Median(v);
  return std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}

size_t UniformIndex(Rng& rng, size_t bound) {  // in [0, bound)
  return std::min(bound - 1, static_cast<size_t>(rng.Uniform() * static_cast<double>(bound)));
}

}  // namespace

std::string_view ToString(Alternative a) {
  switch (a) {
    case Alternative::kTwoSided: return "two.sided";
    case Alternative::kLess: return "less";
    case Alternative::kGreater: return "greater";
  }
  return "?";
}

TestResult SignTest(std::span<const double> x, std::span<const double> y, Alternative alt) {
  if (x.size() != y.size()) return Error("sign test", "x and y must have the same length");
  if (!AllFinite(x) || !AllFinite(y)) return Error("sign test", "non-finite value");
  int pos = 0, neg = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    if (x[i] > y[i]) ++pos;
    if (x[i] < y[i]) ++neg;
  }
  TestResult r;
  r.test = "sign test";
  r.method = "exact binomial(n, 1/2)";
  r.statistic_name = "S (positive differences)";
  r.statistic = pos;
  r.n = pos + neg;
  r.alternative = alt;
  r.effect_size_name = "(n+ - n-) / n";
  if (r.n == 0) return Error("sign test", "all differences are zero");
  r.effect_size = static_cast<double>(pos - neg) / r.n;
  const bm::binomial bin(r.n, 0.5);
  const double lower = bm::cdf(bin, pos);                              // P(S <= pos)
  const double upper = pos == 0 ? 1.0 : bm::cdf(bm::complement(bin, pos - 1));  // P(S >= pos)
  switch (alt) {
    case Alternative::kGreater: r.p_value = upper; break;
    case Alternative::kLess: r.p_value = lower; break;
    case Alternative::kTwoSided: r.p_value = std::min(1.0, 2 * std::min(lower, upper)); break;
  }
  return r;
}

TestResult WilcoxonSignedRank(std::span<const double> x, std::span<const double> y,
                              Alternative alt) {
  const char* name = "Wilcoxon signed-rank";
  if (x.size() != y.size()) return Error(name, "x and y must have the same length");
  if (!AllFinite(x) || !AllFinite(y)) return Error(name, "non-finite value");
  std::vector<double> d, absd;
  bool zeroes = false;
  for (size_t i = 0; i < x.size(); ++i) {
    const double di = x[i] - y[i];
    if (di == 0) {
      zeroes = true;
      continue;
    }
    d.push_back(di);
    absd.push_back(std::fabs(di));
  }
  const int n = static_cast<int>(d.size());
  if (n == 0) return Error(name, "all differences are zero");
  std::vector<int> ties;
  const std::vector<double> ranks = AverageRanks(absd, &ties);
  double v = 0, total = 0;
  for (int i = 0; i < n; ++i) {
    total += ranks[i];
    if (d[i] > 0) v += ranks[i];
  }
  TestResult r;
  r.test = name;
  r.statistic_name = "V";
  r.statistic = v;
  r.n = n;
  r.alternative = alt;
  r.effect_size_name = "matched-pairs rank-biserial r";
  r.effect_size = (v - (total - v)) / total;
  if (n < 50 && ties.empty() && !zeroes) {
    r.method = "exact";
    r.p_value = DiscreteP(SignedRankDistribution(n), static_cast<int>(std::lround(v)), alt);
  } else {
    r.method = "normal approximation with tie and continuity correction";
    const double nn = n;
    const double sigma = std::sqrt(nn * (nn + 1) * (2 * nn + 1) / 24 - TieSum(ties) / 48);
    r.p_value = NormalApproxP(v - nn * (nn + 1) / 4, sigma, alt);
  }
  return r;
}

TestResult WilcoxonRankSum(std::span<const double> x, std::span<const double> y,
                           Alternative alt) {
  const char* name = "Wilcoxon rank-sum (Mann-Whitney)";
  if (x.empty() || y.empty()) return Error(name, "both samples must be non-empty");
  if (!AllFinite(x) || !AllFinite(y)) return Error(name, "non-finite value");
  std::vector<double> pooled(x.begin(), x.end());
  pooled.insert(pooled.end(), y.begin(), y.end());
  std::vector<int> ties;
  const std::vector<double> ranks = AverageRanks(pooled, &ties);
  const double nx = static_cast<double>(x.size()), ny = static_cast<double>(y.size());
  double rx = 0;
  for (size_t i = 0; i < x.size(); ++i) rx += ranks[i];
  const double w = rx - nx * (nx + 1) / 2;
  TestResult r;
  r.test = name;
  r.statistic_name = "W";
  r.statistic = w;
  r.n = static_cast<int>(pooled.size());
  r.alternative = alt;
  r.effect_size_name = "rank-biserial r = 2W / (n_x n_y) - 1";
  r.effect_size = 2 * w / (nx * ny) - 1;
  if (x.size() < 50 && y.size() < 50 && ties.empty()) {
    r.method = "exact";
    r.p_value = DiscreteP(RankSumDistribution(static_cast<int>(x.size()), static_cast<int>(y.size())),
                          static_cast<int>(std::lround(w)), alt);
  } else {
    r.method = "normal approximation with tie and continuity correction";
    const double n = nx + ny;
    const double sigma = std::sqrt((nx * ny / 12) * ((n + 1) - TieSum(ties) / (n * (n - 1))));
    r.p_value = NormalApproxP(w - nx * ny / 2, sigma, alt);
  }
  return r;
}

TestResult PermutationTest(std::span<const double> x, std::span<const double> y, Alternative alt,
                           const PermutationOptions& options) {
  const char* name = "random permutation test";
  if (x.empty() || y.empty()) return Error(name, "both samples must be non-empty");
  if (options.paired && x.size() != y.size()) return Error(name, "paired samples differ in length");
  if (options.permutations < 1) return Error(name, "permutations must be >= 1");
  if (!AllFinite(x) || !AllFinite(y)) return Error(name, "non-finite value");
  const auto stat = options.statistic;
  Rng rng = Rng::Stream(options.seed, 0x5045524D);  // "PERM"
  std::vector<double> a, b;
  double observed = 0;
  std::vector<double> pooled(x.begin(), x.end());
  std::vector<double> diffs;
  if (options.paired) {
    for (size_t i = 0; i < x.size(); ++i) diffs.push_back(x[i] - y[i]);
    a = diffs;
    observed = Location(a, stat);
  } else {
    pooled.insert(pooled.end(), y.begin(), y.end());
    a.assign(x.begin(), x.end());
    b.assign(y.begin(), y.end());
    observed = Location(a, stat) - Location(b, stat);
  }
  // Ties between T* and T must count as "as extreme" despite rounding in the sums.
  double scale = 0;
  for (double v : pooled) scale = std::max(scale, std::fabs(v));
  for (double v : y) scale = std::max(scale, std::fabs(v));
  const double eps = 1e-9 * std::max(1.0, scale);
  int extreme = 0;
  for (int it = 0; it < options.permutations; ++it) {
    double t;
    if (options.paired) {
      a.resize(diffs.size());
      for (size_t i = 0; i < diffs.size(); ++i) a[i] = (rng.Next() >> 63) ? -diffs[i] : diffs[i];
      t = Location(a, stat);
    } else {
      for (size_t i = pooled.size() - 1; i > 0; --i) std::swap(pooled[i], pooled[UniformIndex(rng, i + 1)]);
      a.assign(pooled.begin(), pooled.begin() + static_cast<ptrdiff_t>(x.size()));
      b.assign(pooled.begin() + static_cast<ptrdiff_t>(x.size()), pooled.end());
      t = Location(a, stat) - Location(b, stat);
    }
    bool hit = false;
    switch (alt) {
      case Alternative::kGreater: hit = t >= observed - eps; break;
      case Alternative::kLess: hit = t <= observed + eps; break;
      case Alternative::kTwoSided: hit = std::fabs(t) >= std::fabs(observed) - eps; break;
    }
    extreme += hit ? 1 : 0;
  }
  TestResult r;
  r.test = name;
  r.method = "Monte Carlo, " + std::to_string(options.permutations) +
             (options.paired ? " random sign flips" : " random relabellings") +
             ", p = (1 + extreme) / (1 + permutations)";
  const bool median = stat == PermutationStatistic::kMedianDifference;
  r.statistic_name = options.paired ? (median ? "median of x - y" : "mean of x - y")
                                    : (median ? "median(x) - median(y)" : "mean(x) - mean(y)");
  r.statistic = observed;
  r.n = static_cast<int>(options.paired ? x.size() : x.size() + y.size());
  r.alternative = alt;
  r.p_value = (1.0 + extreme) / (1.0 + options.permutations);
  r.effect_size_name = r.statistic_name;
  r.effect_size = observed;
  return r;
}

TestResult FriedmanTest(std::span<const double> y, int blocks, int groups) {
  const char* name = "Friedman rank sum";
  if (blocks < 1 || groups < 2) return Error(name, "need >= 1 block and >= 2 groups");
  if (y.size() != static_cast<size_t>(blocks) * groups) return Error(name, "y is not blocks x groups");
  if (!AllFinite(y)) return Error(name, "non-finite value");
  std::vector<double> rank_sums(groups, 0.0);
  double tie_sum = 0;
  std::vector<int> ties;
  for (int b = 0; b < blocks; ++b) {
    const auto row = y.subspan(static_cast<size_t>(b) * groups, groups);
    const auto ranks = AverageRanks(row, &ties);
    for (int g = 0; g < groups; ++g) rank_sums[g] += ranks[g];
    tie_sum += TieSum(ties);
  }
  const double n = blocks, k = groups;
  double ss = 0;
  for (double s : rank_sums) ss += (s - n * (k + 1) / 2) * (s - n * (k + 1) / 2);
  const double denom = n * k * (k + 1) - tie_sum / (k - 1);
  TestResult r;
  r.test = name;
  r.method = "chi-squared approximation, tie-corrected";
  r.statistic_name = "Friedman chi-squared";
  r.statistic = denom > 0 ? 12 * ss / denom : 0;
  r.df = k - 1;
  r.n = blocks * groups;
  r.alternative = Alternative::kTwoSided;
  r.p_value = bm::cdf(bm::complement(bm::chi_squared(r.df), r.statistic));
  r.effect_size_name = "Kendall's W";
  r.effect_size = r.statistic / (n * (k - 1));
  return r;
}

double KolmogorovSurvival(double lambda) {
  if (lambda <= 0) return 1.0;
  if (lambda < 1.18) {  // P(K <= l) = sqrt(2 pi) / l sum exp(-(2k - 1)^2 pi^2 / (8 l^2))
    const double pi = 3.14159265358979323846;
    double s = 0;
    for (int k = 1; k <= 20; ++k) {
      const double t = (2.0 * k - 1) * pi / lambda;
      s += std::exp(-t * t / 8);
    }
    return std::clamp(1.0 - std::sqrt(2 * pi) / lambda * s, 0.0, 1.0);
  }
  double s = 0;
  for (int k = 1; k <= 100; ++k) {
    const double term = std::exp(-2.0 * k * k * lambda * lambda);
    s += (k % 2 == 1 ? term : -term);
    if (term < 1e-300) break;
  }
  return std::clamp(2 * s, 0.0, 1.0);
}

TestResult TwoSampleKolmogorovSmirnov(std::span<const double> x, std::span<const double> y,
                                      Alternative alt) {
  const char* name = "two-sample Kolmogorov-Smirnov";
  if (x.empty() || y.empty()) return Error(name, "both samples must be non-empty");
  if (!AllFinite(x) || !AllFinite(y)) return Error(name, "non-finite value");
  std::vector<double> xs(x.begin(), x.end()), ys(y.begin(), y.end());
  std::sort(xs.begin(), xs.end());
  std::sort(ys.begin(), ys.end());
  const int64_t m = static_cast<int64_t>(xs.size()), n = static_cast<int64_t>(ys.size());
  // diff = i n - j m = m n (F_x - F_y) after all values <= v; integers avoid rounding.
  int64_t max_pos = 0, max_neg = 0;
  bool ties = false;
  size_t i = 0, j = 0;
  while (i < xs.size() || j < ys.size()) {
    const double v = (j >= ys.size() || (i < xs.size() && xs[i] <= ys[j])) ? xs[i] : ys[j];
    int count = 0;
    while (i < xs.size() && xs[i] == v) ++i, ++count;
    while (j < ys.size() && ys[j] == v) ++j, ++count;
    if (count > 1) ties = true;
    const int64_t diff = static_cast<int64_t>(i) * n - static_cast<int64_t>(j) * m;
    max_pos = std::max(max_pos, diff);
    max_neg = std::max(max_neg, -diff);
  }
  int64_t d_int = std::max(max_pos, max_neg);
  if (alt == Alternative::kLess) d_int = max_pos;     // sup (F_x - F_y): x stochastically smaller
  if (alt == Alternative::kGreater) d_int = max_neg;  // sup (F_y - F_x): x stochastically larger
  TestResult r;
  r.test = name;
  r.statistic_name = alt == Alternative::kTwoSided ? "D" : (alt == Alternative::kLess ? "D^+ = sup(F_x - F_y)" : "D^- = sup(F_y - F_x)");
  r.statistic = static_cast<double>(d_int) / static_cast<double>(m * n);
  r.n = static_cast<int>(m + n);
  r.alternative = alt;
  r.effect_size_name = "D";
  r.effect_size = r.statistic;
  if (m * n < 10000 && !ties) {
    r.method = "exact (lattice-path count)";
    if (d_int == 0) {
      r.p_value = 1.0;
      return r;
    }
    // Paths (0,0) -> (m,n) that stay strictly inside the band: P(D < d).
    std::vector<double> u(static_cast<size_t>(n) + 1, 0.0);
    auto inside = [&](int64_t a, int64_t b) {
      const int64_t diff = a * n - b * m;
      if (alt == Alternative::kLess) return diff < d_int;
      if (alt == Alternative::kGreater) return -diff < d_int;
      return diff < d_int && -diff < d_int;
    };
    for (int64_t b = 0; b <= n; ++b) u[b] = (inside(0, b) && (b == 0 || u[b - 1] > 0)) ? 1.0 : 0.0;
    for (int64_t a = 1; a <= m; ++a) {  // u[b]: paths to (a, b) inside the band
      u[0] = inside(a, 0) ? u[0] : 0.0;
      for (int64_t b = 1; b <= n; ++b) u[b] = inside(a, b) ? u[b] + u[b - 1] : 0.0;
    }
    // All paths: C(m+n, m) (m n < 10^4 keeps the counts finite in double).
    const double log_total = std::lgamma(static_cast<double>(m + n + 1)) -
                       std::lgamma(static_cast<double>(m + 1)) - std::lgamma(static_cast<double>(n + 1));
    r.p_value = std::clamp(1.0 - std::exp(std::log(u[n]) - log_total), 0.0, 1.0);
    if (u[n] <= 0) r.p_value = 1.0;
  } else {
    const double ne = static_cast<double>(m) * n / static_cast<double>(m + n);
    if (alt == Alternative::kTwoSided) {
      r.method = ties ? "asymptotic Kolmogorov distribution (ties present)" : "asymptotic Kolmogorov distribution";
      r.p_value = KolmogorovSurvival(std::sqrt(ne) * r.statistic);
    } else {
      r.method = ties ? "asymptotic exp(-2 n D^2) (ties present)" : "asymptotic exp(-2 n D^2)";
      r.p_value = std::exp(-2 * ne * r.statistic * r.statistic);
    }
  }
  return r;
}

TestResult ChiSquaredGoodnessOfFit(std::span<const double> observed,
                                   std::span<const double> expected_probabilities) {
  const char* name = "chi-squared goodness of fit";
  const size_t k = observed.size();
  if (k < 2) return Error(name, "need >= 2 cells");
  if (!expected_probabilities.empty() && expected_probabilities.size() != k)
    return Error(name, "expected probabilities and observed differ in length");
  double total = 0, psum = 0;
  for (size_t i = 0; i < k; ++i) {
    if (!(observed[i] >= 0) || !std::isfinite(observed[i])) return Error(name, "negative or non-finite count");
    total += observed[i];
    const double p = expected_probabilities.empty() ? 1.0 : expected_probabilities[i];
    if (!(p > 0) || !std::isfinite(p)) return Error(name, "expected probabilities must be > 0");
    psum += p;
  }
  if (total <= 0) return Error(name, "no observations");
  double x2 = 0;
  for (size_t i = 0; i < k; ++i) {
    const double p = (expected_probabilities.empty() ? 1.0 : expected_probabilities[i]) / psum;
    const double e = total * p;
    x2 += (observed[i] - e) * (observed[i] - e) / e;
  }
  TestResult r;
  r.test = name;
  r.method = "chi-squared approximation";
  r.statistic_name = "X-squared";
  r.statistic = x2;
  r.df = static_cast<double>(k - 1);
  r.n = static_cast<int>(std::lround(total));
  r.p_value = bm::cdf(bm::complement(bm::chi_squared(r.df), x2));
  r.effect_size_name = "Cohen's w";
  r.effect_size = std::sqrt(x2 / total);
  return r;
}

TestResult ChiSquaredIndependence(std::span<const double> table, int rows, int cols, bool yates) {
  const char* name = "chi-squared test of independence";
  if (rows < 2 || cols < 2) return Error(name, "need a table of at least 2 x 2");
  if (table.size() != static_cast<size_t>(rows) * cols) return Error(name, "table is not rows x cols");
  std::vector<double> rs(rows, 0.0), cs(cols, 0.0);
  double total = 0;
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j) {
      const double v = table[static_cast<size_t>(i) * cols + j];
      if (!(v >= 0) || !std::isfinite(v)) return Error(name, "negative or non-finite count");
      rs[i] += v;
      cs[j] += v;
      total += v;
    }
  for (double v : rs) if (v <= 0) return Error(name, "a row sums to zero");
  for (double v : cs) if (v <= 0) return Error(name, "a column sums to zero");
  const bool correct = yates && rows == 2 && cols == 2;
  double x2 = 0;
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j) {
      const double e = rs[i] * cs[j] / total;
      double dev = std::fabs(table[static_cast<size_t>(i) * cols + j] - e);
      if (correct) dev -= std::min(0.5, dev);
      x2 += dev * dev / e;
    }
  TestResult r;
  r.test = name;
  r.method = correct ? "chi-squared approximation with Yates' continuity correction"
                     : "chi-squared approximation";
  r.statistic_name = "X-squared";
  r.statistic = x2;
  r.df = static_cast<double>((rows - 1) * (cols - 1));
  r.n = static_cast<int>(std::lround(total));
  r.p_value = bm::cdf(bm::complement(bm::chi_squared(r.df), x2));
  r.effect_size_name = "Cramer's V";
  r.effect_size = std::sqrt(x2 / (total * (std::min(rows, cols) - 1)));
  return r;
}

namespace {

struct LeastSquares {
  double rss = 0;
  int rank = 0;
};
LeastSquares FitRss(const Eigen::MatrixXd& x, const Eigen::VectorXd& y) {
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(x);
  qr.setThreshold(1e-10);
  const Eigen::VectorXd beta = qr.solve(y);
  return {(y - x * beta).squaredNorm(), static_cast<int>(qr.rank())};
}

std::vector<int> LevelIndices(std::span<const int> f, int* levels) {
  std::map<int, int> index;
  for (int v : f) index.emplace(v, 0);
  int next = 0;
  for (auto& [value, idx] : index) idx = next++;
  *levels = next;
  std::vector<int> out(f.size());
  for (size_t i = 0; i < f.size(); ++i) out[i] = index[f[i]];
  return out;
}

}  // namespace

TwoWayAnovaResult TwoWayAnova(std::span<const double> y, std::span<const int> factor_a,
                              std::span<const int> factor_b, bool interaction,
                              std::string_view name_a, std::string_view name_b) {
  TwoWayAnovaResult out;
  const size_t n = y.size();
  if (factor_a.size() != n || factor_b.size() != n) {
    out.error = "y and the factors differ in length";
    return out;
  }
  if (!AllFinite(y)) {
    out.error = "non-finite value";
    return out;
  }
  int la = 0, lb = 0;
  const auto a = LevelIndices(factor_a, &la);
  const auto b = LevelIndices(factor_b, &lb);
  if (la < 2 || lb < 2) {
    out.error = "each factor needs at least 2 levels";
    return out;
  }
  // Columns: intercept | A (la-1) | B (lb-1) | A:B ((la-1)(lb-1)), treatment coding.
  auto design = [&](bool use_a, bool use_b, bool use_ab) {
    const int cols = 1 + (use_a ? la - 1 : 0) + (use_b ? lb - 1 : 0) + (use_ab ? (la - 1) * (lb - 1) : 0);
    Eigen::MatrixXd x = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(n), cols);
    for (size_t i = 0; i < n; ++i) {
      const auto r = static_cast<Eigen::Index>(i);
      x(r, 0) = 1;
      int c = 1;
      if (use_a) {
        if (a[i] > 0) x(r, c + a[i] - 1) = 1;
        c += la - 1;
      }
      if (use_b) {
        if (b[i] > 0) x(r, c + b[i] - 1) = 1;
        c += lb - 1;
      }
      if (use_ab && a[i] > 0 && b[i] > 0) x(r, c + (a[i] - 1) * (lb - 1) + (b[i] - 1)) = 1;
    }
    return x;
  };
  Eigen::VectorXd yv(static_cast<Eigen::Index>(n));
  for (size_t i = 0; i < n; ++i) yv(static_cast<Eigen::Index>(i)) = y[i];
  const LeastSquares additive = FitRss(design(true, true, false), yv);
  const LeastSquares only_b = FitRss(design(false, true, false), yv);
  const LeastSquares only_a = FitRss(design(true, false, false), yv);
  LeastSquares full = additive;
  if (interaction) {
    full = FitRss(design(true, true, true), yv);
    if (full.rank == additive.rank) {
      out.error = "the interaction is not estimable (no replicated cells)";
      return out;
    }
  }
  out.n = static_cast<int>(n);
  out.residual_df = static_cast<double>(static_cast<int>(n) - full.rank);
  out.residual_sum_sq = full.rss;
  if (out.residual_df <= 0) {
    out.error = "no residual degrees of freedom (one observation per cell needs interaction = false)";
    return out;
  }
  const double mse = full.rss / out.residual_df;
  auto effect = [&](std::string effect_name, double ss, int df) {
    AnovaEffect e;
    e.name = std::move(effect_name);
    e.df = df;
    e.sum_sq = std::max(0.0, ss);
    e.mean_sq = df > 0 ? e.sum_sq / df : 0;
    e.f = mse > 0 ? e.mean_sq / mse : 0;
    e.p_value = df > 0 && mse > 0 ? bm::cdf(bm::complement(bm::fisher_f(df, out.residual_df), e.f)) : 1.0;
    e.partial_eta_squared = e.sum_sq + full.rss > 0 ? e.sum_sq / (e.sum_sq + full.rss) : 0;
    return e;
  };
  // Type II: main effects adjusted for each other, the interaction for both.
  out.effects.push_back(effect(std::string(name_a), only_b.rss - additive.rss, additive.rank - only_b.rank));
  out.effects.push_back(effect(std::string(name_b), only_a.rss - additive.rss, additive.rank - only_a.rank));
  if (interaction) {
    out.effects.push_back(effect(std::string(name_a) + ":" + std::string(name_b),
                                 additive.rss - full.rss, full.rank - additive.rank));
  }
  return out;
}

std::vector<TestResult> TwoWayAnovaResult::AsTests() const {
  std::vector<TestResult> tests;
  for (const auto& e : effects) {
    TestResult r;
    r.error = error;
    r.test = "two-way ANOVA: " + e.name;
    r.method = "F test, Type II sums of squares";
    r.statistic_name = std::string("F");  // not a literal: GCC 12 -Wrestrict false positive
    r.statistic = e.f;
    r.p_value = e.p_value;
    r.n = n;
    r.df = e.df;
    r.df2 = residual_df;
    r.effect_size_name = "partial eta squared";
    r.effect_size = e.partial_eta_squared;
    tests.push_back(std::move(r));
  }
  return tests;
}

std::vector<double> BonferroniAdjust(std::span<const double> p_values) {
  std::vector<double> out(p_values.begin(), p_values.end());
  const double m = static_cast<double>(out.size());
  for (double& p : out) p = std::min(1.0, p * m);
  return out;
}

void BonferroniAdjust(std::vector<TestResult>& results) {
  const double m = static_cast<double>(results.size());
  for (auto& r : results) {
    r.p_value = std::min(1.0, r.p_value * m);
    r.method += "; Bonferroni-adjusted over " + std::to_string(results.size()) + " tests";
  }
}

}  // namespace dolsim::stats

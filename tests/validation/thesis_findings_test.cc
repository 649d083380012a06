// Validation against the thesis's findings, on reduced but statistically meaningful samples, at
// both fidelity levels. Each finding is a one-sided test at the thesis's confidence level of 95 %
// (alpha = 0.05; distributions from Boost.Math), paired by instance where the thesis pairs
// (Sec. 4.8):
//  - VD is more efficient than always-out at low density for 4 s-bots (Sec. 4.8.3);
//  - final P_l is bimodal under VD: foragers and loafers present, few undecided (Sec. 4.9);
//  - faster robots end up foragers more often (Sec. 4.10);
//  - ALLIANCE is the most efficient and the least performing of VD/ALLIANCE/Li at D = 0.01 with
//    MindS-bots (Sec. 5.6.3).
// Labelled "validation"; the runs of each test are spread over the machine's cores.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <boost/math/distributions/normal.hpp>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numeric>
#include <thread>
#include <vector>

#include "dolsim/foraging/foraging_run.h"
#include "dolsim/core/random.h"
#include "dolsim/ode/ode_thread.h"

namespace dolsim::foraging {
namespace {

constexpr double kAlpha = 0.05;  // the thesis tests at 95 % confidence throughout

// Runs configs[i] for every i on all cores; results in input order.
std::vector<RunResult> RunAll(const std::vector<ForagingRunConfig>& configs) {
  dolsim::ode::GlobalInit();
  std::vector<RunResult> results(configs.size());
  std::atomic<size_t> next{0};
  const unsigned threads = std::max(1u, std::thread::hardware_concurrency());
  std::vector<std::thread> pool;
  for (unsigned t = 0; t < threads; ++t) {
    pool.emplace_back([&] {
      dolsim::ode::ThreadInit();
      for (size_t i = next++; i < configs.size(); i = next++) results[i] = RunForaging(configs[i], nullptr);
      dolsim::ode::ThreadCleanup();
    });
  }
  for (auto& t : pool) t.join();
  return results;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Average ranks (ties share their mean rank), 1-based.
std::vector<double> Ranks(const std::vector<double>& v) {
  std::vector<size_t> idx(v.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return v[a] < v[b]; });
  std::vector<double> r(v.size());
  for (size_t i = 0; i < idx.size();) {
    size_t j = i;
    while (j + 1 < idx.size() && v[idx[j + 1]] == v[idx[i]]) ++j;
    for (size_t k = i; k <= j; ++k) r[idx[k]] = 0.5 * static_cast<double>(i + j) + 1;
    i = j + 1;
  }
  return r;
}

// One-sided Wilcoxon signed-rank test, H1: x > y (paired), normal approximation with tie
// correction. Returns the p-value.
double WilcoxonSignedRankGreater(const std::vector<double>& x, const std::vector<double>& y) {
  std::vector<double> d, absd;
  for (size_t i = 0; i < x.size(); ++i) {
    if (x[i] != y[i]) {
      d.push_back(x[i] - y[i]);
      absd.push_back(std::abs(x[i] - y[i]));
    }
  }
  const double n = static_cast<double>(d.size());
  if (n == 0) return 1.0;
  const std::vector<double> r = Ranks(absd);
  double w_plus = 0;
  for (size_t i = 0; i < d.size(); ++i) w_plus += d[i] > 0 ? r[i] : 0;
  const double mean = n * (n + 1) / 4;
  double var = n * (n + 1) * (2 * n + 1) / 24;
  std::vector<double> sorted = absd;
  std::sort(sorted.begin(), sorted.end());
  for (size_t i = 0; i < sorted.size();) {
    size_t j = i;
    while (j < sorted.size() && sorted[j] == sorted[i]) ++j;
    const double t = static_cast<double>(j - i);
    var -= (t * t * t - t) / 48;
    i = j;
  }
  const double z = (w_plus - mean - 0.5) / std::sqrt(var);  // continuity correction
  return boost::math::cdf(boost::math::complement(boost::math::normal(), z));
}

// One-sided Mann-Whitney U test, H1: a tends to be larger than b. Normal approximation with tie
// correction. Returns the p-value.
double MannWhitneyGreater(const std::vector<double>& a, const std::vector<double>& b) {
  std::vector<double> all = a;
  all.insert(all.end(), b.begin(), b.end());
  const std::vector<double> r = Ranks(all);
  const double n1 = static_cast<double>(a.size()), n2 = static_cast<double>(b.size());
  double r1 = 0;
  for (size_t i = 0; i < a.size(); ++i) r1 += r[i];
  const double u = r1 - n1 * (n1 + 1) / 2;
  const double n = n1 + n2;
  std::vector<double> sorted = all;
  std::sort(sorted.begin(), sorted.end());
  double ties = 0;
  for (size_t i = 0; i < sorted.size();) {
    size_t j = i;
    while (j < sorted.size() && sorted[j] == sorted[i]) ++j;
    const double t = static_cast<double>(j - i);
    ties += t * t * t - t;
    i = j;
  }
  const double var = n1 * n2 / 12 * ((n + 1) - ties / (n * (n - 1)));
  const double z = (u - n1 * n2 / 2 - 0.5) / std::sqrt(var);
  return boost::math::cdf(boost::math::complement(boost::math::normal(), z));
}

ForagingRunConfig BaseConfig(RobotKind robot, Fidelity fidelity, PolicyKind policy, int group,
                             double density, double duration_s, int instance) {
  ForagingRunConfig c;
  c.robot = DefaultRobotModel(robot);
  c.fidelity = fidelity;
  c.policy.kind = policy;
  c.group_size = group;
  c.density = density;
  c.duration_s = duration_s;
  c.instance_seed = MixSeed({20061, static_cast<uint64_t>(instance)});  // paired across policies
  c.run_seed = MixSeed({20062, static_cast<uint64_t>(instance), static_cast<uint64_t>(policy),
                        static_cast<uint64_t>(group)});
  return c;
}

class ThesisFindings : public ::testing::TestWithParam<Fidelity> {
 protected:
  // Fewer instances in the (ten times slower) wheeled model; both stay significant.
  int Instances(int planar, int wheeled) const {
    return GetParam() == Fidelity::kPlanar ? planar : wheeled;
  }
};

TEST_P(ThesisFindings, VariableDeltaIsMoreEfficientThanAlwaysOutAtLowDensity) {
  const int n = Instances(30, 16);
  std::vector<ForagingRunConfig> configs;
  for (int k = 0; k < n; ++k) {
    configs.push_back(BaseConfig(RobotKind::kSBot, GetParam(), PolicyKind::kVariableDelta, 4,
                                 0.005, 2400, k));
    configs.push_back(BaseConfig(RobotKind::kSBot, GetParam(), PolicyKind::kAlwaysOut, 4, 0.005,
                                 2400, k));
  }
  const std::vector<RunResult> r = RunAll(configs);
  std::vector<double> vd, ao;
  for (int k = 0; k < n; ++k) {
    EXPECT_EQ(r[2 * k].prey_appeared, r[2 * k + 1].prey_appeared) << "instances must be paired";
    vd.push_back(r[2 * k].efficiency);
    ao.push_back(r[2 * k + 1].efficiency);
  }
  const double p = WilcoxonSignedRankGreater(vd, ao);
  std::printf("VD vs always-out, 4 s-bots, D=0.005, %d instances: median nu %.5f vs %.5f, p=%.2g\n",
              n, Median(vd), Median(ao), p);
  EXPECT_LT(p, kAlpha);
}

TEST_P(ThesisFindings, FinalPlIsBimodalUnderVariableDelta) {
  const int n = Instances(30, 12);
  std::vector<ForagingRunConfig> configs;
  for (int k = 0; k < n; ++k) {
    configs.push_back(BaseConfig(RobotKind::kSBot, GetParam(), PolicyKind::kVariableDelta, 4, 0.02,
                                 2400, k));
  }
  const std::vector<RunResult> r = RunAll(configs);
  int foragers = 0, loafers = 0, undecided = 0;
  for (const RunResult& run : r) {
    for (const RobotResult& robot : run.robots) {
      foragers += robot.final_class == RobotClass::kForager;
      loafers += robot.final_class == RobotClass::kLoafer;
      undecided += robot.final_class == RobotClass::kUndecided;
    }
  }
  const double total = foragers + loafers + undecided;
  std::printf("VD final classes, 4 s-bots, D=0.02: forager %.2f undecided %.2f loafer %.2f\n",
              foragers / total, undecided / total, loafers / total);
  // Both peaks present (Fig. 4.14/4.15) ...
  EXPECT_GT(foragers / total, 0.10);
  EXPECT_GT(loafers / total, 0.10);
  // ... and few in between: the undecided band covers 72 % of [P_min, P_max] (0.007-0.042) but
  // holds fewer robots than the two narrow bands at its ends together.
  EXPECT_LT(undecided, foragers + loafers);
}

TEST_P(ThesisFindings, FasterRobotsBecomeForagersMoreOften) {
  // Sec. 4.10: six s-bots with speed factors 0.5 ... 1.5, all 15 groups of four, D = 0.01.
  const std::vector<double> pool = {0.5, 0.7, 0.9, 1.1, 1.3, 1.5};
  const int n = Instances(5, 2);
  std::vector<ForagingRunConfig> configs;
  for (int k = 0; k < n; ++k) {
    for (int a = 0; a < 6; ++a)
      for (int b = a + 1; b < 6; ++b)
        for (int c = b + 1; c < 6; ++c)
          for (int d = c + 1; d < 6; ++d) {
            ForagingRunConfig cfg = BaseConfig(RobotKind::kSBot, GetParam(),
                                               PolicyKind::kVariableDelta, 4, 0.01, 2400, k);
            cfg.speed_factors = {pool[a], pool[b], pool[c], pool[d]};
            cfg.run_seed = MixSeed({cfg.run_seed, static_cast<uint64_t>(a * 1000 + b * 100 + c * 10 + d)});
            configs.push_back(cfg);
          }
  }
  const std::vector<RunResult> r = RunAll(configs);
  std::vector<double> fast, slow;  // final P_l of robots faster / slower than nominal
  std::vector<int> forager_count(6, 0), count(6, 0);
  for (const RunResult& run : r) {
    for (const RobotResult& robot : run.robots) {
      (robot.speed_factor > 1 ? fast : slow).push_back(robot.final_pl);
      const int i = static_cast<int>(std::lround((robot.speed_factor - 0.5) / 0.2));
      ++count[i];
      forager_count[i] += robot.final_pl > 0.025;  // Sec. 4.10's forager threshold
    }
  }
  for (int i = 0; i < 6; ++i) {
    std::printf("speed %.1f: forager %.2f\n", pool[i], double(forager_count[i]) / count[i]);
  }
  const double p = MannWhitneyGreater(fast, slow);
  std::printf("final P_l of fast vs slow s-bots: p=%.2g\n", p);
  EXPECT_LT(p, kAlpha);
}

TEST_P(ThesisFindings, AllianceIsTheMostEfficientAndTheLeastPerforming) {
  // Sec. 5.6: MindS-bots, D = 0.01, 3600 s; 4 robots (the case also tested with real robots).
  const int n = Instances(24, 12);
  const PolicyKind policies[] = {PolicyKind::kVariableDelta, PolicyKind::kAlliance,
                                 PolicyKind::kLi};
  std::vector<ForagingRunConfig> configs;
  for (int k = 0; k < n; ++k) {
    for (PolicyKind p : policies) {
      configs.push_back(BaseConfig(RobotKind::kMindSBot, GetParam(), p, 4, 0.01, 3600, k));
    }
  }
  const std::vector<RunResult> r = RunAll(configs);
  std::vector<double> eff[3], perf[3];
  for (int k = 0; k < n; ++k) {
    for (int p = 0; p < 3; ++p) {
      eff[p].push_back(r[3 * k + p].efficiency);
      perf[p].push_back(r[3 * k + p].prey_retrieved);
    }
  }
  std::printf("MindS-bots D=0.01 G=4: median nu VD %.5f ALLIANCE %.5f Li %.5f; "
              "median retrieved VD %.1f ALLIANCE %.1f Li %.1f\n",
              Median(eff[0]), Median(eff[1]), Median(eff[2]), Median(perf[0]), Median(perf[1]),
              Median(perf[2]));
  const double p_eff_vd = WilcoxonSignedRankGreater(eff[1], eff[0]);
  const double p_eff_li = WilcoxonSignedRankGreater(eff[1], eff[2]);
  const double p_perf_vd = WilcoxonSignedRankGreater(perf[0], perf[1]);
  const double p_perf_li = WilcoxonSignedRankGreater(perf[2], perf[1]);
  std::printf("p: eff A>VD %.2g, A>Li %.2g; perf VD>A %.2g, Li>A %.2g\n", p_eff_vd, p_eff_li,
              p_perf_vd, p_perf_li);
  EXPECT_LT(p_eff_vd, kAlpha);
  EXPECT_LT(p_eff_li, kAlpha);
  EXPECT_LT(p_perf_vd, kAlpha);
  EXPECT_LT(p_perf_li, kAlpha);
}

INSTANTIATE_TEST_SUITE_P(BothFidelities, ThesisFindings,
                         ::testing::Values(Fidelity::kPlanar, Fidelity::kWheeled),
                         [](const ::testing::TestParamInfo<Fidelity>& param_info) {
                           return std::string(ToString(param_info.param));
                         });

}  // namespace
}  // namespace dolsim::foraging

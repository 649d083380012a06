#include "summary_table.h"

#include <cstdio>
#include <map>
#include <string>

#include "dolsim/spec/factors.h"

namespace dolsim::cli {

namespace {

// SANET rows: the cell, the bounds, the median entropy at each report time, the ratios.
void PrintSanetTable(const dolsim::v1::ExperimentSummary& s) {
  std::printf("%6s %10s %5s %9s %9s %9s %9s  %s\n", "robots", "help_dens", "runs", "lower",
              "upper_est", "delivery", "help_srv", "median_entropy (t_s=S)");
  for (const auto& g : s.sanet_groups()) {
    std::map<int32_t, double> entropy(g.median_entropy().begin(), g.median_entropy().end());
    std::string series;
    for (const auto& [t, v] : entropy) {
      char buf[48];
      std::snprintf(buf, sizeof buf, "%s%d=%.4f", series.empty() ? "" : " ", t, v);
      series += buf;
    }
    char help[16] = "-";
    if (g.has_help_served_ratio()) std::snprintf(help, sizeof help, "%.3f", g.help_served_ratio());
    std::printf("%6d %10.3g %5d %9.4f %9.4f %9.3f %9s  %s\n", g.robots(), g.help_density(),
                g.runs(), g.lower_bound(), g.upper_bound_estimate(), g.delivery_ratio(), help,
                series.c_str());
    if (g.factor_levels_size() > 0) {
      const std::vector<dolsim::v1::FactorLevel> levels(g.factor_levels().begin(),
                                                        g.factor_levels().end());
      std::printf("    at %s\n", spec::FactorLevelsLabel(levels).c_str());
    }
  }
}

}  // namespace

void PrintSummaryTable(const dolsim::v1::ExperimentSummary& s) {
  if (s.sanet_groups_size() > 0) {
    PrintSanetTable(s);
    return;
  }
  std::printf("%-15s %-9s %5s %8s %5s %12s %10s %9s %3s %8s %9s %7s %7s\n", "policy", "robot",
              "G", "D", "runs", "median_nu", "median_ret", "rel_perf", "by", "forager",
              "undecided", "loafer", "active");
  for (const auto& g : s.groups()) {
    std::printf("%-15s %-9s %5d %8.4f %5d %12.6f %10.1f %9.3f %3s %8.3f %9.3f %7.3f %7.3f\n",
                g.policy().c_str(), g.robot().c_str(), g.group_size(), g.density(), g.runs(),
                g.median_efficiency(), g.median_performance(), g.median_relative_performance(),
                g.classified_by() == "T_L" ? "T_l" : "P_l", g.forager_fraction(),
                g.undecided_fraction(), g.loafer_fraction(), g.most_active_fraction());
    if (g.factor_levels_size() > 0) {
      const std::vector<dolsim::v1::FactorLevel> levels(g.factor_levels().begin(),
                                                        g.factor_levels().end());
      std::printf("    at %s\n", spec::FactorLevelsLabel(levels).c_str());
    }
    for (const auto& b : g.by_speed_factor()) {
      std::printf("    speed factor %.2f: forager fraction %.3f (%d robots)\n", b.speed_factor(),
                  b.forager_fraction(), b.robots());
    }
  }
}

}  // namespace dolsim::cli

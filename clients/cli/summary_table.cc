#include "summary_table.h"

#include <cstdio>

namespace dolsim::cli {

void PrintSummaryTable(const dolsim::v1::ExperimentSummary& s) {
  std::printf("%-15s %-9s %5s %8s %5s %12s %10s %9s %8s %9s %7s\n", "policy", "robot", "G", "D",
              "runs", "median_nu", "median_ret", "rel_perf", "forager", "undecided", "loafer");
  for (const auto& g : s.groups()) {
    std::printf("%-15s %-9s %5d %8.4f %5d %12.6f %10.1f %9.3f %8.3f %9.3f %7.3f\n",
                g.policy().c_str(), g.robot().c_str(), g.group_size(), g.density(), g.runs(),
                g.median_efficiency(), g.median_performance(), g.median_relative_performance(),
                g.forager_fraction(), g.undecided_fraction(), g.loafer_fraction());
    for (const auto& b : g.by_speed_factor()) {
      std::printf("    speed factor %.2f: forager fraction %.3f (%d robots)\n", b.speed_factor(),
                  b.forager_fraction(), b.robots());
    }
  }
}

}  // namespace dolsim::cli

// Division-of-labour measures of Chapters 4-5: forager / undecided / loafer proportions (Sec. 4.9.2,
// Figs. 4.15-4.16; the classes and Fig. 5.11's most active robots are foraging::Classify and
// foraging::MostActive), the Table 4.6 matrix of forager counts per group and robot with its
// chi-squared and ANOVA tests (Sec. 4.10), and fixed-width histograms of final T_l (Fig. 5.8).
// Plain functions on spans; no Eigen here.
#pragma once

#include <span>
#include <vector>

#include "dolsim/foraging/classes.h"
#include "dolsim/stats/statistical_tests.h"

namespace dolsim::foraging {

// Proportions of the forager / undecided / loafer classes (Sec. 4.9.2, Figs. 4.15-4.16) among
// robots classified by foraging::Classify (by P_l, or by T_l for ALLIANCE and Li).
struct ActivityProportions {
  int n = 0;
  int foragers = 0;
  int undecided = 0;
  int loafers = 0;
  double forager_fraction = 0;  // of n; all 0 if n == 0
  double undecided_fraction = 0;
  double loafer_fraction = 0;
};
ActivityProportions CountClasses(std::span<const foraging::RobotClass> classes);

// Table 4.6: one record per (run, robot): the group the run used, the robot, and whether it ended
// as a forager (Sec. 4.10: P_l > 0.025).
struct ForagerRecord {
  int group = 0;
  int robot = 0;
  bool forager = false;
};
struct ForagerMatrix {
  std::vector<int> groups;  // distinct group ids, ascending (rows)
  std::vector<int> robots;  // distinct robot ids, ascending (columns)
  // Row-major groups x robots: runs in which the robot was in the group, and of those, how many
  // ended with it as a forager. trials == 0 marks a robot not in that group ("-" in Table 4.6).
  std::vector<int> trials;
  std::vector<int> foragers;
  int at(int group_row, int robot_col) const {
    return foragers[static_cast<size_t>(group_row) * robots.size() + robot_col];
  }
};
ForagerMatrix ForagerCountsByGroupAndRobot(std::span<const ForagerRecord> records);

// Footnote 12 (Sec. 4.10.3): chi-squared test that every robot has the same probability of being
// a forager (4.8b), pooled over groups: the robots x {forager, not forager} table.
stats::TestResult ForagerHomogeneityTest(const ForagerMatrix& m);
// Footnote 13: two-way ANOVA of the forager counts by group and robot (cells with trials > 0).
stats::TwoWayAnovaResult ForagerCountAnova(const ForagerMatrix& m);

// Fig. 5.8: counts in the thesis's right-closed bins (origin + i w, origin + (i + 1) w] ("T_l in
// (600, 700]"), the first bin closed at origin too ([0, 100]: Fig. 5.11's 0 <= T_l <= 100 s);
// values below origin are counted in `below`; the last bin is the one holding the maximum value.
struct Histogram {
  double origin = 0;
  double bin_width = 0;
  std::vector<int> counts;
  int below = 0;
};
Histogram FixedWidthHistogram(std::span<const double> values, double bin_width = 100.0,
                              double origin = 0.0);

}  // namespace dolsim::foraging

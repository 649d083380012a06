#include "dolsim/foraging/division_of_labour.h"

#include <algorithm>
#include <cmath>
#include <map>

namespace dolsim::foraging {

ActivityProportions CountClasses(std::span<const foraging::RobotClass> classes) {
  ActivityProportions out;
  out.n = static_cast<int>(classes.size());
  for (foraging::RobotClass c : classes) {
    switch (c) {
      case foraging::RobotClass::kForager: ++out.foragers; break;
      case foraging::RobotClass::kUndecided: ++out.undecided; break;
      case foraging::RobotClass::kLoafer: ++out.loafers; break;
    }
  }
  if (out.n > 0) {
    out.forager_fraction = static_cast<double>(out.foragers) / out.n;
    out.undecided_fraction = static_cast<double>(out.undecided) / out.n;
    out.loafer_fraction = static_cast<double>(out.loafers) / out.n;
  }
  return out;
}

ForagerMatrix ForagerCountsByGroupAndRobot(std::span<const ForagerRecord> records) {
  ForagerMatrix m;
  std::map<int, int> groups, robots;
  for (const auto& r : records) {
    groups.emplace(r.group, 0);
    robots.emplace(r.robot, 0);
  }
  for (auto& [id, idx] : groups) {
    idx = static_cast<int>(m.groups.size());
    m.groups.push_back(id);
  }
  for (auto& [id, idx] : robots) {
    idx = static_cast<int>(m.robots.size());
    m.robots.push_back(id);
  }
  m.trials.assign(m.groups.size() * m.robots.size(), 0);
  m.foragers.assign(m.trials.size(), 0);
  for (const auto& r : records) {
    const size_t cell = static_cast<size_t>(groups[r.group]) * m.robots.size() + robots[r.robot];
    ++m.trials[cell];
    if (r.forager) ++m.foragers[cell];
  }
  return m;
}

stats::TestResult ForagerHomogeneityTest(const ForagerMatrix& m) {
  const size_t nr = m.robots.size();
  std::vector<double> table(nr * 2, 0.0);  // robots x {forager, not forager}
  for (size_t g = 0; g < m.groups.size(); ++g) {
    for (size_t r = 0; r < nr; ++r) {
      const size_t cell = g * nr + r;
      table[r * 2] += m.foragers[cell];
      table[r * 2 + 1] += m.trials[cell] - m.foragers[cell];
    }
  }
  stats::TestResult res = stats::ChiSquaredIndependence(table, static_cast<int>(nr), 2, /*yates=*/false);
  res.test = "chi-squared homogeneity of forager probability across robots";
  return res;
}

stats::TwoWayAnovaResult ForagerCountAnova(const ForagerMatrix& m) {
  std::vector<double> y;
  std::vector<int> a, b;
  for (size_t g = 0; g < m.groups.size(); ++g) {
    for (size_t r = 0; r < m.robots.size(); ++r) {
      const size_t cell = g * m.robots.size() + r;
      if (m.trials[cell] == 0) continue;
      y.push_back(m.foragers[cell]);
      a.push_back(m.groups[g]);
      b.push_back(m.robots[r]);
    }
  }
  return stats::TwoWayAnova(y, a, b, /*interaction=*/false, "group", "robot");
}

Histogram FixedWidthHistogram(std::span<const double> values, double bin_width, double origin) {
  Histogram h;
  h.origin = origin;
  h.bin_width = bin_width;
  if (!(bin_width > 0)) return h;
  for (double v : values) {
    if (!std::isfinite(v)) continue;
    if (v < origin) {
      ++h.below;
      continue;
    }
    const double k = std::ceil((v - origin) / bin_width) - 1;
    const auto bin = k < 0 ? size_t{0} : static_cast<size_t>(k);
    if (bin >= h.counts.size()) h.counts.resize(bin + 1, 0);
    ++h.counts[bin];
  }
  return h;
}

}  // namespace dolsim::foraging

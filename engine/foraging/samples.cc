#include "dolsim/foraging/samples.h"

namespace dolsim::foraging {

bool PerRobot(Metric m) { return m == Metric::kFinalPl || m == Metric::kFinalMeanRest; }

bool ReadsRobots(Metric m) { return PerRobot(m) || m == Metric::kForagers; }

stats::Sample SampleOf(std::span<const RunRecord> runs, Metric metric, double forager_above,
                       const FreeFactors& free) {
  stats::Sample s;
  for (const RunRecord& r : runs) {
    auto key = [&](int32_t robot) {
      stats::PairKey k;
      k.instance = r.instance;
      k.factors = {free.policy ? r.policy : std::string(),
                   static_cast<int64_t>(free.group_size ? r.group_size : 0),
                   free.density ? r.density : 0.0, r.speed_factors};
      for (const std::string& path : free.factors) {
        std::string level;
        for (const auto& [p, v] : r.factor_levels) {
          if (p == path) level = v;
        }
        k.factors.push_back(std::move(level));
      }
      k.robot = robot;
      return k;
    };
    switch (metric) {
      case Metric::kEfficiency:
        s.push_back({key(-1), r.efficiency});
        break;
      case Metric::kPreyRetrieved:
        s.push_back({key(-1), static_cast<double>(r.prey_retrieved)});
        break;
      case Metric::kRelativePerformance:
        if (r.prey_appeared > 0) {
          s.push_back({key(-1), static_cast<double>(r.prey_retrieved) / r.prey_appeared});
        }
        break;
      case Metric::kGroupDutyTime:
        s.push_back({key(-1), r.group_duty_time_s});
        break;
      case Metric::kFinalPl:
        for (const RobotValues& v : r.robots) s.push_back({key(v.robot), v.pl});
        break;
      case Metric::kFinalMeanRest:
        for (const RobotValues& v : r.robots) s.push_back({key(v.robot), v.mean_rest_s});
        break;
      case Metric::kForagers: {
        int n = 0;
        for (const RobotValues& v : r.robots) n += v.pl > forager_above ? 1 : 0;
        s.push_back({key(-1), static_cast<double>(n)});
        break;
      }
    }
  }
  return s;
}

std::vector<int> PoolPositions(std::span<const double> pool, std::span<const double> factors) {
  std::vector<int> pos;
  size_t next = 0;
  for (double f : factors) {
    size_t j = next;
    while (j < pool.size() && pool[j] != f) ++j;
    if (j >= pool.size()) return {};
    pos.push_back(static_cast<int>(j));
    next = j + 1;
  }
  return pos;
}

}  // namespace dolsim::foraging

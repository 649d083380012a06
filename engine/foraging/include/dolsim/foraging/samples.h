// The samples the analysis compares (analysis_service.proto's CompareGroups), built from plain
// run records: which value each run (or robot) contributes for a metric, and its pairing key
// (dolsim/stats/samples.h). Instance k shares its prey schedule across policies, group sizes and
// speed groups (spec/run_plan.h), so equal keys are paired. No storage, no protos.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "dolsim/stats/samples.h"

namespace dolsim::foraging {

// The metrics of a comparison (CompareGroupsRequest's Metric).
enum class Metric : uint8_t {
  kEfficiency,           // nu, per run (Eq. 4.4)
  kPreyRetrieved,        // per run
  kRelativePerformance,  // retrieved / appeared, per run with prey appeared > 0
  kGroupDutyTime,        // per run
  kFinalPl,              // per robot
  kFinalMeanRest,        // per robot: T_l, or 1 / P_l for the probability rules
  kForagers,             // per run: robots with P_l above a threshold
};
// kFinalPl and kFinalMeanRest.
bool PerRobot(Metric m);
// The metrics that read the robots' values (per robot, and kForagers).
bool ReadsRobots(Metric m);

// A robot's values at the time compared (the end of the run unless a time is asked).
struct RobotValues {
  int32_t robot = 0;
  double pl = 0;
  double mean_rest_s = 0;  // T_l, or 1 / P_l
};

// One run with its factors and the results a comparison reads.
struct RunRecord {
  int32_t instance = 0;
  std::string policy;
  int32_t group_size = 0;
  double density = 0;
  std::string speed_factors;  // the speed-factor combination (one text per combination)
  // Sweeps: the run's level of each swept factor, as (path, level text); empty without factors.
  std::vector<std::pair<std::string, std::string>> factor_levels;
  double efficiency = 0;
  int32_t prey_appeared = 0;
  int32_t prey_retrieved = 0;
  double group_duty_time_s = 0;
  std::vector<RobotValues> robots;  // read by ReadsRobots metrics only
};

// The factors that identify a pair: those some group of the comparison leaves free. The
// speed-factor combination always does.
struct FreeFactors {
  bool policy = false;
  bool group_size = false;
  bool density = false;
  // Swept factors (by path) some group leaves free, in one order for the whole comparison.
  std::vector<std::string> factors;
};

// The values of `metric` for the runs (per robot for PerRobot metrics), in run order, keyed by
// (instance, policy, group size, density, speed factors, levels of free.factors, robot), the
// factors not free set to neutral levels (a run without a level of a free factor: ""), so that
// runs of one instance pair only at equal levels of every free factor. forager_above: the P_l
// threshold of kForagers.
stats::Sample SampleOf(std::span<const RunRecord> runs, Metric metric, double forager_above,
                       const FreeFactors& free);

// Sec. 4.10: the identity of each robot of a heterogeneous run is its position in the speed-factor
// pool (two robots of equal speed stay apart); a run's speed factors list its robots in pool
// order. Empty if a factor is not in the pool in that order.
std::vector<int> PoolPositions(std::span<const double> pool, std::span<const double> factors);

}  // namespace dolsim::foraging

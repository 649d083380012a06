#include "dolsim/spec/plan.h"

#include <bit>
#include <iterator>
#include <utility>

#include "dolsim/core/random.h"
#include "dolsim/spec/factors.h"

namespace dolsim::spec {

std::vector<int> SanetRobotLevels(const dolsim::v1::SanetSpec& sanet) {
  if (sanet.robots().empty()) {
    return std::vector<int>(std::begin(kDefaultSanetRobots), std::end(kDefaultSanetRobots));
  }
  return std::vector<int>(sanet.robots().begin(), sanet.robots().end());
}

std::vector<double> SanetHelpDensityLevels(const dolsim::v1::SanetSpec& sanet) {
  if (sanet.help_densities().empty()) {
    return std::vector<double>(std::begin(kDefaultHelpDensities), std::end(kDefaultHelpDensities));
  }
  return std::vector<double>(sanet.help_densities().begin(), sanet.help_densities().end());
}

double SanetDurationS(const dolsim::v1::SanetSpec& sanet) {
  return sanet.has_duration_s() ? sanet.duration_s() : kDefaultSanetDurationS;
}

std::vector<LevelCell> LevelCells(const dolsim::v1::ExperimentSpec& spec) {
  std::vector<LevelCell> cells;
  for (std::vector<int>& indices : FactorCombinations(spec)) {
    LevelCell cell;
    cell.levels = FactorLevelsAt(spec, indices);
    cell.indices = std::move(indices);
    cells.push_back(std::move(cell));
  }
  return cells;
}

uint64_t DensityBits(double density) {
  return std::bit_cast<uint64_t>(density + 0.0);  // + 0.0 folds -0.0 into +0.0
}

uint64_t InstanceSeed(const dolsim::v1::ExperimentSpec& spec, int k) {
  return MixSeed({spec.seed(), static_cast<uint64_t>(k), kInstanceSeedTag});
}

RunPlan PlanAt(int run_index, int k, const LevelCell& cell,
               const dolsim::v1::ExperimentSpec& spec) {
  RunPlan run;
  run.run_index = run_index;
  run.instance = k;
  run.factor_level_indices = cell.indices;
  run.factor_levels = cell.levels;
  run.instance_seed = InstanceSeed(spec, k);
  return run;
}

}  // namespace dolsim::spec

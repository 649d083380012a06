#include "dolsim/spec/run_plan.h"

#include <bit>
#include <cassert>
#include <cstdint>
#include <iterator>

#include "dolsim/core/random.h"
#include "dolsim/spec/factors.h"

namespace dolsim::spec {
namespace {

// Every k-subset of {0, ..., n-1} as sorted positions, in lexicographic order.
std::vector<std::vector<int>> Combinations(int n, int k) {
  std::vector<std::vector<int>> out;
  std::vector<int> c(k);
  for (int i = 0; i < k; ++i) c[i] = i;
  while (true) {
    out.push_back(c);
    int i = k - 1;
    while (i >= 0 && c[i] == n - k + i) --i;
    if (i < 0) break;
    ++c[i];
    for (int j = i + 1; j < k; ++j) c[j] = c[j - 1] + 1;
  }
  return out;
}

// Identifies a speed group by its robots' pool positions, not by its index among the groups.
uint64_t SpeedGroupKey(const std::vector<int>& pool_indices) {
  uint64_t key = 0x73706565642D6770ull;  // "speed-gp"
  for (int i : pool_indices) key = MixSeed({key, static_cast<uint64_t>(i)});
  return key;
}

uint64_t DensityBits(double density) {
  return std::bit_cast<uint64_t>(density + 0.0);  // + 0.0 folds -0.0 into +0.0
}

// The factor-level combinations of the spec with their levels, the first factor outermost.
struct LevelCell {
  std::vector<int> indices;
  std::vector<dolsim::v1::FactorLevel> levels;
};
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

std::vector<RunPlan> ExpandSanetRuns(const dolsim::v1::ExperimentSpec& spec, int instances) {
  const std::vector<LevelCell> level_cells = LevelCells(spec);
  std::vector<RunPlan> runs;
  for (const int robots : SanetRobotLevels(spec.sanet())) {
    for (const double help_density : SanetHelpDensityLevels(spec.sanet())) {
      for (const LevelCell& cell : level_cells) {
        for (int k = 0; k < instances; ++k) {
          RunPlan run;
          run.run_index = static_cast<int>(runs.size());
          run.factors = SanetFactors{robots, help_density};
          run.instance = k;
          run.factor_level_indices = cell.indices;
          run.factor_levels = cell.levels;
          const uint64_t uk = static_cast<uint64_t>(k);
          run.instance_seed = MixSeed({spec.seed(), uk, kInstanceSeedTag});
          run.run_seed = MixSeed({spec.seed(), uk, static_cast<uint64_t>(robots),
                                  DensityBits(help_density), kSanetRunSeedTag});
          runs.push_back(std::move(run));
        }
      }
    }
  }
  return runs;
}

}  // namespace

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

double RunDurationS(const dolsim::v1::ExperimentSpec& spec) {
  if (spec.has_sanet()) {
    return spec.sanet().has_duration_s() ? spec.sanet().duration_s() : kDefaultSanetDurationS;
  }
  return spec.foraging().duration_s();
}

const char* KindName(const dolsim::v1::ExperimentSpec& spec) {
  return spec.has_sanet() ? "sanet" : "foraging";
}

std::vector<RunPlan> ExpandRuns(const dolsim::v1::ExperimentSpec& spec,
                                std::optional<int> instances_override) {
  if (spec.has_sanet()) {
    const int instances = instances_override.value_or(spec.instances());
    assert(instances >= 1);
    return ExpandSanetRuns(spec, instances);
  }
  assert(spec.has_foraging());
  const dolsim::v1::ForagingSpec& f = spec.foraging();
  const int instances = instances_override.value_or(spec.instances());
  assert(instances >= 1);

  const dolsim::v1::Physics physics =
      f.physics() == dolsim::v1::PHYSICS_UNSPECIFIED ? dolsim::v1::PLANAR : f.physics();
  const std::string robot_name = dolsim::v1::RobotModel_Name(f.robot());
  const std::string fidelity_name = dolsim::v1::Physics_Name(physics);

  // One "speed group" without a pool: all robots at factor 1, key 0.
  struct SpeedGroup {
    int index;
    std::vector<int> pool_indices;
    std::vector<double> factors;
    uint64_t key;
  };

  const std::vector<LevelCell> level_cells = LevelCells(spec);
  std::vector<RunPlan> runs;
  for (const int group_size : f.group_sizes()) {
    std::vector<SpeedGroup> groups;
    if (f.speed_factor_pool().empty()) {
      groups.push_back({-1, {}, {}, 0});
    } else {
      const std::vector<std::vector<int>> combinations =
          Combinations(f.speed_factor_pool_size(), group_size);
      for (size_t g = 0; g < combinations.size(); ++g) {
        SpeedGroup group{static_cast<int>(g), combinations[g], {}, SpeedGroupKey(combinations[g])};
        for (int i : group.pool_indices) group.factors.push_back(f.speed_factor_pool(i));
        groups.push_back(std::move(group));
      }
    }
    for (const SpeedGroup& group : groups) {
      for (const double density : f.densities()) {
        for (const int policy : f.policies()) {
          for (const LevelCell& cell : level_cells) {
            for (int k = 0; k < instances; ++k) {
              RunPlan run;
              run.run_index = static_cast<int>(runs.size());
              ForagingFactors& ff = run.factors.emplace<ForagingFactors>();
              ff.robot = f.robot();
              ff.physics = physics;
              ff.policy = static_cast<dolsim::v1::RestPolicy>(policy);
              ff.robot_name = robot_name;
              ff.fidelity_name = fidelity_name;
              ff.policy_name = dolsim::v1::RestPolicy_Name(ff.policy);
              ff.group_size = group_size;
              ff.density = density;
              ff.speed_group = group.index;
              ff.speed_pool_indices = group.pool_indices;
              ff.speed_factors = group.factors;
              run.instance = k;
              run.factor_level_indices = cell.indices;
              run.factor_levels = cell.levels;
              const uint64_t uk = static_cast<uint64_t>(k);
              run.instance_seed = MixSeed({spec.seed(), uk, kInstanceSeedTag});
              run.run_seed = MixSeed({spec.seed(), uk, static_cast<uint64_t>(policy),
                                      static_cast<uint64_t>(group_size), DensityBits(density),
                                      group.key, kRunSeedTag});
              runs.push_back(std::move(run));
            }
          }
        }
      }
    }
  }
  return runs;
}

}  // namespace dolsim::spec

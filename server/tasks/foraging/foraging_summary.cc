// The summary of a prey-retrieval experiment (Ch. 4-5): one GroupSummary per (policy, robot,
// group size, initial density, factor levels), from the stored run and robot results
// (summary.proto has every field).
#include "foraging/foraging_summary.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/foraging/foraging_run.h"
#include "dolsim/spec/factors.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/spec_json.h"
#include "task_util.h"

namespace dolsim::tasks {
namespace {

struct Cell {
  dolsim::v1::GroupSummary* row = nullptr;
  std::vector<double> efficiency, performance, relative;
  int64_t robots = 0, foragers = 0, undecided = 0, loafers = 0, most_active = 0;
  std::map<double, std::pair<int64_t, int64_t>> by_speed;  // factor -> (robots, foragers)
  bool heterogeneous = false;
  foraging::PolicyKind kind = foraging::PolicyKind::kVariableDelta;
};

}  // namespace

absl::StatusOr<dolsim::v1::ExperimentSummary> SummarizeForaging(
    storage::Database& db, const storage::ExperimentRow& experiment,
    const std::vector<storage::RunRow>& runs) {
  const int64_t experiment_id = experiment.id;
  absl::StatusOr<dolsim::v1::ExperimentSpec> spec = spec::ParseSpecJson(experiment.spec_json);
  if (!spec.ok()) {
    return absl::InternalError(absl::StrCat("experiment ", experiment_id,
                                            ": stored spec does not parse: ",
                                            spec.status().message()));
  }
  const foraging::ClassThresholds thresholds =
      spec::ToClassThresholds(spec->foraging().class_thresholds());

  dolsim::v1::ExperimentSummary summary;
  summary.set_experiment_id(experiment_id);
  summary.set_name(experiment.name);
  // A cell: policy, robot, group size, density and the factor levels (as stored: equal levels
  // are equal text).
  using Key = std::tuple<std::string, std::string, int32_t, double, std::string>;
  std::map<Key, Cell> cells;
  std::vector<Cell*> order;
  double wall = 0, simulated = 0;
  int32_t finished = 0;
  for (const storage::RunRow& run : runs) {
    if (run.state != storage::RunState::kSucceeded) continue;
    ASSIGN_OR_RETURN(storage::RunResultRow result, db.GetRunResult(run.id));
    ++finished;
    wall += run.wall_seconds.value_or(0);
    simulated += result.simulated_s;
    auto [it, inserted] =
        cells.try_emplace(Key{run.policy, run.robot_kind, run.group_size, run.density,
                              run.factor_levels});
    Cell& cell = it->second;
    if (inserted) {
      cell.row = summary.add_groups();
      cell.row->set_policy(run.policy);
      cell.row->set_robot(run.robot_kind);
      cell.row->set_group_size(run.group_size);
      cell.row->set_density(run.density);
      for (const dolsim::v1::FactorLevel& level : spec::ParseFactorLevelsJson(run.factor_levels)) {
        *cell.row->add_factor_levels() = level;
      }
      cell.kind = spec::ToPolicyKind(run.policy);
      cell.row->set_classified_by(foraging::TimeBased(cell.kind) ? "T_L" : "P_L");
      order.push_back(&cell);
    }
    cell.efficiency.push_back(result.efficiency);
    cell.performance.push_back(result.prey_retrieved);
    if (result.prey_appeared > 0) {
      cell.relative.push_back(static_cast<double>(result.prey_retrieved) / result.prey_appeared);
    }
    cell.heterogeneous |= !run.speed_factors.empty();
    for (const storage::RobotResultRow& robot : result.robots) {
      ++cell.robots;
      const bool forager = robot.final_class == storage::RobotClass::kForager;
      cell.foragers += forager;
      cell.undecided += robot.final_class == storage::RobotClass::kUndecided;
      cell.loafers += robot.final_class == storage::RobotClass::kLoafer;
      cell.most_active += foraging::MostActive(cell.kind, robot.final_mean_rest_s, thresholds);
      auto& [n, f] = cell.by_speed[robot.speed_factor];
      ++n;
      f += forager;
    }
  }
  for (Cell* cell : order) {
    dolsim::v1::GroupSummary& row = *cell->row;
    row.set_runs(static_cast<int32_t>(cell->efficiency.size()));
    row.set_median_efficiency(internal::Median(cell->efficiency));
    row.set_median_performance(internal::Median(cell->performance));
    if (!cell->relative.empty()) {
      row.set_median_relative_performance(internal::Median(cell->relative));
    }
    const double n = static_cast<double>(std::max<int64_t>(1, cell->robots));
    row.set_forager_fraction(cell->foragers / n);
    row.set_undecided_fraction(cell->undecided / n);
    row.set_loafer_fraction(cell->loafers / n);
    row.set_most_active_fraction(cell->most_active / n);
    if (cell->heterogeneous) {
      for (const auto& [factor, counts] : cell->by_speed) {
        dolsim::v1::SpeedFactorSummary* s = row.add_by_speed_factor();
        s->set_speed_factor(factor);
        s->set_robots(static_cast<int32_t>(counts.first));
        s->set_forager_fraction(static_cast<double>(counts.second) / counts.first);
      }
    }
  }
  summary.set_runs(finished);
  summary.set_wall_seconds(wall);
  summary.set_simulated_seconds(simulated);
  return summary;
}

}  // namespace dolsim::tasks

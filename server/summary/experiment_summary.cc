#include "dolsim/summary/experiment_summary.h"

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <tuple>
#include <vector>

namespace dolsim::summary {
namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

struct Cell {
  dolsim::v1::GroupSummary* row = nullptr;
  std::vector<double> efficiency, performance, relative;
  int64_t robots = 0, foragers = 0, undecided = 0, loafers = 0;
  std::map<double, std::pair<int64_t, int64_t>> by_speed;  // factor -> (robots, foragers)
  bool heterogeneous = false;
};

}  // namespace

absl::StatusOr<dolsim::v1::ExperimentSummary> SummarizeExperiment(storage::Database& db,
                                                                  int64_t experiment_id) {
  absl::StatusOr<storage::ExperimentRow> experiment = db.GetExperiment(experiment_id);
  if (!experiment.ok()) return experiment.status();
  absl::StatusOr<std::vector<storage::RunRow>> runs = db.ListRuns(experiment_id);
  if (!runs.ok()) return runs.status();

  dolsim::v1::ExperimentSummary summary;
  summary.set_experiment_id(experiment_id);
  summary.set_name(experiment->name);
  using Key = std::tuple<std::string, std::string, int32_t, double>;
  std::map<Key, Cell> cells;
  std::vector<Cell*> order;
  double wall = 0, simulated = 0;
  int32_t finished = 0;
  for (const storage::RunRow& run : *runs) {
    if (run.state != storage::RunState::kSucceeded) continue;
    absl::StatusOr<storage::RunResultRow> result = db.GetRunResult(run.id);
    if (!result.ok()) return result.status();
    ++finished;
    wall += run.wall_seconds.value_or(0);
    simulated += result->simulated_s;
    auto [it, inserted] =
        cells.try_emplace(Key{run.policy, run.robot_kind, run.group_size, run.density});
    Cell& cell = it->second;
    if (inserted) {
      cell.row = summary.add_groups();
      cell.row->set_policy(run.policy);
      cell.row->set_robot(run.robot_kind);
      cell.row->set_group_size(run.group_size);
      cell.row->set_density(run.density);
      order.push_back(&cell);
    }
    cell.efficiency.push_back(result->efficiency);
    cell.performance.push_back(result->prey_retrieved);
    if (result->prey_appeared > 0) {
      cell.relative.push_back(static_cast<double>(result->prey_retrieved) / result->prey_appeared);
    }
    cell.heterogeneous |= !run.speed_factors.empty();
    for (const storage::RobotResultRow& robot : result->robots) {
      ++cell.robots;
      const bool forager = robot.final_class == storage::RobotClass::kForager;
      cell.foragers += forager;
      cell.undecided += robot.final_class == storage::RobotClass::kUndecided;
      cell.loafers += robot.final_class == storage::RobotClass::kLoafer;
      auto& [n, f] = cell.by_speed[robot.speed_factor];
      ++n;
      f += forager;
    }
  }
  for (Cell* cell : order) {
    dolsim::v1::GroupSummary& row = *cell->row;
    row.set_runs(static_cast<int32_t>(cell->efficiency.size()));
    row.set_median_efficiency(Median(cell->efficiency));
    row.set_median_performance(Median(cell->performance));
    if (!cell->relative.empty()) row.set_median_relative_performance(Median(cell->relative));
    const double n = static_cast<double>(std::max<int64_t>(1, cell->robots));
    row.set_forager_fraction(cell->foragers / n);
    row.set_undecided_fraction(cell->undecided / n);
    row.set_loafer_fraction(cell->loafers / n);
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

std::string SummaryToJson(const dolsim::v1::ExperimentSummary& summary) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(summary, &out, options);
  return out;
}

}  // namespace dolsim::summary

#include "dolsim/summary/experiment_summary.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/type_resolver_util.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <tuple>
#include <vector>

#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/foraging/foraging_run.h"
#include "dolsim/spec/factors.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/spec_json.h"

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
  int64_t robots = 0, foragers = 0, undecided = 0, loafers = 0, most_active = 0;
  std::map<double, std::pair<int64_t, int64_t>> by_speed;  // factor -> (robots, foragers)
  bool heterogeneous = false;
  foraging::PolicyKind kind = foraging::PolicyKind::kVariableDelta;
};

struct SanetCell {
  dolsim::v1::SanetGroupSummary* row = nullptr;
  double duration_s = 0;  // the longest simulated time of the cell's runs
  std::vector<std::vector<storage::EntropyRow>> entropy;  // per run
  std::vector<bool> balch;                                // per run: the method is BALCH_CU
  std::vector<double> lower, upper, delivery, help_served;
};

// The report times of the median entropy (summary.proto): 0, 120, 1200, 2400, 3600 within the
// duration, every further multiple of 1200 s, and floor(duration).
std::vector<int32_t> ReportTimes(double duration_s) {
  std::vector<int32_t> t;
  for (int32_t v : {0, 120}) {
    if (v <= duration_s) t.push_back(v);
  }
  for (int64_t v = 1200; v <= duration_s; v += 1200) t.push_back(static_cast<int32_t>(v));
  const int32_t end = static_cast<int32_t>(std::floor(duration_s));
  if (t.empty() || t.back() < end) t.push_back(end);
  return t;
}

// A run's entropy at report time T: the sample at T or, when the period does not hit T, the last
// sample before it (1e-9 s of rounding tolerated). NaN if there is none.
double EntropyAt(const std::vector<storage::EntropyRow>& trace, bool balch, double t) {
  double value = std::nan("");
  for (const storage::EntropyRow& e : trace) {
    if (e.t_s > t + 1e-9) break;
    value = balch ? e.balch_cu : e.single_linkage;
  }
  return value;
}

absl::StatusOr<dolsim::v1::ExperimentSummary> SummarizeSanet(
    storage::Database& db, const storage::ExperimentRow& experiment,
    const std::vector<storage::RunRow>& runs) {
  dolsim::v1::ExperimentSummary summary;
  summary.set_experiment_id(experiment.id);
  summary.set_name(experiment.name);
  std::map<std::tuple<int32_t, double, std::string>, SanetCell> cells;
  std::vector<SanetCell*> order;
  double wall = 0, simulated = 0;
  int32_t finished = 0;
  for (const storage::RunRow& run : runs) {
    if (run.state != storage::RunState::kSucceeded) continue;
    ASSIGN_OR_RETURN(storage::SanetRunResultRow result, db.GetSanetRunResult(run.id));
    ASSIGN_OR_RETURN(std::vector<storage::EntropyRow> trace, db.GetEntropyTrace(run.id));
    ++finished;
    wall += run.wall_seconds.value_or(0);
    const storage::SanetResultRow& r = result.result;
    simulated += r.simulated_s;
    auto [it, inserted] = cells.try_emplace({run.group_size, run.density, run.factor_levels});
    SanetCell& cell = it->second;
    if (inserted) {
      cell.row = summary.add_sanet_groups();
      cell.row->set_robots(run.group_size);
      cell.row->set_help_density(run.density);
      for (const dolsim::v1::FactorLevel& level : spec::ParseFactorLevelsJson(run.factor_levels)) {
        *cell.row->add_factor_levels() = level;
      }
      order.push_back(&cell);
    }
    cell.duration_s = std::max(cell.duration_s, r.simulated_s);
    cell.entropy.push_back(std::move(trace));
    cell.balch.push_back(r.entropy_method == "BALCH_CU");
    cell.lower.push_back(r.lower_bound);
    cell.upper.push_back(r.upper_bound_estimate);
    cell.delivery.push_back(r.delivery_ratio);
    if (r.help_raised > 0) {
      cell.help_served.push_back(static_cast<double>(r.help_served) / r.help_raised);
    }
  }
  for (SanetCell* cell : order) {
    dolsim::v1::SanetGroupSummary& row = *cell->row;
    row.set_runs(static_cast<int32_t>(cell->lower.size()));
    for (const int32_t t : ReportTimes(cell->duration_s)) {
      std::vector<double> values;
      for (size_t i = 0; i < cell->entropy.size(); ++i) {
        const double v = EntropyAt(cell->entropy[i], cell->balch[i], t);
        if (!std::isnan(v)) values.push_back(v);
      }
      if (!values.empty()) (*row.mutable_median_entropy())[t] = Median(values);
    }
    row.set_lower_bound(Median(cell->lower));
    row.set_upper_bound_estimate(Median(cell->upper));
    row.set_delivery_ratio(Median(cell->delivery));
    if (!cell->help_served.empty()) row.set_help_served_ratio(Median(cell->help_served));
  }
  summary.set_runs(finished);
  summary.set_wall_seconds(wall);
  summary.set_simulated_seconds(simulated);
  return summary;
}

}  // namespace

absl::StatusOr<dolsim::v1::ExperimentSummary> SummarizeExperiment(storage::Database& db,
                                                                  int64_t experiment_id) {
  ASSIGN_OR_RETURN(storage::ExperimentRow experiment, db.GetExperiment(experiment_id));
  ASSIGN_OR_RETURN(std::vector<storage::RunRow> runs, db.ListRuns(experiment_id));
  if (experiment.kind == "sanet") return SummarizeSanet(db, experiment, runs);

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
    row.set_median_efficiency(Median(cell->efficiency));
    row.set_median_performance(Median(cell->performance));
    if (!cell->relative.empty()) row.set_median_relative_performance(Median(cell->relative));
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

std::string SummaryToJson(const dolsim::v1::ExperimentSummary& summary) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  // Deterministic serialization sorts map keys (median_entropy by time): the same summary always
  // prints the same text, whatever the map's hash order.
  std::string binary;
  {
    google::protobuf::io::StringOutputStream stream(&binary);
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    summary.SerializeToCodedStream(&coded);
  }
  std::unique_ptr<google::protobuf::util::TypeResolver> resolver(
      google::protobuf::util::NewTypeResolverForDescriptorPool(
          "type.googleapis.com", google::protobuf::DescriptorPool::generated_pool()));
  std::string out;
  (void)google::protobuf::util::BinaryToJsonString(
      resolver.get(), "type.googleapis.com/" + summary.GetDescriptor()->full_name(), binary, &out,
      options);
  return out;
}

}  // namespace dolsim::summary

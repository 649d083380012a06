// The summary of a SANET experiment (Ch. 6): one SanetGroupSummary per (robots, help density,
// factor levels), from the stored results and entropy traces (summary.proto has every field).
#include "sanet/sanet_summary.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "dolsim/common/status_macros.h"
#include "dolsim/spec/factors.h"
#include "task_util.h"

namespace dolsim::tasks {
namespace {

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

}  // namespace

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
      if (!values.empty()) (*row.mutable_median_entropy())[t] = internal::Median(values);
    }
    row.set_lower_bound(internal::Median(cell->lower));
    row.set_upper_bound_estimate(internal::Median(cell->upper));
    row.set_delivery_ratio(internal::Median(cell->delivery));
    if (!cell->help_served.empty()) row.set_help_served_ratio(internal::Median(cell->help_served));
  }
  summary.set_runs(finished);
  summary.set_wall_seconds(wall);
  summary.set_simulated_seconds(simulated);
  return summary;
}

}  // namespace dolsim::tasks

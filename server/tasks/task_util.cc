#include "task_util.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "dolsim/spec/factors.h"

namespace dolsim::tasks::internal {

double Median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

storage::RunRow CommonRunRow(const spec::RunPlan& plan) {
  storage::RunRow r;
  r.run_index = plan.run_index;
  r.factor_levels = spec::FactorLevelsJson(plan.factor_levels);
  r.instance = plan.instance;
  r.run_seed = plan.run_seed;
  r.instance_seed = plan.instance_seed;
  return r;
}

absl::Status SetCommonPlan(const storage::RunRow& row, const dolsim::v1::ExperimentSpec& spec,
                           spec::RunPlan& plan) {
  plan.run_index = row.run_index;
  plan.instance = row.instance;
  plan.instance_seed = row.instance_seed;
  plan.run_seed = row.run_seed;
  if (spec.factors_size() == 0) return absl::OkStatus();
  plan.factor_levels = spec::ParseFactorLevelsJson(row.factor_levels);
  absl::StatusOr<std::vector<int>> indices = spec::LevelIndices(spec, plan.factor_levels);
  if (!indices.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("run ", row.id, ": stored factor levels ",
                                                   row.factor_levels, ": ",
                                                   indices.status().message()));
  }
  plan.factor_level_indices = *std::move(indices);
  return absl::OkStatus();
}

}  // namespace dolsim::tasks::internal

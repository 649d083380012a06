// What the kinds' code shares: the row <-> plan parts and the summaries' median (private to
// server/tasks).
#pragma once

#include <vector>

#include "absl/status/status.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/storage/rows.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::tasks::internal {

// The median of `v` (the mean of the two middle values for an even count); NaN when empty.
double Median(std::vector<double> v);

// The columns every kind stores the same way: run_index, instance, seeds and the factor levels
// (spec.factors, runs.factor_levels).
storage::RunRow CommonRunRow(const spec::RunPlan& plan);
// The plan's run_index, instance and seeds from the row, and its factor levels matched against
// the spec's factors (InvalidArgument naming the run and the stored levels if they do not match).
absl::Status SetCommonPlan(const storage::RunRow& row, const dolsim::v1::ExperimentSpec& spec,
                           spec::RunPlan& plan);

}  // namespace dolsim::tasks::internal

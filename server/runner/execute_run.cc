#include "dolsim/runner/execute_run.h"

#include "dolsim/spec/spec_json.h"

namespace dolsim::runner {

storage::NewExperiment MakeNewExperiment(const dolsim::v1::ExperimentSpec& spec) {
  storage::NewExperiment experiment;
  experiment.name = spec.name();
  experiment.kind = std::string(tasks::TaskFor(spec).name());
  experiment.spec_json = spec::CanonicalSpecJson(spec);
  experiment.seed = spec.seed();
  return experiment;
}

std::vector<storage::RunRow> ToRunRows(const std::vector<spec::RunPlan>& plans) {
  std::vector<storage::RunRow> rows;
  rows.reserve(plans.size());
  for (const spec::RunPlan& p : plans) rows.push_back(tasks::TaskFor(p.kind()).ToRunRow(p));
  return rows;
}

absl::StatusOr<spec::RunPlan> RunPlanFromRow(const storage::RunRow& row,
                                             const dolsim::v1::ExperimentSpec& spec) {
  return tasks::TaskFor(spec).PlanFromRow(row, spec);
}

absl::Status StoreExecutedRun(storage::Database& db, int64_t run_id, const ExecutedRun& run) {
  return tasks::TaskFor(run).Store(db, run_id, run);
}

PreparedRun PrepareRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan) {
  return tasks::TaskFor(spec).Prepare(spec, plan);
}

ExecutedRun ExecutePrepared(const PreparedRun& prepared, const RunControl& control) {
  return tasks::TaskFor(prepared).Execute(prepared, control);
}

}  // namespace dolsim::runner

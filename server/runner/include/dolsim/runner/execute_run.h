// Executing one run of an experiment of either kind, shared by the local runner (`dolsim sim`) and
// the service's workers (dolsimd), so that both store bit-identical outputs for the same spec:
// the spec's expansion as storage rows, a stored run back to its plan, and one run from plan to
// storage rows. Each call dispatches to the run's kind through the Task registry
// (dolsim/tasks/task.h; server/tasks/foraging/, server/tasks/sanet/).
#pragma once

#include <vector>

#include "absl/status/statusor.h"
#include "dolsim/core/run_control.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/storage/database.h"
#include "dolsim/storage/rows.h"
#include "dolsim/tasks/task.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::runner {

// The outputs and engine configs of both kinds (server/tasks: dolsim/tasks/task.h).
using tasks::ExecutedRun;
using tasks::PreparedRun;

// The experiment row of a spec: name, kind (its task's name, "foraging" or "sanet"), canonical
// JSON, seed; no request_id. REQUIRES: ValidateSpec(spec).ok().
storage::NewExperiment MakeNewExperiment(const dolsim::v1::ExperimentSpec& spec);

// The run rows of an expansion (factors, run_index and seeds), in plan order, each by its kind's
// Task::ToRunRow.
std::vector<storage::RunRow> ToRunRows(const std::vector<spec::RunPlan>& plans);

// The plan of a stored run of `spec`'s experiment, by the spec's kind (Task::PlanFromRow): the
// factor values, instance, seeds and factor levels. speed_group and speed_pool_indices are not
// stored and stay empty. InvalidArgument for an unknown factor name or stored levels the spec's
// factors do not have.
absl::StatusOr<spec::RunPlan> RunPlanFromRow(const storage::RunRow& row,
                                             const dolsim::v1::ExperimentSpec& spec);

// Stores a finished run's output with its kind's call (StoreRunOutput or StoreSanetRunOutput),
// one transaction that also marks it SUCCEEDED.
absl::Status StoreExecutedRun(storage::Database& db, int64_t run_id, const ExecutedRun& run);

// One run's engine config by the spec's kind (Task::Prepare). REQUIRES: ValidateSpec(spec).ok(),
// plan from ExpandRuns(spec) or RunPlanFromRow of one of its runs.
PreparedRun PrepareRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan);
// Runs a prepared run in the calling thread (Task::Execute of its kind). REQUIRES: the calling
// thread has called ode::ThreadInit() (after ode::GlobalInit() once per process).
ExecutedRun ExecutePrepared(const PreparedRun& prepared, const RunControl& control = {});

}  // namespace dolsim::runner

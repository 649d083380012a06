// Executing one run of a prey-retrieval experiment, shared by the local runner (`dolsim sim`) and
// the service's workers (dolsimd), so that both store bit-identical outputs for the same spec:
// the spec's expansion as storage rows, a stored run back to its plan, and one run from plan to
// storage::RunOutput (ToForagingRunConfig -> RunForaging -> a collecting sink).
#pragma once

#include <vector>

#include "absl/status/statusor.h"
#include "dolsim/engine/foraging_run.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/storage/rows.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::runner {

// The experiment row of a spec: name, kind "foraging", canonical JSON, seed; no request_id.
// REQUIRES: ValidateSpec(spec).ok() and spec.has_foraging().
storage::NewExperiment MakeNewExperiment(const dolsim::v1::ExperimentSpec& spec);

// The run rows of an expansion (factors, run_index and seeds), in plan order.
std::vector<storage::RunRow> ToRunRows(const std::vector<spec::RunPlan>& plans);

// The plan of a stored run: the factor values and seeds ToForagingRunConfig reads (robot,
// physics, policy, group size, density, speed factors, instance and seeds). speed_group and
// speed_pool_indices are not stored and stay empty. InvalidArgument for an unknown factor name.
absl::StatusOr<spec::RunPlan> RunPlanFromRow(const storage::RunRow& row);

// What one run produced; `cancelled` when control.cancel stopped it before the end (the output
// is then partial and must not be stored).
struct ExecutedRun {
  storage::RunOutput output;
  bool cancelled = false;
};

// Runs one simulation in the calling thread and collects its outputs as storage rows.
// REQUIRES: ValidateSpec(spec).ok(), spec.has_foraging(), plan from ExpandRuns(spec) or
// RunPlanFromRow of one of its runs, and the calling thread has called
// foraging::EngineThreadInit() (after foraging::EngineGlobalInit() once per process).
ExecutedRun ExecuteForagingRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan,
                               const foraging::RunControl& control = {});

}  // namespace dolsim::runner

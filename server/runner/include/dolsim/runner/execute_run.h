// Executing one run of an experiment of either kind, shared by the local runner (`dolsim sim`) and
// the service's workers (dolsimd), so that both store bit-identical outputs for the same spec:
// the spec's expansion as storage rows, a stored run back to its plan, and one run from plan to
// storage rows: prey retrieval (ToForagingRunConfig -> RunForaging -> a collecting sink ->
// storage::RunOutput) or SANET (ToSanetRunConfig -> RunSanet -> a collecting SanetSink ->
// storage::SanetRunOutput). ExecuteRun dispatches on the spec's kind.
#pragma once

#include <optional>
#include <variant>
#include <vector>

#include "absl/status/statusor.h"
#include "dolsim/foraging/foraging_run.h"
#include "dolsim/core/run_control.h"
#include "dolsim/sanet/sanet_config.h"
#include "dolsim/storage/database.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/storage/rows.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::runner {

// The experiment row of a spec: name, kind ("foraging" or "sanet"), canonical JSON, seed; no
// request_id. REQUIRES: ValidateSpec(spec).ok().
storage::NewExperiment MakeNewExperiment(const dolsim::v1::ExperimentSpec& spec);

// The run rows of an expansion (factors, run_index and seeds), in plan order. SANET plans store
// robots as group_size and the help density as density (storage/rows.h).
std::vector<storage::RunRow> ToRunRows(const std::vector<spec::RunPlan>& plans);

// The plan of a stored run: the factor values and seeds ToForagingRunConfig reads (robot,
// physics, policy, group size, density, speed factors, instance and seeds). speed_group and
// speed_pool_indices are not stored and stay empty. InvalidArgument for an unknown factor name.
absl::StatusOr<spec::RunPlan> RunPlanFromRow(const storage::RunRow& row);
// The same for a run of `spec`'s experiment, of either kind: for SANET the robots, help density,
// instance and seeds.
absl::StatusOr<spec::RunPlan> RunPlanFromRow(const storage::RunRow& row,
                                             const dolsim::v1::ExperimentSpec& spec);

// What one run produced; `cancelled` when control.cancel stopped it before the end (the output
// is then partial and must not be stored). A SANET run fills `sanet` (and leaves `output` empty);
// simulated_s() is the time reached by either.
struct ExecutedRun {
  storage::RunOutput output;
  std::optional<storage::SanetRunOutput> sanet;
  bool cancelled = false;
  double simulated_s() const {
    return sanet.has_value() ? sanet->result.simulated_s : output.result.simulated_s;
  }
  double wall_seconds() const {
    return sanet.has_value() ? sanet->wall_seconds : output.wall_seconds;
  }
};

// Stores a finished run's output with the call of its kind (StoreRunOutput or
// StoreSanetRunOutput), one transaction that also marks it SUCCEEDED.
absl::Status StoreExecutedRun(storage::Database& db, int64_t run_id, const ExecutedRun& run);

// Runs one simulation in the calling thread and collects its outputs as storage rows.
// REQUIRES: ValidateSpec(spec).ok(), spec.has_foraging(), plan from ExpandRuns(spec) or
// RunPlanFromRow of one of its runs, and the calling thread has called
// ode::ThreadInit() (after ode::GlobalInit() once per process).
ExecutedRun ExecuteForagingRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan,
                               const foraging::RunControl& control = {});

// One SANET run (RunSanet) collected as storage::SanetRunOutput in ExecutedRun::sanet. Same
// REQUIRES, with spec.has_sanet().
ExecutedRun ExecuteSanetRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan,
                            const RunControl& control = {});

// One run's engine config, computed from the spec (protobuf) before the run executes: the
// execution itself then touches neither protobuf nor storage, so it can run in a forked process
// (isolated_run.h).
struct PreparedRun {
  std::variant<foraging::ForagingRunConfig, sanet::SanetRunConfig> config;
};
// REQUIRES: as ExecuteRun.
PreparedRun PrepareRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan);
// Runs a prepared run in the calling thread (same REQUIRES on the engine's thread set-up).
ExecutedRun ExecutePrepared(const PreparedRun& prepared, const RunControl& control = {});

// ExecuteForagingRun or ExecuteSanetRun by the spec's kind.
ExecutedRun ExecuteRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan,
                       const RunControl& control = {});

}  // namespace dolsim::runner

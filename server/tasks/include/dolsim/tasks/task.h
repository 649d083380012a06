// The Task seam (issue 11 item 1): what the server does with a run of one kind of task, behind one
// interface, so that a kind's code lives in its own folder (server/tasks/foraging/,
// server/tasks/sanet/) and the layers above dispatch through one table (TaskFor) instead of
// asking the spec which kind it is.
//
// A kind provides, for one run: its storage row from its plan and back (the factors it stores),
// its engine config from the spec and the plan (the adapter), the execution with a sink that
// collects the engine's traces as storage rows, the output of a run cancelled midway, and the
// call that stores a finished run; and what the services answer about its stored runs (their
// factors, results and summaries). Validation and expansion are the kind's model (model.h, no
// engine link), which Task::model() names; the trace query bodies are still in server/service
// (docs/architecture.md, "The Task seam", says what moves next).
//
// The outputs of the kinds are one variant (ExecutedRun::output), and so are their engine
// configs (PreparedRun::config): code that needs the kind's rows visits the variant, code that
// does not (the queue, the workers' transport, isolation) carries it as it is.
#pragma once

#include <cstdint>
#include <span>
#include <string_view>
#include <variant>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "dolsim/core/run_control.h"
#include "dolsim/foraging/foraging_config.h"
#include "dolsim/sanet/sanet_config.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/storage/database.h"
#include "dolsim/storage/rows.h"
#include "dolsim/tasks/model.h"
#include "dolsim/v1/service.pb.h"
#include "dolsim/v1/spec.pb.h"
#include "dolsim/v1/summary.pb.h"

namespace dolsim::tasks {

// One run's engine config, computed from the spec (protobuf) before the run executes: the
// execution itself then touches neither protobuf nor storage, so it can run in a forked process
// (runner/isolated_run.h). The alternative is the kind's.
struct PreparedRun {
  std::variant<foraging::ForagingRunConfig, sanet::SanetRunConfig> config;
};

// What one run produced, as the storage rows of its kind; `cancelled` when control.cancel
// stopped it before the end (the output is then partial and must not be stored; only its
// simulated_s() is kept). Default: an empty foraging output.
struct ExecutedRun {
  std::variant<storage::RunOutput, storage::SanetRunOutput> output;
  bool cancelled = false;

  spec::RunKind kind() const {
    return std::holds_alternative<storage::SanetRunOutput>(output) ? spec::RunKind::kSanet
                                                                   : spec::RunKind::kForaging;
  }
  // The kind's output. REQUIRES: kind() is that kind.
  storage::RunOutput& foraging() { return std::get<storage::RunOutput>(output); }
  const storage::RunOutput& foraging() const { return std::get<storage::RunOutput>(output); }
  storage::SanetRunOutput& sanet() { return std::get<storage::SanetRunOutput>(output); }
  const storage::SanetRunOutput& sanet() const {
    return std::get<storage::SanetRunOutput>(output);
  }
  // The simulated time reached and the wall-clock time of the simulation, whatever the kind.
  double simulated_s() const {
    return std::visit([](const auto& o) { return o.result.simulated_s; }, output);
  }
  double wall_seconds() const {
    return std::visit([](const auto& o) { return o.wall_seconds; }, output);
  }
};

class Task {
 public:
  virtual ~Task() = default;

  virtual spec::RunKind kind() const = 0;
  // The name stored with the experiment (experiments.kind): "foraging" or "sanet".
  virtual std::string_view name() const = 0;
  // The kind's model: its validation and expansion (model.h).
  const TaskModel& model() const { return ModelFor(kind()); }

  // The storage row of a planned run: its factors (the kind's columns), run_index, instance,
  // seeds and factor levels.
  virtual storage::RunRow ToRunRow(const spec::RunPlan& plan) const = 0;
  // The plan of a stored run of `spec`'s experiment: what ToRunRow stored, with the factor
  // levels matched against the spec's factors. InvalidArgument for a row this kind cannot have
  // written (an unknown factor name, levels the spec does not have).
  virtual absl::StatusOr<spec::RunPlan> PlanFromRow(
      const storage::RunRow& row, const dolsim::v1::ExperimentSpec& spec) const = 0;

  // The engine's config of one run (the adapter). REQUIRES: ValidateSpec(spec).ok(), the spec
  // is of this kind, plan from ExpandRuns(spec) or PlanFromRow of one of its runs.
  virtual PreparedRun Prepare(const dolsim::v1::ExperimentSpec& spec,
                              const spec::RunPlan& plan) const = 0;
  // Runs the simulation in the calling thread and collects its outputs as storage rows.
  // REQUIRES: `prepared` from this kind's Prepare; the calling thread has called
  // ode::ThreadInit() (after ode::GlobalInit() once per process).
  virtual ExecutedRun Execute(const PreparedRun& prepared, const RunControl& control) const = 0;
  // The output of a run of this kind stopped at `simulated_s` (cancelled, empty rows).
  virtual ExecutedRun Cancelled(double simulated_s) const = 0;

  // Stores a finished run's output in one transaction that also marks it SUCCEEDED.
  // REQUIRES: run.kind() == kind().
  virtual absl::Status Store(storage::Database& db, int64_t run_id,
                             const ExecutedRun& run) const = 0;

  // --- What the services answer about this kind's stored runs (server/service) ---

  // The kind's factors on a Run message (ListRuns): foraging the policy, robot, physics, group
  // size, density and speed factors; SANET the robots and the help density.
  virtual void SetRunFactors(const storage::RunRow& row, dolsim::v1::Run& run) const = 0;
  // The stored result of a SUCCEEDED run (GetRunResult, ListRunResults). NotFound if the run has
  // none of this kind.
  virtual absl::StatusOr<dolsim::v1::RunResult> StoredResult(storage::Database& reader,
                                                             const storage::RunRow& run) const = 0;
  // The experiment's summary, one row per cell of this kind's factors and the factor levels,
  // over its SUCCEEDED runs (summary.proto; `dolsim sim --json`, GetExperimentSummary).
  // REQUIRES: `runs` are the experiment's, in run_index order.
  virtual absl::StatusOr<dolsim::v1::ExperimentSummary> Summarize(
      storage::Database& reader, const storage::ExperimentRow& experiment,
      const std::vector<storage::RunRow>& runs) const = 0;
  // The TraceService calls that read one run of this kind, and the one that reads a cell of its
  // experiments; the names the refusals of the other kinds' calls point to.
  virtual std::span<const std::string_view> TraceCalls() const = 0;
  virtual std::string_view DistributionCall() const = 0;
  // How refusals name the kind: as a noun ("prey retrieval", "SANET") and before "runs"
  // ("prey-retrieval", "SANET").
  virtual std::string_view Title() const = 0;
  virtual std::string_view RunsAdjective() const = 0;
};

// The registry: every kind, in spec::RunKind order (one table, server/tasks/registry.cc).
std::span<const Task* const> AllTasks();
// The kind of a spec (its `kind` oneof). REQUIRES: the spec has a kind (ValidateSpec).
const Task& TaskFor(const dolsim::v1::ExperimentSpec& spec);
const Task& TaskFor(spec::RunKind kind);
// The kind of a stored run's output or config.
inline const Task& TaskFor(const ExecutedRun& run) { return TaskFor(run.kind()); }
const Task& TaskFor(const PreparedRun& prepared);
// By stored name; nullptr for a name no kind has.
const Task* FindTask(std::string_view name);
// By stored name; Unimplemented naming the kind for a name no kind has (a row this server's
// kinds did not write).
absl::StatusOr<const Task*> TaskNamed(std::string_view name);

// The summary of a stored experiment by its kind (Task::Summarize): in order of first appearance
// in run_index order; wall_seconds is the sum of the runs' wall times (callers may overwrite it).
// NotFound for an unknown experiment, Unimplemented for a kind this server does not have.
absl::StatusOr<dolsim::v1::ExperimentSummary> SummarizeExperiment(storage::Database& reader,
                                                                  int64_t experiment_id);

// The kind whose runs `call` reads (one of its TraceCalls or its DistributionCall); nullptr if
// none.
const Task* TaskServing(std::string_view call);

// OK if `call` (a run-level TraceService call) reads runs of `run_kind`; else InvalidArgument
// naming run_id, the run's kind, the kind the call serves and the run's kind's calls.
absl::Status RequireTraceCall(const Task& run_kind, int64_t run_id, std::string_view call);
// OK if `call` (a cell-level distribution call) reads experiments of `kind`; else
// InvalidArgument naming experiment_id, its kind, the kind the call serves and the kind's call.
absl::Status RequireDistributionCall(const Task& kind, int64_t experiment_id,
                                     std::string_view call);

}  // namespace dolsim::tasks

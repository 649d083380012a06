// The model-only part of the Task seam (issue 11 item 1): what a kind of task knows of its spec
// without running anything. Its validation, its expansion into run plans and its runs' duration,
// each in the kind's folder (server/tasks/<kind>/<kind>_model.cc, library
// dolsim_task_<kind>_model), listed in one table (models.cc, dolsim_task_models).
//
// These libraries link the engine's *_model libraries and server/spec's core, never ODE, gRPC or
// storage: dolsim_spec's whole-spec calls (ValidateSpec, ExpandRuns, RunDurationS) and the CLI's
// validation dispatch through them. The run part of a kind (tasks::Task, task.h) links the
// simulations and storage, and names its model (Task::model()).
#pragma once

#include <span>
#include <string_view>
#include <vector>

#include "dolsim/spec/checks.h"
#include "dolsim/spec/plan.h"
#include "dolsim/v1/spec.pb.h"
#include "google/protobuf/message.h"

namespace dolsim::tasks {

class TaskModel {
 public:
  virtual ~TaskModel() = default;

  virtual spec::RunKind kind() const = 0;
  // The name stored with the experiment (experiments.kind) and of the spec's oneof field:
  // "foraging" or "sanet".
  virtual std::string_view name() const = 0;
  // The ExperimentSpec.kind case of this kind's specs.
  virtual dolsim::v1::ExperimentSpec::KindCase spec_case() const = 0;
  // The kind's message of `spec` (spec.foraging(), spec.sanet()), where factor paths point.
  virtual const google::protobuf::Message& KindMessage(
      const dolsim::v1::ExperimentSpec& spec) const = 0;

  // Appends every problem of the kind's part of `spec` to `errors`, each naming the field path
  // in JSON spelling, the value and what is allowed (validate.h has the wording). The factors,
  // if any, are applied already; `factor_cells` (1 without factors) multiplies the runs counted
  // against kMaxRuns. REQUIRES: spec.kind_case() == spec_case().
  virtual void Validate(spec::Errors& errors, const dolsim::v1::ExperimentSpec& spec,
                        double factor_cells) const = 0;

  // Appends the runs of `spec` to `runs`: the kind's built-in factors as nested loops, then the
  // factor-level cells, then instances 0..instances-1 innermost, run_index counting on from
  // runs.size() (run_plan.h has each kind's order and seeds).
  // REQUIRES: ValidateSpec(spec).ok(), spec.kind_case() == spec_case(), instances >= 1, `cells`
  // from spec::LevelCells(spec).
  virtual void Expand(const dolsim::v1::ExperimentSpec& spec, int instances,
                      std::span<const spec::LevelCell> cells,
                      std::vector<spec::RunPlan>& runs) const = 0;

  // The simulated duration of each run (s). REQUIRES: spec.kind_case() == spec_case().
  virtual double RunDurationS(const dolsim::v1::ExperimentSpec& spec) const = 0;

  // The work of one run per simulated second, relative to the other runs of the experiment (the
  // ETA from throughput, service/work_eta.h): per_run + per_robot x the run's robots.
  struct WorkWeights {
    double per_run = 0;
    double per_robot = 1;
  };
  virtual WorkWeights WorkPerSimulatedSecond(const dolsim::v1::ExperimentSpec& spec) const = 0;
};

// Every kind's model, in spec::RunKind order (one table, server/tasks/models.cc).
std::span<const TaskModel* const> AllModels();
const TaskModel& ModelFor(spec::RunKind kind);
// The kind of a spec (its `kind` oneof); a spec without a kind counts as the first (foraging),
// as before the seam.
const TaskModel& ModelFor(const dolsim::v1::ExperimentSpec& spec);
// By stored name; nullptr for a name no kind has.
const TaskModel* FindModel(std::string_view name);

}  // namespace dolsim::tasks

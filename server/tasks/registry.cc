// The one table of task kinds' run parts. A new kind adds its folder (server/tasks/<kind>/), a
// spec::RunKind, its oneof case in ExperimentSpec, one line here and one in models.cc.
#include <array>
#include <cassert>

#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/common/strings.h"
#include "dolsim/tasks/model.h"
#include "dolsim/tasks/task.h"
#include "foraging/foraging_task.h"
#include "sanet/sanet_task.h"

namespace dolsim::tasks {
namespace {

// In spec::RunKind order (the models' table, models.cc, has the same order and the
// ExperimentSpec.kind case of each).
constexpr const Task& (*kTasks[])() = {&ForagingTask, &SanetTask};

const Task* const* Table() {
  static const auto table = [] {
    std::array<const Task*, std::size(kTasks)> t{};
    for (size_t i = 0; i < t.size(); ++i) t[i] = &kTasks[i]();
    return t;
  }();
  return table.data();
}

}  // namespace

std::span<const Task* const> AllTasks() { return {Table(), std::size(kTasks)}; }

const Task& TaskFor(spec::RunKind kind) {
  for (const Task* t : AllTasks()) {
    if (t->kind() == kind) return *t;
  }
  assert(false && "a spec::RunKind without a task");
  return *AllTasks()[0];
}

const Task& TaskFor(const dolsim::v1::ExperimentSpec& spec) {
  // The spec's kind by its model (a spec without a kind counts as foraging, as before the seam).
  return TaskFor(ModelFor(spec).kind());
}

const Task& TaskFor(const PreparedRun& prepared) {
  return std::holds_alternative<sanet::SanetRunConfig>(prepared.config)
             ? TaskFor(spec::RunKind::kSanet)
             : TaskFor(spec::RunKind::kForaging);
}

const Task* FindTask(std::string_view name) {
  for (const Task* t : AllTasks()) {
    if (t->name() == name) return t;
  }
  return nullptr;
}

absl::StatusOr<const Task*> TaskNamed(std::string_view name) {
  if (const Task* t = FindTask(name)) return t;
  return absl::UnimplementedError(
      absl::StrCat("experiment kind '", ToAbsl(name), "' does not run on this server"));
}

namespace {

// The kind whose runs `call` reads (by TraceCalls or DistributionCall); nullptr if none.
const Task* ServingTask(std::string_view call, bool distribution) {
  for (const Task* t : AllTasks()) {
    if (distribution) {
      if (t->DistributionCall() == call) return t;
      continue;
    }
    for (std::string_view c : t->TraceCalls()) {
      if (c == call) return t;
    }
  }
  return nullptr;
}

}  // namespace

absl::StatusOr<dolsim::v1::ExperimentSummary> SummarizeExperiment(storage::Database& reader,
                                                                  int64_t experiment_id) {
  ASSIGN_OR_RETURN(storage::ExperimentRow experiment, reader.GetExperiment(experiment_id));
  ASSIGN_OR_RETURN(std::vector<storage::RunRow> runs, reader.ListRuns(experiment_id));
  ASSIGN_OR_RETURN(const Task* kind, TaskNamed(experiment.kind));
  return kind->Summarize(reader, experiment, runs);
}

const Task* TaskServing(std::string_view call) {
  const Task* t = ServingTask(call, false);
  return t != nullptr ? t : ServingTask(call, true);
}

absl::Status RequireTraceCall(const Task& run_kind, int64_t run_id, std::string_view call) {
  const Task* serving = ServingTask(call, false);
  if (serving == &run_kind) return absl::OkStatus();
  std::string calls;
  for (std::string_view c : run_kind.TraceCalls()) {
    absl::StrAppend(&calls, calls.empty() ? "" : ", ", ToAbsl(c));
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "run_id: run ", run_id, " is a ", ToAbsl(run_kind.name()), " run; ", ToAbsl(call),
      " serves ", serving != nullptr ? ToAbsl(serving->RunsAdjective()) : "other",
      " runs (for ", ToAbsl(run_kind.Title()), " use ", calls, ")"));
}

absl::Status RequireDistributionCall(const Task& kind, int64_t experiment_id,
                                     std::string_view call) {
  const Task* serving = ServingTask(call, true);
  if (serving == &kind) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat(
      "experiment_id: experiment ", experiment_id, " is a ", ToAbsl(kind.name()),
      " experiment; ", ToAbsl(call), " serves ",
      serving != nullptr ? ToAbsl(serving->Title()) : "other kinds", " (use ",
      ToAbsl(kind.DistributionCall()), ")"));
}

}  // namespace dolsim::tasks

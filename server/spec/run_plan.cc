// The whole-spec calls of run_plan.h: the spec's kind (the registry of models) expands it and
// knows its runs' duration; the loops are the kind's (server/tasks/<kind>/<kind>_model.cc).
#include "dolsim/spec/run_plan.h"

#include <cassert>

#include "dolsim/tasks/model.h"

namespace dolsim::spec {

double RunDurationS(const dolsim::v1::ExperimentSpec& spec) {
  return tasks::ModelFor(spec).RunDurationS(spec);
}

std::vector<RunPlan> ExpandRuns(const dolsim::v1::ExperimentSpec& spec,
                                std::optional<int> instances_override) {
  const int instances = instances_override.value_or(spec.instances());
  assert(instances >= 1);
  std::vector<RunPlan> runs;
  const std::vector<LevelCell> cells = LevelCells(spec);
  tasks::ModelFor(spec).Expand(spec, instances, cells, runs);
  return runs;
}

}  // namespace dolsim::spec

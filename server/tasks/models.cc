// The one table of the kinds' models (tasks::TaskModel). A new kind adds its folder
// (server/tasks/<kind>/ with <kind>_model.cc and <kind>_task.cc), a spec::RunKind, its oneof case
// in ExperimentSpec, one line here and one in registry.cc.
#include <array>
#include <cassert>
#include <iterator>

#include "dolsim/tasks/model.h"
#include "foraging/foraging_model.h"
#include "sanet/sanet_model.h"

namespace dolsim::tasks {
namespace {

// In spec::RunKind order.
constexpr const TaskModel& (*kModels[])() = {&ForagingModel, &SanetModel};

const TaskModel* const* Table() {
  static const auto table = [] {
    std::array<const TaskModel*, std::size(kModels)> t{};
    for (size_t i = 0; i < t.size(); ++i) t[i] = &kModels[i]();
    return t;
  }();
  return table.data();
}

}  // namespace

std::span<const TaskModel* const> AllModels() { return {Table(), std::size(kModels)}; }

const TaskModel& ModelFor(spec::RunKind kind) {
  for (const TaskModel* m : AllModels()) {
    if (m->kind() == kind) return *m;
  }
  assert(false && "a spec::RunKind without a model");
  return *AllModels()[0];
}

const TaskModel& ModelFor(const dolsim::v1::ExperimentSpec& spec) {
  for (const TaskModel* m : AllModels()) {
    if (m->spec_case() == spec.kind_case()) return *m;
  }
  return *AllModels()[0];
}

const TaskModel* FindModel(std::string_view name) {
  for (const TaskModel* m : AllModels()) {
    if (m->name() == name) return m;
  }
  return nullptr;
}

}  // namespace dolsim::tasks

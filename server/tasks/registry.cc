// The one table of task kinds. A new kind adds its folder (server/tasks/<kind>/), a spec::RunKind,
// its oneof case in ExperimentSpec, and one line here.
#include <array>
#include <cassert>

#include "dolsim/tasks/task.h"
#include "foraging/foraging_task.h"
#include "sanet/sanet_task.h"

namespace dolsim::tasks {
namespace {

// In spec::RunKind order, next to the ExperimentSpec.kind case of each.
struct Entry {
  const Task& (*task)();
  dolsim::v1::ExperimentSpec::KindCase spec_case;
};
constexpr Entry kTasks[] = {
    {&ForagingTask, dolsim::v1::ExperimentSpec::kForaging},
    {&SanetTask, dolsim::v1::ExperimentSpec::kSanet},
};

const Task* const* Table() {
  static const auto table = [] {
    std::array<const Task*, std::size(kTasks)> t{};
    for (size_t i = 0; i < t.size(); ++i) t[i] = &kTasks[i].task();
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
  for (size_t i = 0; i < std::size(kTasks); ++i) {
    if (kTasks[i].spec_case == spec.kind_case()) return *AllTasks()[i];
  }
  return *AllTasks()[0];  // as before the seam: a spec without a kind counts as foraging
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

}  // namespace dolsim::tasks

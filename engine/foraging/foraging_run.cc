#include "dolsim/foraging/foraging_run.h"

#include <algorithm>

#include "foraging/simulation.h"

namespace dolsim::foraging {
namespace {
constexpr size_t kSinkBatch = 4096;

void Flush(ForagingSimulation& sim, RunSink* sink) {
  if (sink != nullptr) {
    if (!sim.pl_changes().empty()) sink->OnPlChanges(sim.pl_changes());
    if (!sim.transitions().empty()) sink->OnStateTransitions(sim.transitions());
  }
  sim.pl_changes().clear();
  sim.transitions().clear();
}
}  // namespace

RunResult RunForaging(const ForagingRunConfig& config, RunSink* sink, const RunControl& control) {
  const ForagingRunConfig cfg = ResolveDefaults(config);
  ForagingSimulation sim(cfg, MakePreySchedule(cfg.instance_seed, cfg.density, cfg.density_changes,
                                               cfg.duration_s, cfg.arena));
  const int64_t ticks = std::llround(cfg.duration_s / cfg.control_step_s);
  sim.set_cancel(control.cancel);
  // Cancel and progress every 256 control cycles, or more often when the cycles have many physics
  // sub-steps: at least every ~1024 physics steps, so a cancel stops any run within a second.
  const int64_t poll_ticks =
      std::clamp<int64_t>(ForagingSimulation::kCancelPollSubsteps / sim.substeps(), 1, 256);
  bool cancelled = false;
  for (int64_t t = 0; t < ticks; ++t) {
    sim.Step();
    if (t % poll_ticks == 0) {
      if (control.cancel != nullptr && control.cancel->load(std::memory_order_relaxed)) {
        cancelled = true;
        break;
      }
      if (control.progress_s != nullptr) {
        control.progress_s->store(sim.time_s(), std::memory_order_relaxed);
      }
      if (sim.pl_changes().size() + sim.transitions().size() > kSinkBatch) Flush(sim, sink);
    }
  }
  Flush(sim, sink);
  RunResult result = sim.Result();
  result.cancelled = cancelled;
  if (control.progress_s != nullptr) control.progress_s->store(sim.time_s());
  return result;
}

}  // namespace dolsim::foraging

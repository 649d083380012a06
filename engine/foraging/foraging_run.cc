#include "dolsim/engine/foraging_run.h"

#include <ode/ode.h>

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

std::string_view ToString(RobotState state) {
  switch (state) {
    case RobotState::kRest: return "REST";
    case RobotState::kSearch: return "SEARCH";
    case RobotState::kRetrieve: return "RETRIEVE";
    case RobotState::kDeposit: return "DEPOSIT";
    case RobotState::kGiveUp: return "GIVE_UP";
  }
  return "?";
}

std::string_view ToString(RobotClass c) {
  switch (c) {
    case RobotClass::kForager: return "FORAGER";
    case RobotClass::kUndecided: return "UNDECIDED";
    case RobotClass::kLoafer: return "LOAFER";
  }
  return "?";
}

RobotClass Classify(PolicyKind kind, double pl, double tl_s, const ClassThresholds& t) {
  if (TimeBased(kind)) {
    if (tl_s <= t.forager_tl_s) return RobotClass::kForager;
    if (tl_s > t.loafer_tl_s) return RobotClass::kLoafer;
    return RobotClass::kUndecided;
  }
  if (pl > t.forager_pl) return RobotClass::kForager;
  if (pl < t.loafer_pl) return RobotClass::kLoafer;
  return RobotClass::kUndecided;
}

bool MostActive(PolicyKind kind, double mean_rest_s, const ClassThresholds& t) {
  if (kind == PolicyKind::kAlliance) {
    return mean_rest_s > t.alliance_most_active_min_s &&
           mean_rest_s <= t.alliance_most_active_max_s;
  }
  return mean_rest_s >= 0 && mean_rest_s <= t.most_active_max_s;
}

void CheckOdeRandomInterposed();  // ode_random.cc

void EngineGlobalInit() {
  static const bool initialised = [] {
    CheckOdeRandomInterposed();
    dInitODE2(0);
    return true;
  }();
  (void)initialised;
}

// Debian's libode has no ODE_EXT_ou: its collision caches are global unless each thread allocates
// its own data (see docs/threading.md for the evidence that this makes parallel worlds safe).
void EngineThreadInit() { dAllocateODEDataForThread(dAllocateMaskAll); }
void EngineThreadCleanup() { dCleanupODEAllDataForThread(); }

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

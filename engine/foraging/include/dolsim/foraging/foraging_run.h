// One prey-retrieval run: the entry point of the foraging engine, its outputs and the sink through
// which traces leave it. The engine knows nothing of storage: the caller implements RunSink.
#pragma once

#include <atomic>
#include <cstdint>
#include <span>
#include <vector>

#include "dolsim/foraging/classes.h"
#include "dolsim/foraging/foraging_config.h"
#include "dolsim/core/run_control.h"

namespace dolsim::foraging {

// A change of a robot's P_l (and T_l for time-based rules; NaN otherwise). The initial value is
// reported at t = 0.
struct PlChange {
  double t_s;
  int32_t robot;
  double pl;
  double tl_s;
};
struct StateTransition {
  double t_s;
  int32_t robot;
  RobotState from;
  RobotState to;
};

struct RobotResult {
  int32_t robot = 0;
  double speed_factor = 1.0;
  int32_t retrieved = 0;    // successes (Deposit -> Rest)
  int32_t failures = 0;     // Search -> GiveUp
  double duty_time_s = 0;   // time not resting
  double final_pl = 0;
  double final_mean_rest_s = 0;
  RobotClass final_class = RobotClass::kUndecided;
};

struct RunResult {
  int32_t prey_appeared = 0;
  int32_t prey_retrieved = 0;
  double group_duty_time_s = 0;  // sum over robots of time not resting (Sec. 4.8)
  double efficiency = 0;         // nu = retrieved / group duty time (Eq. 4.4); 0 if no duty time
  double simulated_s = 0;
  bool cancelled = false;
  std::vector<RobotResult> robots;
};

// Receives traces in batches, between steps, from the thread that runs the simulation.
class RunSink {
 public:
  virtual ~RunSink() = default;
  virtual void OnPlChanges(std::span<const PlChange> changes) = 0;
  virtual void OnStateTransitions(std::span<const StateTransition> transitions) = 0;
};

using dolsim::RunControl;

// Runs one simulation to config.duration_s. REQUIRES: the calling thread has called
// ode::ThreadInit() (dolsim/ode/ode_thread.h). sink may be null.
RunResult RunForaging(const ForagingRunConfig& config, RunSink* sink,
                      const RunControl& control = {});

}  // namespace dolsim::foraging

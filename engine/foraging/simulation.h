// A prey-retrieval simulation: the ODE world, one controller per robot (the state machine of
// Fig. 4.2 with the subsumption behaviours of Table 4.3), its rest policy, and the prey schedule.
// One Step() is one control cycle: sense + control for every robot, then the physics sub-steps
// (ARGoS's fixed sequence). RunForaging drives it to the end of a run; the calibration commands
// drive it with hand-placed prey.
#pragma once

#include <atomic>
#include <memory>
#include <optional>
#include <vector>

#include "dolsim/foraging/foraging_run.h"
#include "dolsim/foraging/prey_schedule.h"
#include "dolsim/core/random.h"
#include "dolsim/foraging/rest_policy.h"
#include "foraging/neighbour_grid.h"
#include "foraging/world.h"

namespace dolsim::foraging {

// What a robot's sensors report in one control cycle (Tables 4.1, 4.2), noise included.
struct Percept {
  bool in_nest = false;
  double nest_bearing = 0;      // direction of the light, relative to the heading (rad)
  int prey_seen = -1;           // nearest prey perceived (camera / front light sensor)
  double prey_bearing = 0;
  int prey_in_gripper = -1;     // prey within G_T in front of the gripper
  bool object_front = false;    // IR ring (s-bot) or bumper (MindS-bot), excluding the gripped prey
  bool object_back = false;
};

// The configuration with fidelity defaults resolved (physics step).
ForagingRunConfig ResolveDefaults(const ForagingRunConfig& config);

class ForagingSimulation {
 public:
  // schedule: prey appearances to play (may be empty). config must be resolved (ResolveDefaults).
  ForagingSimulation(const ForagingRunConfig& config, std::vector<PreyAppearance> schedule);

  // One control cycle. With a cancel flag set (set_cancel), the physics sub-steps stop early once
  // it reads true (a relaxed load every kCancelPollSubsteps sub-steps): the run is then abandoned.
  void Step();
  void set_cancel(const std::atomic<bool>* cancel) { cancel_ = cancel; }
  bool cancelled() const { return cancel_ != nullptr && cancel_->load(std::memory_order_relaxed); }
  int substeps() const { return substeps_; }
  static constexpr int kCancelPollSubsteps = 1024;
  double time_s() const { return static_cast<double>(tick_) * cfg_.control_step_s; }
  int64_t tick() const { return tick_; }

  // Hooks for calibration and tests.
  ForagingWorld& world() { return world_; }
  int AddPrey(double x, double y);
  // Rest -> Search now, regardless of the policy; explore_heading replaces the random initial
  // direction of Explore when given.
  void StartSearch(int robot, std::optional<double> explore_heading = std::nullopt);
  RobotState state(int robot) const { return agents_[robot].state; }
  double last_found_s(int robot) const { return agents_[robot].last_found_s; }
  double last_success_s(int robot) const { return agents_[robot].last_success_s; }
  const RestPolicy& policy(int robot) const { return *agents_[robot].policy; }
  Percept Sense(int robot);

  // Results so far. Traces accumulate until TakeTraces().
  RunResult Result() const;
  std::vector<PlChange>& pl_changes() { return pl_changes_; }
  std::vector<StateTransition>& transitions() { return transitions_; }

 private:
  enum class Manoeuvre : uint8_t { kNone, kBackoff, kTurn, kForward, kScan };
  struct Agent {
    RobotState state = RobotState::kRest;
    std::unique_ptr<RestPolicy> policy;
    Rng rng{0};
    double speed_factor = 1.0;
    int64_t rest_ticks = 0;
    int64_t search_start_tick = 0;
    double last_found_s = -1;     // search time of the last found prey (for ALLIANCE)
    double last_success_s = -1;   // simulated time of the last deposit
    bool gripper_closed = false;
    int grip_target = -1;
    int64_t grip_timer = 0;
    int64_t deposit_timer = 0;
    double settle_target_m = -1;  // >= 0: in the nest, backing to a rest point this far from the lamp
    int64_t settle_ticks = 0;
    Manoeuvre man = Manoeuvre::kNone;
    int64_t man_ticks = 0;
    double man_turn_rate = 0;     // rad/s while turning
    double explore_heading = 0;
    int64_t duty_ticks = 0;
    int retrieved = 0;
    int failures = 0;
    double last_pl = -1, last_tl = -1;
  };

  void Control(int i);
  void ControlAndCount(int i);
  void Transition(int i, RobotState to);
  void RecordPl(int i);
  std::vector<Pose2> StartPoses() const;
  void Park(int i);
  void Drive(int i, double v, double w);  // forward speed (m/s), turn rate (rad/s), noisy
  void TurnTowards(int i, double bearing_error, double forward);
  void StartAvoid(int i, const Percept& p);
  void StartForward(int i);
  bool RunManoeuvre(int i, const Percept& p);
  void SearchNest(int i, const Percept& p);
  void BeginSettle(int i);
  bool Settle(int i, const Percept& p);
  double MaxSpeed(int i) const { return cfg_.robot.max_speed_mps * agents_[i].speed_factor; }
  int64_t Ticks(double seconds) const;

  // Sense's proximity scan over the other robots through a grid of their positions, built once
  // per control cycle (positions do not change during it): O(G) a cycle instead of O(G^2)
  // (issue 14, large groups). The candidates come in increasing robot index, as the plain loop
  // visits them, so the noise draws and every result are the same bit for bit. Sense called
  // outside Step (calibration, tests) takes the plain loop.
  NeighbourGrid grid_;
  bool grid_ready_ = false;
  std::vector<int> candidates_;
  void BuildNeighbourGrid();

  ForagingRunConfig cfg_;
  ForagingWorld world_;
  std::vector<Agent> agents_;
  std::vector<PreyAppearance> schedule_;
  size_t next_prey_ = 0;
  int64_t tick_ = 0;
  int64_t ticks_per_second_;
  int substeps_;
  const std::atomic<bool>* cancel_ = nullptr;
  int prey_appeared_ = 0;
  int prey_retrieved_ = 0;
  std::vector<PlChange> pl_changes_;
  std::vector<StateTransition> transitions_;
};

}  // namespace dolsim::foraging

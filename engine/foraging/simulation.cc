#include "foraging/simulation.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

namespace dolsim::foraging {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTwoPi = 2 * kPi;
constexpr double kHeadingGain = 3.0;       // rad/s per rad of heading error
constexpr double kAlignTolerance = 0.35;   // rad: turn on the spot above this error
constexpr uint64_t kRobotStreamBase = 0x524F424F54000000ull;  // "ROBOT"

// Sense considers the robots whose edge is within the proximity range and this margin (the noise
// of a reading may bring them in range).
constexpr double kProximityMarginM = 0.05;

double Wrap(double a) {
  a = std::fmod(a + kPi, kTwoPi);
  if (a < 0) a += kTwoPi;
  return a - kPi;
}

}  // namespace

ForagingRunConfig ResolveDefaults(const ForagingRunConfig& config) {
  ForagingRunConfig c = config;
  if (c.physics_step_s <= 0) c.physics_step_s = DefaultPhysicsStepS(c.fidelity);
  if (c.policy.alliance.min_delay_s <= 0) {
    c.policy.alliance.min_delay_s = DefaultAllianceMinDelayS(c.robot.kind);
  }
  if (static_cast<int>(c.speed_factors.size()) != c.group_size) {
    c.speed_factors.assign(static_cast<size_t>(c.group_size), 1.0);
  }
  return c;
}

ForagingSimulation::ForagingSimulation(const ForagingRunConfig& config,
                                       std::vector<PreyAppearance> schedule)
    : cfg_(config), world_(cfg_), schedule_(std::move(schedule)) {
  assert(cfg_.physics_step_s > 0);
  ticks_per_second_ = std::llround(1.0 / cfg_.control_step_s);
  substeps_ = std::max(1, static_cast<int>(std::lround(cfg_.control_step_s / cfg_.physics_step_s)));
  agents_.resize(static_cast<size_t>(cfg_.group_size));
  const std::vector<Pose2> start = StartPoses();
  for (int i = 0; i < cfg_.group_size; ++i) {
    Agent& a = agents_[i];
    a.policy = MakeRestPolicy(cfg_.policy, cfg_.robot.search_timeout_s);
    a.rng = Rng::Stream(cfg_.run_seed, kRobotStreamBase + static_cast<uint64_t>(i));
    a.speed_factor = cfg_.speed_factors[static_cast<size_t>(i)];
    world_.PlaceRobot(i, start[i].x, start[i].y, start[i].heading);
    Park(i);
    a.policy->OnEnterRest();
    RecordPl(i);
  }
}

// Robots start resting in the nest, around the lamp, facing outward (Fig. 4.2). Out of the
// world they share one ring at 0.6 N_T. As bodies they must not overlap: rings 0.6 N_T, then
// alternately further in and out by one robot width, each holding what fits on it.
std::vector<Pose2> ForagingSimulation::StartPoses() const {
  const int g = cfg_.group_size;
  const double ring = 0.6 * cfg_.arena.nest_radius_m;
  std::vector<Pose2> poses;
  poses.reserve(static_cast<size_t>(g));
  if (!cfg_.arena.resting_robots_in_world) {
    for (int i = 0; i < g; ++i) {
      const double ang = kTwoPi * i / g;
      poses.push_back(Pose2{ring * std::cos(ang), ring * std::sin(ang), ang});
    }
    return poses;
  }
  const double radius = cfg_.robot.kind == RobotKind::kMindSBot
                           ? std::hypot(cfg_.robot.body_radius_m, 0.8 * cfg_.robot.body_radius_m)
                           : cfg_.robot.body_radius_m;  // the MindS-bot is a box
  const double pitch = 2.2 * radius;  // centre to centre, 10 % clearance
  for (int k = 0; static_cast<int>(poses.size()) < g; ++k) {
    // k = 0, 1, 2, 3, ...: offsets 0, -1, +1, -2, +2, ... pitches from the first ring.
    const int step = (k + 1) / 2 * (k % 2 == 1 ? -1 : 1);
    const double r = ring + step * pitch;
    if (r < pitch / 2) continue;  // too close to the lamp for a ring (the next one is outward)
    const int fits = static_cast<int>(std::floor(kTwoPi * r / pitch));
    const int n = std::min(fits, g - static_cast<int>(poses.size()));
    for (int j = 0; j < n; ++j) {
      const double ang = kTwoPi * j / n + (k % 2) * kPi / std::max(1, n);
      poses.push_back(Pose2{r * std::cos(ang), r * std::sin(ang), ang});
    }
  }
  return poses;
}

// A robot starting its rest: out of the world, or braked where it stands.
void ForagingSimulation::Park(int i) {
  if (cfg_.arena.resting_robots_in_world) {
    world_.SetWheelSpeeds(i, 0, 0);
  } else {
    world_.SetRobotEnabled(i, false);
  }
}

int64_t ForagingSimulation::Ticks(double seconds) const {
  return std::max<int64_t>(1, std::llround(seconds / cfg_.control_step_s));
}

int ForagingSimulation::AddPrey(double x, double y) {
  ++prey_appeared_;
  return world_.AddPrey(x, y);
}

void ForagingSimulation::RecordPl(int i) {
  Agent& a = agents_[i];
  const double pl = a.policy->Pl();
  const double tl = a.policy->TimeBased() ? a.policy->MeanRestS()
                                          : std::numeric_limits<double>::quiet_NaN();
  const bool tl_changed = a.policy->TimeBased() && tl != a.last_tl;
  if (pl == a.last_pl && !tl_changed) return;
  a.last_pl = pl;
  a.last_tl = tl;
  pl_changes_.push_back(PlChange{time_s(), i, pl, tl});
}

void ForagingSimulation::Transition(int i, RobotState to) {
  Agent& a = agents_[i];
  transitions_.push_back(StateTransition{time_s(), i, a.state, to});
  a.state = to;
  a.man = Manoeuvre::kNone;
  a.man_ticks = 0;
  a.settle_target_m = -1;
  a.settle_ticks = 0;
  if (to == RobotState::kRest) {
    Park(i);
    a.rest_ticks = 0;
    a.policy->OnEnterRest();
  } else if (to == RobotState::kSearch) {
    world_.SetRobotEnabled(i, true);
    a.search_start_tick = tick_;
    a.gripper_closed = false;
    a.grip_timer = 0;
    // Explore starts in a random direction away from the nest (Sec. 4.5.2).
    const Pose2 pose = world_.RobotPose(i);
    const double outward = std::atan2(pose.y, pose.x);
    a.explore_heading = Wrap(outward + a.rng.Uniform(-kPi / 2, kPi / 2));
  }
}

void ForagingSimulation::StartSearch(int robot, std::optional<double> explore_heading) {
  if (agents_[robot].state == RobotState::kRest) Transition(robot, RobotState::kSearch);
  if (explore_heading) agents_[robot].explore_heading = *explore_heading;
}

Percept ForagingSimulation::Sense(int i) {
  Agent& a = agents_[i];
  const RobotModel& m = cfg_.robot;
  const ArenaParams& arena = cfg_.arena;
  const Pose2 pose = world_.RobotPose(i);
  Percept p;
  // Light: distance to the lamp with relative noise; bearing of the light gradient.
  const double lamp = std::hypot(pose.x, pose.y);
  p.in_nest = lamp * (1 + a.rng.Normal(0, m.light_noise_rel_sd)) < arena.nest_radius_m;
  p.nest_bearing = Wrap(std::atan2(-pose.y, -pose.x) - pose.heading +
                        a.rng.Normal(0, m.bearing_noise_sd_rad));
  // Prey: nearest free prey within the sensing range and angle; the gripper test is exact
  // (a contact / short-range reading).
  double best_seen = std::numeric_limits<double>::infinity();
  double best_grip = std::numeric_limits<double>::infinity();
  const int held = world_.HeldPrey(i);
  for (int k = 0; k < world_.prey_slots(); ++k) {
    if (!world_.PreyActive(k) || world_.PreyHeldBy(k) >= 0) continue;
    double px, py;
    world_.PreyPosition(k, &px, &py);
    const double dx = px - pose.x, dy = py - pose.y;
    const double centre = std::hypot(dx, dy);
    const double edge = centre - m.body_radius_m - arena.prey_radius_m;
    if (edge > m.prey_sense_range_m + 0.1) continue;
    const double bearing = Wrap(std::atan2(dy, dx) - pose.heading);
    if (edge <= m.grip_distance_m && std::abs(bearing) <= m.grip_half_angle_rad &&
        edge < best_grip) {
      best_grip = edge;
      p.prey_in_gripper = k;
    }
    const double sensed = edge + a.rng.Normal(0, m.range_noise_sd_m);
    if (sensed <= m.prey_sense_range_m && std::abs(bearing) <= m.prey_sense_half_angle_rad &&
        edge < best_seen) {
      best_seen = edge;
      p.prey_seen = k;
      p.prey_bearing = bearing + a.rng.Normal(0, m.bearing_noise_sd_rad);
    }
  }
  if (held >= 0) p.prey_in_gripper = held;
  // Obstacles.
  if (m.obstacles_by_contact) {
    p.object_front = world_.BumpFront(i) && p.prey_in_gripper < 0;
    // The back bumper shares the front light sensor's input (Sec. 3.1.3): not read in Search.
    p.object_back = world_.BumpBack(i) && (m.back_bumper_in_search || a.state != RobotState::kSearch);
  } else {
    auto classify = [&](double edge, double bearing) {
      if (edge + a.rng.Normal(0, m.range_noise_sd_m) > m.proximity_range_m) return;
      if (std::abs(bearing) <= m.proximity_front_half_angle_rad) {
        p.object_front = true;
      } else if (m.proximity_back_half_angle_rad <= 0 ||
                 std::abs(bearing) >= kPi - m.proximity_back_half_angle_rad) {
        p.object_back = true;
      }
    };
    // Centre distances beyond `reach` are out of range whatever the noise; the 1e-6 slack keeps
    // the squared test from skipping a robot the exact test below would keep.
    const double reach = m.proximity_range_m + kProximityMarginM + 2 * m.body_radius_m;
    const double reach2 = reach * reach * (1 + 1e-6);
    const auto robot = [&](int j) {
      if (j == i || !world_.RobotEnabled(j)) return;
      double ox, oy;  // the position only: j's heading (an atan2) is not needed
      world_.RobotPosition(j, &ox, &oy);
      const double dx = ox - pose.x, dy = oy - pose.y;
      if (dx * dx + dy * dy > reach2) return;
      const double edge = std::hypot(dx, dy) - 2 * m.body_radius_m;
      if (edge > m.proximity_range_m + kProximityMarginM) return;
      classify(edge, Wrap(std::atan2(dy, dx) - pose.heading));
    };
    if (grid_ready_) {
      grid_.Candidates(i, candidates_);
      for (int j : candidates_) robot(j);
    } else {
      for (int j = 0; j < world_.robot_count(); ++j) robot(j);
    }
    classify(arena.radius_m - lamp - m.body_radius_m,
             Wrap(std::atan2(pose.y, pose.x) - pose.heading));
    if (p.prey_in_gripper >= 0) p.object_front = false;  // object_front excludes prey_in_gripper
  }
  return p;
}

void ForagingSimulation::Drive(int i, double v, double w) {
  Agent& a = agents_[i];
  const double half_base = cfg_.robot.wheel_base_m / 2;
  const double vmax = MaxSpeed(i);
  double left = v - w * half_base, right = v + w * half_base;
  const double scale = std::max({1.0, std::abs(left) / vmax, std::abs(right) / vmax});
  left /= scale;
  right /= scale;
  const double noise = cfg_.robot.wheel_noise_rel_sd;
  world_.SetWheelSpeeds(i, left * (1 + a.rng.Normal(0, noise)), right * (1 + a.rng.Normal(0, noise)));
}

void ForagingSimulation::TurnTowards(int i, double error, double forward) {
  const double turn_rate = 2 * MaxSpeed(i) * cfg_.robot.turn_speed_fraction / cfg_.robot.wheel_base_m;
  const double w = std::clamp(kHeadingGain * error, -turn_rate, turn_rate);
  if (std::abs(error) > kAlignTolerance) {
    Drive(i, 0, w);
  } else {
    Drive(i, forward, w);
  }
}

void ForagingSimulation::StartAvoid(int i, const Percept& p) {
  Agent& a = agents_[i];
  const RobotModel& m = cfg_.robot;
  if (p.object_front && p.object_back) {  // boxed in: motors off
    a.man = Manoeuvre::kNone;
    Drive(i, 0, 0);
    return;
  }
  if (p.object_back) {  // move forward for a short time
    StartForward(i);
  } else {  // back off, then rotate left or right with equal probability
    a.man = Manoeuvre::kBackoff;
    a.man_ticks = Ticks(m.avoid_backoff_s);
  }
}

// AvoidObstacle with an obstacle only behind: forward for a short time, straight, or along an arc
// when robot.avoid_back_turn_rad > 0.
void ForagingSimulation::StartForward(int i) {
  Agent& a = agents_[i];
  const RobotModel& m = cfg_.robot;
  a.man = Manoeuvre::kForward;
  a.man_ticks = Ticks(m.avoid_backoff_s);
  a.man_turn_rate = 0;
  if (m.avoid_back_turn_rad > 0) {
    const double angle = m.avoid_back_turn_rad * a.rng.Uniform(0.5, 1.0);
    const double dir = a.rng.Bernoulli(0.5) ? 1.0 : -1.0;
    a.man_turn_rate = dir * angle / (static_cast<double>(a.man_ticks) * cfg_.control_step_s);
  }
}

// Continues the manoeuvre in progress; false when there is none.
bool ForagingSimulation::RunManoeuvre(int i, const Percept& p) {
  Agent& a = agents_[i];
  const RobotModel& m = cfg_.robot;
  const double turn_rate = 2 * MaxSpeed(i) * m.turn_speed_fraction / m.wheel_base_m;
  switch (a.man) {
    case Manoeuvre::kNone:
      return false;
    case Manoeuvre::kBackoff:
      Drive(i, -MaxSpeed(i), 0);
      if (--a.man_ticks <= 0) {
        const double angle = a.rng.Uniform(m.avoid_turn_min_rad, m.avoid_turn_max_rad);
        const double dir = a.rng.Bernoulli(0.5) ? 1.0 : -1.0;
        a.man = Manoeuvre::kTurn;
        a.man_turn_rate = dir * turn_rate;
        a.man_ticks = Ticks(angle / turn_rate);
      }
      return true;
    case Manoeuvre::kTurn:
      Drive(i, 0, a.man_turn_rate);
      if (--a.man_ticks <= 0) {
        a.man = Manoeuvre::kNone;
        a.explore_heading = world_.RobotPose(i).heading;
      }
      return true;
    case Manoeuvre::kForward:
      Drive(i, MaxSpeed(i), a.man_turn_rate);
      if (--a.man_ticks <= 0) a.man = Manoeuvre::kNone;
      return true;
    case Manoeuvre::kScan:
      // MindS-bot stop-and-turn: spin on the spot looking for prey with the front sensor.
      if (p.prey_seen >= 0) {
        a.man = Manoeuvre::kNone;
        return false;
      }
      Drive(i, 0, a.man_turn_rate);
      if (--a.man_ticks <= 0) {
        a.man = Manoeuvre::kNone;
        a.explore_heading = world_.RobotPose(i).heading;
      }
      return true;
  }
  return false;
}

// SearchNest: follow the light gradient, back towards the lamp (the gripper faces outward).
void ForagingSimulation::SearchNest(int i, const Percept& p) {
  TurnTowards(i, Wrap(p.nest_bearing + kPi), -MaxSpeed(i));
}

// arena.spread_rest_points: a robot that has entered the nest draws its resting point's distance
// from the lamp, uniform by area over the nest disk.
void ForagingSimulation::BeginSettle(int i) {
  Agent& a = agents_[i];
  a.settle_target_m = cfg_.arena.nest_radius_m * std::sqrt(a.rng.Uniform(0, 1));
  a.settle_ticks = 0;
}

// One control cycle of backing to the resting point; true when the robot is there (the lamp
// distance read with the light sensor's noise), has a body right behind it, or has run out of the
// time to cross the nest twice.
bool ForagingSimulation::Settle(int i, const Percept& p) {
  Agent& a = agents_[i];
  const Pose2 pose = world_.RobotPose(i);
  const double lamp = std::hypot(pose.x, pose.y) * (1 + a.rng.Normal(0, cfg_.robot.light_noise_rel_sd));
  if (lamp <= a.settle_target_m || p.object_back ||
      a.settle_ticks >= Ticks(2 * cfg_.arena.nest_radius_m / MaxSpeed(i))) {
    Drive(i, 0, 0);
    return true;
  }
  ++a.settle_ticks;
  SearchNest(i, p);
  return false;
}

void ForagingSimulation::Control(int i) {
  Agent& a = agents_[i];
  const RobotModel& m = cfg_.robot;
  if (a.state == RobotState::kRest) {
    // ExitFromNest: the rest policy decides once per second of rest.
    if (++a.rest_ticks % ticks_per_second_ == 0 && a.policy->RestSecond(a.rng)) {
      Transition(i, RobotState::kSearch);
    } else {
      return;
    }
  }
  const Percept p = Sense(i);
  switch (a.state) {
    case RobotState::kRest:
      break;
    case RobotState::kSearch: {
      const double searched = static_cast<double>(tick_ - a.search_start_tick) * cfg_.control_step_s;
      if (searched > m.search_timeout_s) {  // timeout: a failure (Search -> GiveUp)
        a.gripper_closed = false;
        a.grip_timer = 0;
        ++a.failures;
        a.policy->OnFailure(m.search_timeout_s);
        RecordPl(i);
        Transition(i, RobotState::kGiveUp);
        SearchNest(i, p);
        break;
      }
      // CloseGripper (hit_prey): the joint is made after the gripper delay.
      if (a.grip_timer > 0) {
        Drive(i, 0, 0);
        if (--a.grip_timer == 0) {
          if (p.prey_in_gripper >= 0 && p.prey_in_gripper == a.grip_target &&
              world_.PreyHeldBy(a.grip_target) < 0) {
            world_.Grip(i, a.grip_target);
            a.last_found_s = searched;
            Transition(i, RobotState::kRetrieve);  // have_prey
          }
        }
        break;
      }
      if (p.prey_in_gripper >= 0 && !a.gripper_closed) {
        a.gripper_closed = true;
        a.grip_target = p.prey_in_gripper;
        a.grip_timer = Ticks(m.gripper_delay_s);
        Drive(i, 0, 0);
        break;
      }
      // AvoidObstacle: object_front and not have_prey, or object_back.
      if (p.object_front || p.object_back) {
        if (a.man == Manoeuvre::kNone || a.man == Manoeuvre::kScan ||
            (p.object_front && p.object_back)) {
          StartAvoid(i, p);
        }
      }
      if (RunManoeuvre(i, p)) break;
      // OpenGripper: gripper closed on nothing.
      if (a.gripper_closed && p.prey_in_gripper < 0) a.gripper_closed = false;
      // Explore.
      if (p.prey_seen >= 0) {
        TurnTowards(i, p.prey_bearing, MaxSpeed(i));
      } else if (m.scan_rate_per_s > 0 && a.rng.Bernoulli(m.scan_rate_per_s * cfg_.control_step_s)) {
        const double turn_rate = 2 * MaxSpeed(i) * m.turn_speed_fraction / m.wheel_base_m;
        a.man = Manoeuvre::kScan;
        a.man_turn_rate = a.rng.Bernoulli(0.5) ? turn_rate : -turn_rate;
        a.man_ticks = Ticks(kTwoPi / turn_rate);
        Drive(i, 0, a.man_turn_rate);
      } else {
        TurnTowards(i, Wrap(a.explore_heading - world_.RobotPose(i).heading), MaxSpeed(i));
      }
      break;
    }
    case RobotState::kRetrieve:
    case RobotState::kGiveUp:
      if (a.settle_target_m >= 0) {  // GiveUp, in the nest, backing to its resting point
        if (Settle(i, p)) Transition(i, RobotState::kRest);
        break;
      }
      if (p.in_nest) {
        if (a.state == RobotState::kRetrieve) {
          a.deposit_timer = Ticks(m.deposit_time_s);
          Transition(i, RobotState::kDeposit);
          Drive(i, 0, 0);
        } else if (!cfg_.arena.spread_rest_points) {
          Transition(i, RobotState::kRest);
        } else {
          BeginSettle(i);
          if (Settle(i, p)) Transition(i, RobotState::kRest);
        }
        break;
      }
      if (p.object_back && a.man == Manoeuvre::kNone) StartForward(i);
      if (RunManoeuvre(i, p)) break;
      SearchNest(i, p);
      break;
    case RobotState::kDeposit:
      // LeavePrey: release; free prey in the nest are removed (by the simulator for s-bots, by the
      // experimenter for MindS-bots). Deposit -> Rest is a success. With spread_rest_points,
      // SearchNest then backs the robot to its resting point first (Table 4.3's Deposit).
      if (a.settle_target_m < 0) {
        Drive(i, 0, 0);
        if (--a.deposit_timer > 0) break;
        if (const int prey = world_.HeldPrey(i); prey >= 0) world_.RemovePrey(prey);
        a.gripper_closed = false;
        ++a.retrieved;
        ++prey_retrieved_;
        a.last_success_s = time_s();
        if (cfg_.arena.spread_rest_points) {
          BeginSettle(i);
          if (!Settle(i, p)) break;
        }
      } else if (!Settle(i, p)) {
        break;
      }
      a.policy->OnSuccess(a.last_found_s,
                          static_cast<double>(tick_ - a.search_start_tick) * cfg_.control_step_s);
      RecordPl(i);
      Transition(i, RobotState::kRest);
      break;
  }
}

void ForagingSimulation::ControlAndCount(int i) {
  Control(i);
  // Duty time: every control cycle that ends out of Rest (Sec. 4.8's "on duty").
  if (agents_[i].state != RobotState::kRest) ++agents_[i].duty_ticks;
}

void ForagingSimulation::BuildNeighbourGrid() {
  if (!grid_.initialised()) {
    // A robot Sense considers is less than `reach` away centre to centre.
    const RobotModel& m = cfg_.robot;
    const double reach = 2 * m.body_radius_m + m.proximity_range_m + kProximityMarginM;
    grid_.Init(cfg_.arena.radius_m + reach, reach, cfg_.group_size);
    candidates_.reserve(static_cast<size_t>(cfg_.group_size));
  }
  grid_.Build([this](int j, double* x, double* y) { world_.RobotPosition(j, x, y); });
  grid_ready_ = true;
}

void ForagingSimulation::Step() {
  const double now = time_s();
  while (next_prey_ < schedule_.size() && schedule_[next_prey_].t_s <= now + 1e-9) {
    AddPrey(schedule_[next_prey_].x_m, schedule_[next_prey_].y_m);
    ++next_prey_;
  }
  if (!cfg_.robot.obstacles_by_contact) BuildNeighbourGrid();
  for (int i = 0; i < cfg_.group_size; ++i) ControlAndCount(i);
  grid_ready_ = false;
  world_.ClearContactFlags();
  for (int s = 0; s < substeps_; ++s) {
    world_.Step();
    if ((s + 1) % kCancelPollSubsteps == 0 && cancelled()) break;
  }
  ++tick_;
}

RunResult ForagingSimulation::Result() const {
  RunResult r;
  r.prey_appeared = prey_appeared_;
  r.prey_retrieved = prey_retrieved_;
  r.simulated_s = time_s();
  r.robots.reserve(agents_.size());
  for (int i = 0; i < cfg_.group_size; ++i) {
    const Agent& a = agents_[i];
    RobotResult rr;
    rr.robot = i;
    rr.speed_factor = a.speed_factor;
    rr.retrieved = a.retrieved;
    rr.failures = a.failures;
    rr.duty_time_s = static_cast<double>(a.duty_ticks) * cfg_.control_step_s;
    rr.final_pl = a.policy->Pl();
    rr.final_mean_rest_s = a.policy->MeanRestS();
    rr.final_class =
        Classify(cfg_.policy.kind, rr.final_pl, rr.final_mean_rest_s, cfg_.thresholds);
    r.group_duty_time_s += rr.duty_time_s;
    r.robots.push_back(rr);
  }
  r.efficiency = r.group_duty_time_s > 0 ? r.prey_retrieved / r.group_duty_time_s : 0.0;
  return r;
}

}  // namespace dolsim::foraging

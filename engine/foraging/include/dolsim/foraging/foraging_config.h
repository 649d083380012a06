// Configuration of one prey-retrieval run (thesis Ch. 4-5). Plain structs with the thesis's values
// as defaults and units in every field's name or comment. Validated once, at the edge (the spec
// adapter); the engine asserts invariants only.
#pragma once

#include <cstdint>
#include <string_view>
#include <vector>

namespace dolsim::foraging {

enum class RobotKind : uint8_t { kSBot, kMindSBot };
enum class Fidelity : uint8_t {
  kPlanar,   // bodies held in the plane by dJointPlane2D; wheel speeds become body velocity motors.
  kWheeled,  // differential drive through wheels on a ground plane with friction (MindS-miss).
};
// How a WHEELED robot's wheels move it (docs/model.md; docs/performance.md has the costs).
enum class WheeledDrive : uint8_t {
  // The wheels are spheres fixed to the chassis, one rigid body: each driven wheel's ground
  // contact moves at the wheel's surface speed (ODE's contact surface motion, as for a track or a
  // conveyor), its traction bounded by the motor's force; casters are frictionless contacts.
  kDrivenContacts,
  // The wheels are bodies on hinges driven by velocity motors limited to the motor's torque; their
  // traction is mu times their share of the load (the model before issue 14; 3x the cost).
  kHingedWheels,
};
enum class PolicyKind : uint8_t { kVariableDelta, kFixedDelta, kAlliance, kLi, kAlwaysOut };

std::string_view ToString(RobotKind kind);
std::string_view ToString(Fidelity fidelity);
std::string_view ToString(PolicyKind kind);
std::string_view ToString(WheeledDrive drive);

// A robot model with its sensors (Tables 4.1, 4.2; Sec. 3.2.1). Obtain one from DefaultRobotModel()
// and override fields; the sensing ranges are calibrated (see docs/calibration.md) so that a lone
// robot's median time to find one prey equals the thesis's search timeout.
struct RobotModel {
  RobotKind kind = RobotKind::kSBot;
  double body_radius_m = 0.058;      // footprint radius (s-bot: 11.6 cm diameter)
  double body_height_m = 0.10;
  double body_mass_kg = 0.66;
  double max_speed_mps = 0.15;       // forward speed at speed factor 1
  double wheel_base_m = 0.09;        // distance between left and right wheels/tracks
  double wheel_radius_m = 0.022;     // WHEELED only
  WheeledDrive wheeled_drive = WheeledDrive::kDrivenContacts;  // WHEELED only
  double motor_force_n = 5.0;        // max force of the planar velocity motors / wheel torque scale
  // Prey perception. s-bot: omnidirectional camera (half angle pi); MindS-bot: front light sensor.
  double prey_sense_range_m = 0.25;  // from the body edge to the prey edge
  double prey_sense_half_angle_rad = 3.14159265358979;
  // Obstacle perception. s-bot: IR ring, range from the body edge; MindS-bot: bumpers (contacts).
  bool obstacles_by_contact = false;
  // Bumpers only (obstacles_by_contact): whether the back bumper is read in Search. The MindS-bot's
  // back bumper shares one input with the front light sensor, and the robot reads it only where it
  // moves backward and needs no prey sensing, in Retrieve and GiveUp (Sec. 3.1.3): false. Table
  // 4.3 lists object_back among Search's AvoidObstacle conditions: true (docs/fidelity.md).
  bool back_bumper_in_search = true;
  double proximity_range_m = 0.04;
  double proximity_front_half_angle_rad = 1.5708;  // obstacles within +-this of heading are "front"
  // Obstacles within +-this of the rear are "back" (object_back, Table 4.2's "IR sensors on the
  // back"); 0 = every bearing outside the front sector (the default). Smaller: a robot backing
  // past a body at its side does not take it for one behind it (docs/fidelity.md).
  double proximity_back_half_angle_rad = 0.0;
  // Gripper (G_T: maximum gripping distance between body edge and prey edge).
  double grip_distance_m = 0.015;
  double grip_half_angle_rad = 0.6;
  double gripper_delay_s = 0.5;      // close command -> joint (MindS-miss: arms take time to move)
  // LeavePrey in the nest: the s-bot opens the gripper; the MindS-bot turns 90 deg, opens and
  // realigns (Table 4.3). Modelled as a stop of this duration before the prey is released.
  double deposit_time_s = 0.5;
  // T_L, the search timeout (Sec. 4.7.1): 71.2 s s-bot, 228 s MindS-bot.
  double search_timeout_s = 71.2;
  // MindS-bot Explore: random stop-and-turn scans (rate per second while exploring; 0 = none).
  double scan_rate_per_s = 0.0;
  double turn_speed_fraction = 0.5;  // wheel speed fraction used when turning on the spot
  // AvoidObstacle manoeuvre: back off for this long, then turn a random angle in [min, max].
  double avoid_backoff_s = 0.5;
  double avoid_turn_min_rad = 0.8;
  double avoid_turn_max_rad = 2.4;
  // The back-obstacle move of AvoidObstacle: straight forward for avoid_backoff_s (Sec. 4.5.2,
  // the default 0), or, when > 0, along an arc whose wheel speeds ask for a turn by a random angle
  // of random side in [0.5, 1] x this (the outer wheel capped at the top speed makes it less), so
  // that a robot backing into a body (Retrieve, GiveUp) slides along it instead of meeting it
  // again on the same line (docs/fidelity.md; not in the thesis's text).
  double avoid_back_turn_rad = 0.0;
  // Noise (Sec. 3.2.1): relative sd on each wheel-speed command, sd on sensed distances (m) and
  // on sensed bearings (rad), probability of a missed prey detection per control cycle.
  double wheel_noise_rel_sd = 0.05;
  double range_noise_sd_m = 0.01;
  double bearing_noise_sd_rad = 0.05;
  double light_noise_rel_sd = 0.05;
};
RobotModel DefaultRobotModel(RobotKind kind);

// The physics sub-step used when ForagingRunConfig::physics_step_s is 0: 1/30 s for PLANAR (three
// sub-steps per 100 ms control cycle), 20 ms for WHEELED (at 25 ms and more a wheeled s-bot no longer
// drives straight at the commanded speed; at 10 ms the retrieval counts were those of 20 ms).
// PLANAR at 50 ms lets pushed robots interpenetrate by more than 5 % (docs/performance.md).
double DefaultPhysicsStepS(Fidelity fidelity);

// ALLIANCE's min_delay measured as Sec. 5.4.1 says (a prey just outside the nest, in front of the
// robot; `dolsim calibrate` prints it): the default when AllianceParams::min_delay_s is 0.
double DefaultAllianceMinDelayS(RobotKind kind);

// The arena (Sec. 4.7.1): circular, 2.40 m diameter, nest light at the centre.
struct ArenaParams {
  double radius_m = 1.20;
  double nest_radius_m = 0.30;       // N_T: in_nest when the lamp is closer than this
  double prey_min_r_m = 0.5;         // prey appear uniformly (by area) in this annulus
  double prey_max_r_m = 1.1;
  double prey_radius_m = 0.03;
  double prey_height_m = 0.05;
  double prey_mass_kg = 0.15;
  double prey_friction_mu = 0.4;     // Coulomb friction against the floor
  double wall_friction_mu = 0.3;
  double robot_friction_mu = 0.5;    // robot-robot and robot-prey contacts
  // Whether a resting robot stays a body in the physics world, braked where it stopped in the
  // nest, as the thesis's robots do ("there would not have been room enough in the nest",
  // Sec. 4.9.3). Off: it leaves the world while it rests (cheaper; no interference in the nest).
  bool resting_robots_in_world = false;
  // Where a returning robot comes to rest. Off (default): where in_nest first holds, on the nest's
  // edge (Table 4.2's in_nest ends GiveUp; Rest's ExitFromNest "does not move the robot").
  // On: having entered the nest, it goes on backing towards the lamp (SearchNest, which Table 4.3
  // also lists in Deposit after LeavePrey) to a resting point drawn uniformly by area in the nest
  // disk, and stops there, at a body behind it (object_back), or after 2 N_T / its speed. Most
  // relevant with resting_robots_in_world (docs/fidelity.md, "Where robots rest in the nest").
  bool spread_rest_points = false;
};

// Alg. 2 (Variable Delta).
struct VariableDeltaParams {
  double delta = 0.005;
  double p_min = 0.0015;
  double p_max = 0.05;
  double p_init = 0.033;
};
// Alg. 1 (Deneubourg et al. 1987): fixed increments. P_l starts at P_min as in the algorithm.
struct FixedDeltaParams {
  double delta_plus = 0.005;
  double delta_minus = 0.005;
  double p_min = 0.0015;
  double p_max = 1.0;
  double p_init = 0.0015;
};
// What a successful trial contributes to ALLIANCE's task_time (a failure always contributes the
// search timeout, Sec. 5.4.1). Alg. 3 says "average searching time"; the text of Sec. 5.4.1 says
// "the average time to retrieve a prey", and Eq. 5.4 measures task_time from low = min_delay,
// the time "to exit the nest, to grab a prey and to retrieve it" (docs/fidelity.md).
enum class AllianceTaskTime : uint8_t {
  kSearchTime,  // leaving the nest -> gripping (Alg. 3)
  kTripTime,    // leaving the nest -> the deposit in the nest (Sec. 5.4.1's text, Eq. 5.4's low)
};
// Alg. 3 (ALLIANCE ported to prey retrieval, Sec. 5.4.1).
struct AllianceParams {
  AllianceTaskTime task_time = AllianceTaskTime::kSearchTime;
  double theta = 1.0;
  double m0_fraction = 0.87;    // m(0) = 0.87 theta
  double t_max_s = 667.0;       // = 1 / P_min
  double min_delay_s = 0.0;     // 0 = the value measured for the robot model
                                // (DefaultAllianceMinDelayS, `dolsim calibrate`)
  double max_delay_s = 0.0;     // 0 = the search timeout T_L
  double low_s = -1.0;          // < 0: low = min_delay (Sec. 5.4.1)
  double high_s = -1.0;         // < 0: high = max_delay
};
// Alg. 4 (Li et al. ported, Tables 5.2-5.4).
struct LiParams {
  double t_init_s = 30.0;
  double t_min_s = 1.0;
  double t_max_s = 667.0;
  double e = 1.9;   // offset enlarge factor
  double f = 0.3;   // factor enlarge ratio
  double u = 2.0;   // offset shrink divider
  double v = 0.5;   // factor shrink ratio
  double offset_plus_init = 5.0, offset_plus_min = 2.0, offset_plus_max = 30.0;        // Delta_+
  double offset_minus_init = -5.0, offset_minus_min = -30.0, offset_minus_max = -2.0;  // Delta_-
  double factor_plus_init = 2.4, factor_plus_min = 1.1, factor_plus_max = 5.0;         // delta_+
  double factor_minus_init = 0.5, factor_minus_min = 0.2, factor_minus_max = 0.9;      // delta_-
};

struct PolicyParams {
  PolicyKind kind = PolicyKind::kVariableDelta;
  VariableDeltaParams variable_delta;
  FixedDeltaParams fixed_delta;
  AllianceParams alliance;
  LiParams li;
};

// True for the rules that adapt a rest time T_l (ALLIANCE, Li) rather than a probability P_l.
constexpr bool TimeBased(PolicyKind kind) {
  return kind == PolicyKind::kAlliance || kind == PolicyKind::kLi;
}

// Forager / undecided / loafer classes, and the "most active" robots of Fig. 5.11.
// - Probability rules (VD, fixed delta, always out) by P_l (Sec. 4.9.2: forager P_l > 0.042,
//   loafer P_l < 0.007; Sec. 4.10 uses forager P_l > 0.025).
// - Time-based rules (ALLIANCE, Li) by T_l: the thesis reads them through the distribution of T_l
//   in 100-s bins (Sec. 5.7, Fig. 5.8), never through 1 / T_l, which would put ALLIANCE's peak
//   (T_l 200-300 s, P_l 0.003-0.005) among the P_l loafers. The thesis defines no classes for them;
//   the defaults are chosen from its text (docs/model.md): foragers are Fig. 5.8's first bin,
//   T_l <= 100 s, which is also Sec. 5.8's "most active" range of Li; loafers have T_l > 300 s,
//   above ALLIANCE's single peak, where "the majority of the individuals" works (Sec. 5.7.3), so
//   that ALLIANCE's undifferentiated group reads as undecided, not as loafers.
// - Most active (Sec. 5.8, Fig. 5.11), by the mean rest time (T_l, or 1 / P_l for probability
//   rules): [0, most_active_max_s] for every rule but ALLIANCE, and
//   (alliance_most_active_min_s, alliance_most_active_max_s] for ALLIANCE.
struct ClassThresholds {
  double forager_pl = 0.042;                 // P_l > this: forager (1/s)
  double loafer_pl = 0.007;                  // P_l < this: loafer (1/s)
  double forager_tl_s = 100.0;               // T_l <= this: forager (s)
  double loafer_tl_s = 300.0;                // T_l > this: loafer (s)
  double most_active_max_s = 100.0;          // VD, Li, ...: 0 <= rest <= this (s)
  double alliance_most_active_min_s = 200.0; // ALLIANCE: min < T_l <= max (s)
  double alliance_most_active_max_s = 300.0;
};

struct DensityChange {
  double at_s = 0;
  double density = 0;  // prey per second, in [0, 1]
};

struct ForagingRunConfig {
  RobotModel robot;
  Fidelity fidelity = Fidelity::kPlanar;
  ArenaParams arena;
  PolicyParams policy;
  ClassThresholds thresholds;
  int group_size = 4;
  std::vector<double> speed_factors;  // one per robot (empty = all 1.0), Sec. 4.10
  double density = 0.01;              // initial prey density D (prey per second)
  std::vector<DensityChange> density_changes;  // sorted by at_s
  double duration_s = 2400.0;
  double control_step_s = 0.1;        // control cycle (10 Hz)
  double physics_step_s = 0.0;        // physics sub-step; 0 = DefaultPhysicsStepS(fidelity);
                                      // control_step_s must be a multiple
  int solver_iterations = 10;         // dWorldQuickStep iterations
  uint64_t instance_seed = 1;         // the prey schedule (paired across policies and group sizes)
  uint64_t run_seed = 1;              // robots' decisions and noise
};

}  // namespace dolsim::foraging

#include "dolsim/spec/foraging_adapter.h"

#include <cassert>

#include "adapter_binders.h"
#include "dolsim/foraging/arena_geometry.h"
#include "dolsim/spec/factors.h"

namespace dolsim::spec {

using dolsim::foraging::Fidelity;
using dolsim::foraging::PolicyKind;
using dolsim::foraging::RobotKind;
using dolsim::foraging::WheeledDrive;

// One line per override field binds optional field `field` of the overrides message `from` to
// the same-named member of the engine struct `to` (spec.proto names override fields after the
// engine's). The binder `b` decides what a line does: Apply copies the value when the spec sets
// it; CollectDefaults (EngineDefaults, the test of the declared defaults) reads the member.
#define DOLSIM_APPLY(from, to, field) \
  b(from, #field, (from).has_##field(), (from).field(), (to).field)

RobotKind ToRobotKind(dolsim::v1::RobotModel robot) {
  switch (robot) {
    case dolsim::v1::SBOT: return RobotKind::kSBot;
    case dolsim::v1::MINDSBOT: return RobotKind::kMindSBot;
    default: break;
  }
  assert(false && "robot model not validated");
  return RobotKind::kSBot;
}

Fidelity ToFidelity(dolsim::v1::Physics physics) {
  switch (physics) {
    case dolsim::v1::PHYSICS_UNSPECIFIED:
    case dolsim::v1::PLANAR: return Fidelity::kPlanar;
    case dolsim::v1::WHEELED: return Fidelity::kWheeled;
    default: break;
  }
  assert(false && "physics not validated");
  return Fidelity::kPlanar;
}

WheeledDrive ToWheeledDrive(dolsim::v1::WheeledDrive drive) {
  switch (drive) {
    case dolsim::v1::DRIVEN_CONTACTS: return WheeledDrive::kDrivenContacts;
    case dolsim::v1::HINGED_WHEELS: return WheeledDrive::kHingedWheels;
    default: break;
  }
  assert(false && "wheeled drive not validated");
  return WheeledDrive::kDrivenContacts;
}

PolicyKind ToPolicyKind(dolsim::v1::RestPolicy policy) {
  switch (policy) {
    case dolsim::v1::VARIABLE_DELTA: return PolicyKind::kVariableDelta;
    case dolsim::v1::FIXED_DELTA: return PolicyKind::kFixedDelta;
    case dolsim::v1::ALLIANCE: return PolicyKind::kAlliance;
    case dolsim::v1::LI: return PolicyKind::kLi;
    case dolsim::v1::ALWAYS_OUT: return PolicyKind::kAlwaysOut;
    default: break;
  }
  assert(false && "policy not validated");
  return PolicyKind::kVariableDelta;
}

PolicyKind ToPolicyKind(const std::string& name) {
  dolsim::v1::RestPolicy p = dolsim::v1::REST_POLICY_UNSPECIFIED;
  if (!dolsim::v1::RestPolicy_Parse(name, &p) || p == dolsim::v1::REST_POLICY_UNSPECIFIED) {
    return PolicyKind::kVariableDelta;
  }
  return ToPolicyKind(p);
}

namespace {

template <typename Binder>
void ApplyRobot(Binder& b, const dolsim::v1::RobotOverrides& o, dolsim::foraging::RobotModel& r) {
  DOLSIM_APPLY(o, r, body_radius_m);
  DOLSIM_APPLY(o, r, body_height_m);
  DOLSIM_APPLY(o, r, body_mass_kg);
  DOLSIM_APPLY(o, r, max_speed_mps);
  DOLSIM_APPLY(o, r, wheel_base_m);
  DOLSIM_APPLY(o, r, wheel_radius_m);
  if (o.has_wheeled_drive() && o.wheeled_drive() != dolsim::v1::WHEELED_DRIVE_UNSPECIFIED) {
    r.wheeled_drive = ToWheeledDrive(o.wheeled_drive());  // unspecified: the model's default
  }
  DOLSIM_APPLY(o, r, motor_force_n);
  DOLSIM_APPLY(o, r, prey_sense_range_m);
  DOLSIM_APPLY(o, r, prey_sense_half_angle_rad);
  DOLSIM_APPLY(o, r, obstacles_by_contact);
  DOLSIM_APPLY(o, r, back_bumper_in_search);
  DOLSIM_APPLY(o, r, proximity_range_m);
  DOLSIM_APPLY(o, r, proximity_front_half_angle_rad);
  DOLSIM_APPLY(o, r, proximity_back_half_angle_rad);
  DOLSIM_APPLY(o, r, grip_distance_m);
  DOLSIM_APPLY(o, r, grip_half_angle_rad);
  DOLSIM_APPLY(o, r, gripper_delay_s);
  DOLSIM_APPLY(o, r, deposit_time_s);
  DOLSIM_APPLY(o, r, search_timeout_s);
  DOLSIM_APPLY(o, r, scan_rate_per_s);
  DOLSIM_APPLY(o, r, turn_speed_fraction);
  DOLSIM_APPLY(o, r, avoid_backoff_s);
  DOLSIM_APPLY(o, r, avoid_turn_min_rad);
  DOLSIM_APPLY(o, r, avoid_turn_max_rad);
  DOLSIM_APPLY(o, r, avoid_back_turn_rad);
  DOLSIM_APPLY(o, r, wheel_noise_rel_sd);
  DOLSIM_APPLY(o, r, range_noise_sd_m);
  DOLSIM_APPLY(o, r, bearing_noise_sd_rad);
  DOLSIM_APPLY(o, r, light_noise_rel_sd);
}

template <typename Binder>
void ApplyArena(Binder& b, const dolsim::v1::ArenaOverrides& o, dolsim::foraging::ArenaParams& a) {
  DOLSIM_APPLY(o, a, radius_m);
  DOLSIM_APPLY(o, a, nest_radius_m);
  DOLSIM_APPLY(o, a, prey_min_r_m);
  DOLSIM_APPLY(o, a, prey_max_r_m);
  DOLSIM_APPLY(o, a, prey_radius_m);
  DOLSIM_APPLY(o, a, prey_height_m);
  DOLSIM_APPLY(o, a, prey_mass_kg);
  DOLSIM_APPLY(o, a, prey_friction_mu);
  DOLSIM_APPLY(o, a, wall_friction_mu);
  DOLSIM_APPLY(o, a, robot_friction_mu);
  DOLSIM_APPLY(o, a, resting_robots_in_world);
  DOLSIM_APPLY(o, a, spread_rest_points);
}

template <typename Binder>
void ApplyPolicies(Binder& b, const dolsim::v1::PolicyOverrides& o, dolsim::foraging::PolicyParams& p) {
  const auto& vd = o.variable_delta();
  DOLSIM_APPLY(vd, p.variable_delta, delta);
  DOLSIM_APPLY(vd, p.variable_delta, p_min);
  DOLSIM_APPLY(vd, p.variable_delta, p_max);
  DOLSIM_APPLY(vd, p.variable_delta, p_init);

  const auto& fd = o.fixed_delta();
  DOLSIM_APPLY(fd, p.fixed_delta, delta_plus);
  DOLSIM_APPLY(fd, p.fixed_delta, delta_minus);
  DOLSIM_APPLY(fd, p.fixed_delta, p_min);
  DOLSIM_APPLY(fd, p.fixed_delta, p_max);
  DOLSIM_APPLY(fd, p.fixed_delta, p_init);

  const auto& al = o.alliance();
  DOLSIM_APPLY(al, p.alliance, theta);
  DOLSIM_APPLY(al, p.alliance, m0_fraction);
  DOLSIM_APPLY(al, p.alliance, t_max_s);
  DOLSIM_APPLY(al, p.alliance, min_delay_s);
  DOLSIM_APPLY(al, p.alliance, max_delay_s);
  DOLSIM_APPLY(al, p.alliance, low_s);
  DOLSIM_APPLY(al, p.alliance, high_s);
  p.alliance.task_time = al.task_time() == dolsim::v1::TRIP_TIME
                             ? dolsim::foraging::AllianceTaskTime::kTripTime
                             : dolsim::foraging::AllianceTaskTime::kSearchTime;

  const auto& li = o.li();
  DOLSIM_APPLY(li, p.li, t_init_s);
  DOLSIM_APPLY(li, p.li, t_min_s);
  DOLSIM_APPLY(li, p.li, t_max_s);
  DOLSIM_APPLY(li, p.li, e);
  DOLSIM_APPLY(li, p.li, f);
  DOLSIM_APPLY(li, p.li, u);
  DOLSIM_APPLY(li, p.li, v);
  DOLSIM_APPLY(li, p.li, offset_plus_init);
  DOLSIM_APPLY(li, p.li, offset_plus_min);
  DOLSIM_APPLY(li, p.li, offset_plus_max);
  DOLSIM_APPLY(li, p.li, offset_minus_init);
  DOLSIM_APPLY(li, p.li, offset_minus_min);
  DOLSIM_APPLY(li, p.li, offset_minus_max);
  DOLSIM_APPLY(li, p.li, factor_plus_init);
  DOLSIM_APPLY(li, p.li, factor_plus_min);
  DOLSIM_APPLY(li, p.li, factor_plus_max);
  DOLSIM_APPLY(li, p.li, factor_minus_init);
  DOLSIM_APPLY(li, p.li, factor_minus_min);
  DOLSIM_APPLY(li, p.li, factor_minus_max);
}

template <typename Binder>
void ApplyThresholds(Binder& b, const dolsim::v1::ClassThresholds& t,
                     dolsim::foraging::ClassThresholds& out) {
  DOLSIM_APPLY(t, out, forager_pl);
  DOLSIM_APPLY(t, out, loafer_pl);
  DOLSIM_APPLY(t, out, forager_tl_s);
  DOLSIM_APPLY(t, out, loafer_tl_s);
  DOLSIM_APPLY(t, out, most_active_max_s);
  DOLSIM_APPLY(t, out, alliance_most_active_min_s);
  DOLSIM_APPLY(t, out, alliance_most_active_max_s);
}

template <typename Binder>
void ApplyTiming(Binder& b, const dolsim::v1::SimulationTiming& t,
                 dolsim::foraging::ForagingRunConfig& config) {
  DOLSIM_APPLY(t, config, control_step_s);
  DOLSIM_APPLY(t, config, physics_step_s);
  DOLSIM_APPLY(t, config, solver_iterations);
}

}  // namespace

dolsim::foraging::RobotModel ToRobotModel(const dolsim::v1::ForagingSpec& f) {
  Apply b;
  dolsim::foraging::RobotModel robot = dolsim::foraging::DefaultRobotModel(ToRobotKind(f.robot()));
  ApplyRobot(b, f.robot_overrides(), robot);
  return robot;
}

dolsim::foraging::ArenaParams ToArenaParams(const dolsim::v1::ForagingSpec& f, int group_size) {
  Apply b;
  dolsim::foraging::ArenaParams arena;
  ApplyArena(b, f.arena_overrides(), arena);
  if (f.arena_overrides().scale_arena_with_group()) {
    arena = dolsim::foraging::ScaleArenaForGroup(arena, group_size);
  }
  return arena;
}

dolsim::foraging::ClassThresholds ToClassThresholds(const dolsim::v1::ClassThresholds& t) {
  dolsim::foraging::ClassThresholds out;
  Apply b;
  ApplyThresholds(b, t, out);
  return out;
}

dolsim::foraging::ForagingRunConfig ToForagingRunConfig(const dolsim::v1::ExperimentSpec& spec,
                                                        const RunPlan& plan) {
  // A run of a factor level is the run of the spec with that override set (factors.h).
  if (spec.factors_size() > 0) {
    return ToForagingRunConfig(SpecAtLevels(spec, plan.factor_level_indices), plan);
  }
  assert(spec.has_foraging());
  assert(plan.kind() == RunKind::kForaging);
  const dolsim::v1::ForagingSpec& f = spec.foraging();
  const ForagingFactors& factors = plan.foraging();
  dolsim::foraging::ForagingRunConfig config;

  Apply b;
  config.robot = dolsim::foraging::DefaultRobotModel(ToRobotKind(factors.robot));
  ApplyRobot(b, f.robot_overrides(), config.robot);
  config.fidelity = ToFidelity(factors.physics);
  config.arena = ToArenaParams(f, factors.group_size);
  config.policy.kind = ToPolicyKind(factors.policy);
  ApplyPolicies(b, f.policy_overrides(), config.policy);
  config.thresholds = ToClassThresholds(f.class_thresholds());

  config.group_size = factors.group_size;
  config.speed_factors = factors.speed_factors;
  config.density = factors.density;
  config.density_changes.clear();
  for (const dolsim::v1::DensityChange& c : f.density_changes()) {
    config.density_changes.push_back({.at_s = c.at_s(), .density = c.density()});
  }
  config.duration_s = f.duration_s();
  ApplyTiming(b, f.timing(), config);
  config.instance_seed = plan.instance_seed;
  config.run_seed = plan.run_seed;
  return config;
}

void AppendForagingDefaults(std::vector<EngineDefault>& out) {
  CollectDefaults b{out, ""};
  for (const dolsim::v1::RobotModel model : {dolsim::v1::SBOT, dolsim::v1::MINDSBOT}) {
    b.context = dolsim::v1::RobotModel_Name(model);
    dolsim::foraging::RobotModel robot = dolsim::foraging::DefaultRobotModel(ToRobotKind(model));
    ApplyRobot(b, dolsim::v1::RobotOverrides::default_instance(), robot);
  }
  b.context = "";
  dolsim::foraging::ForagingRunConfig config;
  ApplyArena(b, dolsim::v1::ArenaOverrides::default_instance(), config.arena);
  ApplyPolicies(b, dolsim::v1::PolicyOverrides::default_instance(), config.policy);
  dolsim::foraging::ClassThresholds thresholds;
  ApplyThresholds(b, dolsim::v1::ClassThresholds::default_instance(), thresholds);
  ApplyTiming(b, dolsim::v1::SimulationTiming::default_instance(), config);
}

#undef DOLSIM_APPLY

}  // namespace dolsim::spec

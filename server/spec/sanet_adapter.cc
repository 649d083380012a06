#include "dolsim/spec/sanet_adapter.h"

#include <cassert>

#include "adapter_binders.h"
#include "dolsim/spec/factors.h"

namespace dolsim::spec {

using dolsim::sanet::EntropyMethod;
using dolsim::sanet::PropagationModel;

// One line per override field binds optional field `field` of the spec message `from` to the
// same-named member of the engine struct `to` (spec.proto names SANET fields after the engine's);
// the binder `b` (adapter_binders.h) applies a set value or reads the engine's default.
#define DOLSIM_APPLY(from, to, field) \
  b(from, #field, (from).has_##field(), (from).field(), (to).field)

PropagationModel ToPropagationModel(dolsim::v1::PropagationModel m) {
  switch (m) {
    case dolsim::v1::PROPAGATION_MODEL_UNSPECIFIED:
    case dolsim::v1::UNIT_DISK: return PropagationModel::kUnitDisk;
    case dolsim::v1::LOG_DISTANCE: return PropagationModel::kLogDistance;
    default: break;
  }
  assert(false && "propagation model not validated");
  return PropagationModel::kUnitDisk;
}

EntropyMethod ToEntropyMethod(dolsim::v1::EntropyMethod m) {
  switch (m) {
    case dolsim::v1::ENTROPY_METHOD_UNSPECIFIED:
    case dolsim::v1::SINGLE_LINKAGE: return EntropyMethod::kSingleLinkage;
    case dolsim::v1::BALCH_CU: return EntropyMethod::kBalchCu;
    default: break;
  }
  assert(false && "entropy method not validated");
  return EntropyMethod::kSingleLinkage;
}

namespace {

template <typename Binder>
void ApplyScenario(Binder& b, const dolsim::v1::SanetScenario& o, dolsim::sanet::ScenarioConfig& c) {
  DOLSIM_APPLY(o, c, area_side_m);
  DOLSIM_APPLY(o, c, mote_grid_n);
  DOLSIM_APPLY(o, c, mote_jitter_m);
  DOLSIM_APPLY(o, c, corner_inset_m);
  DOLSIM_APPLY(o, c, corner_spacing_m);
  DOLSIM_APPLY(o, c, base_hello_period_s);
}

template <typename Binder>
void ApplyRadio(Binder& b, const dolsim::v1::SanetRadio& o, dolsim::sanet::RadioConfig& c) {
  if (o.has_propagation()) c.propagation = ToPropagationModel(o.propagation());
  DOLSIM_APPLY(o, c, range_m);
  DOLSIM_APPLY(o, c, path_loss_exponent);
  DOLSIM_APPLY(o, c, tx_power_dbm);
  DOLSIM_APPLY(o, c, bitrate_bps);
  DOLSIM_APPLY(o, c, mac_header_bytes);
  DOLSIM_APPLY(o, c, phy_overhead_us);
  DOLSIM_APPLY(o, c, slot_us);
  DOLSIM_APPLY(o, c, difs_us);
  DOLSIM_APPLY(o, c, cw_min);
  DOLSIM_APPLY(o, c, cw_max);
  DOLSIM_APPLY(o, c, mac_retries);
  DOLSIM_APPLY(o, c, mac_queue_capacity);
  DOLSIM_APPLY(o, c, mac_wait_ewma_weight);
  DOLSIM_APPLY(o, c, propagation_speed_mps);
}

template <typename Binder>
void ApplyNetwork(Binder& b, const dolsim::v1::SanetNetwork& o, dolsim::sanet::NetworkConfig& c) {
  DOLSIM_APPLY(o, c, beta_disc);
  DOLSIM_APPLY(o, c, beta_rout);
  DOLSIM_APPLY(o, c, a1);
  DOLSIM_APPLY(o, c, a2);
  DOLSIM_APPLY(o, c, pheromone_gamma);
  DOLSIM_APPLY(o, c, t_hop_s);
  DOLSIM_APPLY(o, c, h_constant);
  DOLSIM_APPLY(o, c, discovery_timeout_s);
  DOLSIM_APPLY(o, c, discovery_retries);
  DOLSIM_APPLY(o, c, proactive_every_packets);
  DOLSIM_APPLY(o, c, proactive_broadcast_p);
  DOLSIM_APPLY(o, c, hello_period_robot_s);
  DOLSIM_APPLY(o, c, hello_period_mote_s);
  DOLSIM_APPLY(o, c, hello_timeout_mobile_s);
  DOLSIM_APPLY(o, c, hello_timeout_static_s);
  DOLSIM_APPLY(o, c, max_hops);
  DOLSIM_APPLY(o, c, control_packet_bytes);
  DOLSIM_APPLY(o, c, route_info_bytes);
  DOLSIM_APPLY(o, c, hello_on_base_learned);
}

template <typename Binder>
void ApplyFilter(Binder& b, const dolsim::v1::SanetFilter& o, dolsim::sanet::FilterConfig& c) {
  DOLSIM_APPLY(o, c, enabled);
  DOLSIM_APPLY(o, c, q_min);
  DOLSIM_APPLY(o, c, q_max);
  DOLSIM_APPLY(o, c, q_init);
  DOLSIM_APPLY(o, c, delta_q);
  DOLSIM_APPLY(o, c, gamma1_per_s);
  DOLSIM_APPLY(o, c, hop_threshold);
  DOLSIM_APPLY(o, c, remember_every_packet);
}

template <typename Binder>
void ApplyApp(Binder& b, const dolsim::v1::SanetApp& o, dolsim::sanet::AppConfig& c) {
  DOLSIM_APPLY(o, c, beta_task);
  DOLSIM_APPLY(o, c, tau_min);
  DOLSIM_APPLY(o, c, tau_max);
  DOLSIM_APPLY(o, c, delta_tau);
  DOLSIM_APPLY(o, c, tau_init);
  DOLSIM_APPLY(o, c, task_period_s);
  DOLSIM_APPLY(o, c, temperature_packet_bytes);
  DOLSIM_APPLY(o, c, sound_stream_bytes);
  DOLSIM_APPLY(o, c, video_stream_bytes);
  DOLSIM_APPLY(o, c, stream_chunk_bytes);
  DOLSIM_APPLY(o, c, stream_chunk_interval_s);
  DOLSIM_APPLY(o, c, mt_req_s);
  DOLSIM_APPLY(o, c, m_retr);
  DOLSIM_APPLY(o, c, rt_req_s);
  DOLSIM_APPLY(o, c, r_retr);
  DOLSIM_APPLY(o, c, rt_trav_s);
  DOLSIM_APPLY(o, c, rd_appr_m);
  DOLSIM_APPLY(o, c, rd_reach_m);
  DOLSIM_APPLY(o, c, keepalive_period_s);
  DOLSIM_APPLY(o, c, help_dest_exponent);
  DOLSIM_APPLY(o, c, help_buffer_lifetime_s);
}

template <typename Binder>
void ApplyRobot(Binder& b, const dolsim::v1::SanetRobot& o, dolsim::sanet::RobotConfig& c) {
  DOLSIM_APPLY(o, c, max_speed_mps);
  DOLSIM_APPLY(o, c, body_radius_m);
  DOLSIM_APPLY(o, c, body_height_m);
  DOLSIM_APPLY(o, c, body_mass_kg);
  DOLSIM_APPLY(o, c, wheel_radius_m);
  DOLSIM_APPLY(o, c, wheel_mass_kg);
  DOLSIM_APPLY(o, c, wheel_mu_rolling);
  DOLSIM_APPLY(o, c, wheel_mu_lateral);
  DOLSIM_APPLY(o, c, motor_max_torque_nm);
  DOLSIM_APPLY(o, c, physics_step_s);
  DOLSIM_APPLY(o, c, control_period_s);
}

template <typename Binder>
void ApplyMeasurement(Binder& b, const dolsim::v1::SanetMeasurement& o, dolsim::sanet::MeasurementConfig& c) {
  DOLSIM_APPLY(o, c, entropy_period_s);
  DOLSIM_APPLY(o, c, snapshot_period_s);
  if (o.has_entropy_method()) c.entropy_method = ToEntropyMethod(o.entropy_method());
  DOLSIM_APPLY(o, c, upper_bound_starts);
  DOLSIM_APPLY(o, c, upper_bound_iterations);
}

template <typename Binder>
void ApplyAll(Binder& b, const dolsim::v1::SanetSpec& s, dolsim::sanet::SanetRunConfig& config) {
  ApplyScenario(b, s.scenario(), config.scenario);
  ApplyRadio(b, s.radio(), config.radio);
  ApplyNetwork(b, s.network(), config.network);
  ApplyFilter(b, s.filter(), config.filter);
  ApplyApp(b, s.app(), config.app);
  ApplyRobot(b, s.robot(), config.robot);
  ApplyMeasurement(b, s.measurement(), config.measurement);
}

}  // namespace

dolsim::sanet::SanetRunConfig ToSanetRunConfig(const dolsim::v1::ExperimentSpec& spec,
                                               const RunPlan& plan) {
  // A run of a factor level is the run of the spec with that override set (factors.h).
  if (spec.factors_size() > 0) {
    return ToSanetRunConfig(SpecAtLevels(spec, plan.factor_level_indices), plan);
  }
  assert(spec.has_sanet());
  assert(plan.kind() == RunKind::kSanet);
  const dolsim::v1::SanetSpec& s = spec.sanet();
  dolsim::sanet::SanetRunConfig config;
  Apply b;
  ApplyAll(b, s, config);
  config.scenario.robots = plan.sanet().robots;
  config.scenario.help_density_per_s = plan.sanet().help_density;
  config.duration_s = SanetDurationS(spec.sanet());
  config.instance_seed = plan.instance_seed;
  config.run_seed = plan.run_seed;
  return config;
}

void AppendSanetDefaults(std::vector<EngineDefault>& out) {
  CollectDefaults b{out, ""};
  dolsim::sanet::SanetRunConfig config;
  ApplyAll(b, dolsim::v1::SanetSpec::default_instance(), config);
}

#undef DOLSIM_APPLY

}  // namespace dolsim::spec

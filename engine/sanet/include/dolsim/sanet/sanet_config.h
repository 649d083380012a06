// Configuration of one SANET run (thesis Ch. 3.3 and 6): a discrete-event simulation of motes and
// robots with an 802.11-like radio, a modified AntHocNet, probabilistic task selection, packet
// filtering and help requests answered by robots that move through an ODE world.
//
// Plain structs with the thesis's values as defaults (Table 6.3, Sec. 6.7) and units in every
// field's name or comment. Where the thesis is silent the default is our choice and the comment
// says so ("choice:"); docs/sanet.md explains each. Validated once, at the edge (the spec adapter);
// the engine asserts invariants only.
#pragma once

#include <cstdint>
#include <string_view>

namespace dolsim::sanet {

inline constexpr int kNumTasks = 4;  // T1 temperature, T2 sound, T3 video, T4 help (Sec. 6.3)

enum class PropagationModel : uint8_t {
  kUnitDisk,     // received iff distance <= radio.range_m
  kLogDistance,  // received iff path loss (log-distance, exponent radio.path_loss_exponent) leaves
                 // the signal above radio.sensitivity_dbm; range_m is the distance where it does
                 // for the default transmit power (so both models share the same nominal range)
};
enum class EntropyMethod : uint8_t {
  kSingleLinkage,  // the thesis's clustering (Sec. 6.8.1): join points within d of each other
  kBalchCu,        // Balch's U-diametric clusters (Balch 2000)
};
std::string_view ToString(PropagationModel m);
std::string_view ToString(EntropyMethod m);

// Sec. 6.7. The area is a square with the origin at the bottom-left corner; "top-left" is
// (0, side). Motes sit at the centres of a grid_n x grid_n grid of cells, each displaced uniformly
// within mote_jitter_m of its grid point (instance stream). Robots start at the four corners,
// robots / 4 per corner (robots must be a multiple of 4), spaced corner_spacing_m apart.
struct ScenarioConfig {
  double area_side_m = 500.0;
  int32_t mote_grid_n = 5;            // 25 motes
  double mote_jitter_m = 5.0;
  int32_t robots = 4;                 // 4, 8 or 12 in the thesis
  double corner_inset_m = 2.0;        // choice: robots start this far inside each corner
  double corner_spacing_m = 2.0;      // choice: spacing of robots that share a corner
  double base_hello_period_s = 30.0;  // choice: how often the base broadcasts BaseHello
  // Help requests: each mote raises them as a Poisson process of this rate (s^-1). The thesis
  // uses 12.5e-6, 25e-6 and 50e-6. Paired across help densities (see HelpSchedule).
  double help_density_per_s = 25e-6;
};

// 802.11-like shared channel and MAC (Mobility Framework style; the thesis gives no values).
struct RadioConfig {
  PropagationModel propagation = PropagationModel::kUnitDisk;
  // choice: 160 m. Grid spacing is 100 m, so each mote reaches its 4 axis neighbours (<= 110 m
  // with jitter) and its 4 diagonal ones (<= 155.5 m): the grid is connected with many paths.
  double range_m = 160.0;
  double path_loss_exponent = 3.0;     // kLogDistance only
  double tx_power_dbm = 20.0;          // kLogDistance only
  double bitrate_bps = 2e6;            // Mobility Framework default
  int32_t mac_header_bytes = 34;       // 802.11 MAC header + FCS
  int32_t phy_overhead_us = 192;       // PLCP preamble + header at 1 Mbit/s
  int32_t slot_us = 20;                // backoff slot
  int32_t difs_us = 50;
  int32_t cw_min = 31;                 // contention window (slots), doubled per retry up to cw_max
  int32_t cw_max = 1023;
  int32_t mac_retries = 4;             // unicast retransmissions before the link counts as broken
  int32_t mac_queue_capacity = 64;     // packets; beyond it new packets are dropped (counted)
  double mac_wait_ewma_weight = 0.1;   // moving average of the MAC waiting time (T^_MAC)
  double propagation_speed_mps = 3e8;
};

// Network layer (Sec. 6.4, Table 6.3a).
struct NetworkConfig {
  double beta_disc = 1.0;
  double beta_rout = 2.0;
  double a1 = 0.4;                      // acceptance factor, same first hop
  double a2 = 0.9;                      // acceptance factor, different first hop
  double pheromone_gamma = 0.7;         // choice: gamma of Eq. 6.5 (AntHocNet's value)
  double t_hop_s = 0.003;               // choice: T_hop, one hop in unloaded conditions
  double h_constant = 1e6;              // choice: H, the high value of r(.)
  double discovery_timeout_s = 1.0;     // AntHocNet: 1 s
  int32_t discovery_retries = 3;        // AntHocNet: 3
  int32_t proactive_every_packets = 5;  // choice: a proactive forward ant every n data packets
  double proactive_broadcast_p = 0.1;   // choice: probability that a proactive ant is broadcast
  double hello_period_robot_s = 30.0;
  double hello_period_mote_s = 120.0;
  double hello_timeout_mobile_s = 180.0;
  double hello_timeout_static_s = 600.0;
  int32_t max_hops = 32;                // choice: TTL of any packet
  int32_t control_packet_bytes = 48;    // choice: size of hello/discovery/response/failure packets
  int32_t route_info_bytes = 8;         // choice: per-hop path statistics carried by every packet
  // Added (choice): a node that first learns the base's address sends its HelloMessage (which
  // replicates the address, Sec. 6.7) at once instead of at its next period, so the address
  // spreads over the grid in seconds rather than in several 120 s mote hello periods.
  bool hello_on_base_learned = true;
};

// Packet filtering (Sec. 6.6.1, Table 6.3a).
struct FilterConfig {
  bool enabled = true;
  double q_min = 0.01;
  double q_max = 1.0;
  double q_init = 1.0;
  double delta_q = 0.02;
  double gamma1_per_s = 0.01;  // gamma in alpha_2 = 1 - exp(-gamma * dt) (Table 6.3: gamma_2)
  int32_t hop_threshold = 2;   // D
  // choice: which packets set "the last packet received of a given type and for a given
  // destination" whose age is dt. false: only the packets the filter decides on (first packets of
  // sources within D hops); true: every data packet the node relays, exempt ones included.
  bool remember_every_packet = false;
};

// Application layer (Sec. 6.3, 6.6.2; Table 6.3b).
struct AppConfig {
  double beta_task = 3.0;
  double tau_min = 0.1;
  double tau_max = 10.0;
  double delta_tau = 0.5;
  double tau_init = 3.0;
  // choice: an idle agent selects a task every task_period_s (first selection at a uniformly
  // random phase in [0, task_period_s) once it knows the base's address).
  double task_period_s = 10.0;
  int32_t temperature_packet_bytes = 64;   // choice: T1 sends one packet of this size
  int32_t sound_stream_bytes = 40000;      // 40 kB
  int32_t video_stream_bytes = 400000;     // 400 kB
  int32_t stream_chunk_bytes = 1000;       // choice: payload per stream packet
  double stream_chunk_interval_s = 0.05;   // choice: a stream sends one chunk every this long
  // Help requests (Figs. 6.1-6.4).
  double mt_req_s = 30.0;
  int32_t m_retr = 3;
  double rt_req_s = 30.0;
  int32_t r_retr = 3;
  double rt_trav_s = 300.0;
  double rd_appr_m = 10.0;
  double rd_reach_m = 4.0;
  double keepalive_period_s = 10.0;  // choice: robot -> mote keep-alive while travelling
  double help_dest_exponent = -0.5;  // P(d) proportional to h_d^exponent
  // Added (choice): a robot forgets a buffered help request not heard again within this time
  // (default: the mote's whole broadcast cycle, MT_req * (1 + M_retr)).
  double help_buffer_lifetime_s = 120.0;
};

// Robertino-like robots (Sec. 3.2, 3.3.2): three omni wheels modelled as spheres on hinges with
// anisotropic friction (dContactMu2 / dContactFDir1); odesim steps the world as a periodic event.
struct RobotConfig {
  double max_speed_mps = 1.0;       // choice: cruise speed towards the next hop
  double body_radius_m = 0.2;       // Robertino: about 40 cm across
  double body_height_m = 0.42;      // Fig. 6.5: 42 cm tall
  double body_mass_kg = 3.0;
  double wheel_radius_m = 0.04;
  double wheel_mass_kg = 0.2;
  double wheel_mu_rolling = 1.0;    // friction along the wheel's rolling direction
  double wheel_mu_lateral = 0.02;   // friction across it (the omni wheel's free rollers)
  double motor_max_torque_nm = 2.0;
  double physics_step_s = 0.05;     // odesim self-message period
  double control_period_s = 0.1;    // drive controller period
};

// What the run measures and reports.
struct MeasurementConfig {
  double entropy_period_s = 60.0;        // entropy trace sample period (also sampled at t = 0)
  double snapshot_period_s = 60.0;       // task-probability snapshots of every agent
  EntropyMethod entropy_method = EntropyMethod::kSingleLinkage;  // the method the summary uses
  int32_t upper_bound_starts = 8;        // random starts of the upper-bound search (Sec. 6.9)
  int32_t upper_bound_iterations = 2000; // local-search iterations per start
};

struct SanetRunConfig {
  uint64_t run_seed = 1;       // the run's own streams (task choice, MAC backoff, routing, ...)
  uint64_t instance_seed = 1;  // shared across paired runs: mote jitter and help events
  double duration_s = 3600.0;
  ScenarioConfig scenario;
  RadioConfig radio;
  NetworkConfig network;
  FilterConfig filter;
  AppConfig app;
  RobotConfig robot;
  MeasurementConfig measurement;
};

}  // namespace dolsim::sanet

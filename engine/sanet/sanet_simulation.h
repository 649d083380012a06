// One SANET simulation (thesis Ch. 6): motes, robots and the base on a shared 802.11-like channel,
// a modified AntHocNet network layer, the application layer (task selection, packet filtering,
// help requests) and the ODE robot world, all driven by one EventKernel. RunSanet (sanet_run.cc)
// wraps it; tests drive it directly through SanetScenario and the scripting calls below.
//
// Node ids: agents 0 .. motes-1 (motes), motes .. agents-1 (robots), then the base (id agents).
// Event dispatch is a switch over EventKind; packets live in a pool with a free list; routing
// tables are dense arrays indexed [class][destination][next hop]: no allocation in steady state.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "dolsim/engine/random.h"
#include "dolsim/engine/sanet_config.h"
#include "dolsim/engine/sanet_run.h"
#include "dolsim/engine/social_entropy.h"
#include "sanet/event_kernel.h"
#include "sanet/robot_world.h"

namespace dolsim::sanet {

struct Vec2 {
  double x = 0, y = 0;
};

// Placement and automation switches; defaults give the thesis set-up (Sec. 6.7).
struct SanetScenario {
  std::vector<Vec2> motes;   // empty: the jittered grid of config.scenario
  std::vector<Vec2> robots;  // empty: the four corners
  std::optional<Vec2> base;  // empty: top-left corner (0, side)
  bool autonomous_tasks = true;  // agents select tasks by Eq. 6.1 once they know the base
  bool help_events = true;       // Poisson help events per mote (instance stream)
  bool base_hello = true;        // the base broadcasts BaseHello
  bool hellos = true;            // nodes broadcast HelloMessages
};

// Eq. of Sec. 6.6.1: probability of routing a packet. first: first packet of this class for
// this destination seen; hops: hops travelled; dt_s: time since the previous one.
double FilterRouteProbability(const FilterConfig& f, double q, bool first, int hops, double dt_s);

// One route tuple <t, h, e, s, m, v> (Sec. 6.4.3). t is kept as the inverse of AntHocNet's
// pheromone, so that r_time = 1/t is the pheromone and Eq. 6.5 is the update of 1/t.
struct RouteTuple {
  float t = 0;  // estimated transmission time (s)
  float h = 0;  // hops
  float e = 0;  // energy (J)
  float s = 0;  // minimal link SNR margin (dB)
  bool m = false;       // next hop mobile
  bool v = false;       // valid for routing
  bool present = false;
};

enum class MoteHelpState : uint8_t { kIdle, kRequestSent, kWaitingForRobot };
enum class RobotHelpState : uint8_t {
  kIdle, kAskDestination, kFindNextHop, kRequestNextHop, kGoToNextHop, kGoToDestination
};
// The help messages of Figs. 6.3-6.4; ra / ma / a are set as the thesis says.
enum class HelpMsg : uint8_t { kRequest, kProbe, kAsk, kReply, kKeepAlive, kGiveUp, kArrived };

class SanetSimulation {
 public:
  SanetSimulation(const SanetRunConfig& config, SanetScenario scenario = {});
  ~SanetSimulation();
  SanetSimulation(const SanetSimulation&) = delete;
  SanetSimulation& operator=(const SanetSimulation&) = delete;

  // Processes events up to and including time t_s (at most max_events); returns false when
  // nothing is left to do before t_s.
  bool RunUntil(double t_s, uint64_t max_events = UINT64_MAX);
  double now_s() const { return ToSeconds(kernel_.now()); }
  uint64_t events() const { return kernel_.fired(); }

  // Scripting (tests).
  void StartTask(int agent, int task);  // T1..T4 as 0..3, ignoring Eq. 6.1
  void RaiseHelp(int mote);             // a help event now
  void SetNodeEnabled(int node, bool enabled);  // a disabled node neither sends nor receives
  void LearnBase(int agent);            // as if a BaseHello had arrived
  void SendProbe(int from, int to, int task, int bytes = 64);  // one data packet (tests)
  void SendHelloNow(int node) { SendHello(node); }

  // Observation.
  int motes() const { return motes_; }
  int robots() const { return robots_; }
  int agents() const { return agents_; }
  int base() const { return agents_; }
  int nodes() const { return agents_ + 1; }
  bool is_robot(int node) const { return node >= motes_ && node < agents_; }
  Vec2 position(int node) const { return pos_[node]; }
  double tau(int agent, int task) const { return agents_state_[agent].tau[task]; }
  std::array<double, kNumTasks> TaskProbabilities(int agent) const;  // Eq. 6.1
  double filter_q(int node, int task, int dest) const;
  // When the filter last remembered a packet of (class, destination); negative if never.
  double filter_last_seen_s(int node, int task, int dest) const;
  const RouteTuple& route(int node, int task, int dest, int next) const {
    return routes_[RouteIndex(node, task, dest, next)];
  }
  bool HasRoute(int node, int task, int dest) const;
  bool HeardFrom(int node, int n) const {
    return neighbours_[static_cast<size_t>(node) * nodes_ + n].last_heard >= 0;
  }
  bool knows_base(int agent) const { return agents_state_[agent].base_known; }
  const PacketCounters& counters(PacketType t) const { return counters_[static_cast<int>(t)]; }
  const std::array<PacketCounters, kNumPacketTypes>& all_counters() const { return counters_; }
  int64_t delivered_from(int agent) const { return delivered_from_[agent]; }
  const std::vector<HelpRecord>& help() const { return help_; }
  MoteHelpState mote_help_state(int mote) const { return agents_state_[mote].mote_state; }
  RobotHelpState robot_help_state(int robot) const { return agents_state_[robot].robot_state; }
  int current_task(int agent) const { return agents_state_[agent].task; }
  int mac_queue_length(int node) const { return macs_[node].q_size; }
  double mac_wait_s(int node) const { return macs_[node].wait_avg_s; }
  uint64_t physics_steps() const { return world_ ? world_->steps() : 0; }
  // Counts of help messages received, by kind (tests of Figs. 6.3-6.4).
  int help_msgs_received(int node, HelpMsg kind) const {
    return help_rx_[node * 8 + static_cast<int>(kind)];
  }
  std::vector<EntropySample>& entropy_samples() { return entropy_; }
  std::vector<TaskSnapshot>& snapshots() { return snapshots_; }

 private:
  enum EventKind : uint16_t {
    kEvMacAccess, kEvTxEnd, kEvMacDone, kEvHello, kEvBaseHello, kEvDiscoveryTimeout,
    kEvTaskSelect, kEvStreamChunk, kEvHelpEvent, kEvMoteTimer, kEvRobotTimer, kEvRobotTrav,
    kEvRobotControl, kEvKeepAlive, kEvPhysics, kEvEntropy, kEvSnapshot,
  };
  static constexpr int kMaxPath = 48;
  struct Packet {
    PacketType type = PacketType::kHello;
    int8_t task = -1;  // routing class (T1..T4 as 0..3); -1: none
    bool flood = false;
    bool first_of_stream = false;
    bool proactive = false;
    bool sender_mobile = false;
    bool base_known = false;  // HelloMessage: the sender knows the base's address
    bool high_priority = false;
    int16_t origin = -1, dest = -1, mac_dest = -1, sender = -1;
    int16_t hops = 0;
    int32_t bytes = 0;
    uint32_t seq = 0;
    uint32_t instance = 0;  // task instance at the origin
    float t_sum = 0, e_sum = 0, s_min = 1e9f;  // path statistics (passive learning)
    float ant_t = 0;                           // backward ant: sum of T^i toward the destination
    int8_t path_len = 0, path_pos = 0;
    std::array<int16_t, kMaxPath> path{};
    // Help messages (Sec. 6.6.2).
    HelpMsg help = HelpMsg::kRequest;
    bool ra = false, ma = false, a = false;
    int32_t help_id = -1;
    float hop_time_s = 0;
    // RouteFailure: what failed.
    PacketType failed_type = PacketType::kHello;
    int8_t failed_task = -1;
    bool failed_filtered = false;
    int16_t failed_dest = -1;
    // MAC bookkeeping.
    SimTime enqueued = 0;
    uint32_t next = UINT32_MAX;  // free list / discovery buffer
  };
  struct Mac {
    std::vector<uint32_t> queue;  // ring buffer of packet ids
    int q_head = 0, q_size = 0;
    bool busy = false;            // contending or transmitting the head packet
    bool transmitting = false;
    uint32_t current = UINT32_MAX;
    int retries = 0;
    int cw = 0;
    SimTime tx_start = 0, tx_end = 0;
    double wait_avg_s = 0;  // T^_MAC, moving average of the MAC waiting time
    // Receiver.
    int rx_from = -1;
    bool rx_ok = false;
    SimTime rx_until = 0;
    std::vector<int16_t> receivers;
  };
  struct Neighbour {
    SimTime last_heard = -1;
    bool mobile = false;
  };
  struct AntMemory {
    uint32_t seq = UINT32_MAX;
    int16_t best_hops = 0, first_hop = -1;
  };
  struct Discovery {
    int attempts = 0;
    EventHandle timer;
    uint32_t buffer_head = UINT32_MAX, buffer_tail = UINT32_MAX;
    int buffered = 0;
  };
  struct FilterEntry {
    SimTime last_seen = -1;
    double q = 0;
  };
  struct HelpBufferEntry {
    int32_t help_id = -1;
    SimTime heard = -1;
    int16_t hops = 0;
  };
  struct AgentState {
    std::array<double, kNumTasks> tau{};
    bool base_known = false;
    int task = -1;  // current task, -1 idle
    uint32_t instance = 0;
    std::array<uint32_t, 8> failed_ring{};
    int failed_pos = 0;
    EventHandle task_timer;
    // Streams (T2, T3).
    int chunks_left = 0;
    bool chunk_first = false;
    EventHandle chunk_timer;
    // Mote help (Fig. 6.1).
    std::vector<int32_t> pending_help;  // indices into help_, oldest first
    MoteHelpState mote_state = MoteHelpState::kIdle;
    int broadcasts = 0;
    int assigned_robot = -1;
    int32_t active_help = -1;
    EventHandle mote_timer;
    // Robot help (Fig. 6.2).
    std::vector<HelpBufferEntry> buffer;  // indexed by mote
    RobotHelpState robot_state = RobotHelpState::kIdle;
    int help_dest = -1;
    int32_t help_id = -1;
    int next_hop = -1;
    int retries = 0;
    bool appr_sent = false;
    bool assigned = false;
    EventHandle robot_timer, trav_timer, control_timer, keepalive_timer;
    std::vector<int16_t> invalidated;  // hops this trip invalidated (restored at the end)
  };

  // Kernel.
  void Dispatch(const FiredEvent& ev);
  // Packets.
  uint32_t NewPacket();
  void FreePacket(uint32_t id);
  Packet& P(uint32_t id) { return pool_[id]; }
  // Radio and MAC.
  bool InRange(int a, int b) const;
  double LinkMarginDb(int a, int b) const;
  SimTime TxTime(int bytes) const;
  void MacEnqueue(int node, uint32_t pkt);
  void MacTryStart(int node);
  void MacAccess(int node);
  void MacTxEnd(int node);
  void MacDone(int node, bool success);
  bool CarrierBusy(int node, SimTime* busy_until) const;
  SimTime Backoff(int node, int cw);
  // Network layer.
  size_t RouteIndex(int node, int task, int dest, int next) const {
    return ((static_cast<size_t>(node) * kNumTasks + task) * nodes_ + dest) * nodes_ + next;
  }
  RouteTuple& R(int node, int task, int dest, int next) {
    return routes_[RouteIndex(node, task, dest, next)];
  }
  bool NeighbourAlive(int node, int n) const;
  void LearnRoute(int node, int task, int dest, int via, double t_hat, double hops, double e,
                  double s, bool mobile);
  void RemoveNeighbour(int node, int n);
  double NodeDelay(int node) const;  // T^i = (Q_MAC + 1) T^_MAC
  int ChooseNextHop(int node, int task, int dest, double beta, bool robot_travel);
  void Transmit(int node, uint32_t pkt, int mac_dest);  // stamps path statistics, enqueues
  void SendFromOrigin(int node, uint32_t pkt);
  void StartDiscovery(int node, int task, int dest, bool retry);
  void SendForwardAnt(int node, int task, int dest, bool proactive, int unicast_to);
  void FlushDiscovery(int node, int task, int dest, bool success);
  void Route(int node, uint32_t pkt);  // relay or originate a unicast packet
  void SendRouteFailure(int node, const Packet& failed, bool filtered);
  void OnReceive(int node, const Packet& pkt);
  void OnForwardAnt(int node, const Packet& pkt);
  void OnBackwardAnt(int node, const Packet& pkt);
  bool FilterAccepts(int node, const Packet& pkt);
  void OnLinkFailure(int node, uint32_t pkt);
  void SendHello(int node);
  // Application layer.
  void OnBaseLearned(int agent);
  void SelectTask(int agent);
  void BeginTask(int agent, int task);
  void EndTask(int agent);
  void SendChunk(int agent);
  void OnTaskFailure(int agent, int task, uint32_t instance);
  void Reinforce(int agent, int task, bool success);  // Eqs. 6.2 / 6.3
  void OnAppReceive(int node, const Packet& pkt);
  void SendHelpMsg(int from, int to, HelpMsg kind, bool ra, bool ma, bool a, int32_t help_id);
  void FloodHelpRequest(int mote);
  void MoteOnHelpMsg(int mote, const Packet& pkt);
  void MoteTimer(int mote);
  void MoteEndHelp(int mote);
  void RobotOnHelpMsg(int robot, const Packet& pkt);
  void RobotFindNextHop(int robot);
  void RobotRequestNextHop(int robot);
  void RobotTimer(int robot);
  void RobotControl(int robot);
  void RobotFail(int robot, bool notify_mote);
  void RobotEndHelp(int robot);
  void DriveTo(int robot, int target);
  void EnsurePhysics();
  // Measurement.
  void SampleEntropy();
  void Snapshot();

  const SanetRunConfig cfg_;
  SanetScenario scenario_;
  int motes_ = 0, robots_ = 0, agents_ = 0, nodes_ = 0;
  EventKernel kernel_;
  std::unique_ptr<RobotWorld> world_;
  std::vector<Vec2> pos_;
  std::vector<uint8_t> enabled_;
  std::vector<Packet> pool_;
  uint32_t free_packets_ = UINT32_MAX;
  std::vector<Mac> macs_;
  std::vector<Neighbour> neighbours_;  // [node][n]
  std::vector<RouteTuple> routes_;
  std::vector<AntMemory> ants_;        // [node][origin * kNumTasks + task]
  std::vector<Discovery> discoveries_; // [node][task * nodes + dest]
  std::vector<FilterEntry> filters_;   // [node][task * nodes + dest]
  std::vector<uint32_t> flood_seen_;   // [node][origin]: last help flood sequence seen
  std::vector<uint32_t> sent_count_;   // [node][task * nodes + dest]: data packets originated
  std::vector<uint32_t> seq_;          // per node
  std::vector<AgentState> agents_state_;
  std::vector<Rng> rng_task_, rng_mac_, rng_route_;
  std::vector<int64_t> delivered_from_;
  std::vector<int> help_rx_;
  std::array<PacketCounters, kNumPacketTypes> counters_{};
  std::vector<HelpRecord> help_;
  std::vector<EntropySample> entropy_;
  std::vector<TaskSnapshot> snapshots_;
  bool physics_scheduled_ = false;
  std::vector<double> help_weights_;             // scratch of the destination choice
  std::vector<analysis::AgentPoint> points_;     // scratch of the entropy samples
  // Constants derived from the config once.
  double range_eff_m_ = 0, range2_ = 0;
  SimTime difs_ = 0, slot_ = 0, sifs_ = 0, ack_time_ = 0, cca_ = 0;
  SimTime physics_dt_ = 0, control_dt_ = 0;
};

}  // namespace dolsim::sanet

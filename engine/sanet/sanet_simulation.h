// One SANET simulation (thesis Ch. 6): motes, robots and the base on a shared 802.11-like channel,
// a modified AntHocNet network layer, the application layer (task selection, packet filtering,
// help requests) and the ODE robot world. RunSanet (sanet_run.cc) wraps it; tests drive it
// directly through SanetScenario and the scripting calls below.
//
// SanetSimulation is the kernel: it owns the shared state (SanetContext: config, the one event
// queue, the packet pool, positions, counters, random streams) and the parts, each in its own
// file with its own state:
//   radio_mac.h        the channel and the 802.11-like MAC
//   anthocnet.h        the network layer: routing classes, ants, hellos, route failures
//   packet_filter.h    Sec. 6.6.1's filter
//   task_allocation.h  Eq. 6.1-6.3, the data tasks T1-T3
//   help_protocol.h    T4: the help state machines of motes and robots, and the robot world
//   measurement.h      entropy and task-probability traces
// Every event goes through Dispatch, one switch over EventKind, to a part; parts call each other
// directly. No virtual call and no allocation per event in steady state (packets come from the
// pool's free list; routing tables are dense arrays indexed [node][class][destination][next hop]).
//
// Node ids: agents 0 .. motes-1 (motes), motes .. agents-1 (robots), then the base (id agents).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "dolsim/sanet/sanet_config.h"
#include "dolsim/sanet/sanet_run.h"
#include "sanet/anthocnet.h"
#include "sanet/help_protocol.h"
#include "sanet/measurement.h"
#include "sanet/packet_filter.h"
#include "sanet/radio_mac.h"
#include "sanet/sanet_context.h"
#include "sanet/task_allocation.h"

namespace dolsim::sanet {

class SanetSimulation {
 public:
  SanetSimulation(const SanetRunConfig& config, SanetScenario scenario = {});
  ~SanetSimulation();
  SanetSimulation(const SanetSimulation&) = delete;
  SanetSimulation& operator=(const SanetSimulation&) = delete;

  // Processes events up to and including time t_s (at most max_events); returns false when
  // nothing is left to do before t_s.
  bool RunUntil(double t_s, uint64_t max_events = UINT64_MAX);
  double now_s() const { return ctx_.now_s(); }
  uint64_t events() const { return ctx_.kernel.fired(); }

  // Scripting (tests).
  void StartTask(int agent, Task task) { tasks_.StartTask(agent, task); }  // ignoring Eq. 6.1
  void RaiseHelp(int mote) { help_.RaiseHelp(mote); }                     // a help event now
  void SetNodeEnabled(int node, bool enabled) { ctx_.enabled[node] = enabled ? 1 : 0; }
  void LearnBase(int agent) { tasks_.OnBaseLearned(agent); }  // as if a BaseHello had arrived
  void SendProbe(int from, int to, Task task, int bytes = 64) {  // one data packet
    tasks_.SendProbe(from, to, task, bytes);
  }
  void SendHelloNow(int node) { net_.SendHello(node); }

  // Observation.
  int motes() const { return ctx_.motes; }
  int robots() const { return ctx_.robots; }
  int agents() const { return ctx_.agents; }
  int base() const { return ctx_.base(); }
  int nodes() const { return ctx_.nodes; }
  bool is_robot(int node) const { return ctx_.is_robot(node); }
  Vec2 position(int node) const { return ctx_.pos[node]; }
  double tau(int agent, Task task) const { return tasks_.tau(agent, task); }
  std::array<double, kNumTasks> TaskProbabilities(int agent) const {  // Eq. 6.1
    return tasks_.TaskProbabilities(agent);
  }
  double filter_q(int node, Task task, int dest) const { return filter_.q(node, task, dest); }
  // When the filter last remembered a packet of (class, destination); negative if never.
  double filter_last_seen_s(int node, Task task, int dest) const {
    return filter_.last_seen_s(node, task, dest);
  }
  const RouteTuple& route(int node, Task task, int dest, int next) const {
    return net_.route(node, task, dest, next);
  }
  bool HasRoute(int node, Task task, int dest) const { return net_.HasRoute(node, task, dest); }
  bool HeardFrom(int node, int n) const { return net_.HeardFrom(node, n); }
  bool knows_base(int agent) const { return tasks_.knows_base(agent); }
  const PacketCounters& counters(PacketType t) const { return ctx_.counters[static_cast<int>(t)]; }
  const std::array<PacketCounters, kNumPacketTypes>& all_counters() const { return ctx_.counters; }
  int64_t delivered_from(int agent) const { return net_.delivered_from(agent); }
  const std::vector<HelpRecord>& help() const { return help_.help(); }
  MoteHelpState mote_help_state(int mote) const { return help_.mote_state(mote); }
  RobotHelpState robot_help_state(int robot) const { return help_.robot_state(robot); }
  Task current_task(int agent) const { return tasks_.current_task(agent); }
  int mac_queue_length(int node) const { return mac_.queue_length(node); }
  double mac_wait_s(int node) const { return mac_.wait_s(node); }
  uint64_t physics_steps() const { return help_.physics_steps(); }
  // Packets alive now (queued, buffered for a discovery, or being handled), and the most ever.
  int64_t live_packets() const { return ctx_.pool.live(); }
  int64_t peak_live_packets() const { return ctx_.pool.peak(); }
  // Counts of help messages received, by kind (tests of Figs. 6.3-6.4).
  int help_msgs_received(int node, HelpMsg kind) const { return help_.help_msgs_received(node, kind); }
  std::vector<EntropySample>& entropy_samples() { return measurement_.entropy_samples(); }
  std::vector<TaskSnapshot>& snapshots() { return measurement_.snapshots(); }

 private:
  void Dispatch(const FiredEvent& ev);

  SanetContext ctx_;
  RadioMac mac_{ctx_};
  AntHocNet net_{ctx_};
  PacketFilter filter_{ctx_};
  TaskAllocation tasks_{ctx_};
  HelpProtocol help_{ctx_};
  Measurement measurement_{ctx_};
};

}  // namespace dolsim::sanet

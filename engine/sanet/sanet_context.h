// The state every part of a SANET simulation shares, owned by SanetSimulation (the kernel):
// the config, the one event queue, the packet pool, node positions and switches, the packet
// counters and the per-node random streams. The parts (radio_mac.h, anthocnet.h, packet_filter.h,
// task_allocation.h, help_protocol.h, measurement.h) each keep their own state and reach this one
// by reference; they call each other directly (no virtual calls), and every event goes through
// SanetSimulation::Dispatch, one switch over EventKind.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <utility>
#include <vector>

#include "dolsim/core/random.h"
#include "dolsim/sanet/sanet_config.h"
#include "dolsim/sanet/sanet_run.h"
#include "sanet/event_kernel.h"
#include "sanet/packet.h"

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

// Every event of a run; SanetSimulation::Dispatch switches over it. `node` is the node the event
// concerns (-1 for run-wide events), `arg` is per kind.
enum EventKind : uint16_t {
  kEvMacAccess,          // radio_mac: contend for the medium (DIFS + backoff elapsed)
  kEvTxEnd,              // radio_mac: the node's transmission ends
  kEvMacDone,            // radio_mac: arg 1 = ACKed, 0 = failed
  kEvHello,              // anthocnet: periodic HelloMessage
  kEvBaseHello,          // anthocnet: the base's periodic BaseHello
  kEvDiscoveryTimeout,   // anthocnet: arg = DiscoveryKey(task, dest)
  kEvTaskSelect,         // task_allocation: Eq. 6.1
  kEvStreamChunk,        // task_allocation: the next chunk of a T2/T3 stream
  kEvHelpEvent,          // help_protocol: a mote's help event
  kEvMoteTimer,          // help_protocol: MT_req or the robot's announced hop time
  kEvRobotTimer,         // help_protocol: RT_req
  kEvRobotTrav,          // help_protocol: RT_trav
  kEvRobotControl,       // help_protocol: drive controller
  kEvKeepAlive,          // help_protocol: robot -> mote keep-alive
  kEvPhysics,            // help_protocol: one ODE step of the robot world
  kEvEntropy,            // measurement
  kEvSnapshot,           // measurement
};

struct SanetContext {
  SanetContext(const SanetRunConfig& config, SanetScenario s)
      : cfg(config), scenario(std::move(s)) {}

  const SanetRunConfig cfg;
  const SanetScenario scenario;
  int motes = 0, robots = 0, agents = 0, nodes = 0;
  EventKernel kernel;
  PacketPool pool;
  std::vector<Vec2> pos;          // per node
  std::vector<uint8_t> enabled;   // per node: a disabled node neither sends nor receives
  std::array<PacketCounters, kNumPacketTypes> counters{};
  std::vector<Rng> rng_task, rng_mac, rng_route;  // per node

  int base() const { return agents; }
  bool is_robot(int node) const { return node >= motes && node < agents; }
  bool is_agent(int node) const { return node < agents; }
  double now_s() const { return ToSeconds(kernel.now()); }
  PacketCounters& counter(PacketType t) { return counters[static_cast<int>(t)]; }
  Packet& P(PacketId id) { return pool[id]; }
};

}  // namespace dolsim::sanet

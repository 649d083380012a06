// The network layer (thesis Sec. 6.4): AntHocNet modified as the thesis says, with one routing
// class per task and route tuples <t, h, e, s, m, v> (Sec. 6.4.3); HelloMessages and the base's
// BaseHello; reactive forward / backward ants with the acceptance factors a1 / a2, discovery
// retries and a buffer of the packets that wait for a route; proactive ants; passive learning from
// every packet; RouteFailure. What arrives for the application goes up to help_protocol (T4) or is
// counted at the base (T1-T3).
#pragma once

#include <cstdint>
#include <vector>

#include "sanet/sanet_context.h"

namespace dolsim::sanet {

class HelpProtocol;
class PacketFilter;
class RadioMac;
class TaskAllocation;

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

class AntHocNet {
 public:
  explicit AntHocNet(SanetContext& ctx) : ctx_(ctx) {}
  void Init(RadioMac* mac, PacketFilter* filter, TaskAllocation* tasks, HelpProtocol* help);

  // Routing tables.
  const RouteTuple& route(int node, Task task, int dest, int next) const {
    return routes_[RouteIndex(node, task, dest, next)];
  }
  RouteTuple& route(int node, Task task, int dest, int next) {
    return routes_[RouteIndex(node, task, dest, next)];
  }
  bool HasRoute(int node, Task task, int dest) const;
  bool NeighbourAlive(int node, int n) const;
  bool HeardFrom(int node, int n) const { return neighbour(node, n).last_heard >= 0; }
  // The fewest hops of a valid route to dest through a live neighbour; 0 if none.
  double ShortestRouteHops(int node, Task task, int dest) const;
  // Eq. 6.6: a next hop drawn by pheromone^beta (robot_travel: by (1/h)^beta, Sec. 6.6.2);
  // -1 if no route.
  int ChooseNextHop(int node, Task task, int dest, double beta, bool robot_travel);
  // Whether packets of node's (task, dest) wait for a route discovery.
  bool DiscoveryPending(int node, Task task, int dest) const;

  // Sending. The packet's type, task, dest and fields of its kind are set; these take it over.
  void SendFromOrigin(int node, PacketId pkt);      // unicast by route, discovering it if needed
  void Transmit(int node, PacketId pkt, int mac_dest);  // one hop (mac_dest < 0: broadcast)
  void SendHello(int node);
  uint32_t NextSeq(int node) { return seq_[node]++; }

  // From the MAC.
  void OnReceive(int node, PacketId pkt);
  void OnLinkFailure(int node, PacketId pkt);  // MAC retries exhausted

  // Events.
  void OnHelloEvent(int node);
  void OnBaseHelloEvent(int node);
  void OnDiscoveryTimeout(int node, uint32_t key);

  int64_t delivered_from(int agent) const { return delivered_from_[agent]; }

 private:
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
    PacketId buffer_head = kNoPacket, buffer_tail = kNoPacket;
    int buffered = 0;
  };
  size_t RouteIndex(int node, Task task, int dest, int next) const {
    const size_t n = static_cast<size_t>(ctx_.nodes);
    return ((static_cast<size_t>(node) * kNumTasks + static_cast<size_t>(Index(task))) * n +
            static_cast<size_t>(dest)) * n + static_cast<size_t>(next);
  }
  Neighbour& neighbour(int node, int n) {
    return neighbours_[static_cast<size_t>(node) * ctx_.nodes + n];
  }
  const Neighbour& neighbour(int node, int n) const {
    return neighbours_[static_cast<size_t>(node) * ctx_.nodes + n];
  }
  AntMemory& ant(int node, int origin, Task task) {
    return ants_[(static_cast<size_t>(node) * ctx_.nodes + origin) * kNumTasks + Index(task)];
  }
  uint32_t& flood_seen(int node, int origin) {
    return flood_seen_[static_cast<size_t>(node) * ctx_.nodes + origin];
  }
  uint32_t DiscoveryKey(Task task, int dest) const {
    return static_cast<uint32_t>(Index(task) * ctx_.nodes + dest);
  }

  void LearnRoute(int node, Task task, int dest, int via, double t_hat, double hops, double e,
                  double s, bool mobile);
  void RemoveNeighbour(int node, int n);
  void StartDiscovery(int node, Task task, int dest, bool retry);
  void SendForwardAnt(int node, Task task, int dest, bool proactive, int unicast_to);
  void FlushDiscovery(int node, Task task, int dest, bool success);
  void Route(int node, PacketId pkt);  // relay or originate a unicast packet
  void SendRouteFailure(int node, PacketId failed, bool filtered);
  void OnForwardAnt(int node, PacketId pkt);
  void OnBackwardAnt(int node, PacketId pkt);
  void Deliver(int node, PacketId pkt);  // to the application

  SanetContext& ctx_;
  RadioMac* mac_ = nullptr;
  PacketFilter* filter_ = nullptr;
  TaskAllocation* tasks_ = nullptr;
  HelpProtocol* help_ = nullptr;
  std::vector<Neighbour> neighbours_;  // [node][n]
  std::vector<RouteTuple> routes_;     // [node][task][dest][next hop]
  std::vector<AntMemory> ants_;        // [node][origin][task]
  NodeTaskDestTable<Discovery> discoveries_;
  std::vector<uint32_t> flood_seen_;   // [node][origin]: last help flood sequence seen
  NodeTaskDestTable<uint32_t> sent_count_;  // data packets originated
  std::vector<double> hop_values_, hop_weights_;  // ChooseNextHop's scratch, one per node
  std::vector<uint8_t> hop_candidate_;
  std::vector<uint32_t> seq_;          // per node
  std::vector<int64_t> delivered_from_;
};

}  // namespace dolsim::sanet

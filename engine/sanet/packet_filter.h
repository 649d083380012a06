// Packet filtering (thesis Sec. 6.6.1): an agent asked to relay the first packet of another
// agent's data stream routes it with a probability that adapts per (class, destination), and
// reinforces its own task of that class (Eqs. 6.2 / 6.3) by what it decided.
#pragma once

#include <vector>

#include "sanet/sanet_context.h"

namespace dolsim::sanet {

class TaskAllocation;

// The equation of Sec. 6.6.1: probability of routing a packet. first: first packet of this class
// for this destination seen; hops: hops travelled; dt_s: time since the previous one.
double FilterRouteProbability(const FilterConfig& f, double q, bool first, int hops, double dt_s);

class PacketFilter {
 public:
  explicit PacketFilter(SanetContext& ctx) : ctx_(ctx) {}
  void Init(TaskAllocation* tasks);

  // Whether `node` relays `pkt` (a data packet addressed to it for relaying).
  bool Accepts(int node, PacketId pkt);

  double q(int node, Task task, int dest) const { return entries_(node, task, dest).q; }
  // When the filter last remembered a packet of (class, destination); negative if never.
  double last_seen_s(int node, Task task, int dest) const {
    const SimTime t = entries_(node, task, dest).last_seen;
    return t < 0 ? -1.0 : ToSeconds(t);
  }

 private:
  struct Entry {
    SimTime last_seen = -1;
    double q = 0;
  };
  SanetContext& ctx_;
  TaskAllocation* tasks_ = nullptr;
  NodeTaskDestTable<Entry> entries_;
};

}  // namespace dolsim::sanet

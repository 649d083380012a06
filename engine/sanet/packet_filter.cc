#include "sanet/packet_filter.h"

#include <algorithm>
#include <cmath>

#include "sanet/task_allocation.h"

namespace dolsim::sanet {

double FilterRouteProbability(const FilterConfig& f, double q, bool first, int hops, double dt_s) {
  if (first) return q;
  const double a1 = 1.0 - std::exp(-5.0 * hops / f.hop_threshold);
  const double a2 = 1.0 - std::exp(-f.gamma1_per_s * dt_s);
  return f.q_min + a1 * a2 * (q - f.q_min);
}

void PacketFilter::Init(TaskAllocation* tasks) {
  tasks_ = tasks;
  entries_.Assign(ctx_.nodes, Entry{-1, ctx_.cfg.filter.q_init});
}

// Sec. 6.6.1: the probabilistic rejection of others' packets.
bool PacketFilter::Accepts(int node, PacketId id) {
  const FilterConfig& f = ctx_.cfg.filter;
  const Packet& pkt = ctx_.P(id);
  if (!f.enabled || !ctx_.is_agent(node) || pkt.flood || pkt.mac_dest < 0 || pkt.task == Task::kNone) {
    return true;
  }
  Entry& e = entries_(node, pkt.task, pkt.dest);
  // Exemptions: broadcast; not the first packet of a stream; T4; source beyond D hops.
  if (!pkt.first_of_stream || pkt.task == Task::kHelp || pkt.hops > f.hop_threshold) {
    if (f.remember_every_packet) e.last_seen = ctx_.kernel.now();
    return true;
  }
  const bool first = e.last_seen < 0;
  const double dt = first ? 0.0 : ToSeconds(ctx_.kernel.now() - e.last_seen);
  const double p_route = FilterRouteProbability(f, e.q, first, pkt.hops, dt);
  e.last_seen = ctx_.kernel.now();
  const bool route = ctx_.rng_route[node].Uniform() < p_route;
  if (route) {
    e.q = std::min(e.q + f.delta_q, f.q_max);
    tasks_->Reinforce(node, pkt.task, false);  // Eq. 6.3 for each packet routed
  } else {
    e.q = std::max(e.q - f.delta_q, f.q_min);
    tasks_->Reinforce(node, pkt.task, true);  // Eq. 6.2 when rejecting
  }
  return route;
}

}  // namespace dolsim::sanet

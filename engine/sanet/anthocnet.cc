#include "sanet/anthocnet.h"

#include <algorithm>
#include <cmath>

#include "sanet/help_protocol.h"
#include "sanet/packet_filter.h"
#include "sanet/radio_mac.h"
#include "sanet/task_allocation.h"

namespace dolsim::sanet {
namespace {

constexpr int kDiscoveryBufferCap = 32;  // packets held per (class, destination) during discovery

}  // namespace

void AntHocNet::Init(RadioMac* mac, PacketFilter* filter, TaskAllocation* tasks,
                     HelpProtocol* help) {
  mac_ = mac;
  filter_ = filter;
  tasks_ = tasks;
  help_ = help;
  const size_t n = static_cast<size_t>(ctx_.nodes);
  neighbours_.assign(n * n, Neighbour{});
  routes_.assign(n * kNumTasks * n * n, RouteTuple{});
  ants_.assign(n * n * kNumTasks, AntMemory{});
  discoveries_.Assign(ctx_.nodes, Discovery{});
  flood_seen_.assign(n * n, UINT32_MAX);
  sent_count_.Assign(ctx_.nodes, 0);
  seq_.assign(n, 0);
  delivered_from_.assign(n, 0);
  hop_values_.assign(n, 0);
  hop_weights_.assign(n, 0);
  hop_candidate_.assign(n, 0);
}

bool AntHocNet::NeighbourAlive(int node, int n) const {
  const Neighbour& nb = neighbour(node, n);
  if (nb.last_heard < 0) return false;
  const double timeout = nb.mobile ? ctx_.cfg.network.hello_timeout_mobile_s
                                   : ctx_.cfg.network.hello_timeout_static_s;
  return ctx_.kernel.now() - nb.last_heard <= FromSeconds(timeout);
}

// The operator (+) of Sec. 6.4.3: Eq. 6.5 on the pheromone 1/t, the same weighted sum on h, e,
// s; m set to the new value. Nothing happens while the stored entry is invalid.
void AntHocNet::LearnRoute(int node, Task task, int dest, int via, double t_hat, double hops,
                           double e, double s, bool mobile) {
  if (dest == node || via == node) return;
  RouteTuple& r = route(node, task, dest, via);
  const double rho = 2.0 / (t_hat + hops * ctx_.cfg.network.t_hop_s);  // ((T + h T_hop)/2)^-1
  const double g = ctx_.cfg.network.pheromone_gamma;
  if (!r.present) {
    r.present = true;
    r.v = true;
    r.t = static_cast<float>(1.0 / rho);
    r.h = static_cast<float>(hops);
    r.e = static_cast<float>(e);
    r.s = static_cast<float>(s);
    r.m = mobile;
    return;
  }
  if (!r.v) return;
  r.t = static_cast<float>(1.0 / (g / r.t + (1 - g) * rho));
  r.h = static_cast<float>(g * r.h + (1 - g) * hops);
  r.e = static_cast<float>(g * r.e + (1 - g) * e);
  r.s = static_cast<float>(g * r.s + (1 - g) * s);
  r.m = mobile;
}

void AntHocNet::RemoveNeighbour(int node, int n) {
  neighbour(node, n).last_heard = -1;
  for (Task task : kTasks) {
    for (int d = 0; d < ctx_.nodes; ++d) route(node, task, d, n) = RouteTuple{};
  }
}

bool AntHocNet::HasRoute(int node, Task task, int dest) const {
  for (int n = 0; n < ctx_.nodes; ++n) {
    const RouteTuple& r = route(node, task, dest, n);
    if (r.present && r.v && NeighbourAlive(node, n)) return true;
  }
  return false;
}

double AntHocNet::ShortestRouteHops(int node, Task task, int dest) const {
  double h = 0;
  for (int n = 0; n < ctx_.nodes; ++n) {
    const RouteTuple& r = route(node, task, dest, n);
    if (r.present && r.v && NeighbourAlive(node, n) && (h == 0 || r.h < h)) h = r.h;
  }
  return h;
}

bool AntHocNet::DiscoveryPending(int node, Task task, int dest) const {
  const Discovery& d = discoveries_(node, task, dest);
  return d.buffered > 0 || ctx_.kernel.IsPending(d.timer);
}

// Eq. 6.6 with r(.) of Sec. 6.4.3 (packets) or of Sec. 6.6.2 (robot travel: 1/h).
// The candidates are exactly HasRoute's (present, valid, live neighbour), so that a route HasRoute
// sees is always chosen: Route relies on it (no route and our own packet: SendFromOrigin, which
// routes again when HasRoute holds). At the edges of the spec's ranges (beta up to 100, H in
// (0, 1e12]) v^beta under- or overflows; the weights are then taken relative to the largest v,
// (v / v_max)^beta, which keeps their proportions; with no usable magnitude at all (every v zero,
// infinite or NaN) the choice is uniform among the candidates. In range, the weights and the draw
// are the plain v^beta ones.
int AntHocNet::ChooseNextHop(int node, Task task, int dest, double beta, bool robot_travel) {
  const double H = ctx_.cfg.network.h_constant;
  double total = 0;
  int candidates = 0;
  double* const values = hop_values_.data();
  double* const weights = hop_weights_.data();
  uint8_t* const candidate = hop_candidate_.data();
  for (int n = 0; n < ctx_.nodes; ++n) {
    weights[n] = 0;
    candidate[n] = 0;
    const RouteTuple& r = route(node, task, dest, n);
    if (!r.present || !r.v || !NeighbourAlive(node, n)) continue;
    double v;
    if (n == dest) {
      v = H;
    } else if (robot_travel) {
      v = 1.0 / std::max(1.0f, r.h);
    } else {
      const double rt = r.t != 0 ? 1.0 / r.t : H;
      v = r.m ? rt / 2 : rt;
    }
    values[n] = v;
    candidate[n] = 1;
    ++candidates;
    weights[n] = std::pow(v, beta);
    total += weights[n];
  }
  if (candidates == 0) return -1;
  if (!(total > 0) || !std::isfinite(total)) {
    double v_max = 0;
    for (int n = 0; n < ctx_.nodes; ++n) {
      if (candidate[n] && values[n] > v_max) v_max = values[n];
    }
    total = 0;
    for (int n = 0; n < ctx_.nodes; ++n) {
      if (!candidate[n] || !(values[n] >= 0)) {
        weights[n] = 0;
        continue;
      }
      if (std::isinf(v_max)) {  // 1/t of a denormal t: the infinite ones take it
        weights[n] = std::isinf(values[n]) ? 1.0 : 0.0;
      } else if (v_max > 0) {
        weights[n] = std::pow(values[n] / v_max, beta);
      } else {
        weights[n] = 1.0;
      }
      total += weights[n];
    }
    if (!(total > 0) || !std::isfinite(total)) {  // e.g. every v NaN: uniform among candidates
      total = 0;
      for (int n = 0; n < ctx_.nodes; ++n) {
        weights[n] = candidate[n];
        total += weights[n];
      }
    }
  }
  double u = ctx_.rng_route[node].Uniform() * total;
  int last = -1;
  for (int n = 0; n < ctx_.nodes; ++n) {
    if (weights[n] <= 0) continue;
    last = n;
    if (u < weights[n]) return n;
    u -= weights[n];
  }
  return last;
}

// Every transmitted packet carries path statistics (Sec. 6.4.3, passive route learning).
void AntHocNet::Transmit(int node, PacketId pkt, int mac_dest) {
  Packet& p = ctx_.P(pkt);
  p.sender = static_cast<int16_t>(node);
  p.mac_dest = static_cast<int16_t>(mac_dest);
  p.sender_mobile = ctx_.is_robot(node);
  p.t_sum += static_cast<float>(mac_->NodeDelay(node));
  p.e_sum += static_cast<float>(ToSeconds(mac_->TxTime(p.bytes)) *
                                std::pow(10.0, ctx_.cfg.radio.tx_power_dbm / 10.0) * 1e-3);
  mac_->Enqueue(node, pkt);
}

void AntHocNet::SendFromOrigin(int node, PacketId pkt) {
  Packet& p = ctx_.P(pkt);
  p.origin = static_cast<int16_t>(node);
  p.hops = 0;
  const Task task = p.task;
  const int dest = p.dest;
  const PacketType type = p.type;
  if (IsData(type)) {
    uint32_t& count = sent_count_(node, task, dest);
    if (++count % static_cast<uint32_t>(std::max(1, ctx_.cfg.network.proactive_every_packets)) == 0) {
      // Proactive forward ant (Sec. 6.4.2): unicast by pheromone, broadcast with probability p.
      if (ctx_.rng_route[node].Bernoulli(ctx_.cfg.network.proactive_broadcast_p)) {
        SendForwardAnt(node, task, dest, true, -1);
      } else {
        const int n = ChooseNextHop(node, task, dest, ctx_.cfg.network.beta_disc, false);
        if (n >= 0) SendForwardAnt(node, task, dest, true, n);
      }
    }
  }
  if (HasRoute(node, task, dest)) {
    Route(node, pkt);
    return;
  }
  Discovery& d = discoveries_(node, task, dest);
  if (d.buffered >= kDiscoveryBufferCap) {
    ++ctx_.counter(type).mac_drops;
    ctx_.pool.Free(pkt);
    return;
  }
  ctx_.P(pkt).next = kNoPacket;
  if (d.buffer_tail == kNoPacket) {
    d.buffer_head = d.buffer_tail = pkt;
  } else {
    ctx_.P(d.buffer_tail).next = pkt;
    d.buffer_tail = pkt;
  }
  ++d.buffered;
  if (!ctx_.kernel.IsPending(d.timer)) StartDiscovery(node, task, dest, false);
}

void AntHocNet::StartDiscovery(int node, Task task, int dest, bool retry) {
  Discovery& d = discoveries_(node, task, dest);
  d.attempts = retry ? d.attempts + 1 : 1;
  SendForwardAnt(node, task, dest, false, -1);
  d.timer = ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.network.discovery_timeout_s),
                                   kEvDiscoveryTimeout, node, DiscoveryKey(task, dest));
}

void AntHocNet::OnDiscoveryTimeout(int node, uint32_t key) {
  const Task task = TaskOf(static_cast<int>(key / static_cast<uint32_t>(ctx_.nodes)));
  const int dest = static_cast<int>(key % static_cast<uint32_t>(ctx_.nodes));
  Discovery& d = discoveries_(node, task, dest);
  d.timer = EventHandle{};
  if (HasRoute(node, task, dest)) {
    FlushDiscovery(node, task, dest, true);
  } else if (d.attempts <= ctx_.cfg.network.discovery_retries) {
    StartDiscovery(node, task, dest, true);
  } else {
    FlushDiscovery(node, task, dest, false);
  }
}

void AntHocNet::SendForwardAnt(int node, Task task, int dest, bool proactive, int unicast_to) {
  const PacketId id = ctx_.pool.New();
  Packet& p = ctx_.P(id);
  p.type = PacketType::kRouteDiscovery;
  p.task = task;
  p.origin = static_cast<int16_t>(node);
  p.dest = static_cast<int16_t>(dest);
  p.proactive = proactive;
  p.seq = NextSeq(node);
  p.path_len = 1;
  p.path[0] = static_cast<int16_t>(node);
  p.bytes = ctx_.cfg.network.control_packet_bytes + 2 * p.path_len;
  ++ctx_.counter(PacketType::kRouteDiscovery).originated;
  // The origin remembers its own ant so that copies coming back are not accepted.
  AntMemory& mem = ant(node, node, task);
  mem.seq = p.seq;
  mem.best_hops = 0;
  Transmit(node, id, unicast_to);
}

void AntHocNet::FlushDiscovery(int node, Task task, int dest, bool success) {
  Discovery& d = discoveries_(node, task, dest);
  ctx_.kernel.Cancel(d.timer);
  PacketId id = d.buffer_head;
  d.buffer_head = d.buffer_tail = kNoPacket;
  d.buffered = 0;
  d.attempts = 0;
  while (id != kNoPacket) {
    const PacketId next = ctx_.P(id).next;
    ctx_.P(id).next = kNoPacket;
    if (success && HasRoute(node, task, dest)) {
      Route(node, id);
    } else {
      // No route (Sec. 6.4.3): the network layer tells the application (ERROR).
      const Packet& p = ctx_.P(id);
      ++ctx_.counter(p.type).route_failures;
      if (ctx_.is_agent(node) && p.origin == node) tasks_->OnTaskFailure(node, p.task, p.instance);
      ctx_.pool.Free(id);
    }
    id = next;
  }
}

// Relays (or originates, once a route exists) a unicast packet toward p.dest.
void AntHocNet::Route(int node, PacketId pkt) {
  const Packet& p = ctx_.P(pkt);
  if (p.hops >= ctx_.cfg.network.max_hops) {
    ctx_.pool.Free(pkt);
    return;
  }
  const int n = ChooseNextHop(node, p.task, p.dest, ctx_.cfg.network.beta_rout, false);
  if (n < 0) {
    if (p.origin == node) {  // our own packet lost its routes: discover again
      --sent_count_(node, p.task, p.dest);
      SendFromOrigin(node, pkt);
      return;
    }
    if (p.type != PacketType::kRouteFailure) SendRouteFailure(node, pkt, false);
    ctx_.pool.Free(pkt);
    return;
  }
  Transmit(node, pkt, n);
}

void AntHocNet::SendRouteFailure(int node, PacketId failed_id, bool filtered) {
  const Packet& failed = ctx_.P(failed_id);
  if (failed.origin < 0 || failed.origin == node) return;
  const PacketType failed_type = failed.type;
  const Task failed_task = failed.task;
  const int16_t failed_origin = failed.origin, failed_dest = failed.dest;
  const uint32_t failed_instance = failed.instance;
  ++ctx_.counter(failed_type).route_failures;
  const PacketId id = ctx_.pool.New();  // `failed` is not read from here on
  Packet& p = ctx_.P(id);
  p.type = PacketType::kRouteFailure;
  p.task = failed_task;
  p.origin = static_cast<int16_t>(node);
  p.dest = failed_origin;
  p.failed_type = failed_type;
  p.failed_task = failed_task;
  p.failed_filtered = filtered;
  p.failed_dest = failed_dest;
  p.instance = failed_instance;
  p.bytes = ctx_.cfg.network.control_packet_bytes;
  ++ctx_.counter(PacketType::kRouteFailure).originated;
  const int n = ChooseNextHop(node, p.task, p.dest, ctx_.cfg.network.beta_rout, false);
  if (n < 0) {
    ctx_.pool.Free(id);
    return;
  }
  Transmit(node, id, n);
}

void AntHocNet::OnLinkFailure(int node, PacketId pkt) {
  Packet& p = ctx_.P(pkt);
  RemoveNeighbour(node, p.mac_dest);  // exhausted MAC retries: the link counts as broken
  switch (p.type) {
    case PacketType::kRouteDiscoveryResponse:
    case PacketType::kRouteDiscovery:
    case PacketType::kHello:
    case PacketType::kBaseHello:
      ++ctx_.counter(p.type).mac_drops;
      ctx_.pool.Free(pkt);
      return;
    default:
      // Undo the statistics of the failed hop and route again (another hop, or RouteFailure).
      p.t_sum -= static_cast<float>(mac_->NodeDelay(node));
      if (p.origin == node && p.type != PacketType::kRouteFailure) {
        --sent_count_(node, p.task, p.dest);
        SendFromOrigin(node, pkt);
      } else {
        Route(node, pkt);
      }
  }
}

void AntHocNet::SendHello(int node) {
  if (!ctx_.enabled[node]) return;
  const PacketId id = ctx_.pool.New();
  Packet& p = ctx_.P(id);
  p.type = PacketType::kHello;
  p.origin = static_cast<int16_t>(node);
  p.base_known = node == ctx_.base() || (ctx_.is_agent(node) && tasks_->knows_base(node));
  p.bytes = ctx_.cfg.network.control_packet_bytes;
  ++ctx_.counter(PacketType::kHello).originated;
  Transmit(node, id, -1);
}

void AntHocNet::OnHelloEvent(int node) {
  SendHello(node);
  ctx_.kernel.ScheduleIn(FromSeconds(ctx_.is_robot(node) ? ctx_.cfg.network.hello_period_robot_s
                                                         : ctx_.cfg.network.hello_period_mote_s),
                         kEvHello, node);
}

void AntHocNet::OnBaseHelloEvent(int node) {
  if (ctx_.enabled[node]) {
    const PacketId id = ctx_.pool.New();
    Packet& p = ctx_.P(id);
    p.type = PacketType::kBaseHello;
    p.origin = static_cast<int16_t>(node);
    p.bytes = ctx_.cfg.network.control_packet_bytes;
    ++ctx_.counter(PacketType::kBaseHello).originated;
    Transmit(node, id, -1);
  }
  ctx_.kernel.ScheduleIn(FromSeconds(ctx_.cfg.scenario.base_hello_period_s), kEvBaseHello, node);
}

// `id` is the sender's packet, alive and unchanged until its MAC is done with it: never written
// here, and re-read through its id after anything that may allocate.
void AntHocNet::OnReceive(int node, PacketId id) {
  const Packet& in = ctx_.P(id);
  const int from = in.sender;
  Neighbour& nb = neighbour(node, from);
  nb.last_heard = ctx_.kernel.now();
  nb.mobile = in.sender_mobile;
  const int hops = in.hops + 1;
  const double margin = std::min(static_cast<double>(in.s_min), mac_->LinkMarginDb(node, from));
  switch (in.type) {
    case PacketType::kHello:
    case PacketType::kBaseHello: {
      // A neighbour is a one-hop route in every class.
      for (Task task : kTasks) {
        LearnRoute(node, task, from, from, mac_->NodeDelay(node), 1, in.e_sum, margin,
                   in.sender_mobile);
      }
      if (ctx_.is_agent(node) && !tasks_->knows_base(node) &&
          (in.type == PacketType::kBaseHello || in.base_known)) {
        tasks_->OnBaseLearned(node);
      }
      return;
    }
    case PacketType::kRouteDiscoveryResponse:
      OnBackwardAnt(node, id);
      return;
    default:
      break;
  }
  // Passive route learning from every packet toward its origin (Sec. 6.4.3).
  if (in.task != Task::kNone && in.origin >= 0) {
    LearnRoute(node, in.task, in.origin, from, in.t_sum, hops, in.e_sum, margin, in.sender_mobile);
  }
  if (in.type == PacketType::kRouteDiscovery) {
    OnForwardAnt(node, id);
    return;
  }
  if (in.flood) {  // help request broadcast: deliver once, rebroadcast once
    uint32_t& seen = flood_seen(node, in.origin);
    if (in.origin == node || (seen != UINT32_MAX && in.seq <= seen)) return;
    seen = in.seq;
    Deliver(node, id);
    if (hops < ctx_.cfg.network.max_hops && ctx_.enabled[node]) {
      const PacketId copy = ctx_.pool.Clone(id);
      Packet& c = ctx_.P(copy);
      c.hops = static_cast<int16_t>(hops);
      c.s_min = static_cast<float>(margin);
      Transmit(node, copy, -1);
    }
    return;
  }
  if (in.dest == node) {
    if (in.type == PacketType::kRouteFailure) {
      // The route through `from` failed for (class, destination) unless the packet was filtered.
      if (!in.failed_filtered && in.failed_dest >= 0 && in.failed_task != Task::kNone) {
        route(node, in.failed_task, in.failed_dest, from) = RouteTuple{};
      }
      if (ctx_.is_agent(node) && IsData(in.failed_type)) {
        tasks_->OnTaskFailure(node, in.failed_task, in.instance);
      }
      return;
    }
    Deliver(node, id);
    return;
  }
  if (in.dest < 0) return;
  // A packet to relay: our own copy, one hop further.
  const PacketType type = in.type;
  const PacketId copy = ctx_.pool.Clone(id);
  Packet& c = ctx_.P(copy);
  c.hops = static_cast<int16_t>(hops);
  c.s_min = static_cast<float>(margin);
  if (IsData(type) && !filter_->Accepts(node, copy)) {
    ++ctx_.counter(type).filtered;
    SendRouteFailure(node, copy, true);
    ctx_.pool.Free(copy);
    return;
  }
  Route(node, copy);
}

// Forward ant (Sec. 6.4.1): acceptance factors a1 / a2, unicast by Eq. 6.4 with beta_disc where a
// route is known, broadcast otherwise; the destination answers with a backward ant.
void AntHocNet::OnForwardAnt(int node, PacketId id) {
  const Packet& in = ctx_.P(id);
  const int hops = in.hops + 1;
  for (int k = 0; k < in.path_len; ++k) {
    if (in.path[k] == node) return;  // loop
  }
  const int first_hop = in.path_len > 1 ? in.path[1] : node;
  AntMemory& mem = ant(node, in.origin, in.task);
  if (mem.seq != in.seq) {
    mem.seq = in.seq;
    mem.best_hops = static_cast<int16_t>(hops);
    mem.first_hop = static_cast<int16_t>(first_hop);
  } else {
    const double a = first_hop == mem.first_hop ? ctx_.cfg.network.a1 : ctx_.cfg.network.a2;
    if (hops - mem.best_hops > a * mem.best_hops) return;  // worse than a times the best
    if (hops < mem.best_hops) {
      mem.best_hops = static_cast<int16_t>(hops);
      mem.first_hop = static_cast<int16_t>(first_hop);
    }
  }
  if (in.path_len >= kMaxPath || hops >= ctx_.cfg.network.max_hops || !ctx_.enabled[node]) return;
  if (node == in.dest) {
    const PacketId bid = ctx_.pool.New();  // `in` is not read from here on
    const Packet& fwd = ctx_.P(id);
    Packet& b = ctx_.P(bid);
    b.type = PacketType::kRouteDiscoveryResponse;
    b.task = fwd.task;
    b.origin = static_cast<int16_t>(node);
    b.dest = fwd.origin;
    b.high_priority = true;
    b.path = fwd.path;
    b.path_len = fwd.path_len;
    b.path_pos = static_cast<int8_t>(fwd.path_len - 1);  // index of the next node to visit
    b.hops = 0;
    b.ant_t = 0;
    b.bytes = ctx_.cfg.network.control_packet_bytes + 2 * b.path_len;
    ++ctx_.counter(PacketType::kRouteDiscoveryResponse).originated;
    b.sender = static_cast<int16_t>(node);
    Transmit(node, bid, b.path[b.path_pos]);
    return;
  }
  const PacketId fid = ctx_.pool.Clone(id);  // `in` is not read from here on
  Packet& p = ctx_.P(fid);
  p.hops = static_cast<int16_t>(hops);
  p.path[p.path_len++] = static_cast<int16_t>(node);
  p.bytes = ctx_.cfg.network.control_packet_bytes + 2 * p.path_len;
  const int n = ChooseNextHop(node, p.task, p.dest, ctx_.cfg.network.beta_disc, false);
  Transmit(node, fid, n);  // n < 0: broadcast
}

// Backward ant: estimates T = sum (Q_MAC + 1) T_MAC along the path and updates Eq. 6.5.
void AntHocNet::OnBackwardAnt(int node, PacketId id) {
  const Packet& in = ctx_.P(id);
  const int from = in.sender;
  const int hops = in.hops + 1;
  const double t_hat = mac_->NodeDelay(node) + in.ant_t;
  const double margin = std::min(static_cast<double>(in.s_min), mac_->LinkMarginDb(node, from));
  LearnRoute(node, in.task, in.origin, from, t_hat, hops, in.e_sum, margin, in.sender_mobile);
  if (node == in.dest) {  // the ant's origin: the discovery succeeded
    const Task task = in.task;
    const int origin = in.origin;
    const Discovery& d = discoveries_(node, task, origin);
    if (d.buffer_head != kNoPacket || ctx_.kernel.IsPending(d.timer)) {
      FlushDiscovery(node, task, origin, true);
    }
    return;
  }
  if (in.path_pos <= 0 || !ctx_.enabled[node]) return;
  const PacketId bid = ctx_.pool.Clone(id);  // `in` is not read from here on
  Packet& p = ctx_.P(bid);
  p.hops = static_cast<int16_t>(hops);
  p.ant_t = static_cast<float>(t_hat);
  p.s_min = static_cast<float>(margin);
  --p.path_pos;
  Transmit(node, bid, p.path[p.path_pos]);
}

void AntHocNet::Deliver(int node, PacketId id) {
  const Packet& pkt = ctx_.P(id);
  if (node == ctx_.base()) {
    if (IsData(pkt.type)) {
      ++ctx_.counter(pkt.type).delivered_to_base;
      ++delivered_from_[pkt.origin];
    }
    return;
  }
  if (pkt.type != PacketType::kHelpRequest) return;
  help_->OnMessage(node, id);
}

}  // namespace dolsim::sanet

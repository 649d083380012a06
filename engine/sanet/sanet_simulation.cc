#include "sanet/sanet_simulation.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>

#include "dolsim/engine/social_entropy.h"

namespace dolsim::sanet {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kHelpClass = 3;  // T4
constexpr uint32_t kNoPacket = UINT32_MAX;
constexpr double kSifsUs = 10;
constexpr int kAckBytes = 14;
constexpr int kDiscoveryBufferCap = 32;  // packets held per (class, destination) during discovery

PacketType DataType(int task) {
  switch (task) {
    case 0: return PacketType::kTemperature;
    case 1: return PacketType::kSound;
    case 2: return PacketType::kVideo;
    default: return PacketType::kHelpRequest;
  }
}
bool IsData(PacketType t) {
  return t == PacketType::kTemperature || t == PacketType::kSound || t == PacketType::kVideo;
}

}  // namespace

double FilterRouteProbability(const FilterConfig& f, double q, bool first, int hops, double dt_s) {
  if (first) return q;
  const double a1 = 1.0 - std::exp(-5.0 * hops / f.hop_threshold);
  const double a2 = 1.0 - std::exp(-f.gamma1_per_s * dt_s);
  return f.q_min + a1 * a2 * (q - f.q_min);
}

SanetSimulation::SanetSimulation(const SanetRunConfig& config, SanetScenario scenario)
    : cfg_(config), scenario_(std::move(scenario)) {
  const ScenarioConfig& sc = cfg_.scenario;
  const double side = sc.area_side_m;
  // Placement (Sec. 6.7): motes on the jittered grid (instance stream), robots at the corners.
  std::vector<Vec2> motes = scenario_.motes, robots = scenario_.robots;
  if (motes.empty()) {
    const int n = sc.mote_grid_n;
    const double cell = side / n;
    for (int row = 0; row < n; ++row) {
      for (int col = 0; col < n; ++col) {
        const int m = row * n + col;
        Rng rng = Rng::Stream(cfg_.instance_seed, 0x100000 + static_cast<uint64_t>(m));
        // Uniform in the disc of radius mote_jitter_m around the grid point.
        const double r = sc.mote_jitter_m * std::sqrt(rng.Uniform());
        const double a = 2 * kPi * rng.Uniform();
        motes.push_back(Vec2{(col + 0.5) * cell + r * std::cos(a), (row + 0.5) * cell + r * std::sin(a)});
      }
    }
  }
  if (robots.empty()) {
    const int per_corner = sc.robots / 4;
    const double in = sc.corner_inset_m;
    const Vec2 corners[4] = {{in, in}, {side - in, in}, {side - in, side - in}, {in, side - in}};
    const Vec2 along[4] = {{1, 0}, {0, 1}, {-1, 0}, {0, -1}};  // along the wall, inside the area
    for (int c = 0; c < 4; ++c) {
      for (int k = 0; k < per_corner; ++k) {
        robots.push_back(Vec2{corners[c].x + along[c].x * k * sc.corner_spacing_m,
                              corners[c].y + along[c].y * k * sc.corner_spacing_m});
      }
    }
  }
  motes_ = static_cast<int>(motes.size());
  robots_ = static_cast<int>(robots.size());
  agents_ = motes_ + robots_;
  nodes_ = agents_ + 1;
  pos_ = motes;
  pos_.insert(pos_.end(), robots.begin(), robots.end());
  pos_.push_back(scenario_.base.value_or(Vec2{0, side}));
  enabled_.assign(nodes_, 1);

  world_ = std::make_unique<RobotWorld>(cfg_.robot, cfg_.run_seed, robots_);
  for (int r = 0; r < robots_; ++r) world_->Place(r, robots[r].x, robots[r].y);

  // Radio constants. Log-distance: received iff Ptx - 10 n log10(d) >= Pdefault - 10 n log10(range).
  const RadioConfig& rc = cfg_.radio;
  range_eff_m_ = rc.range_m;
  if (rc.propagation == PropagationModel::kLogDistance) {
    range_eff_m_ = rc.range_m * std::pow(10.0, (rc.tx_power_dbm - RadioConfig{}.tx_power_dbm) /
                                                    (10.0 * rc.path_loss_exponent));
  }
  range2_ = range_eff_m_ * range_eff_m_;
  difs_ = static_cast<SimTime>(rc.difs_us) * 1000;
  slot_ = static_cast<SimTime>(rc.slot_us) * 1000;
  sifs_ = static_cast<SimTime>(kSifsUs * 1000);
  ack_time_ = TxTime(kAckBytes - rc.mac_header_bytes);
  cca_ = slot_ / 2;  // a transmission is sensed half a slot after it starts
  physics_dt_ = FromSeconds(cfg_.robot.physics_step_s);
  control_dt_ = FromSeconds(cfg_.robot.control_period_s);

  const size_t n = static_cast<size_t>(nodes_);
  macs_.resize(n);
  for (Mac& m : macs_) {
    m.queue.assign(static_cast<size_t>(std::max(1, rc.mac_queue_capacity)), kNoPacket);
    m.cw = rc.cw_min;
    m.receivers.reserve(n);
  }
  neighbours_.assign(n * n, Neighbour{});
  routes_.assign(n * kNumTasks * n * n, RouteTuple{});
  ants_.assign(n * n * kNumTasks, AntMemory{});
  discoveries_.assign(n * kNumTasks * n, Discovery{});
  filters_.assign(n * kNumTasks * n, FilterEntry{-1, cfg_.filter.q_init});
  flood_seen_.assign(n * n, UINT32_MAX);
  sent_count_.assign(n * kNumTasks * n, 0);
  seq_.assign(n, 0);
  delivered_from_.assign(n, 0);
  help_rx_.assign(n * 8, 0);
  pool_.reserve(4096);
  agents_state_.resize(static_cast<size_t>(agents_));
  for (int a = 0; a < agents_; ++a) {
    AgentState& s = agents_state_[a];
    s.tau.fill(cfg_.app.tau_init);
    if (is_robot(a)) s.buffer.assign(static_cast<size_t>(motes_), HelpBufferEntry{});
  }
  for (int i = 0; i < nodes_; ++i) {
    rng_task_.push_back(Rng::Stream(cfg_.run_seed, 0x1000 + static_cast<uint64_t>(i)));
    rng_mac_.push_back(Rng::Stream(cfg_.run_seed, 0x2000 + static_cast<uint64_t>(i)));
    rng_route_.push_back(Rng::Stream(cfg_.run_seed, 0x3000 + static_cast<uint64_t>(i)));
  }

  // Periodic network and application events.
  if (scenario_.hellos) {
    for (int i = 0; i < nodes_; ++i) {
      const double period = is_robot(i) ? cfg_.network.hello_period_robot_s
                                        : cfg_.network.hello_period_mote_s;
      kernel_.ScheduleAt(FromSeconds(period * rng_route_[i].Uniform()), kEvHello, i);
    }
  }
  if (scenario_.base_hello) kernel_.ScheduleAt(0, kEvBaseHello, base());
  // Help events: each mote's unit-rate Poisson times (instance stream) scaled by 1/density, so
  // runs of one instance see the same events in the same order at every help density.
  if (scenario_.help_events && sc.help_density_per_s > 0) {
    for (int m = 0; m < motes_; ++m) {
      Rng rng = Rng::Stream(cfg_.instance_seed, 0x200000 + static_cast<uint64_t>(m));
      double unit_t = 0;
      for (;;) {
        unit_t += -std::log(1.0 - rng.Uniform());
        const double t = unit_t / sc.help_density_per_s;
        if (t > cfg_.duration_s) break;
        kernel_.ScheduleAt(FromSeconds(t), kEvHelpEvent, m);
      }
    }
  }
  if (cfg_.measurement.entropy_period_s > 0) kernel_.ScheduleAt(0, kEvEntropy, -1, 0, 100);
  if (cfg_.measurement.snapshot_period_s > 0) kernel_.ScheduleAt(0, kEvSnapshot, -1, 0, 100);
}

SanetSimulation::~SanetSimulation() = default;

bool SanetSimulation::RunUntil(double t_s, uint64_t max_events) {
  const SimTime until = FromSeconds(t_s);
  FiredEvent ev;
  for (uint64_t k = 0; k < max_events; ++k) {
    if (!kernel_.PopNext(until, &ev)) {
      kernel_.AdvanceTo(until);
      return false;
    }
    Dispatch(ev);
  }
  return true;
}

void SanetSimulation::Dispatch(const FiredEvent& ev) {
  const int n = ev.node;
  switch (static_cast<EventKind>(ev.kind)) {
    case kEvMacAccess: MacAccess(n); break;
    case kEvTxEnd: MacTxEnd(n); break;
    case kEvMacDone: MacDone(n, ev.arg != 0); break;
    case kEvHello:
      SendHello(n);
      kernel_.ScheduleIn(FromSeconds(is_robot(n) ? cfg_.network.hello_period_robot_s
                                                 : cfg_.network.hello_period_mote_s),
                         kEvHello, n);
      break;
    case kEvBaseHello: {
      if (enabled_[n]) {
        const uint32_t id = NewPacket();
        Packet& p = P(id);
        p.type = PacketType::kBaseHello;
        p.origin = static_cast<int16_t>(n);
        p.bytes = cfg_.network.control_packet_bytes;
        ++counters_[static_cast<int>(PacketType::kBaseHello)].originated;
        Transmit(n, id, -1);
      }
      kernel_.ScheduleIn(FromSeconds(cfg_.scenario.base_hello_period_s), kEvBaseHello, n);
      break;
    }
    case kEvDiscoveryTimeout: {
      const int task = static_cast<int>(ev.arg / nodes_), dest = static_cast<int>(ev.arg % nodes_);
      Discovery& d = discoveries_[(static_cast<size_t>(n) * kNumTasks + task) * nodes_ + dest];
      d.timer = EventHandle{};
      if (HasRoute(n, task, dest)) {
        FlushDiscovery(n, task, dest, true);
      } else if (d.attempts <= cfg_.network.discovery_retries) {
        StartDiscovery(n, task, dest, true);
      } else {
        FlushDiscovery(n, task, dest, false);
      }
      break;
    }
    case kEvTaskSelect: SelectTask(n); break;
    case kEvStreamChunk: SendChunk(n); break;
    case kEvHelpEvent: RaiseHelp(n); break;
    case kEvMoteTimer: MoteTimer(n); break;
    case kEvRobotTimer: RobotTimer(n); break;
    case kEvRobotTrav:
      agents_state_[n].trav_timer = EventHandle{};
      RobotFail(n, true);
      break;
    case kEvRobotControl: RobotControl(n); break;
    case kEvKeepAlive: {
      AgentState& s = agents_state_[n];
      s.keepalive_timer = EventHandle{};
      if (s.assigned && s.robot_state != RobotHelpState::kIdle) {
        SendHelpMsg(n, s.help_dest, HelpMsg::kKeepAlive, false, false, false, s.help_id);
        s.keepalive_timer = kernel_.ScheduleIn(FromSeconds(cfg_.app.keepalive_period_s),
                                               kEvKeepAlive, n);
      }
      break;
    }
    case kEvPhysics: {
      physics_scheduled_ = false;
      world_->Step();
      for (int r = 0; r < robots_; ++r) {
        if (world_->active(r)) world_->Position(r, &pos_[motes_ + r].x, &pos_[motes_ + r].y);
      }
      if (world_->any_active()) {
        physics_scheduled_ = true;
        kernel_.ScheduleIn(physics_dt_, kEvPhysics, -1, 0, -10);
      }
      break;
    }
    case kEvEntropy:
      SampleEntropy();
      kernel_.ScheduleIn(FromSeconds(cfg_.measurement.entropy_period_s), kEvEntropy, -1, 0, 100);
      break;
    case kEvSnapshot:
      Snapshot();
      kernel_.ScheduleIn(FromSeconds(cfg_.measurement.snapshot_period_s), kEvSnapshot, -1, 0, 100);
      break;
  }
}

// ---------------------------------------------------------------------------------------------
// Packets

uint32_t SanetSimulation::NewPacket() {
  uint32_t id;
  if (free_packets_ != kNoPacket) {
    id = free_packets_;
    free_packets_ = pool_[id].next;
    pool_[id] = Packet{};
  } else {
    id = static_cast<uint32_t>(pool_.size());
    pool_.emplace_back();
  }
  return id;
}

void SanetSimulation::FreePacket(uint32_t id) {
  pool_[id].next = free_packets_;
  free_packets_ = id;
}

// ---------------------------------------------------------------------------------------------
// Radio and MAC (802.11-like DCF: DIFS + random backoff, carrier sense, unicast ACK abstraction)

bool SanetSimulation::InRange(int a, int b) const {
  const double dx = pos_[a].x - pos_[b].x, dy = pos_[a].y - pos_[b].y;
  return dx * dx + dy * dy <= range2_;
}

// SNR margin of a link over the reception threshold (dB), log-distance with the configured
// exponent: the "s" of the route tuples.
double SanetSimulation::LinkMarginDb(int a, int b) const {
  const double d = std::max(1.0, std::hypot(pos_[a].x - pos_[b].x, pos_[a].y - pos_[b].y));
  return 10.0 * cfg_.radio.path_loss_exponent * std::log10(range_eff_m_ / d);
}

SimTime SanetSimulation::TxTime(int bytes) const {
  const double bits = 8.0 * (bytes + cfg_.radio.mac_header_bytes);
  return static_cast<SimTime>(cfg_.radio.phy_overhead_us) * 1000 +
         static_cast<SimTime>(std::llround(bits / cfg_.radio.bitrate_bps * 1e9));
}

SimTime SanetSimulation::Backoff(int node, int cw) {
  const uint64_t slots = rng_mac_[node].Next() % static_cast<uint64_t>(cw + 1);
  return difs_ + static_cast<SimTime>(slots) * slot_;
}

void SanetSimulation::MacEnqueue(int node, uint32_t pkt) {
  Mac& m = macs_[node];
  const int cap = static_cast<int>(m.queue.size());
  Packet& p = P(pkt);
  if (m.q_size >= cap) {
    ++counters_[static_cast<int>(p.type)].mac_drops;
    FreePacket(pkt);
    return;
  }
  p.enqueued = kernel_.now();
  if (p.high_priority && m.q_size > 0) {
    // Backward ants go first (Sec. 6.4.1); the head may be in transmission, so insert behind it.
    const int insert_at = m.busy ? 1 : 0;
    for (int k = m.q_size; k > insert_at; --k) {
      m.queue[(m.q_head + k) % cap] = m.queue[(m.q_head + k - 1) % cap];
    }
    m.queue[(m.q_head + insert_at) % cap] = pkt;
  } else {
    m.queue[(m.q_head + m.q_size) % cap] = pkt;
  }
  ++m.q_size;
  MacTryStart(node);
}

void SanetSimulation::MacTryStart(int node) {
  Mac& m = macs_[node];
  if (m.busy || m.q_size == 0) return;
  m.busy = true;
  m.current = m.queue[m.q_head];
  m.retries = 0;
  m.cw = cfg_.radio.cw_min;
  kernel_.ScheduleIn(Backoff(node, m.cw), kEvMacAccess, node);
}

bool SanetSimulation::CarrierBusy(int node, SimTime* busy_until) const {
  const SimTime now = kernel_.now();
  bool busy = false;
  SimTime until = now;
  for (int j = 0; j < nodes_; ++j) {
    const Mac& o = macs_[j];
    if (j == node || !o.transmitting || o.tx_start + cca_ > now || !InRange(node, j)) continue;
    busy = true;
    until = std::max(until, o.tx_end);
  }
  *busy_until = until;
  return busy;
}

void SanetSimulation::MacAccess(int node) {
  Mac& m = macs_[node];
  if (!enabled_[node]) {  // a disabled node drops what it holds
    MacDone(node, false);
    return;
  }
  SimTime busy_until;
  if (CarrierBusy(node, &busy_until)) {
    // Defer: wait for the medium, then DIFS and a fresh backoff from the current window.
    kernel_.ScheduleAt(busy_until + Backoff(node, m.cw), kEvMacAccess, node);
    return;
  }
  Packet& p = P(m.current);
  const SimTime now = kernel_.now();
  if (m.retries == 0) {
    const double w = cfg_.radio.mac_wait_ewma_weight;
    m.wait_avg_s = (1 - w) * m.wait_avg_s + w * ToSeconds(now - p.enqueued);
  }
  const SimTime dur = TxTime(p.bytes);
  m.transmitting = true;
  m.tx_start = now;
  m.tx_end = now + dur;
  if (m.rx_until > now) m.rx_ok = false;  // half duplex: what it was receiving is lost
  ++counters_[static_cast<int>(p.type)].transmissions;
  m.receivers.clear();
  for (int j = 0; j < nodes_; ++j) {
    if (j == node || !enabled_[j] || !InRange(node, j)) continue;
    Mac& r = macs_[j];
    if (r.transmitting) continue;
    if (r.rx_until > now) {  // overlapping signals at j: both lost (Sec. 3.3.1 snrEval/decider)
      r.rx_ok = false;
      r.rx_until = std::max(r.rx_until, m.tx_end);
      ++counters_[static_cast<int>(p.type)].collisions;
      continue;
    }
    r.rx_from = node;
    r.rx_ok = true;
    r.rx_until = m.tx_end;
    m.receivers.push_back(static_cast<int16_t>(j));
  }
  kernel_.ScheduleAt(m.tx_end, kEvTxEnd, node, 0, -5);
}

void SanetSimulation::MacTxEnd(int node) {
  Mac& m = macs_[node];
  m.transmitting = false;
  const uint32_t id = m.current;
  const Packet& p = P(id);
  bool acked = false;
  // Deliver after the loop bookkeeping: receivers may enqueue packets of their own.
  for (int16_t j : m.receivers) {
    Mac& r = macs_[j];
    if (r.rx_from != node) continue;
    r.rx_from = -1;
    if (!r.rx_ok) {
      ++counters_[static_cast<int>(p.type)].collisions;
      continue;
    }
    if (p.mac_dest >= 0 && p.mac_dest != j) continue;  // not addressed to j
    if (p.mac_dest == j) acked = true;
    OnReceive(j, P(id));
  }
  if (P(id).mac_dest < 0) {
    MacDone(node, true);
  } else if (acked) {
    kernel_.ScheduleIn(sifs_ + ack_time_, kEvMacDone, node, 1);  // ACK abstraction
  } else if (m.retries < cfg_.radio.mac_retries) {
    ++m.retries;
    m.cw = std::min(2 * m.cw + 1, cfg_.radio.cw_max);
    kernel_.ScheduleIn(sifs_ + ack_time_ + Backoff(node, m.cw), kEvMacAccess, node);
  } else {
    MacDone(node, false);
  }
}

void SanetSimulation::MacDone(int node, bool success) {
  Mac& m = macs_[node];
  const int cap = static_cast<int>(m.queue.size());
  const uint32_t id = m.current;
  m.q_head = (m.q_head + 1) % cap;
  --m.q_size;
  m.busy = false;
  m.current = kNoPacket;
  if (success || P(id).mac_dest < 0) {
    FreePacket(id);
  } else if (!enabled_[node]) {
    ++counters_[static_cast<int>(P(id).type)].mac_drops;
    FreePacket(id);
  } else {
    OnLinkFailure(node, id);
  }
  MacTryStart(node);
}

// ---------------------------------------------------------------------------------------------
// Network layer: AntHocNet with per-class tables of <t, h, e, s, m, v> (Sec. 6.4)

bool SanetSimulation::NeighbourAlive(int node, int n) const {
  const Neighbour& nb = neighbours_[static_cast<size_t>(node) * nodes_ + n];
  if (nb.last_heard < 0) return false;
  const double timeout = nb.mobile ? cfg_.network.hello_timeout_mobile_s
                                   : cfg_.network.hello_timeout_static_s;
  return kernel_.now() - nb.last_heard <= FromSeconds(timeout);
}

double SanetSimulation::NodeDelay(int node) const {
  const Mac& m = macs_[node];
  return (m.q_size + 1) * m.wait_avg_s;  // T^i = (Q_MAC + 1) T^_MAC
}

// The operator (+) of Sec. 6.4.3: Eq. 6.5 on the pheromone 1/t, the same weighted sum on h, e,
// s; m set to the new value. Nothing happens while the stored entry is invalid.
void SanetSimulation::LearnRoute(int node, int task, int dest, int via, double t_hat,
                                 double hops, double e, double s, bool mobile) {
  if (dest == node || via == node) return;
  RouteTuple& r = R(node, task, dest, via);
  const double rho = 2.0 / (t_hat + hops * cfg_.network.t_hop_s);  // rho = ((T + h T_hop)/2)^-1
  const double g = cfg_.network.pheromone_gamma;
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

void SanetSimulation::RemoveNeighbour(int node, int n) {
  neighbours_[static_cast<size_t>(node) * nodes_ + n].last_heard = -1;
  for (int task = 0; task < kNumTasks; ++task) {
    for (int d = 0; d < nodes_; ++d) R(node, task, d, n) = RouteTuple{};
  }
}

bool SanetSimulation::HasRoute(int node, int task, int dest) const {
  for (int n = 0; n < nodes_; ++n) {
    const RouteTuple& r = route(node, task, dest, n);
    if (r.present && r.v && NeighbourAlive(node, n)) return true;
  }
  return false;
}

// Eq. 6.6 with r(.) of Sec. 6.4.3 (packets) or of Sec. 6.6.2 (robot travel: 1/h).
int SanetSimulation::ChooseNextHop(int node, int task, int dest, double beta, bool robot_travel) {
  const double H = cfg_.network.h_constant;
  double total = 0;
  double weights[256];
  const int n_max = std::min(nodes_, 256);
  for (int n = 0; n < n_max; ++n) {
    weights[n] = 0;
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
    weights[n] = std::pow(v, beta);
    total += weights[n];
  }
  if (total <= 0) return -1;
  double u = rng_route_[node].Uniform() * total;
  int last = -1;
  for (int n = 0; n < n_max; ++n) {
    if (weights[n] <= 0) continue;
    last = n;
    if (u < weights[n]) return n;
    u -= weights[n];
  }
  return last;
}

// Every transmitted packet carries path statistics (Sec. 6.4.3, passive route learning).
void SanetSimulation::Transmit(int node, uint32_t pkt, int mac_dest) {
  Packet& p = P(pkt);
  p.sender = static_cast<int16_t>(node);
  p.mac_dest = static_cast<int16_t>(mac_dest);
  p.sender_mobile = is_robot(node);
  p.t_sum += static_cast<float>(NodeDelay(node));
  p.e_sum += static_cast<float>(ToSeconds(TxTime(p.bytes)) * std::pow(10.0, cfg_.radio.tx_power_dbm / 10.0) * 1e-3);
  MacEnqueue(node, pkt);
}

void SanetSimulation::SendFromOrigin(int node, uint32_t pkt) {
  Packet& p = P(pkt);
  p.origin = static_cast<int16_t>(node);
  p.hops = 0;
  const int task = p.task, dest = p.dest;
  if (IsData(p.type)) {
    uint32_t& count = sent_count_[(static_cast<size_t>(node) * kNumTasks + task) * nodes_ + dest];
    if (++count % static_cast<uint32_t>(std::max(1, cfg_.network.proactive_every_packets)) == 0) {
      // Proactive forward ant (Sec. 6.4.2): unicast by pheromone, broadcast with probability p.
      if (rng_route_[node].Bernoulli(cfg_.network.proactive_broadcast_p)) {
        SendForwardAnt(node, task, dest, true, -1);
      } else {
        const int n = ChooseNextHop(node, task, dest, cfg_.network.beta_disc, false);
        if (n >= 0) SendForwardAnt(node, task, dest, true, n);
      }
    }
  }
  if (HasRoute(node, task, dest)) {
    Route(node, pkt);
    return;
  }
  Discovery& d = discoveries_[(static_cast<size_t>(node) * kNumTasks + task) * nodes_ + dest];
  if (d.buffered >= kDiscoveryBufferCap) {
    ++counters_[static_cast<int>(p.type)].mac_drops;
    FreePacket(pkt);
    return;
  }
  p.next = kNoPacket;
  if (d.buffer_tail == kNoPacket) {
    d.buffer_head = d.buffer_tail = pkt;
  } else {
    P(d.buffer_tail).next = pkt;
    d.buffer_tail = pkt;
  }
  ++d.buffered;
  if (!kernel_.IsPending(d.timer)) StartDiscovery(node, task, dest, false);
}

void SanetSimulation::StartDiscovery(int node, int task, int dest, bool retry) {
  Discovery& d = discoveries_[(static_cast<size_t>(node) * kNumTasks + task) * nodes_ + dest];
  d.attempts = retry ? d.attempts + 1 : 1;
  SendForwardAnt(node, task, dest, false, -1);
  d.timer = kernel_.ScheduleIn(FromSeconds(cfg_.network.discovery_timeout_s), kEvDiscoveryTimeout,
                               node, static_cast<uint32_t>(task * nodes_ + dest));
}

void SanetSimulation::SendForwardAnt(int node, int task, int dest, bool proactive, int unicast_to) {
  const uint32_t id = NewPacket();
  Packet& p = P(id);
  p.type = PacketType::kRouteDiscovery;
  p.task = static_cast<int8_t>(task);
  p.origin = static_cast<int16_t>(node);
  p.dest = static_cast<int16_t>(dest);
  p.proactive = proactive;
  p.seq = seq_[node]++;
  p.path_len = 1;
  p.path[0] = static_cast<int16_t>(node);
  p.bytes = cfg_.network.control_packet_bytes + 2 * p.path_len;
  ++counters_[static_cast<int>(PacketType::kRouteDiscovery)].originated;
  // The origin remembers its own ant so that copies coming back are not accepted.
  AntMemory& mem = ants_[(static_cast<size_t>(node) * nodes_ + node) * kNumTasks + task];
  mem.seq = p.seq;
  mem.best_hops = 0;
  Transmit(node, id, unicast_to);
}

void SanetSimulation::FlushDiscovery(int node, int task, int dest, bool success) {
  Discovery& d = discoveries_[(static_cast<size_t>(node) * kNumTasks + task) * nodes_ + dest];
  kernel_.Cancel(d.timer);
  uint32_t id = d.buffer_head;
  d.buffer_head = d.buffer_tail = kNoPacket;
  d.buffered = 0;
  d.attempts = 0;
  while (id != kNoPacket) {
    const uint32_t next = P(id).next;
    P(id).next = kNoPacket;
    if (success && HasRoute(node, task, dest)) {
      Route(node, id);
    } else {
      // No route (Sec. 6.4.3): the network layer tells the application (ERROR).
      const Packet& p = P(id);
      ++counters_[static_cast<int>(p.type)].route_failures;
      if (node < agents_ && p.origin == node) OnTaskFailure(node, p.task, p.instance);
      FreePacket(id);
    }
    id = next;
  }
}

// Relays (or originates, once a route exists) a unicast packet toward p.dest.
void SanetSimulation::Route(int node, uint32_t pkt) {
  Packet& p = P(pkt);
  if (p.hops >= cfg_.network.max_hops) {
    FreePacket(pkt);
    return;
  }
  const int n = ChooseNextHop(node, p.task, p.dest, cfg_.network.beta_rout, false);
  if (n < 0) {
    if (p.origin == node) {  // our own packet lost its routes: discover again
      --sent_count_[(static_cast<size_t>(node) * kNumTasks + p.task) * nodes_ + p.dest];
      SendFromOrigin(node, pkt);
      return;
    }
    if (p.type != PacketType::kRouteFailure) SendRouteFailure(node, p, false);
    FreePacket(pkt);
    return;
  }
  Transmit(node, pkt, n);
}

void SanetSimulation::SendRouteFailure(int node, const Packet& failed, bool filtered) {
  if (failed.origin < 0 || failed.origin == node) return;
  ++counters_[static_cast<int>(failed.type)].route_failures;
  const uint32_t id = NewPacket();
  Packet& p = P(id);
  p.type = PacketType::kRouteFailure;
  p.task = failed.task;
  p.origin = static_cast<int16_t>(node);
  p.dest = failed.origin;
  p.failed_type = failed.type;
  p.failed_task = failed.task;
  p.failed_filtered = filtered;
  p.failed_dest = failed.dest;
  p.instance = failed.instance;
  p.bytes = cfg_.network.control_packet_bytes;
  ++counters_[static_cast<int>(PacketType::kRouteFailure)].originated;
  const int n = ChooseNextHop(node, p.task, p.dest, cfg_.network.beta_rout, false);
  if (n < 0) {
    FreePacket(id);
    return;
  }
  Transmit(node, id, n);
}

void SanetSimulation::OnLinkFailure(int node, uint32_t pkt) {
  Packet& p = P(pkt);
  RemoveNeighbour(node, p.mac_dest);  // exhausted MAC retries: the link counts as broken
  switch (p.type) {
    case PacketType::kRouteDiscoveryResponse:
    case PacketType::kRouteDiscovery:
    case PacketType::kHello:
    case PacketType::kBaseHello:
      ++counters_[static_cast<int>(p.type)].mac_drops;
      FreePacket(pkt);
      return;
    default:
      // Undo the statistics of the failed hop and route again (another hop, or RouteFailure).
      p.t_sum -= static_cast<float>(NodeDelay(node));
      if (p.origin == node && p.type != PacketType::kRouteFailure) {
        --sent_count_[(static_cast<size_t>(node) * kNumTasks + p.task) * nodes_ + p.dest];
        SendFromOrigin(node, pkt);
      } else {
        Route(node, pkt);
      }
  }
}

void SanetSimulation::SendHello(int node) {
  if (!enabled_[node]) return;
  const uint32_t id = NewPacket();
  Packet& p = P(id);
  p.type = PacketType::kHello;
  p.origin = static_cast<int16_t>(node);
  p.base_known = node == base() || (node < agents_ && agents_state_[node].base_known);
  p.bytes = cfg_.network.control_packet_bytes;
  ++counters_[static_cast<int>(PacketType::kHello)].originated;
  Transmit(node, id, -1);
}

// Sec. 6.6.1: the probabilistic rejection of others' packets.
bool SanetSimulation::FilterAccepts(int node, const Packet& pkt) {
  const FilterConfig& f = cfg_.filter;
  if (!f.enabled || node >= agents_ || pkt.flood || pkt.mac_dest < 0 || pkt.task < 0) return true;
  FilterEntry& e = filters_[(static_cast<size_t>(node) * kNumTasks + pkt.task) * nodes_ + pkt.dest];
  // Exemptions: broadcast; not the first packet of a stream; T4; source beyond D hops.
  if (!pkt.first_of_stream || pkt.task == kHelpClass || pkt.hops > f.hop_threshold) {
    if (f.remember_every_packet) e.last_seen = kernel_.now();
    return true;
  }
  const bool first = e.last_seen < 0;
  const double dt = first ? 0.0 : ToSeconds(kernel_.now() - e.last_seen);
  const double p_route = FilterRouteProbability(f, e.q, first, pkt.hops, dt);
  e.last_seen = kernel_.now();
  const bool route = rng_route_[node].Uniform() < p_route;
  if (route) {
    e.q = std::min(e.q + f.delta_q, f.q_max);
    Reinforce(node, pkt.task, false);  // Eq. 6.3 for each packet routed
  } else {
    e.q = std::max(e.q - f.delta_q, f.q_min);
    Reinforce(node, pkt.task, true);  // Eq. 6.2 when rejecting
  }
  return route;
}

void SanetSimulation::OnReceive(int node, const Packet& in) {
  const int from = in.sender;
  Neighbour& nb = neighbours_[static_cast<size_t>(node) * nodes_ + from];
  nb.last_heard = kernel_.now();
  nb.mobile = in.sender_mobile;
  const int hops = in.hops + 1;
  const double margin = std::min(static_cast<double>(in.s_min), LinkMarginDb(node, from));
  switch (in.type) {
    case PacketType::kHello:
    case PacketType::kBaseHello: {
      // A neighbour is a one-hop route in every class.
      for (int task = 0; task < kNumTasks; ++task) {
        LearnRoute(node, task, from, from, NodeDelay(node), 1, in.e_sum, margin, in.sender_mobile);
      }
      if (node < agents_ && !agents_state_[node].base_known &&
          (in.type == PacketType::kBaseHello || in.base_known)) {
        OnBaseLearned(node);
      }
      return;
    }
    case PacketType::kRouteDiscoveryResponse:
      OnBackwardAnt(node, in);
      return;
    default:
      break;
  }
  // Passive route learning from every packet toward its origin (Sec. 6.4.3).
  if (in.task >= 0 && in.origin >= 0) {
    LearnRoute(node, in.task, in.origin, from, in.t_sum, hops, in.e_sum, margin, in.sender_mobile);
  }
  if (in.type == PacketType::kRouteDiscovery) {
    OnForwardAnt(node, in);
    return;
  }
  if (in.flood) {  // help request broadcast: deliver once, rebroadcast once
    uint32_t& seen = flood_seen_[static_cast<size_t>(node) * nodes_ + in.origin];
    if (in.origin == node || (seen != UINT32_MAX && in.seq <= seen)) return;
    seen = in.seq;
    OnAppReceive(node, in);
    if (hops < cfg_.network.max_hops && enabled_[node]) {
      const uint32_t id = NewPacket();
      P(id) = in;
      P(id).hops = static_cast<int16_t>(hops);
      P(id).s_min = static_cast<float>(margin);
      Transmit(node, id, -1);
    }
    return;
  }
  if (in.dest == node) {
    if (in.type == PacketType::kRouteFailure) {
      // The route through `from` failed for (class, destination) unless the packet was filtered.
      if (!in.failed_filtered && in.failed_dest >= 0 && in.failed_task >= 0) {
        R(node, in.failed_task, in.failed_dest, from) = RouteTuple{};
      }
      if (node < agents_ && IsData(in.failed_type)) {
        OnTaskFailure(node, in.failed_task, in.instance);
      }
      return;
    }
    OnAppReceive(node, in);
    return;
  }
  if (in.dest < 0) return;
  // A packet to relay.
  Packet copy = in;
  copy.hops = static_cast<int16_t>(hops);
  copy.s_min = static_cast<float>(margin);
  if (IsData(in.type) && !FilterAccepts(node, copy)) {
    ++counters_[static_cast<int>(in.type)].filtered;
    SendRouteFailure(node, copy, true);
    return;
  }
  const uint32_t id = NewPacket();
  P(id) = copy;
  Route(node, id);
}

// Forward ant (Sec. 6.4.1): acceptance factors a1 / a2, unicast by Eq. 6.4 with beta_disc where a
// route is known, broadcast otherwise; the destination answers with a backward ant.
void SanetSimulation::OnForwardAnt(int node, const Packet& in) {
  const int hops = in.hops + 1;
  for (int k = 0; k < in.path_len; ++k) {
    if (in.path[k] == node) return;  // loop
  }
  const int first_hop = in.path_len > 1 ? in.path[1] : node;
  AntMemory& mem = ants_[(static_cast<size_t>(node) * nodes_ + in.origin) * kNumTasks + in.task];
  if (mem.seq != in.seq) {
    mem.seq = in.seq;
    mem.best_hops = static_cast<int16_t>(hops);
    mem.first_hop = static_cast<int16_t>(first_hop);
  } else {
    const double a = first_hop == mem.first_hop ? cfg_.network.a1 : cfg_.network.a2;
    if (hops - mem.best_hops > a * mem.best_hops) return;  // worse than a times the best
    if (hops < mem.best_hops) {
      mem.best_hops = static_cast<int16_t>(hops);
      mem.first_hop = static_cast<int16_t>(first_hop);
    }
  }
  if (in.path_len >= kMaxPath || hops >= cfg_.network.max_hops || !enabled_[node]) return;
  if (node == in.dest) {
    const uint32_t id = NewPacket();
    Packet& b = P(id);
    b.type = PacketType::kRouteDiscoveryResponse;
    b.task = in.task;
    b.origin = static_cast<int16_t>(node);
    b.dest = in.origin;
    b.high_priority = true;
    b.path = in.path;
    b.path_len = in.path_len;
    b.path_pos = static_cast<int8_t>(in.path_len - 1);  // index of the next node to visit
    b.hops = 0;
    b.ant_t = 0;
    b.bytes = cfg_.network.control_packet_bytes + 2 * b.path_len;
    ++counters_[static_cast<int>(PacketType::kRouteDiscoveryResponse)].originated;
    b.sender = static_cast<int16_t>(node);
    Transmit(node, id, b.path[b.path_pos]);
    return;
  }
  const uint32_t id = NewPacket();
  Packet& p = P(id);
  p = in;
  p.hops = static_cast<int16_t>(hops);
  p.path[p.path_len++] = static_cast<int16_t>(node);
  p.bytes = cfg_.network.control_packet_bytes + 2 * p.path_len;
  const int n = ChooseNextHop(node, p.task, p.dest, cfg_.network.beta_disc, false);
  Transmit(node, id, n);  // n < 0: broadcast
}

// Backward ant: estimates T = sum (Q_MAC + 1) T_MAC along the path and updates Eq. 6.5.
void SanetSimulation::OnBackwardAnt(int node, const Packet& in) {
  const int from = in.sender;
  const int hops = in.hops + 1;
  const double t_hat = NodeDelay(node) + in.ant_t;
  const double margin = std::min(static_cast<double>(in.s_min), LinkMarginDb(node, from));
  LearnRoute(node, in.task, in.origin, from, t_hat, hops, in.e_sum, margin, in.sender_mobile);
  if (node == in.dest) {  // the ant's origin: the discovery succeeded
    Discovery& d = discoveries_[(static_cast<size_t>(node) * kNumTasks + in.task) * nodes_ + in.origin];
    if (d.buffer_head != kNoPacket || kernel_.IsPending(d.timer)) {
      FlushDiscovery(node, in.task, in.origin, true);
    }
    return;
  }
  if (in.path_pos <= 0 || !enabled_[node]) return;
  const uint32_t id = NewPacket();
  Packet& p = P(id);
  p = in;
  p.hops = static_cast<int16_t>(hops);
  p.ant_t = static_cast<float>(t_hat);
  p.s_min = static_cast<float>(margin);
  --p.path_pos;
  Transmit(node, id, p.path[p.path_pos]);
}

// ---------------------------------------------------------------------------------------------
// Application layer (Sec. 6.3, 6.5, 6.6)

std::array<double, kNumTasks> SanetSimulation::TaskProbabilities(int agent) const {
  std::array<double, kNumTasks> p{};
  double total = 0;
  for (int i = 0; i < kNumTasks; ++i) {
    p[i] = std::pow(agents_state_[agent].tau[i], cfg_.app.beta_task);  // Eq. 6.1
    total += p[i];
  }
  for (double& v : p) v /= total;
  return p;
}

void SanetSimulation::Reinforce(int agent, int task, bool success) {
  double& t = agents_state_[agent].tau[task];
  t = success ? std::min(cfg_.app.tau_max, t + cfg_.app.delta_tau)    // Eq. 6.2
              : std::max(cfg_.app.tau_min, t - cfg_.app.delta_tau);   // Eq. 6.3
}

void SanetSimulation::OnBaseLearned(int agent) {
  AgentState& s = agents_state_[agent];
  if (s.base_known) return;
  s.base_known = true;
  // The address travels on in this node's HelloMessage: send one now (choice, docs/sanet.md).
  if (scenario_.hellos && cfg_.network.hello_on_base_learned) SendHello(agent);
  if (scenario_.autonomous_tasks && s.task < 0 && !kernel_.IsPending(s.task_timer)) {
    s.task_timer = kernel_.ScheduleIn(
        FromSeconds(cfg_.app.task_period_s * rng_task_[agent].Uniform()), kEvTaskSelect, agent);
  }
}

void SanetSimulation::LearnBase(int agent) { OnBaseLearned(agent); }

void SanetSimulation::SelectTask(int agent) {
  AgentState& s = agents_state_[agent];
  s.task_timer = EventHandle{};
  if (s.task >= 0) return;
  const std::array<double, kNumTasks> p = TaskProbabilities(agent);
  double u = rng_task_[agent].Uniform();
  int task = kNumTasks - 1;
  for (int i = 0; i < kNumTasks; ++i) {
    if (u < p[i]) {
      task = i;
      break;
    }
    u -= p[i];
  }
  BeginTask(agent, task);
}

void SanetSimulation::StartTask(int agent, int task) {
  AgentState& s = agents_state_[agent];
  kernel_.Cancel(s.task_timer);
  if (s.task >= 0) return;
  BeginTask(agent, task);
}

void SanetSimulation::BeginTask(int agent, int task) {
  AgentState& s = agents_state_[agent];
  s.task = task;
  ++s.instance;
  if (task < kHelpClass) {
    Reinforce(agent, task, true);  // success by default, right after the selection (Sec. 6.5)
    const int bytes = task == 0 ? cfg_.app.temperature_packet_bytes
                                : (task == 1 ? cfg_.app.sound_stream_bytes : cfg_.app.video_stream_bytes);
    s.chunks_left = task == 0 ? 1 : std::max(1, (bytes + cfg_.app.stream_chunk_bytes - 1) /
                                                    cfg_.app.stream_chunk_bytes);
    s.chunk_first = true;
    SendChunk(agent);
    return;
  }
  if (!is_robot(agent)) {
    // Mote, Fig. 6.1 "start".
    if (s.pending_help.empty()) {
      Reinforce(agent, kHelpClass, false);
      EndTask(agent);
      return;
    }
    Reinforce(agent, kHelpClass, true);
    s.active_help = s.pending_help.front();
    s.mote_state = MoteHelpState::kRequestSent;
    s.broadcasts = 0;
    s.assigned_robot = -1;
    FloodHelpRequest(agent);
    return;
  }
  // Robot, Fig. 6.2 "start" and "select destination".
  const SimTime lifetime = FromSeconds(cfg_.app.help_buffer_lifetime_s);
  double total = 0;
  std::vector<double>& w = help_weights_;
  w.assign(static_cast<size_t>(motes_), 0.0);
  for (int m = 0; m < motes_; ++m) {
    HelpBufferEntry& e = s.buffer[m];
    if (e.help_id < 0) continue;
    if (kernel_.now() - e.heard > lifetime) {
      e.help_id = -1;
      continue;
    }
    double h = 0;
    for (int n = 0; n < nodes_; ++n) {
      const RouteTuple& r = route(agent, kHelpClass, m, n);
      if (r.present && r.v && NeighbourAlive(agent, n) && (h == 0 || r.h < h)) h = r.h;
    }
    if (h == 0) h = std::max<int16_t>(1, e.hops);
    w[m] = std::pow(h, cfg_.app.help_dest_exponent);
    total += w[m];
  }
  if (total <= 0) {
    Reinforce(agent, kHelpClass, false);
    EndTask(agent);
    return;
  }
  double u = rng_task_[agent].Uniform() * total;
  int dest = -1;
  for (int m = 0; m < motes_; ++m) {
    if (w[m] <= 0) continue;
    dest = m;
    if (u < w[m]) break;
    u -= w[m];
  }
  s.help_dest = dest;
  s.help_id = s.buffer[dest].help_id;
  s.robot_state = RobotHelpState::kAskDestination;
  s.retries = 0;
  s.assigned = false;
  s.next_hop = -1;
  SendHelpMsg(agent, dest, HelpMsg::kAsk, true, false, false, s.help_id);
  s.robot_timer = kernel_.ScheduleIn(FromSeconds(cfg_.app.rt_req_s), kEvRobotTimer, agent);
}

void SanetSimulation::EndTask(int agent) {
  AgentState& s = agents_state_[agent];
  s.task = -1;
  kernel_.Cancel(s.chunk_timer);
  if (scenario_.autonomous_tasks && s.base_known) {
    kernel_.Cancel(s.task_timer);
    s.task_timer = kernel_.ScheduleIn(FromSeconds(cfg_.app.task_period_s), kEvTaskSelect, agent);
  }
}

void SanetSimulation::SendChunk(int agent) {
  AgentState& s = agents_state_[agent];
  s.chunk_timer = EventHandle{};
  if (s.task < 0 || s.task >= kHelpClass) return;
  const int task = s.task;
  const Discovery& d = discoveries_[(static_cast<size_t>(agent) * kNumTasks + task) * nodes_ + base()];
  if (!s.chunk_first && (d.buffered > 0 || kernel_.IsPending(d.timer))) {
    // The stream waits while its route is being discovered.
    s.chunk_timer = kernel_.ScheduleIn(FromSeconds(cfg_.app.stream_chunk_interval_s),
                                       kEvStreamChunk, agent);
    return;
  }
  const uint32_t id = NewPacket();
  Packet& p = P(id);
  p.type = DataType(task);
  p.task = static_cast<int8_t>(task);
  p.dest = static_cast<int16_t>(base());
  p.first_of_stream = s.chunk_first;
  p.instance = s.instance;
  const int payload = task == 0 ? cfg_.app.temperature_packet_bytes : cfg_.app.stream_chunk_bytes;
  p.bytes = payload + cfg_.network.route_info_bytes;
  ++counters_[static_cast<int>(p.type)].originated;
  s.chunk_first = false;
  --s.chunks_left;
  SendFromOrigin(agent, id);
  if (s.task != task) return;  // the send failed synchronously and ended the task
  if (s.chunks_left > 0) {
    s.chunk_timer = kernel_.ScheduleIn(FromSeconds(cfg_.app.stream_chunk_interval_s),
                                       kEvStreamChunk, agent);
  } else {
    EndTask(agent);
  }
}

void SanetSimulation::SendProbe(int from, int to, int task, int bytes) {
  const uint32_t id = NewPacket();
  Packet& p = P(id);
  p.type = DataType(task);
  p.task = static_cast<int8_t>(task);
  p.dest = static_cast<int16_t>(to);
  p.first_of_stream = true;
  p.bytes = bytes;
  ++counters_[static_cast<int>(p.type)].originated;
  SendFromOrigin(from, id);
}

// RouteFailure or ERROR about a data packet: Eq. 6.3 once per task instance; a stream stops.
void SanetSimulation::OnTaskFailure(int agent, int task, uint32_t instance) {
  if (task < 0 || task >= kHelpClass) return;
  AgentState& s = agents_state_[agent];
  const uint32_t key = instance * kNumTasks + static_cast<uint32_t>(task) + 1;
  for (uint32_t k : s.failed_ring) {
    if (k == key) return;
  }
  s.failed_ring[s.failed_pos] = key;
  s.failed_pos = (s.failed_pos + 1) % static_cast<int>(s.failed_ring.size());
  Reinforce(agent, task, false);
  if (s.task == task && s.instance == instance) EndTask(agent);
}

void SanetSimulation::OnAppReceive(int node, const Packet& pkt) {
  if (node == base()) {
    if (IsData(pkt.type)) {
      ++counters_[static_cast<int>(pkt.type)].delivered_to_base;
      ++delivered_from_[pkt.origin];
    }
    return;
  }
  if (pkt.type != PacketType::kHelpRequest) return;
  ++help_rx_[node * 8 + static_cast<int>(pkt.help)];
  if (is_robot(node)) {
    RobotOnHelpMsg(node, pkt);
  } else {
    MoteOnHelpMsg(node, pkt);
  }
}

// ---------------------------------------------------------------------------------------------
// Help requests (Sec. 6.6.2, Figs. 6.1-6.4)

void SanetSimulation::RaiseHelp(int mote) {
  HelpRecord rec{mote, now_s(), std::numeric_limits<double>::quiet_NaN(), -1};
  agents_state_[mote].pending_help.push_back(static_cast<int32_t>(help_.size()));
  help_.push_back(rec);
}

void SanetSimulation::SendHelpMsg(int from, int to, HelpMsg kind, bool ra, bool ma, bool a,
                                  int32_t help_id) {
  const uint32_t id = NewPacket();
  Packet& p = P(id);
  p.type = PacketType::kHelpRequest;
  p.task = kHelpClass;
  p.dest = static_cast<int16_t>(to);
  p.help = kind;
  p.ra = ra;
  p.ma = ma;
  p.a = a;
  p.help_id = help_id;
  p.hop_time_s = static_cast<float>(cfg_.app.rt_trav_s);
  p.bytes = cfg_.network.control_packet_bytes;
  ++counters_[static_cast<int>(PacketType::kHelpRequest)].originated;
  SendFromOrigin(from, id);
}

void SanetSimulation::FloodHelpRequest(int mote) {
  AgentState& s = agents_state_[mote];
  ++s.broadcasts;
  const uint32_t id = NewPacket();
  Packet& p = P(id);
  p.type = PacketType::kHelpRequest;
  p.task = kHelpClass;
  p.flood = true;
  p.origin = static_cast<int16_t>(mote);
  p.seq = seq_[mote]++;
  p.help = HelpMsg::kRequest;
  p.help_id = s.active_help;
  p.bytes = cfg_.network.control_packet_bytes;
  ++counters_[static_cast<int>(PacketType::kHelpRequest)].originated;
  Transmit(mote, id, -1);
  kernel_.Cancel(s.mote_timer);
  s.mote_timer = kernel_.ScheduleIn(FromSeconds(cfg_.app.mt_req_s), kEvMoteTimer, mote);
}

void SanetSimulation::MoteEndHelp(int mote) {
  AgentState& s = agents_state_[mote];
  kernel_.Cancel(s.mote_timer);
  s.mote_state = MoteHelpState::kIdle;
  s.assigned_robot = -1;
  s.active_help = -1;
  EndTask(mote);
}

void SanetSimulation::MoteTimer(int mote) {
  AgentState& s = agents_state_[mote];
  s.mote_timer = EventHandle{};
  if (s.mote_state == MoteHelpState::kRequestSent) {
    if (s.broadcasts <= cfg_.app.m_retr) {
      FloodHelpRequest(mote);  // MT_req without acceptance: broadcast again
    } else {
      MoteEndHelp(mote);  // gives up; tau_T4 unchanged; the request stays pending
    }
  } else if (s.mote_state == MoteHelpState::kWaitingForRobot) {
    // The robot went silent for longer than its announced hop time: drop it (Fig. 6.4, top),
    // broadcast again and return to "request sent".
    SendHelpMsg(mote, s.assigned_robot, HelpMsg::kReply, false, false, false, s.active_help);
    s.assigned_robot = -1;
    s.mote_state = MoteHelpState::kRequestSent;
    s.broadcasts = 0;
    FloodHelpRequest(mote);
  }
}

void SanetSimulation::MoteOnHelpMsg(int mote, const Packet& pkt) {
  AgentState& s = agents_state_[mote];
  const int robot = pkt.origin;
  if (pkt.help == HelpMsg::kRequest || pkt.help == HelpMsg::kReply) return;
  const bool ours = s.mote_state != MoteHelpState::kIdle && pkt.help_id == s.active_help;
  if (pkt.help == HelpMsg::kProbe) {
    return;  // only the route discovery it caused matters
  }
  if (pkt.help == HelpMsg::kAsk) {
    if (ours && s.mote_state == MoteHelpState::kRequestSent) {
      s.mote_state = MoteHelpState::kWaitingForRobot;
      s.assigned_robot = robot;
      SendHelpMsg(mote, robot, HelpMsg::kReply, false, true, false, s.active_help);
      kernel_.Cancel(s.mote_timer);
      s.mote_timer = kernel_.ScheduleIn(FromSeconds(pkt.hop_time_s), kEvMoteTimer, mote);
    } else if (ours && s.assigned_robot == robot) {
      SendHelpMsg(mote, robot, HelpMsg::kReply, false, true, false, s.active_help);
      kernel_.Cancel(s.mote_timer);
      s.mote_timer = kernel_.ScheduleIn(FromSeconds(pkt.hop_time_s), kEvMoteTimer, mote);
    } else {
      // Fulfilled, assigned to another robot, or the mote is busy: refuse (Fig. 6.4, middle).
      SendHelpMsg(mote, robot, HelpMsg::kReply, false, false, false, pkt.help_id);
    }
    return;
  }
  if (!ours || s.assigned_robot != robot) return;
  if (pkt.help == HelpMsg::kKeepAlive) {
    kernel_.Cancel(s.mote_timer);
    s.mote_timer = kernel_.ScheduleIn(FromSeconds(pkt.hop_time_s), kEvMoteTimer, mote);
  } else if (pkt.help == HelpMsg::kGiveUp) {
    // Fig. 6.4, bottom: the robot gave up; broadcast again and return to "request sent".
    s.assigned_robot = -1;
    s.mote_state = MoteHelpState::kRequestSent;
    s.broadcasts = 0;
    FloodHelpRequest(mote);
  } else if (pkt.help == HelpMsg::kArrived) {
    HelpRecord& rec = help_[s.active_help];
    rec.served_s = now_s();
    rec.robot = robot;
    auto& q = s.pending_help;
    q.erase(std::find(q.begin(), q.end(), s.active_help));
    MoteEndHelp(mote);
  }
}

void SanetSimulation::RobotOnHelpMsg(int robot, const Packet& pkt) {
  AgentState& s = agents_state_[robot];
  const int mote = pkt.origin;
  if (pkt.help == HelpMsg::kRequest) {
    // Buffer it, reinforce T4 (Eq. 6.2 per incoming request) and probe the route to the mote.
    HelpBufferEntry& e = s.buffer[mote];
    e.help_id = pkt.help_id;
    e.heard = kernel_.now();
    e.hops = static_cast<int16_t>(pkt.hops + 1);
    Reinforce(robot, kHelpClass, true);
    SendHelpMsg(robot, mote, HelpMsg::kProbe, false, false, false, pkt.help_id);
    return;
  }
  if (pkt.help != HelpMsg::kReply || s.robot_state == RobotHelpState::kIdle ||
      mote != s.help_dest || pkt.help_id != s.help_id) {
    return;
  }
  if (!pkt.ma) {
    s.buffer[mote].help_id = -1;
    RobotFail(robot, false);  // refused, or dropped by the mote
    return;
  }
  if (s.robot_state == RobotHelpState::kAskDestination) {
    s.assigned = true;
    kernel_.Cancel(s.keepalive_timer);
    s.keepalive_timer = kernel_.ScheduleIn(FromSeconds(cfg_.app.keepalive_period_s), kEvKeepAlive, robot);
    RobotFindNextHop(robot);
  } else if (s.robot_state == RobotHelpState::kRequestNextHop) {
    RobotFindNextHop(robot);
  }
}

void SanetSimulation::RobotFindNextHop(int robot) {
  AgentState& s = agents_state_[robot];
  kernel_.Cancel(s.robot_timer);
  const int n = ChooseNextHop(robot, kHelpClass, s.help_dest, cfg_.network.beta_rout, true);
  if (n < 0) {
    if (s.robot_state != RobotHelpState::kRequestNextHop) s.retries = 0;
    RobotRequestNextHop(robot);
    return;
  }
  s.next_hop = n;
  s.appr_sent = false;
  s.robot_state = n == s.help_dest ? RobotHelpState::kGoToDestination : RobotHelpState::kGoToNextHop;
  kernel_.Cancel(s.trav_timer);
  s.trav_timer = kernel_.ScheduleIn(FromSeconds(cfg_.app.rt_trav_s), kEvRobotTrav, robot);
  if (!kernel_.IsPending(s.control_timer)) {
    s.control_timer = kernel_.ScheduleIn(0, kEvRobotControl, robot);
  }
}

void SanetSimulation::RobotRequestNextHop(int robot) {
  AgentState& s = agents_state_[robot];
  world_->Park(robot - motes_);
  s.robot_state = RobotHelpState::kRequestNextHop;
  SendHelpMsg(robot, s.help_dest, HelpMsg::kAsk, true, false, false, s.help_id);
  s.robot_timer = kernel_.ScheduleIn(FromSeconds(cfg_.app.rt_req_s), kEvRobotTimer, robot);
}

void SanetSimulation::RobotTimer(int robot) {
  AgentState& s = agents_state_[robot];
  s.robot_timer = EventHandle{};
  if (s.robot_state != RobotHelpState::kAskDestination &&
      s.robot_state != RobotHelpState::kRequestNextHop) {
    return;
  }
  if (s.retries >= cfg_.app.r_retr) {
    RobotFail(robot, s.assigned);
    return;
  }
  ++s.retries;
  SendHelpMsg(robot, s.help_dest, HelpMsg::kAsk, true, false, false, s.help_id);
  s.robot_timer = kernel_.ScheduleIn(FromSeconds(cfg_.app.rt_req_s), kEvRobotTimer, robot);
}

void SanetSimulation::DriveTo(int robot, int target) {
  const Vec2 me = pos_[robot], to = pos_[target];
  const double dx = to.x - me.x, dy = to.y - me.y;
  const double d = std::hypot(dx, dy);
  const double v = std::min(cfg_.robot.max_speed_mps, d);  // slows down over the last metre
  world_->SetVelocity(robot - motes_, d > 0 ? v * dx / d : 0, d > 0 ? v * dy / d : 0);
  EnsurePhysics();
}

void SanetSimulation::EnsurePhysics() {
  if (physics_scheduled_) return;
  physics_scheduled_ = true;
  // Aligned to the step grid, so the physics does not depend on when robots start moving.
  const SimTime now = kernel_.now();
  const SimTime next = (now / physics_dt_ + 1) * physics_dt_;
  kernel_.ScheduleAt(next, kEvPhysics, -1, 0, -10);
}

// Drive controller (control_period_s): steer to the next hop, RD_appr / RD_reach (Fig. 6.2).
void SanetSimulation::RobotControl(int robot) {
  AgentState& s = agents_state_[robot];
  s.control_timer = EventHandle{};
  if (s.robot_state != RobotHelpState::kGoToNextHop &&
      s.robot_state != RobotHelpState::kGoToDestination) {
    return;
  }
  const int target = s.next_hop;
  const double d = std::hypot(pos_[target].x - pos_[robot].x, pos_[target].y - pos_[robot].y);
  if (s.robot_state == RobotHelpState::kGoToNextHop && !s.appr_sent && d <= cfg_.app.rd_appr_m) {
    // Invalidate the hop in the T4 table and ask the destination again (route discovery).
    s.appr_sent = true;
    RouteTuple& r = R(robot, kHelpClass, s.help_dest, target);
    if (r.present) {
      r.v = false;
      s.invalidated.push_back(static_cast<int16_t>(target));
    }
    SendHelpMsg(robot, s.help_dest, HelpMsg::kAsk, true, false, false, s.help_id);
  }
  if (d <= cfg_.app.rd_reach_m) {
    if (s.robot_state == RobotHelpState::kGoToDestination) {
      SendHelpMsg(robot, s.help_dest, HelpMsg::kArrived, false, false, true, s.help_id);
      Reinforce(robot, kHelpClass, true);
      s.buffer[s.help_dest].help_id = -1;
      RobotEndHelp(robot);
      return;
    }
    RouteTuple& r = R(robot, kHelpClass, s.help_dest, target);
    if (r.present && r.v) {
      r.v = false;
      s.invalidated.push_back(static_cast<int16_t>(target));
    }
    RobotFindNextHop(robot);
    if (s.robot_state == RobotHelpState::kRequestNextHop || s.robot_state == RobotHelpState::kIdle) return;
  } else {
    DriveTo(robot, target);
  }
  if (!kernel_.IsPending(s.control_timer)) {
    s.control_timer = kernel_.ScheduleIn(control_dt_, kEvRobotControl, robot);
  }
}

void SanetSimulation::RobotFail(int robot, bool notify_mote) {
  AgentState& s = agents_state_[robot];
  if (s.robot_state == RobotHelpState::kIdle) return;
  if (notify_mote && s.assigned) {
    SendHelpMsg(robot, s.help_dest, HelpMsg::kGiveUp, false, false, false, s.help_id);
  }
  Reinforce(robot, kHelpClass, false);
  RobotEndHelp(robot);
}

void SanetSimulation::RobotEndHelp(int robot) {
  AgentState& s = agents_state_[robot];
  kernel_.Cancel(s.robot_timer);
  kernel_.Cancel(s.trav_timer);
  kernel_.Cancel(s.control_timer);
  kernel_.Cancel(s.keepalive_timer);
  // Hops invalidated during the trip become usable again for later trips (choice).
  for (int16_t n : s.invalidated) {
    RouteTuple& r = R(robot, kHelpClass, s.help_dest, n);
    if (r.present) r.v = true;
  }
  s.invalidated.clear();
  s.robot_state = RobotHelpState::kIdle;
  s.assigned = false;
  s.help_dest = -1;
  s.help_id = -1;
  world_->Park(robot - motes_);
  EndTask(robot);
}

void SanetSimulation::SetNodeEnabled(int node, bool enabled) { enabled_[node] = enabled ? 1 : 0; }

double SanetSimulation::filter_q(int node, int task, int dest) const {
  return filters_[(static_cast<size_t>(node) * kNumTasks + task) * nodes_ + dest].q;
}

double SanetSimulation::filter_last_seen_s(int node, int task, int dest) const {
  const SimTime t = filters_[(static_cast<size_t>(node) * kNumTasks + task) * nodes_ + dest].last_seen;
  return t < 0 ? -1.0 : ToSeconds(t);
}

// ---------------------------------------------------------------------------------------------
// Measurement

void SanetSimulation::SampleEntropy() {
  std::vector<analysis::AgentPoint>& pts = points_;
  pts.resize(static_cast<size_t>(agents_));
  const double side = cfg_.scenario.area_side_m;
  for (int a = 0; a < agents_; ++a) {
    pts[a].p = TaskProbabilities(a);
    pts[a].x_norm = std::clamp(pos_[a].x / side, 0.0, 1.0);
    pts[a].y_norm = std::clamp(pos_[a].y / side, 0.0, 1.0);
    pts[a].mobile = is_robot(a);
  }
  entropy_.push_back(EntropySample{now_s(),
                                   analysis::SocialEntropy(pts, EntropyMethod::kSingleLinkage),
                                   analysis::SocialEntropy(pts, EntropyMethod::kBalchCu)});
}

void SanetSimulation::Snapshot() {
  for (int a = 0; a < agents_; ++a) {
    snapshots_.push_back(TaskSnapshot{now_s(), a, is_robot(a) ? AgentKind::kRobot : AgentKind::kMote,
                                      pos_[a].x, pos_[a].y, TaskProbabilities(a)});
  }
}

}  // namespace dolsim::sanet

#include "sanet/radio_mac.h"

#include <algorithm>
#include <cmath>

#include "sanet/anthocnet.h"

namespace dolsim::sanet {
namespace {

constexpr double kSifsUs = 10;
constexpr int kAckBytes = 14;

}  // namespace

void RadioMac::Init(AntHocNet* net) {
  net_ = net;
  // Log-distance: received iff Ptx - 10 n log10(d) >= Pdefault - 10 n log10(range).
  const RadioConfig& rc = ctx_.cfg.radio;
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
  macs_.resize(static_cast<size_t>(ctx_.nodes));
  for (Mac& m : macs_) {
    m.queue.assign(static_cast<size_t>(std::max(1, rc.mac_queue_capacity)), kNoPacket);
    m.cw = rc.cw_min;
    m.receivers.reserve(static_cast<size_t>(ctx_.nodes));
  }
}

bool RadioMac::InRange(int a, int b) const {
  const double dx = ctx_.pos[a].x - ctx_.pos[b].x, dy = ctx_.pos[a].y - ctx_.pos[b].y;
  return dx * dx + dy * dy <= range2_;
}

// Log-distance with the configured exponent.
double RadioMac::LinkMarginDb(int a, int b) const {
  const Vec2 pa = ctx_.pos[a], pb = ctx_.pos[b];
  const double d = std::max(1.0, std::hypot(pa.x - pb.x, pa.y - pb.y));
  return 10.0 * ctx_.cfg.radio.path_loss_exponent * std::log10(range_eff_m_ / d);
}

SimTime RadioMac::TxTime(int bytes) const {
  const double bits = 8.0 * (bytes + ctx_.cfg.radio.mac_header_bytes);
  return static_cast<SimTime>(ctx_.cfg.radio.phy_overhead_us) * 1000 +
         static_cast<SimTime>(std::llround(bits / ctx_.cfg.radio.bitrate_bps * 1e9));
}

SimTime RadioMac::Backoff(int node, int cw) {
  const uint64_t slots = ctx_.rng_mac[node].Next() % static_cast<uint64_t>(cw + 1);
  return difs_ + static_cast<SimTime>(slots) * slot_;
}

void RadioMac::Enqueue(int node, PacketId pkt) {
  Mac& m = macs_[node];
  const int cap = static_cast<int>(m.queue.size());
  Packet& p = ctx_.P(pkt);
  if (m.q_size >= cap) {
    ++ctx_.counter(p.type).mac_drops;
    ctx_.pool.Free(pkt);
    return;
  }
  p.enqueued = ctx_.kernel.now();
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
  TryStart(node);
}

void RadioMac::TryStart(int node) {
  Mac& m = macs_[node];
  if (m.busy || m.q_size == 0) return;
  m.busy = true;
  m.current = m.queue[m.q_head];
  m.retries = 0;
  m.cw = ctx_.cfg.radio.cw_min;
  ctx_.kernel.ScheduleIn(Backoff(node, m.cw), kEvMacAccess, node);
}

bool RadioMac::CarrierBusy(int node, SimTime* busy_until) const {
  const SimTime now = ctx_.kernel.now();
  bool busy = false;
  SimTime until = now;
  for (int j = 0; j < ctx_.nodes; ++j) {
    const Mac& o = macs_[j];
    if (j == node || !o.transmitting || o.tx_start + cca_ > now || !InRange(node, j)) continue;
    busy = true;
    until = std::max(until, o.tx_end);
  }
  *busy_until = until;
  return busy;
}

void RadioMac::OnAccess(int node) {
  Mac& m = macs_[node];
  if (!ctx_.enabled[node]) {  // a disabled node drops what it holds
    OnDone(node, false);
    return;
  }
  SimTime busy_until;
  if (CarrierBusy(node, &busy_until)) {
    // Defer: wait for the medium, then DIFS and a fresh backoff from the current window.
    ctx_.kernel.ScheduleAt(busy_until + Backoff(node, m.cw), kEvMacAccess, node);
    return;
  }
  const Packet& p = ctx_.P(m.current);
  const SimTime now = ctx_.kernel.now();
  if (m.retries == 0) {
    const double w = ctx_.cfg.radio.mac_wait_ewma_weight;
    m.wait_avg_s = (1 - w) * m.wait_avg_s + w * ToSeconds(now - p.enqueued);
  }
  const SimTime dur = TxTime(p.bytes);
  m.transmitting = true;
  m.tx_start = now;
  m.tx_end = now + dur;
  if (m.rx_until > now) m.rx_ok = false;  // half duplex: what it was receiving is lost
  PacketCounters& counter = ctx_.counter(p.type);
  ++counter.transmissions;
  m.receivers.clear();
  for (int j = 0; j < ctx_.nodes; ++j) {
    if (j == node || !ctx_.enabled[j] || !InRange(node, j)) continue;
    Mac& r = macs_[j];
    if (r.transmitting) continue;
    if (r.rx_until > now) {  // overlapping signals at j: both lost (Sec. 3.3.1 snrEval/decider)
      r.rx_ok = false;
      r.rx_until = std::max(r.rx_until, m.tx_end);
      ++counter.collisions;
      continue;
    }
    r.rx_from = node;
    r.rx_ok = true;
    r.rx_until = m.tx_end;
    m.receivers.push_back(static_cast<int16_t>(j));
  }
  ctx_.kernel.ScheduleAt(m.tx_end, kEvTxEnd, node, 0, -5);
}

void RadioMac::OnTxEnd(int node) {
  Mac& m = macs_[node];
  m.transmitting = false;
  const PacketId id = m.current;
  // Receivers may send packets of their own (the pool may grow): keep what is needed by value.
  // The packet itself stays alive and unchanged until OnDone of this node.
  const PacketType type = ctx_.P(id).type;
  const int mac_dest = ctx_.P(id).mac_dest;
  bool acked = false;
  for (int16_t j : m.receivers) {
    Mac& r = macs_[j];
    if (r.rx_from != node) continue;
    r.rx_from = -1;
    if (!r.rx_ok) {
      ++ctx_.counter(type).collisions;
      continue;
    }
    if (mac_dest >= 0 && mac_dest != j) continue;  // not addressed to j
    if (mac_dest == j) acked = true;
    net_->OnReceive(j, id);
  }
  if (mac_dest < 0) {
    OnDone(node, true);
  } else if (acked) {
    ctx_.kernel.ScheduleIn(sifs_ + ack_time_, kEvMacDone, node, 1);  // ACK abstraction
  } else if (m.retries < ctx_.cfg.radio.mac_retries) {
    ++m.retries;
    m.cw = std::min(2 * m.cw + 1, ctx_.cfg.radio.cw_max);
    ctx_.kernel.ScheduleIn(sifs_ + ack_time_ + Backoff(node, m.cw), kEvMacAccess, node);
  } else {
    OnDone(node, false);
  }
}

void RadioMac::OnDone(int node, bool success) {
  Mac& m = macs_[node];
  const int cap = static_cast<int>(m.queue.size());
  const PacketId id = m.current;
  m.q_head = (m.q_head + 1) % cap;
  --m.q_size;
  m.busy = false;
  m.current = kNoPacket;
  if (success || ctx_.P(id).mac_dest < 0) {
    ctx_.pool.Free(id);
  } else if (!ctx_.enabled[node]) {
    ++ctx_.counter(ctx_.P(id).type).mac_drops;
    ctx_.pool.Free(id);
  } else {
    net_->OnLinkFailure(node, id);
  }
  TryStart(node);
}

}  // namespace dolsim::sanet

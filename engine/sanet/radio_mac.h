// The radio and the MAC (thesis Sec. 3.3.1; the Mobility Framework's 802.11-like DCF): a shared
// channel with unit-disk or log-distance reception, collisions at receivers, half duplex, DIFS +
// random backoff with carrier sense, unicast ACKs (abstracted as a delay) with retries and binary
// exponential backoff, and one bounded FIFO per node (backward ants first).
#pragma once

#include <vector>

#include "sanet/sanet_context.h"

namespace dolsim::sanet {

class AntHocNet;

class RadioMac {
 public:
  explicit RadioMac(SanetContext& ctx) : ctx_(ctx) {}
  // After the node set is known; net receives what arrives and what fails.
  void Init(AntHocNet* net);

  bool InRange(int a, int b) const;
  // SNR margin of a link over the reception threshold (dB): the "s" of the route tuples.
  double LinkMarginDb(int a, int b) const;
  SimTime TxTime(int bytes) const;
  // T^i = (Q_MAC + 1) T^_MAC, the node's delay estimate (Sec. 6.4.1).
  double NodeDelay(int node) const {
    const Mac& m = macs_[node];
    return (m.q_size + 1) * m.wait_avg_s;
  }
  // Queues the packet (mac_dest < 0: broadcast); a full queue drops it (counted).
  void Enqueue(int node, PacketId pkt);

  // Events.
  void OnAccess(int node);
  void OnTxEnd(int node);
  void OnDone(int node, bool success);

  int queue_length(int node) const { return macs_[node].q_size; }
  double wait_s(int node) const { return macs_[node].wait_avg_s; }

 private:
  struct Mac {
    std::vector<PacketId> queue;  // ring buffer of packet ids
    int q_head = 0, q_size = 0;
    bool busy = false;            // contending or transmitting the head packet
    bool transmitting = false;
    PacketId current = kNoPacket;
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
  void TryStart(int node);
  bool CarrierBusy(int node, SimTime* busy_until) const;
  SimTime Backoff(int node, int cw);

  SanetContext& ctx_;
  AntHocNet* net_ = nullptr;
  std::vector<Mac> macs_;
  double range_eff_m_ = 0, range2_ = 0;
  SimTime difs_ = 0, slot_ = 0, sifs_ = 0, ack_time_ = 0, cca_ = 0;
};

}  // namespace dolsim::sanet

// What every part of the SANET model shares: the tasks (Sec. 6.3), the packet every layer reads
// and writes, and the pool that holds packets by id.
//
// Packets are addressed by id only. The pool is a vector that grows when more packets are alive
// than ever before, so a `Packet&` is valid only until the next NewPacket(): code that may
// allocate (send, relay, answer) re-reads the packet through its id afterwards, or copies the
// fields it needs first.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "dolsim/sanet/sanet_config.h"
#include "dolsim/sanet/sanet_run.h"
#include "sanet/event_kernel.h"

namespace dolsim::sanet {

// The four tasks (Sec. 6.3); each is also a routing class of AntHocNet's tables (Sec. 6.4).
enum class Task : int8_t {
  kNone = -1,        // idle agent; a packet of no class (hellos, base hellos)
  kTemperature = 0,  // T1: one packet
  kSound = 1,        // T2: a 40 kB stream
  kVideo = 2,        // T3: a 400 kB stream
  kHelp = 3,         // T4: help requests (motes) and serving them (robots)
};
inline constexpr std::array<Task, kNumTasks> kTasks = {Task::kTemperature, Task::kSound,
                                                       Task::kVideo, Task::kHelp};
inline constexpr int Index(Task t) { return static_cast<int>(t); }
// REQUIRES: 0 <= i < kNumTasks.
inline constexpr Task TaskOf(int i) { return static_cast<Task>(i); }
inline constexpr bool IsDataTask(Task t) {  // T1-T3 send data to the base
  return t == Task::kTemperature || t == Task::kSound || t == Task::kVideo;
}

// The packet type a task's data travels as (T4's messages are help requests).
inline constexpr PacketType DataType(Task t) {
  switch (t) {
    case Task::kTemperature: return PacketType::kTemperature;
    case Task::kSound: return PacketType::kSound;
    case Task::kVideo: return PacketType::kVideo;
    default: return PacketType::kHelpRequest;
  }
}
inline constexpr bool IsData(PacketType t) {
  return t == PacketType::kTemperature || t == PacketType::kSound || t == PacketType::kVideo;
}

// The help messages of Figs. 6.3-6.4; ra / ma / a are set as the thesis says.
enum class HelpMsg : uint8_t { kRequest, kProbe, kAsk, kReply, kKeepAlive, kGiveUp, kArrived };
inline constexpr int kNumHelpMsgs = 7;

using PacketId = uint32_t;
inline constexpr PacketId kNoPacket = UINT32_MAX;
inline constexpr int kMaxPath = 48;

struct Packet {
  PacketType type = PacketType::kHello;
  Task task = Task::kNone;  // routing class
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
  Task failed_task = Task::kNone;
  bool failed_filtered = false;
  int16_t failed_dest = -1;
  // MAC bookkeeping.
  SimTime enqueued = 0;
  PacketId next = kNoPacket;  // free list / discovery buffer
};

// Packets by id, with a free list: no allocation once the pool has reached the run's peak.
class PacketPool {
 public:
  PacketPool() { pool_.reserve(4096); }

  // A fresh packet (all fields default). Invalidates every Packet& into the pool.
  PacketId New() {
    PacketId id;
    if (free_ != kNoPacket) {
      id = free_;
      free_ = pool_[id].next;
      pool_[id] = Packet{};
    } else {
      id = static_cast<PacketId>(pool_.size());
      pool_.emplace_back();
    }
    if (++live_ > peak_) peak_ = live_;
    return id;
  }
  // A copy of packet `of` (its free-list link cleared). Invalidates every Packet& into the pool.
  PacketId Clone(PacketId of) {
    const PacketId id = New();
    pool_[id] = pool_[of];
    pool_[id].next = kNoPacket;
    return id;
  }
  void Free(PacketId id) {
    pool_[id].next = free_;
    free_ = id;
    --live_;
  }
  Packet& operator[](PacketId id) { return pool_[id]; }
  const Packet& operator[](PacketId id) const { return pool_[id]; }
  int64_t live() const { return live_; }
  int64_t peak() const { return peak_; }

 private:
  std::vector<Packet> pool_;
  PacketId free_ = kNoPacket;
  int64_t live_ = 0, peak_ = 0;
};

// A dense table with one entry per (node, task, destination node): discoveries, filter entries,
// sent counters.
template <typename T>
class NodeTaskDestTable {
 public:
  void Assign(int nodes, const T& value) {
    nodes_ = static_cast<size_t>(nodes);
    v_.assign(nodes_ * kNumTasks * nodes_, value);
  }
  T& operator()(int node, Task task, int dest) { return v_[Offset(node, task, dest)]; }
  const T& operator()(int node, Task task, int dest) const { return v_[Offset(node, task, dest)]; }

 private:
  size_t Offset(int node, Task task, int dest) const {
    return (static_cast<size_t>(node) * kNumTasks + static_cast<size_t>(Index(task))) * nodes_ +
           static_cast<size_t>(dest);
  }
  size_t nodes_ = 0;
  std::vector<T> v_;
};

}  // namespace dolsim::sanet

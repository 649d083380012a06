// One SANET run: the entry point of the SANET engine, its outputs and the sink through which its
// traces leave it. The engine knows nothing of storage: the caller implements SanetSink.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "dolsim/core/run_control.h"
#include "dolsim/sanet/sanet_config.h"

namespace dolsim::sanet {

// Agents are numbered motes first (0 .. motes-1, row-major from the bottom-left grid cell), then
// robots (motes .. motes+robots-1). The base is not an agent.
enum class AgentKind : uint8_t { kMote = 0, kRobot = 1 };

// Packet types counted per run (Tables 6.1, 6.2). Data packets carry their task's type.
enum class PacketType : uint8_t {
  kBaseHello = 0,
  kTemperature = 1,  // T1
  kSound = 2,        // T2 (stream chunks)
  kVideo = 3,        // T3 (stream chunks)
  kHelpRequest = 4,  // T4 mote <-> robot messages
  kHello = 5,
  kRouteDiscovery = 6,
  kRouteDiscoveryResponse = 7,
  kRouteFailure = 8,
};
inline constexpr int kNumPacketTypes = 9;
std::string_view ToString(PacketType t);
std::string_view ToString(AgentKind k);

// One sample of the hierarchic social entropy (bits x distance), by both clustering methods.
struct EntropySample {
  double t_s;
  double single_linkage;
  double balch_cu;
};

// One agent's task probabilities (Eq. 6.1 applied to its tau) and position at a snapshot time.
struct TaskSnapshot {
  double t_s;
  int32_t agent;
  AgentKind kind;
  double x_m;
  double y_m;
  std::array<double, kNumTasks> p;
};

// Counters of one packet type over the run. sent counts packets originated (by the application or
// the network layer) plus relays for "transmissions"; delivered_to_base counts data packets that
// reached the base; filtered counts packets dropped by the filter (Sec. 6.6.1); route_failures
// counts RouteFailure packets generated about packets of this type; mac_drops counts packets lost
// to a full MAC queue or exhausted MAC retries.
struct PacketCounters {
  int64_t originated = 0;
  int64_t transmissions = 0;
  int64_t delivered_to_base = 0;
  int64_t filtered = 0;
  int64_t route_failures = 0;
  int64_t mac_drops = 0;
  int64_t collisions = 0;  // receptions lost to overlapping transmissions
};

// One help request raised by a mote (Sec. 6.6.2). served_s is NaN if no robot arrived.
struct HelpRecord {
  int32_t mote;
  double raised_s;
  double served_s;
  int32_t robot;  // the agent id of the robot that served it, -1 if none
};

struct SanetRunResult {
  int32_t motes = 0;
  int32_t robots = 0;
  double simulated_s = 0;
  bool cancelled = false;
  uint64_t events = 0;  // kernel events processed
  // Entropy bounds (Sec. 6.9) by the configured method: S at t = 0 with uniform task
  // probabilities, and the median of the local maxima of the upper-bound search.
  double lower_bound = 0;
  double upper_bound_estimate = 0;
  double final_entropy = 0;
  std::array<PacketCounters, kNumPacketTypes> packets{};
  double delivery_ratio = 0;  // data packets (T1-T3) delivered to base / originated; 0 if none
  int32_t help_raised = 0;
  int32_t help_served = 0;
  double help_served_ratio = 0;    // served / raised; 0 if none raised
  double median_time_to_serve_s = 0;  // NaN if none served
  std::vector<HelpRecord> help;
  std::vector<std::array<double, kNumTasks>> final_p;  // per agent
};

// Receives traces in batches from the thread that runs the simulation.
class SanetSink {
 public:
  virtual ~SanetSink() = default;
  virtual void OnEntropy(std::span<const EntropySample> samples) = 0;
  virtual void OnTaskSnapshots(std::span<const TaskSnapshot> snapshots) = 0;
};

// Runs one SANET simulation to config.duration_s. REQUIRES: the calling thread has called
// ode::ThreadInit() (ODE per-thread data). sink may be null.
SanetRunResult RunSanet(const SanetRunConfig& config, SanetSink* sink,
                        const RunControl& control = {});

}  // namespace dolsim::sanet

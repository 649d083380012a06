// A SANET stress run: more than 10,000 packets alive at once, so the packet pool grows (4,096 ->
// 8,192 -> 16,384) while receive paths hold packets. Before issue 11's split, MacTxEnd handed
// OnReceive a `const Packet&` into the pool and the receive paths kept reading it after
// NewPacket() had reallocated the pool: this run crashed (SIGSEGV in OnForwardAnt, Release) and
// is a heap-use-after-free under AddressSanitizer. scripts/test.sh also runs it in the ASan +
// UBSan build of the engine's tests.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <string>

#include "dolsim/ode/ode_thread.h"
#include "sanet/sanet_simulation.h"
#include "tests/common/fnv_hash.h"

namespace dolsim::sanet {
namespace {

// Every agent streams (no filter, a short task period), 200-byte chunks every 0.5 ms, into MAC
// queues of 3,000 packets: the channel carries a few hundred packets a second, so queues fill.
SanetRunConfig StressConfig() {
  SanetRunConfig c;
  c.run_seed = 3;
  c.instance_seed = 4;
  c.duration_s = 6;
  c.scenario.robots = 12;
  c.scenario.help_density_per_s = 2e-3;
  c.radio.mac_queue_capacity = 3000;
  c.app.stream_chunk_interval_s = 0.0005;
  c.app.stream_chunk_bytes = 200;
  c.app.task_period_s = 1;
  c.filter.enabled = false;
  c.measurement.entropy_period_s = 1;
  c.measurement.snapshot_period_s = 1;
  c.measurement.upper_bound_starts = 0;
  return c;
}

TEST(SanetStressTest, MoreThanTenThousandLivePackets) {
  ode::GlobalInit();
  ode::ThreadInit();
  const SanetRunConfig c = StressConfig();
  SanetSimulation sim(c);
  while (sim.RunUntil(c.duration_s, 4096)) {
  }
  EXPECT_GT(sim.peak_live_packets(), 10000);
  EXPECT_GT(sim.live_packets(), 0);
  // Whatever is queued is alive, and nothing alive is lost track of: the live count never
  // falls below what the MAC queues hold.
  int64_t queued = 0;
  for (int n = 0; n < sim.nodes(); ++n) queued += sim.mac_queue_length(n);
  EXPECT_GE(sim.live_packets(), queued);
  EXPECT_GT(queued, 5000);
  int64_t delivered = 0;
  for (PacketType t : {PacketType::kTemperature, PacketType::kSound, PacketType::kVideo}) {
    delivered += sim.counters(t).delivered_to_base;
    EXPECT_GT(sim.counters(t).mac_drops + sim.counters(t).transmissions, 0);
  }
  EXPECT_GT(delivered, 0);
  EXPECT_GT(sim.counters(PacketType::kRouteDiscovery).transmissions, 0);
}

// The same run through RunSanet, twice: bit-identical, and equal to the value recorded when the
// use-after-reallocation was fixed (the code before crashed on this run, so it has no earlier
// value).
TEST(SanetStressTest, DeterministicAndRecorded) {
  ode::GlobalInit();
  ode::ThreadInit();
  auto hash = [] {
    const SanetRunResult r = RunSanet(StressConfig(), nullptr);
    test_hash::Fnv1a h;
    auto mix = [&h](const auto& v) { h.Mix(v); };
    mix(r.events);
    for (const PacketCounters& p : r.packets) {
      mix(p.originated);
      mix(p.transmissions);
      mix(p.delivered_to_base);
      mix(p.filtered);
      mix(p.route_failures);
      mix(p.mac_drops);
      mix(p.collisions);
    }
    for (const auto& p : r.final_p) {
      for (double v : p) mix(v);
    }
    return h.hex();
  };
  const std::string first = hash();
  EXPECT_EQ(first, hash());
  EXPECT_EQ(first, "0985ad4e17b00ff4");
}

}  // namespace
}  // namespace dolsim::sanet

// SANET runs off the defaults, bit-identical to values recorded before issue 11's split of
// SanetSimulation into parts (the examples' hashes, tests/data/example-hashes.txt, cover the
// defaults): many help requests (both help state machines), the log-distance radio with the
// filter remembering every packet and Balch's entropy, no filter with a short task period and
// tiny MAC queues (drops, route failures, rediscoveries). A change meant to change results updates
// the values here and says so.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <string>

#include "dolsim/ode/ode_thread.h"
#include "dolsim/sanet/sanet_run.h"
#include "tests/common/fnv_hash.h"

namespace dolsim::sanet {
namespace {

class Hasher : public SanetSink, public test_hash::Fnv1a {
 public:
  void OnEntropy(std::span<const EntropySample> samples) override {
    for (const EntropySample& e : samples) {
      Mix(uint8_t{3});
      Mix(e.t_s);
      Mix(e.single_linkage);
      Mix(e.balch_cu);
    }
  }
  void OnTaskSnapshots(std::span<const TaskSnapshot> snapshots) override {
    for (const TaskSnapshot& s : snapshots) {
      Mix(uint8_t{4});
      Mix(s.t_s);
      Mix(s.agent);
      Mix(s.kind);
      Mix(s.x_m);
      Mix(s.y_m);
      for (double p : s.p) Mix(p);
    }
  }
};

std::string RunHash(const SanetRunConfig& c, SanetRunResult* out = nullptr) {
  Hasher h;
  const SanetRunResult r = RunSanet(c, &h);
  h.Mix(r.motes);
  h.Mix(r.robots);
  h.Mix(r.simulated_s);
  h.Mix(r.events);
  h.Mix(r.lower_bound);
  h.Mix(r.upper_bound_estimate);
  h.Mix(r.final_entropy);
  for (const PacketCounters& p : r.packets) {
    h.Mix(p.originated);
    h.Mix(p.transmissions);
    h.Mix(p.delivered_to_base);
    h.Mix(p.filtered);
    h.Mix(p.route_failures);
    h.Mix(p.mac_drops);
    h.Mix(p.collisions);
  }
  h.Mix(r.delivery_ratio);
  h.Mix(r.help_raised);
  h.Mix(r.help_served);
  h.Mix(r.median_time_to_serve_s);
  for (const HelpRecord& rec : r.help) {
    h.Mix(rec.mote);
    h.Mix(rec.raised_s);
    h.Mix(rec.served_s);
    h.Mix(rec.robot);
  }
  for (const auto& p : r.final_p) {
    for (double v : p) h.Mix(v);
  }
  if (out != nullptr) *out = r;
  return h.hex();
}

SanetRunConfig Base(uint64_t seed, int robots, double duration_s) {
  SanetRunConfig c;
  c.run_seed = seed;
  c.instance_seed = seed * 31 + 7;
  c.duration_s = duration_s;
  c.scenario.robots = robots;
  c.measurement.upper_bound_starts = 2;
  c.measurement.upper_bound_iterations = 200;
  return c;
}

class SanetGoldenTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ode::GlobalInit();
    ode::ThreadInit();
  }
};

TEST_F(SanetGoldenTest, ManyHelpRequests) {
  SanetRunConfig c = Base(11, 8, 1200);
  c.scenario.help_density_per_s = 2e-3;
  SanetRunResult r;
  EXPECT_EQ(RunHash(c, &r), "fe7cc75a4df1e817");
  EXPECT_GT(r.help_served, 5);  // the help protocol is exercised to its end
}

TEST_F(SanetGoldenTest, LogDistanceRememberEveryPacketBalchCu) {
  SanetRunConfig c = Base(12, 12, 900);
  c.radio.propagation = PropagationModel::kLogDistance;
  c.radio.tx_power_dbm = 23;
  c.filter.remember_every_packet = true;
  c.network.hello_on_base_learned = false;
  c.measurement.entropy_method = EntropyMethod::kBalchCu;
  c.scenario.help_density_per_s = 1e-3;
  EXPECT_EQ(RunHash(c), "8f6365e46f7363df");
}

TEST_F(SanetGoldenTest, NoFilterShortTaskPeriodTinyQueues) {
  SanetRunConfig c = Base(13, 4, 600);
  c.filter.enabled = false;
  c.app.task_period_s = 3;
  c.radio.mac_queue_capacity = 6;
  c.scenario.help_density_per_s = 5e-4;
  SanetRunResult r;
  EXPECT_EQ(RunHash(c, &r), "6134afd9bfa0bf81");
  EXPECT_GT(r.packets[static_cast<int>(PacketType::kVideo)].mac_drops, 0);
  EXPECT_GT(r.packets[static_cast<int>(PacketType::kRouteFailure)].originated, 0);
}

}  // namespace
}  // namespace dolsim::sanet

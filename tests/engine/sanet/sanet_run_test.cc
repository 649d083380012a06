// Whole runs: determinism (twice, and on 1 vs 4 threads) and the outputs' invariants.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>
#include <vector>

#include "dolsim/ode/ode_thread.h"
#include "dolsim/sanet/sanet_run.h"
#include "tests/common/fnv_hash.h"

namespace dolsim::sanet {
namespace {

class HashingSink : public SanetSink, public test_hash::Fnv1a {
 public:
  void OnEntropy(std::span<const EntropySample> s) override {
    for (const auto& e : s) {
      Mix(e.t_s);
      Mix(e.single_linkage);
      Mix(e.balch_cu);
    }
    entropy += s.size();
  }
  void OnTaskSnapshots(std::span<const TaskSnapshot> s) override {
    for (const auto& t : s) {
      Mix(t.t_s);
      Mix(t.agent);
      Mix(t.x_m);
      Mix(t.y_m);
      for (double p : t.p) Mix(p);
    }
    snapshots += s.size();
  }
  size_t entropy = 0, snapshots = 0;
};

uint64_t HashResult(const SanetRunResult& r, HashingSink& s) {
  s.Mix(r.events);
  s.Mix(r.final_entropy);
  s.Mix(r.lower_bound);
  s.Mix(r.upper_bound_estimate);
  for (const auto& c : r.packets) {
    s.Mix(c.originated);
    s.Mix(c.transmissions);
    s.Mix(c.delivered_to_base);
    s.Mix(c.filtered);
    s.Mix(c.collisions);
  }
  for (const auto& h : r.help) {
    s.Mix(h.raised_s);
    s.Mix(h.served_s);
    s.Mix(h.robot);
  }
  for (const auto& p : r.final_p) s.Mix(p);
  return s.hash();
}

SanetRunConfig ShortConfig(uint64_t seed, int robots) {
  SanetRunConfig c;
  c.run_seed = seed;
  c.instance_seed = seed + 100;
  c.duration_s = 300;
  c.scenario.robots = robots;
  c.scenario.help_density_per_s = 2e-3;  // several help requests in 300 s
  c.measurement.upper_bound_starts = 2;
  c.measurement.upper_bound_iterations = 100;
  return c;
}

uint64_t RunHash(const SanetRunConfig& c) {
  HashingSink sink;
  const SanetRunResult r = RunSanet(c, &sink);
  return HashResult(r, sink);
}

TEST(SanetRunTest, ProducesTracesAndCounters) {
  ode::GlobalInit();
  ode::ThreadInit();
  SanetRunConfig c = ShortConfig(3, 4);
  HashingSink sink;
  const SanetRunResult r = RunSanet(c, &sink);
  EXPECT_EQ(r.motes, 25);
  EXPECT_EQ(r.robots, 4);
  EXPECT_FALSE(r.cancelled);
  EXPECT_DOUBLE_EQ(r.simulated_s, 300);
  EXPECT_EQ(sink.entropy, 6u);           // t = 0, 60, ..., 300
  EXPECT_EQ(sink.snapshots, 6u * 29u);
  EXPECT_GT(r.packets[static_cast<int>(PacketType::kHello)].transmissions, 0);
  EXPECT_GT(r.packets[static_cast<int>(PacketType::kRouteDiscovery)].originated, 0);
  const int64_t delivered = r.packets[1].delivered_to_base + r.packets[2].delivered_to_base +
                            r.packets[3].delivered_to_base;
  EXPECT_GT(delivered, 0);
  EXPECT_GT(r.delivery_ratio, 0);
  EXPECT_LE(r.delivery_ratio, 1);
  EXPECT_GT(r.lower_bound, 0);
  EXPECT_GE(r.upper_bound_estimate, r.lower_bound);
  EXPECT_EQ(r.final_p.size(), 29u);
  for (const auto& p : r.final_p) {
    EXPECT_NEAR(p[0] + p[1] + p[2] + p[3], 1.0, 1e-12);
  }
}

TEST(SanetRunTest, SameConfigSameBits) {
  ode::GlobalInit();
  ode::ThreadInit();
  const SanetRunConfig c = ShortConfig(5, 8);
  EXPECT_EQ(RunHash(c), RunHash(c));
  SanetRunConfig other = c;
  other.run_seed = 6;
  EXPECT_NE(RunHash(c), RunHash(other));
}

TEST(SanetRunTest, IdenticalOnOneAndFourThreads) {
  ode::GlobalInit();
  std::vector<SanetRunConfig> configs;
  for (int i = 0; i < 4; ++i) configs.push_back(ShortConfig(20 + i, 4 * (1 + i % 3)));
  std::vector<uint64_t> serial(configs.size()), parallel(configs.size());
  std::thread t([&] {
    ode::ThreadInit();
    for (size_t i = 0; i < configs.size(); ++i) serial[i] = RunHash(configs[i]);
  });
  t.join();
  std::vector<std::thread> threads;
  for (size_t i = 0; i < configs.size(); ++i) {
    threads.emplace_back([&, i] {
      ode::ThreadInit();
      parallel[i] = RunHash(configs[i]);
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(serial, parallel);
}

TEST(SanetRunTest, CancelStopsEarly) {
  ode::GlobalInit();
  ode::ThreadInit();
  std::atomic<bool> cancel{true};
  std::atomic<double> progress{0};
  SanetRunConfig c = ShortConfig(1, 4);
  const SanetRunResult r = RunSanet(c, nullptr, RunControl{&cancel, &progress});
  EXPECT_TRUE(r.cancelled);
  EXPECT_LT(r.simulated_s, c.duration_s);
}

}  // namespace
}  // namespace dolsim::sanet

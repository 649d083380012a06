// Determinism: the same config gives bit-identical results and traces whatever ran before in the
// thread and whatever the number of threads. Also the ODE thread-safety stress test (Sec. 8 of
// issue 2): many worlds stepping in parallel threads must match their single-threaded runs.
#include <gtest/gtest.h>

#include <atomic>
#include <cstring>
#include <thread>
#include <vector>

#include "dolsim/foraging/foraging_run.h"
#include "dolsim/core/random.h"
#include "dolsim/ode/ode_thread.h"
#include "tests/common/fnv_hash.h"

namespace dolsim::foraging {
namespace {

// FNV-1a over the bytes of everything a run produced.
class HashingSink : public RunSink, public test_hash::Fnv1a {
 public:
  void OnPlChanges(std::span<const PlChange> changes) override {
    for (const PlChange& c : changes) {
      Mix(c.t_s);
      Mix(c.robot);
      Mix(c.pl);
      Mix(c.tl_s);
    }
  }
  void OnStateTransitions(std::span<const StateTransition> transitions) override {
    for (const StateTransition& t : transitions) {
      Mix(t.t_s);
      Mix(t.robot);
      Mix(static_cast<int>(t.from));
      Mix(static_cast<int>(t.to));
    }
  }
};

uint64_t RunHash(const ForagingRunConfig& c) {
  HashingSink sink;
  const RunResult r = RunForaging(c, &sink);
  sink.Mix(r.prey_appeared);
  sink.Mix(r.prey_retrieved);
  sink.Mix(r.group_duty_time_s);
  sink.Mix(r.efficiency);
  for (const RobotResult& rr : r.robots) {
    sink.Mix(rr.retrieved);
    sink.Mix(rr.failures);
    sink.Mix(rr.duty_time_s);
    sink.Mix(rr.final_pl);
    sink.Mix(rr.final_mean_rest_s);
  }
  return sink.hash();
}

std::vector<ForagingRunConfig> MixedConfigs(int n, double duration_s) {
  std::vector<ForagingRunConfig> configs;
  const PolicyKind policies[] = {PolicyKind::kVariableDelta, PolicyKind::kAlwaysOut,
                                 PolicyKind::kAlliance, PolicyKind::kLi, PolicyKind::kFixedDelta};
  for (int k = 0; k < n; ++k) {
    ForagingRunConfig c;
    c.robot = DefaultRobotModel(k % 2 ? RobotKind::kMindSBot : RobotKind::kSBot);
    c.fidelity = k % 3 == 0 ? Fidelity::kWheeled : Fidelity::kPlanar;
    c.policy.kind = policies[k % 5];
    c.group_size = 2 + k % 5;
    c.density = 0.02;
    c.duration_s = duration_s;
    c.instance_seed = MixSeed({7, static_cast<uint64_t>(k / 2)});
    c.run_seed = MixSeed({8, static_cast<uint64_t>(k)});
    configs.push_back(c);
  }
  return configs;
}

std::vector<uint64_t> RunInThreads(const std::vector<ForagingRunConfig>& configs, int threads) {
  std::vector<uint64_t> hashes(configs.size());
  std::atomic<size_t> next{0};
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    pool.emplace_back([&] {
      dolsim::ode::ThreadInit();
      for (size_t i = next++; i < configs.size(); i = next++) hashes[i] = RunHash(configs[i]);
      dolsim::ode::ThreadCleanup();
    });
  }
  for (auto& t : pool) t.join();
  return hashes;
}

TEST(Determinism, SameConfigSameBitsInOneThread) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  const auto configs = MixedConfigs(4, 300);
  const uint64_t first = RunHash(configs[0]);
  for (const auto& c : configs) (void)RunHash(c);  // whatever ran before...
  EXPECT_EQ(RunHash(configs[0]), first);          // ...the same bits
}

TEST(Determinism, DifferentSeedsDiffer) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  auto configs = MixedConfigs(2, 600);
  ForagingRunConfig other = configs[1];
  other.run_seed ^= 1;
  EXPECT_NE(RunHash(configs[1]), RunHash(other));
}

TEST(Determinism, ManyWorldsInParallelThreadsMatchSingleThreadedRuns) {
  dolsim::ode::GlobalInit();
  const auto configs = MixedConfigs(16, 200);
  const std::vector<uint64_t> serial = RunInThreads(configs, 1);
  for (int threads : {2, 8}) {
    EXPECT_EQ(RunInThreads(configs, threads), serial) << threads << " threads";
  }
}

}  // namespace
}  // namespace dolsim::foraging

// Real-time factor of the foraging engine on one thread (issue 2's targets: PLANAR >= 2000x for 4
// s-bots under VD, WHEELED >= 300x). Each benchmark runs whole 2400 s runs at D = 0.01 and
// reports sim_s_per_wall_s = simulated seconds per wall second.
//   build/bench/foraging_bench --benchmark_min_time=2
#include <benchmark/benchmark.h>

#include "dolsim/foraging/foraging_run.h"
#include "dolsim/core/random.h"
#include "dolsim/ode/ode_thread.h"

namespace dolsim::foraging {
namespace {

void BM_Run(benchmark::State& state) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  ForagingRunConfig c;
  c.robot = DefaultRobotModel(RobotKind::kSBot);
  c.fidelity = state.range(0) ? Fidelity::kWheeled : Fidelity::kPlanar;
  c.policy.kind = state.range(1) ? PolicyKind::kAlwaysOut : PolicyKind::kVariableDelta;
  c.group_size = static_cast<int>(state.range(2));
  c.density = 0.01;
  c.duration_s = 2400;
  uint64_t k = 0;
  double simulated = 0;
  for (auto _ : state) {
    c.instance_seed = MixSeed({1, k});
    c.run_seed = MixSeed({2, k++});
    const RunResult r = RunForaging(c, nullptr);
    benchmark::DoNotOptimize(r.efficiency);
    simulated += r.simulated_s;
  }
  state.counters["sim_s_per_wall_s"] = benchmark::Counter(simulated, benchmark::Counter::kIsRate);
  state.SetLabel(std::string(ToString(c.fidelity)) + " " + std::string(ToString(c.policy.kind)) +
                 " " + std::to_string(c.group_size) + " s-bots");
}

// Args: {fidelity (0 planar, 1 wheeled), policy (0 VD, 1 always-out), group size}
BENCHMARK(BM_Run)
    ->ArgsProduct({{0, 1}, {0, 1}, {4, 8}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(1.0);

}  // namespace
}  // namespace dolsim::foraging

BENCHMARK_MAIN();

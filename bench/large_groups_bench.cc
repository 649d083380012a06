// Cost per robot-second from 4 to 200 robots (issue 14, item 4): always-out s-bots in the arena
// scaled with the group (ScaleArenaForGroup: the robot density of 8 robots in the thesis's arena),
// D = 0.01, whole 300 s runs, one thread. us_per_robot_s = thread CPU time / (robots x simulated
// s);
// flat means the engine's cost is linear in the group.
//   build/bench/foraging_bench --benchmark_filter=BM_LargeGroup --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>

#include "dolsim/core/random.h"
#include "dolsim/foraging/arena_geometry.h"
#include "dolsim/foraging/foraging_run.h"
#include "dolsim/ode/ode_thread.h"

namespace dolsim::foraging {
namespace {

void BM_LargeGroup(benchmark::State& state) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  ForagingRunConfig c;
  c.robot = DefaultRobotModel(RobotKind::kSBot);
  c.fidelity = state.range(0) ? Fidelity::kWheeled : Fidelity::kPlanar;
  c.policy.kind = PolicyKind::kAlwaysOut;
  c.group_size = static_cast<int>(state.range(1));
  c.arena = ScaleArenaForGroup(c.arena, c.group_size);
  c.density = 0.01;
  c.duration_s = 300;
  uint64_t k = 0;
  double robot_s = 0;
  for (auto _ : state) {
    c.instance_seed = MixSeed({1, k});
    c.run_seed = MixSeed({2, k++});
    const RunResult r = RunForaging(c, nullptr);
    benchmark::DoNotOptimize(r.efficiency);
    robot_s += r.simulated_s * c.group_size;
  }
  // kIsRate divides by the wall time; kInvert turns robot-s per second into seconds per robot-s.
  state.counters["us_per_robot_s"] = benchmark::Counter(
      robot_s * 1e-6, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.SetLabel(std::string(ToString(c.fidelity)) + " " + std::to_string(c.group_size) +
                 " s-bots, scaled arena");
}

// Args: {fidelity (0 planar, 1 wheeled), group size}
BENCHMARK(BM_LargeGroup)
    ->ArgsProduct({{0, 1}, {4, 8, 20, 50, 100, 200}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);  // CPU time of the thread: the machine is shared

}  // namespace
}  // namespace dolsim::foraging

// SANET engine benchmarks (issue 4): events/s of the bare discrete-event kernel, and the wall
// time / real-time factor of one 3600 s run with 12 robots on one thread, and the cost of the
// upper-bound estimate of the social entropy at its defaults (target < 0.3 s for 37 agents).
//   build/bench/foraging_bench --benchmark_filter='Sanet|EventKernel|EntropyUpperBound'
// Linked into foraging_bench (bench/CMakeLists.txt globs *_bench.cc; one BENCHMARK_MAIN).
#include <benchmark/benchmark.h>

#include <array>
#include <vector>

#include "dolsim/core/random.h"
#include "dolsim/ode/ode_thread.h"
#include "dolsim/sanet/sanet_run.h"
#include "dolsim/sanet/social_entropy.h"
#include "sanet/event_kernel.h"

namespace {

using dolsim::sanet::EventKernel;
using dolsim::sanet::FiredEvent;

// A steady population of `range(0)` self-rescheduling timers with pseudo-random delays, one in
// eight also cancelling and re-arming another timer: schedule + pop (+ cancel) per event.
void BM_EventKernelEventsPerSecond(benchmark::State& state) {
  const int timers = static_cast<int>(state.range(0));
  EventKernel k;
  std::vector<dolsim::sanet::EventHandle> handles(static_cast<size_t>(timers));
  dolsim::Rng rng(1);
  for (int i = 0; i < timers; ++i) handles[i] = k.ScheduleAt(rng.Next() % 1000000, 0, i);
  uint64_t x = 88172645463325252ull;
  int64_t events = 0;
  FiredEvent ev{};
  for (auto _ : state) {
    for (int n = 0; n < 100000; ++n) {
      k.PopNext(dolsim::sanet::kNever, &ev);
      x ^= x << 13;
      x ^= x >> 7;
      x ^= x << 17;
      handles[ev.node] = k.ScheduleIn(1 + static_cast<int64_t>(x % 1000000), 0, ev.node);
      if ((x & 7) == 0) {
        const int other = static_cast<int>((x >> 8) % static_cast<uint64_t>(timers));
        if (k.Cancel(handles[other])) {
          handles[other] = k.ScheduleIn(1 + static_cast<int64_t>((x >> 20) % 1000000), 0, other);
        }
      }
    }
    events += 100000;
  }
  state.counters["events_per_s"] =
      benchmark::Counter(static_cast<double>(events), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_EventKernelEventsPerSecond)->Arg(64)->Arg(1024)->Arg(16384);

void BM_SanetRun3600s12Robots(benchmark::State& state) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  dolsim::sanet::SanetRunConfig c;
  c.scenario.robots = 12;
  c.duration_s = 3600;
  uint64_t seed = 1;
  double simulated = 0;
  uint64_t events = 0;
  for (auto _ : state) {
    c.run_seed = c.instance_seed = seed++;
    const dolsim::sanet::SanetRunResult r = dolsim::sanet::RunSanet(c, nullptr);
    simulated += r.simulated_s;
    events += r.events;
    benchmark::DoNotOptimize(r.final_entropy);
  }
  state.counters["real_time_factor"] =
      benchmark::Counter(simulated, benchmark::Counter::kIsRate);
  state.counters["events_per_s"] =
      benchmark::Counter(static_cast<double>(events), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_SanetRun3600s12Robots)->Unit(benchmark::kSecond)->Iterations(3)->UseRealTime();

// Sec. 6.7's upper-bound estimate at the defaults (8 starts x 2000 iterations) for the 12-robot
// scenario: 25 motes on a grid, 12 robots near the corners, uniform task probabilities.
void BM_EntropyUpperBound37Agents(benchmark::State& state) {
  using dolsim::sanet::AgentPoint;
  std::vector<AgentPoint> agents;
  const std::array<double, 4> uniform = {0.25, 0.25, 0.25, 0.25};
  for (int r = 0; r < 5; ++r)
    for (int c = 0; c < 5; ++c) agents.push_back({uniform, 0.1 + 0.2 * c, 0.1 + 0.2 * r, false});
  const double corners[4][2] = {{0.004, 0.004}, {0.996, 0.004}, {0.004, 0.996}, {0.996, 0.996}};
  for (int k = 0; k < 12; ++k) {
    agents.push_back({uniform, corners[k % 4][0] + 0.004 * (k / 4), corners[k % 4][1], true});
  }
  const auto method = state.range(0) == 0 ? dolsim::sanet::EntropyMethod::kSingleLinkage
                                          : dolsim::sanet::EntropyMethod::kBalchCu;
  uint64_t seed = 1;
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        dolsim::sanet::EstimateEntropyUpperBound(agents, method, 8, 2000, seed++).median);
  }
  state.SetLabel(state.range(0) == 0 ? "single linkage" : "Balch Cu");
}
BENCHMARK(BM_EntropyUpperBound37Agents)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace

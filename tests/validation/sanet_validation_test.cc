// SANET validation against the thesis (Sec. 6.9), on a reduced sample: in every run the
// hierarchic social entropy at 1200 s exceeds the lower bound (S at t = 0 with uniform task
// probabilities), and data reach the base.
#include <gtest/gtest.h>

#include <thread>
#include <vector>

#include "dolsim/ode/ode_thread.h"
#include "dolsim/sanet/sanet_run.h"

namespace dolsim::sanet {
namespace {

TEST(SanetValidationTest, EntropyAt1200sExceedsLowerBoundAndDataReachTheBase) {
  ode::GlobalInit();
  struct Run {
    SanetRunConfig cfg;
    SanetRunResult result;
  };
  std::vector<Run> runs;
  const int robots[] = {4, 8, 12};
  const double densities[] = {12.5e-6, 50e-6};
  uint64_t seed = 1;
  for (int i = 0; i < 8; ++i) {
    Run r;
    r.cfg.run_seed = seed;
    r.cfg.instance_seed = 1000 + seed;
    ++seed;
    r.cfg.duration_s = 1200;
    r.cfg.scenario.robots = robots[i % 3];
    r.cfg.scenario.help_density_per_s = densities[i % 2];
    r.cfg.measurement.upper_bound_starts = 2;
    r.cfg.measurement.upper_bound_iterations = 300;
    runs.push_back(r);
  }
  std::vector<std::thread> workers;
  for (int w = 0; w < 2; ++w) {
    workers.emplace_back([&, w] {
      ode::ThreadInit();
      for (size_t i = static_cast<size_t>(w); i < runs.size(); i += 2) {
        runs[i].result = RunSanet(runs[i].cfg, nullptr);
      }
    });
  }
  for (auto& t : workers) t.join();
  for (const Run& r : runs) {
    SCOPED_TRACE(::testing::Message() << "robots " << r.cfg.scenario.robots << " seed "
                                      << r.cfg.run_seed);
    EXPECT_DOUBLE_EQ(r.result.simulated_s, 1200);
    EXPECT_GT(r.result.final_entropy, r.result.lower_bound);  // the sample at t = 1200 s
    int64_t delivered = 0;
    for (PacketType t : {PacketType::kTemperature, PacketType::kSound, PacketType::kVideo}) {
      delivered += r.result.packets[static_cast<int>(t)].delivered_to_base;
    }
    EXPECT_GT(delivered, 0);
    EXPECT_GT(r.result.delivery_ratio, 0.0);
  }
}

}  // namespace
}  // namespace dolsim::sanet

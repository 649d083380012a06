// Eq. 6.6 at the edges of the spec's ranges (beta in [0, 100], H in (0, 1e12]): pheromone^beta
// underflows to 0 or overflows to inf. Before the fix, ChooseNextHop then returned "no route"
// while HasRoute said there was one, and Route -> SendFromOrigin -> Route recursed until the stack
// overflowed (found by fuzz/engine_fuzzer.cc in CI: stack-overflow in AntHocNet::ChooseNextHop).
#include <gtest/gtest.h>

#include <cmath>

#include "dolsim/ode/ode_thread.h"
#include "sanet/sanet_simulation.h"

namespace dolsim::sanet {
namespace {

SanetRunConfig Extreme(double beta, double h) {
  SanetRunConfig c;
  c.run_seed = 11;
  c.instance_seed = 12;
  c.duration_s = 30;
  c.scenario.robots = 4;
  c.network.beta_rout = beta;
  c.network.beta_disc = beta;
  c.network.h_constant = h;
  c.measurement.upper_bound_starts = 0;
  return c;
}

class ExtremeRoutingTest : public ::testing::TestWithParam<std::pair<double, double>> {
 protected:
  void SetUp() override {
    ode::GlobalInit();
    ode::ThreadInit();
  }
};

// The run ends, and data still reach the base: a route that exists is used, whatever the weights'
// magnitude.
TEST_P(ExtremeRoutingTest, RunsAndDelivers) {
  const auto [beta, h] = GetParam();
  const SanetRunResult r = RunSanet(Extreme(beta, h), nullptr);
  int64_t delivered = 0;
  for (PacketType t : {PacketType::kTemperature, PacketType::kSound, PacketType::kVideo}) {
    delivered += r.packets[static_cast<int>(t)].delivered_to_base;
  }
  EXPECT_GT(delivered, 0) << "beta " << beta << ", H " << h;
}

INSTANTIATE_TEST_SUITE_P(Edges, ExtremeRoutingTest,
                         ::testing::Values(std::pair{100.0, 1e-300},  // H^beta underflows
                                           std::pair{100.0, 1e12},    // H^beta overflows
                                           std::pair{100.0, 1.0},     // (1/t)^beta overflows
                                           std::pair{0.0, 1e-300}));

}  // namespace
}  // namespace dolsim::sanet

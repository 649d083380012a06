// Network layer: route discovery on the grid, data following the route, a broken link leading to
// RouteFailure and rediscovery, per-class tables (Sec. 6.4, 6.5).
#include <gtest/gtest.h>

#include "dolsim/ode/ode_thread.h"
#include "sanet/sanet_simulation.h"

namespace dolsim::sanet {
namespace {

class RoutingTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ode::GlobalInit();
    ode::ThreadInit();
  }
};

TEST_F(RoutingTest, DiscoversARouteToTheBaseOnTheGridAndDataFollowIt) {
  SanetRunConfig c;
  c.filter.enabled = false;
  SanetScenario s;
  s.autonomous_tasks = false;
  s.help_events = false;
  SanetSimulation sim(c, s);
  sim.RunUntil(5.0);
  const int far = 4;  // bottom-right grid cell, (450, 50): at least 4 hops from (0, 500)
  ASSERT_TRUE(sim.knows_base(far));  // the address spread through HelloMessages
  EXPECT_FALSE(sim.HasRoute(far, Task::kTemperature, sim.base()));
  const int64_t ants_before = sim.counters(PacketType::kRouteDiscovery).originated;
  sim.SendProbe(far, sim.base(), Task::kTemperature);
  sim.RunUntil(10.0);
  EXPECT_GT(sim.counters(PacketType::kRouteDiscovery).originated, ants_before);
  EXPECT_GT(sim.counters(PacketType::kRouteDiscoveryResponse).originated, 0);
  ASSERT_TRUE(sim.HasRoute(far, Task::kTemperature, sim.base()));
  EXPECT_EQ(sim.delivered_from(far), 1);
  // Per-class tables: the route exists for T1 only.
  EXPECT_FALSE(sim.HasRoute(far, Task::kSound, sim.base()));
  // Data follow the discovered route: more packets, all delivered, over >= 4 hops each.
  const int64_t tx_before = sim.counters(PacketType::kTemperature).transmissions;
  for (int i = 0; i < 5; ++i) sim.SendProbe(far, sim.base(), Task::kTemperature);
  sim.RunUntil(15.0);
  EXPECT_EQ(sim.delivered_from(far), 6);
  EXPECT_GE(sim.counters(PacketType::kTemperature).transmissions - tx_before, 5 * 4);
  // The best next hop's tuple has a plausible hop count.
  double best_h = 1e9;
  for (int n = 0; n < sim.nodes(); ++n) {
    const RouteTuple& r = sim.route(far, Task::kTemperature, sim.base(), n);
    if (r.present && r.v) best_h = std::min<double>(best_h, r.h);
  }
  EXPECT_GE(best_h, 4.0);
  EXPECT_LE(best_h, 8.0);
}

TEST_F(RoutingTest, BrokenLinkLeadsToRouteFailureAndRediscovery) {
  SanetRunConfig c;
  c.filter.enabled = false;
  c.scenario.robots = 0;
  SanetScenario s;
  // M0 - M1 - M2 - base on a line, links only between neighbours (100 m, range 160 m); M3 is an
  // alternative relay between M1 and the base, switched off at first.
  s.motes = {{0, 0}, {100, 0}, {200, 0}, {200, 70}};
  s.robots = {};
  s.base = Vec2{300, 0};
  s.autonomous_tasks = false;
  s.help_events = false;
  s.base_hello = false;
  s.hellos = false;
  SanetSimulation sim(c, s);
  sim.SetNodeEnabled(3, false);
  sim.SendProbe(0, sim.base(), Task::kTemperature);
  sim.RunUntil(2.0);
  ASSERT_EQ(sim.delivered_from(0), 1);
  ASSERT_TRUE(sim.route(1, Task::kTemperature, sim.base(), 2).present);
  // Break M1 -> M2: M1's MAC exhausts its retries and M1 has no other route: RouteFailure.
  sim.SetNodeEnabled(2, false);
  sim.SetNodeEnabled(3, true);
  const double tau_before = sim.tau(0, Task::kTemperature);
  sim.SendProbe(0, sim.base(), Task::kTemperature);
  sim.RunUntil(4.0);
  EXPECT_EQ(sim.delivered_from(0), 1);
  EXPECT_GE(sim.counters(PacketType::kRouteFailure).originated, 1);
  EXPECT_GE(sim.counters(PacketType::kTemperature).route_failures, 1);
  EXPECT_FALSE(sim.route(1, Task::kTemperature, sim.base(), 2).present);  // the neighbour and its routes are gone
  EXPECT_LT(sim.tau(0, Task::kTemperature), tau_before);                  // Eq. 6.3 at the origin (Sec. 6.5)
  EXPECT_FALSE(sim.HasRoute(0, Task::kTemperature, sim.base()));
  // The next packet starts a new discovery, which finds the path through M3.
  const int64_t ants = sim.counters(PacketType::kRouteDiscovery).originated;
  sim.SendProbe(0, sim.base(), Task::kTemperature);
  sim.RunUntil(6.0);
  EXPECT_GT(sim.counters(PacketType::kRouteDiscovery).originated, ants);
  EXPECT_EQ(sim.delivered_from(0), 2);
  EXPECT_TRUE(sim.route(1, Task::kTemperature, sim.base(), 3).present);
}

TEST_F(RoutingTest, DiscoveryGivesUpAfterItsRetries) {
  SanetRunConfig c;
  c.scenario.robots = 0;
  SanetScenario s;
  s.motes = {{0, 0}, {100, 0}};
  s.robots = {};
  s.base = Vec2{1000, 0};  // unreachable
  s.autonomous_tasks = false;
  s.help_events = false;
  s.base_hello = false;
  s.hellos = false;
  SanetSimulation sim(c, s);
  sim.SendProbe(0, sim.base(), Task::kTemperature);
  sim.RunUntil(30.0);
  // One discovery and discovery_retries more, one second apart; then ERROR to the application.
  EXPECT_EQ(sim.counters(PacketType::kRouteDiscovery).originated, 1 + c.network.discovery_retries);
  EXPECT_EQ(sim.counters(PacketType::kTemperature).route_failures, 1);
  EXPECT_DOUBLE_EQ(sim.tau(0, Task::kTemperature), c.app.tau_init - c.app.delta_tau);
}

}  // namespace
}  // namespace dolsim::sanet

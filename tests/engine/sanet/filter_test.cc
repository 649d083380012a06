// Packet filtering (Sec. 6.6.1) and the tau / Q updates it causes, against hand-computed values.
#include <gtest/gtest.h>

#include <cmath>

#include "dolsim/ode/ode_thread.h"
#include "sanet/sanet_simulation.h"

namespace dolsim::sanet {
namespace {

TEST(FilterTest, RouteProbabilityMatchesHandComputedValues) {
  FilterConfig f;  // Q_min 0.01, gamma 0.01 /s, D = 2
  EXPECT_DOUBLE_EQ(FilterRouteProbability(f, 0.7, true, 1, 0), 0.7);  // first packet: Q
  // h = 1, dt = 10 s: a1 = 1 - e^-2.5 = 0.917915, a2 = 1 - e^-0.1 = 0.0951626;
  // P = 0.01 + 0.917915 * 0.0951626 * 0.99 = 0.0964770.
  EXPECT_NEAR(FilterRouteProbability(f, 1.0, false, 1, 10), 0.0964770, 1e-6);
  // h = 2, dt = 100 s: a1 = 1 - e^-5 = 0.993262, a2 = 1 - e^-1 = 0.632121;
  // P = 0.01 + 0.993262 * 0.632121 * (0.5 - 0.01) = 0.317652.
  EXPECT_NEAR(FilterRouteProbability(f, 0.5, false, 2, 100), 0.317652, 1e-6);
  // A packet just after the previous one is almost always dropped: P -> Q_min.
  EXPECT_NEAR(FilterRouteProbability(f, 1.0, false, 1, 0), 0.01, 1e-12);
}

class FilterSimTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ode::GlobalInit();
    ode::ThreadInit();
  }
  static SanetScenario Line(int motes) {
    SanetScenario s;
    for (int i = 0; i < motes; ++i) s.motes.push_back(Vec2{100.0 * i, 0});
    s.base = Vec2{100.0 * motes, 0};
    s.autonomous_tasks = false;
    s.help_events = false;
    s.base_hello = false;
    s.hellos = false;
    return s;
  }
};

TEST_F(FilterSimTest, RoutedThenRejectedUpdatesQAndTau) {
  SanetRunConfig c;
  c.scenario.robots = 0;
  c.filter.q_min = 1e-9;
  c.filter.gamma1_per_s = 1e-9;  // alpha_2 ~ 0: the second packet is rejected
  SanetSimulation sim(c, Line(2));  // M0 -> M1 -> base
  const int base = sim.base();
  sim.SendProbe(0, base, Task::kTemperature);
  sim.RunUntil(2.0);
  // At M1, first T1 packet for the base: P = Q_init = 1, routed: Q = min(1 + 0.02, 1) = 1 and
  // tau_T1 = 3 - 0.5 = 2.5 (Eq. 6.3 for each packet routed).
  ASSERT_EQ(sim.delivered_from(0), 1);
  EXPECT_DOUBLE_EQ(sim.filter_q(1, Task::kTemperature, base), 1.0);
  EXPECT_DOUBLE_EQ(sim.tau(1, Task::kTemperature), 2.5);
  EXPECT_DOUBLE_EQ(sim.tau(0, Task::kTemperature), 3.0);
  sim.SendProbe(0, base, Task::kTemperature);
  sim.RunUntil(4.0);
  // Rejected: Q = 1 - 0.02 = 0.98, M1's tau_T1 = 2.5 + 0.5 = 3 (Eq. 6.2), RouteFailure to M0,
  // whose tau_T1 = 3 - 0.5 = 2.5 (Eq. 6.3).
  EXPECT_EQ(sim.delivered_from(0), 1);
  EXPECT_EQ(sim.counters(PacketType::kTemperature).filtered, 1);
  EXPECT_DOUBLE_EQ(sim.filter_q(1, Task::kTemperature, base), 0.98);
  EXPECT_DOUBLE_EQ(sim.tau(1, Task::kTemperature), 3.0);
  EXPECT_DOUBLE_EQ(sim.tau(0, Task::kTemperature), 2.5);
  // A filtered packet does not break the route.
  EXPECT_TRUE(sim.HasRoute(0, Task::kTemperature, base));
}

TEST_F(FilterSimTest, ExemptionsAreNotFiltered) {
  SanetRunConfig c;
  c.scenario.robots = 0;
  c.filter.q_min = 1e-9;
  c.filter.gamma1_per_s = 1e-9;
  c.filter.hop_threshold = 1;  // D = 1
  // M0 -> M1 -> M2 -> base: at M2 the packets from M0 have travelled 2 hops > D: exempt.
  SanetSimulation sim(c, Line(3));
  const int base = sim.base();
  for (int i = 0; i < 3; ++i) {
    sim.SendProbe(0, base, Task::kTemperature);
    sim.RunUntil(2.0 * (i + 1));
  }
  // M1 (1 hop from M0) routes the first and rejects the others; M2 never filters (h = 2 > D).
  EXPECT_EQ(sim.delivered_from(0), 1);
  EXPECT_EQ(sim.counters(PacketType::kTemperature).filtered, 2);
  EXPECT_DOUBLE_EQ(sim.filter_q(2, Task::kTemperature, base), c.filter.q_init);
  EXPECT_DOUBLE_EQ(sim.tau(2, Task::kTemperature), c.app.tau_init);
  // T4 messages are exempt, and so are stream chunks after the first.
  c.filter.hop_threshold = 2;
  SanetSimulation sim2(c, Line(2));
  sim2.StartTask(0, Task::kVideo);  // a video stream: 400 chunks, the first one is the only candidate
  sim2.RunUntil(30.0);
  EXPECT_EQ(sim2.counters(PacketType::kVideo).filtered, 0);
  EXPECT_EQ(sim2.counters(PacketType::kVideo).originated, 400);
  EXPECT_GE(sim2.counters(PacketType::kVideo).delivered_to_base, 390);
}

// Which packets set "the last packet received of a given type and for a given destination"
// whose age is dt (FilterConfig::remember_every_packet). M0 -> M1 -> M2 -> base with D = 1: at M2,
// M1's packets (h = 1) are filter candidates and M0's (h = 2 > D) are exempt.
TEST_F(FilterSimTest, RememberEveryPacketCountsExemptPacketsForDt) {
  for (const bool every : {false, true}) {
    SCOPED_TRACE(every ? "every packet" : "candidates only");
    SanetRunConfig c;
    c.scenario.robots = 0;
    c.filter.hop_threshold = 1;
    c.filter.remember_every_packet = every;
    SanetSimulation sim(c, Line(3));
    const int base = sim.base();
    sim.SendProbe(1, base, Task::kTemperature);  // candidate at M2, first of its class: routed, remembered
    sim.RunUntil(1.0);
    const double first = sim.filter_last_seen_s(2, Task::kTemperature, base);
    ASSERT_GE(first, 0.0);
    ASSERT_LT(first, 1.0);
    sim.RunUntil(100.0);
    sim.SendProbe(0, base, Task::kTemperature);  // exempt at M2 (h = 2 > D)
    sim.RunUntil(101.0);
    ASSERT_EQ(sim.delivered_from(0), 1);
    if (every) {
      EXPECT_GE(sim.filter_last_seen_s(2, Task::kTemperature, base), 100.0);
    } else {
      EXPECT_EQ(sim.filter_last_seen_s(2, Task::kTemperature, base), first);
    }
    // Exempt packets never change Q or M2's tau.
    EXPECT_DOUBLE_EQ(sim.filter_q(2, Task::kTemperature, base), 1.0);
  }
}

}  // namespace
}  // namespace dolsim::sanet

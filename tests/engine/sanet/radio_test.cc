// Radio and MAC: range, collisions at a receiver (hidden terminals), queue measurements.
#include <gtest/gtest.h>

#include "dolsim/ode/ode_thread.h"
#include "sanet/sanet_simulation.h"

namespace dolsim::sanet {
namespace {

SanetScenario Quiet(std::vector<Vec2> motes, Vec2 base) {
  SanetScenario s;
  s.motes = std::move(motes);
  s.robots = {};
  s.base = base;
  s.autonomous_tasks = false;
  s.help_events = false;
  s.base_hello = false;
  s.hellos = false;
  return s;
}

class RadioTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ode::GlobalInit();
    ode::ThreadInit();
  }
};

TEST_F(RadioTest, ReachesNeighbourInRangeOnly) {
  SanetRunConfig c;
  c.scenario.robots = 0;
  SanetSimulation sim(c, Quiet({{0, 0}, {150, 0}, {170, 0}}, {1000, 1000}));
  sim.SendHelloNow(0);
  sim.RunUntil(1.0);
  EXPECT_TRUE(sim.HeardFrom(1, 0));   // 150 m <= 160 m
  EXPECT_FALSE(sim.HeardFrom(2, 0));  // 170 m > 160 m
  EXPECT_FALSE(sim.HeardFrom(3, 0));  // the base, far away
  EXPECT_EQ(sim.counters(PacketType::kHello).transmissions, 1);
  EXPECT_EQ(sim.counters(PacketType::kHello).collisions, 0);
}

TEST_F(RadioTest, LogDistanceRangeFollowsTransmitPower) {
  SanetRunConfig c;
  c.scenario.robots = 0;
  c.radio.propagation = PropagationModel::kLogDistance;
  c.radio.tx_power_dbm = 23.0;  // +3 dB with exponent 3: range x 10^(3/30) = 1.259 -> 201 m
  SanetSimulation sim(c, Quiet({{0, 0}, {195, 0}, {210, 0}}, {1000, 1000}));
  sim.SendHelloNow(0);
  sim.RunUntil(1.0);
  EXPECT_TRUE(sim.HeardFrom(1, 0));
  EXPECT_FALSE(sim.HeardFrom(2, 0));
}

TEST_F(RadioTest, OverlappingTransmissionsCollideAtTheReceiver) {
  SanetRunConfig c;
  c.scenario.robots = 0;
  c.network.control_packet_bytes = 4000;  // 16 ms on air: far longer than any backoff
  // A and C cannot hear each other (300 m) but B hears both: hidden terminals.
  SanetSimulation sim(c, Quiet({{0, 0}, {150, 0}, {300, 0}}, {1000, 1000}));
  sim.SendHelloNow(0);
  sim.SendHelloNow(2);
  sim.RunUntil(1.0);
  EXPECT_FALSE(sim.HeardFrom(1, 0));
  EXPECT_FALSE(sim.HeardFrom(1, 2));
  EXPECT_EQ(sim.counters(PacketType::kHello).collisions, 2);
}

TEST_F(RadioTest, CarrierSenseSerialisesNodesThatHearEachOther) {
  SanetRunConfig c;
  c.scenario.robots = 0;
  c.network.control_packet_bytes = 4000;
  // A and C hear each other (140 m): carrier sense defers one of them, nothing collides.
  SanetSimulation sim(c, Quiet({{0, 0}, {70, 0}, {140, 0}}, {1000, 1000}));
  sim.SendHelloNow(0);
  sim.SendHelloNow(2);
  sim.RunUntil(1.0);
  EXPECT_TRUE(sim.HeardFrom(1, 0));
  EXPECT_TRUE(sim.HeardFrom(1, 2));
  EXPECT_EQ(sim.counters(PacketType::kHello).collisions, 0);
}

TEST_F(RadioTest, QueueLengthAndWaitingTimeAreMeasured) {
  SanetRunConfig c;
  c.scenario.robots = 0;
  c.network.control_packet_bytes = 2000;
  SanetSimulation sim(c, Quiet({{0, 0}, {100, 0}}, {1000, 1000}));
  for (int i = 0; i < 5; ++i) sim.SendHelloNow(0);
  EXPECT_EQ(sim.mac_queue_length(0), 5);
  sim.RunUntil(1.0);
  EXPECT_EQ(sim.mac_queue_length(0), 0);
  EXPECT_GT(sim.mac_wait_s(0), 0.0);
  EXPECT_EQ(sim.counters(PacketType::kHello).transmissions, 5);
}

}  // namespace
}  // namespace dolsim::sanet

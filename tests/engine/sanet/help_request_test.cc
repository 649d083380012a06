// Help requests (Sec. 6.6.2): the mote and robot state machines, normal case (Fig. 6.3) and the
// failure cases of Fig. 6.4, driven by scripted events on a line of motes.
#include <gtest/gtest.h>

#include <cmath>

#include "dolsim/ode/ode_thread.h"
#include "sanet/sanet_simulation.h"

namespace dolsim::sanet {
namespace {

constexpr int kMote = 0;  // the mote that needs help, at (0, 0)

class HelpRequestTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ode::GlobalInit();
    ode::ThreadInit();
    cfg_.scenario.robots = 0;
    cfg_.filter.enabled = false;
  }
  // Motes M0 (0,0), M1 (100,0), M2 (200,0); robots from (300, 0) on; the base out of the way.
  std::unique_ptr<SanetSimulation> Make(int robots) {
    SanetScenario s;
    s.motes = {{0, 0}, {100, 0}, {200, 0}};
    for (int r = 0; r < robots; ++r) s.robots.push_back(Vec2{300, 10.0 * r});
    s.base = Vec2{0, 100};
    s.autonomous_tasks = false;
    s.help_events = false;
    s.base_hello = false;
    auto sim = std::make_unique<SanetSimulation>(cfg_, s);
    for (int i = 0; i < sim->nodes(); ++i) sim->SendHelloNow(i);
    sim->RunUntil(1.0);
    sim->RaiseHelp(kMote);
    sim->StartTask(kMote, Task::kHelp);  // the mote broadcasts its request
    sim->RunUntil(4.0);
    return sim;
  }
  SanetRunConfig cfg_;
};

TEST_F(HelpRequestTest, NormalCaseRobotTravelsHopByHopAndServes) {
  auto sim = Make(1);
  const int robot = 3;
  EXPECT_EQ(sim->mote_help_state(kMote), MoteHelpState::kRequestSent);
  EXPECT_DOUBLE_EQ(sim->tau(kMote, Task::kHelp), 3.5);  // Eq. 6.2: a request to broadcast
  EXPECT_EQ(sim->help_msgs_received(robot, HelpMsg::kRequest), 1);
  EXPECT_DOUBLE_EQ(sim->tau(robot, Task::kHelp), 3.5);  // Eq. 6.2 per incoming request
  EXPECT_EQ(sim->help_msgs_received(kMote, HelpMsg::kProbe), 1);
  sim->StartTask(robot, Task::kHelp);
  sim->RunUntil(6.0);
  EXPECT_EQ(sim->mote_help_state(kMote), MoteHelpState::kWaitingForRobot);
  EXPECT_EQ(sim->robot_help_state(robot), RobotHelpState::kGoToNextHop);
  sim->RunUntil(600.0);
  ASSERT_EQ(sim->help().size(), 1u);
  const HelpRecord& h = sim->help()[0];
  EXPECT_EQ(h.robot, robot);
  ASSERT_FALSE(std::isnan(h.served_s));
  EXPECT_GT(h.served_s, 290.0);  // ~296 m at 1 m/s
  EXPECT_LT(h.served_s, 400.0);
  EXPECT_EQ(sim->mote_help_state(kMote), MoteHelpState::kIdle);
  EXPECT_EQ(sim->robot_help_state(robot), RobotHelpState::kIdle);
  EXPECT_EQ(sim->help_msgs_received(kMote, HelpMsg::kArrived), 1);
  EXPECT_DOUBLE_EQ(sim->tau(robot, Task::kHelp), 4.0);  // and Eq. 6.2 on arrival
  const Vec2 p = sim->position(robot);
  EXPECT_LT(std::hypot(p.x, p.y), cfg_.app.rd_reach_m + 0.5);
  EXPECT_GT(sim->physics_steps(), 0u);
  // Hops were approached one by one: at least one ask per intermediate hop (RD_appr).
  EXPECT_GE(sim->help_msgs_received(kMote, HelpMsg::kAsk), 3);
}

TEST_F(HelpRequestTest, SecondRobotAskingIsRefused) {  // Fig. 6.4, middle
  auto sim = Make(2);
  const int r1 = 3, r2 = 4;
  sim->StartTask(r1, Task::kHelp);
  sim->RunUntil(5.0);
  ASSERT_EQ(sim->mote_help_state(kMote), MoteHelpState::kWaitingForRobot);
  sim->StartTask(r2, Task::kHelp);
  sim->RunUntil(8.0);
  EXPECT_EQ(sim->robot_help_state(r2), RobotHelpState::kIdle);
  EXPECT_DOUBLE_EQ(sim->tau(r2, Task::kHelp), 3.0);  // 3 + 0.5 (request heard) - 0.5 (failure)
  EXPECT_NE(sim->robot_help_state(r1), RobotHelpState::kIdle);
  EXPECT_EQ(sim->mote_help_state(kMote), MoteHelpState::kWaitingForRobot);
  sim->RunUntil(600.0);
  EXPECT_EQ(sim->help()[0].robot, r1);
}

TEST_F(HelpRequestTest, RobotGivesUpAndMoteBroadcastsAgain) {  // Fig. 6.4, bottom
  cfg_.app.rt_trav_s = 20;  // 100 m to the first hop cannot be driven in 20 s
  auto sim = Make(1);
  const int robot = 3;
  sim->StartTask(robot, Task::kHelp);
  sim->RunUntil(30.0);
  EXPECT_EQ(sim->help_msgs_received(kMote, HelpMsg::kGiveUp), 1);
  EXPECT_EQ(sim->robot_help_state(robot), RobotHelpState::kIdle);
  EXPECT_EQ(sim->mote_help_state(kMote), MoteHelpState::kRequestSent);
  EXPECT_EQ(sim->help_msgs_received(robot, HelpMsg::kRequest), 2);  // broadcast again
  EXPECT_DOUBLE_EQ(sim->tau(robot, Task::kHelp), 3.5);  // 3 + 0.5 - 0.5 + 0.5
  EXPECT_TRUE(std::isnan(sim->help()[0].served_s));
}

TEST_F(HelpRequestTest, MoteDropsASilentRobotAndTellsIt) {  // Fig. 6.4, top
  cfg_.app.keepalive_period_s = 1000;
  cfg_.app.rt_trav_s = 150;
  auto sim = Make(1);
  const int robot = 3;
  sim->StartTask(robot, Task::kHelp);
  sim->RunUntil(6.0);
  ASSERT_EQ(sim->robot_help_state(robot), RobotHelpState::kGoToNextHop);
  sim->SetNodeEnabled(robot, false);  // its messages (RD_appr at the first hop) get lost
  // The robot reaches the first hop (~108 s) without a route onwards and asks every RT_req
  // (lost while it is off); it is back on at 150 s, before its next ask (~168 s).
  sim->RunUntil(150.0);
  sim->SetNodeEnabled(robot, true);
  sim->RunUntil(165.0);
  // ~150 s after the robot's last message the mote drops it with ma = false and broadcasts again.
  EXPECT_EQ(sim->mote_help_state(kMote), MoteHelpState::kRequestSent);
  EXPECT_EQ(sim->help_msgs_received(robot, HelpMsg::kReply), 2);  // ma = true, then ma = false
  EXPECT_EQ(sim->robot_help_state(robot), RobotHelpState::kIdle);
  EXPECT_EQ(sim->help_msgs_received(kMote, HelpMsg::kGiveUp), 0);
}

TEST_F(HelpRequestTest, UnansweredAskFailsAfterRRetr) {
  auto sim = Make(1);
  const int robot = 3;
  sim->SetNodeEnabled(kMote, false);
  sim->StartTask(robot, Task::kHelp);
  sim->RunUntil(4.0 + cfg_.app.rt_req_s * cfg_.app.r_retr + 5.0);
  EXPECT_NE(sim->robot_help_state(robot), RobotHelpState::kIdle);
  sim->RunUntil(4.0 + cfg_.app.rt_req_s * (cfg_.app.r_retr + 1) + 5.0);
  EXPECT_EQ(sim->robot_help_state(robot), RobotHelpState::kIdle);
  EXPECT_DOUBLE_EQ(sim->tau(robot, Task::kHelp), 3.0);
}

TEST_F(HelpRequestTest, MoteWithoutPendingHelpFailsT4AndMoteGivesUpAfterMRetr) {
  auto sim = Make(0);
  // M1 has no help need: Eq. 6.3 at once.
  sim->StartTask(1, Task::kHelp);
  EXPECT_DOUBLE_EQ(sim->tau(1, Task::kHelp), 2.5);
  EXPECT_EQ(sim->current_task(1), Task::kNone);
  // No robot answers M0: it broadcasts 1 + M_retr times, MT_req apart, then gives up without
  // changing tau (and the request stays pending).
  sim->RunUntil(4.0 + cfg_.app.mt_req_s * (cfg_.app.m_retr + 1) + 1.0);
  EXPECT_EQ(sim->mote_help_state(kMote), MoteHelpState::kIdle);
  EXPECT_EQ(sim->help_msgs_received(1, HelpMsg::kRequest), 1 + cfg_.app.m_retr);
  EXPECT_DOUBLE_EQ(sim->tau(kMote, Task::kHelp), 3.5);
}

}  // namespace
}  // namespace dolsim::sanet

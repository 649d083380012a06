// Groups beyond the thesis's nest (issue 14): the nest's capacity and the scaled arena
// (arena_geometry.h), and the broadphase of more than 20 robots (ForagingWorld's grid of robot
// pairs): robots still collide, and runs stay deterministic, in one thread and in several.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <thread>
#include <vector>

#include "dolsim/core/random.h"
#include "dolsim/foraging/arena_geometry.h"
#include "dolsim/foraging/foraging_run.h"
#include "dolsim/ode/ode_thread.h"
#include "foraging/simulation.h"
#include "foraging/world.h"

namespace dolsim::foraging {
namespace {

TEST(NestCapacity, TheThesissNestHolds20SBotsAnd6MindSBots) {
  const ArenaParams thesis;
  EXPECT_EQ(NestCapacity(thesis, DefaultRobotModel(RobotKind::kSBot)), 20);
  EXPECT_EQ(NestCapacity(thesis, DefaultRobotModel(RobotKind::kMindSBot)), 6);
  // It grows with the nest's area: the nest scaled for 200 robots holds 25 times as many.
  const ArenaParams big = ScaleArenaForGroup(thesis, 200);
  EXPECT_DOUBLE_EQ(big.nest_radius_m, 5 * thesis.nest_radius_m);
  EXPECT_EQ(NestCapacity(big, DefaultRobotModel(RobotKind::kSBot)), 501);
}

TEST(ScaleArena, KeepsTheThesissArenaUpTo8Robots) {
  for (int g : {1, 2, 8}) EXPECT_EQ(ArenaScaleForGroup(g), 1.0) << g;
  EXPECT_DOUBLE_EQ(ArenaScaleForGroup(32), 2.0);
  const ArenaParams a = ScaleArenaForGroup(ArenaParams{}, 32);
  EXPECT_DOUBLE_EQ(a.radius_m, 2.4);
  EXPECT_DOUBLE_EQ(a.prey_min_r_m, 1.0);
  EXPECT_DOUBLE_EQ(a.prey_max_r_m, 2.2);
  EXPECT_EQ(a.prey_radius_m, ArenaParams{}.prey_radius_m);
}

class LargeWorldTest : public ::testing::TestWithParam<Fidelity> {
 protected:
  void SetUp() override {
    dolsim::ode::GlobalInit();
    dolsim::ode::ThreadInit();
  }
};

// 30 robots, the grid broadphase: two driving head on meet, the 28 others far away.
TEST_P(LargeWorldTest, RobotsCollideAboveTwentyRobots) {
  ForagingRunConfig c;
  c.robot = DefaultRobotModel(RobotKind::kSBot);
  c.fidelity = GetParam();
  c.group_size = 30;
  c.arena = ScaleArenaForGroup(c.arena, c.group_size);
  c = ResolveDefaults(c);
  ForagingWorld w(c);
  for (int i = 2; i < c.group_size; ++i) w.PlaceRobot(i, -1.5 + 0.2 * (i - 2) / 2, 1.5, 0);
  w.PlaceRobot(0, -0.4, 0, 0);
  w.PlaceRobot(1, 0.4, 0, 3.14159265358979);
  const double v = c.robot.max_speed_mps;
  w.SetWheelSpeeds(0, v, v);
  w.SetWheelSpeeds(1, v, v);
  for (int s = 0; s < static_cast<int>(std::lround(8.0 / c.physics_step_s)); ++s) w.Step();
  const Pose2 a = w.RobotPose(0), b = w.RobotPose(1);
  EXPECT_LT(a.x, b.x);  // without contacts they would have swapped sides long ago
  EXPECT_GT(std::hypot(a.x - b.x, a.y - b.y), 1.6 * c.robot.body_radius_m);
  EXPECT_TRUE(w.BumpFront(0) || w.BumpFront(1));
}

INSTANTIATE_TEST_SUITE_P(Fidelities, LargeWorldTest,
                         ::testing::Values(Fidelity::kPlanar, Fidelity::kWheeled));

RunResult Run60Robots(uint64_t k) {
  ForagingRunConfig c;
  c.robot = DefaultRobotModel(RobotKind::kSBot);
  c.policy.kind = PolicyKind::kAlwaysOut;
  c.group_size = 60;
  c.arena = ScaleArenaForGroup(c.arena, c.group_size);
  c.density = 0.05;
  c.duration_s = 60;
  c.instance_seed = MixSeed({14, k});
  c.run_seed = MixSeed({15, k});
  return RunForaging(c, nullptr);
}

bool SameResult(const RunResult& a, const RunResult& b) {
  if (a.prey_appeared != b.prey_appeared || a.prey_retrieved != b.prey_retrieved ||
      a.group_duty_time_s != b.group_duty_time_s || a.robots.size() != b.robots.size()) {
    return false;
  }
  for (size_t i = 0; i < a.robots.size(); ++i) {
    if (a.robots[i].failures != b.robots[i].failures ||
        a.robots[i].retrieved != b.robots[i].retrieved ||
        a.robots[i].duty_time_s != b.robots[i].duty_time_s) {
      return false;
    }
  }
  return true;
}

TEST(LargeGroups, SixtyRobotsAreDeterministicInOneThreadAndInTwo) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  const RunResult first = Run60Robots(0);
  EXPECT_EQ(first.robots.size(), 60u);
  EXPECT_GT(first.prey_appeared, 0);
  EXPECT_TRUE(SameResult(Run60Robots(0), first));
  std::vector<RunResult> parallel(2);
  std::vector<std::thread> pool;
  for (int t = 0; t < 2; ++t) {
    pool.emplace_back([&parallel, t] {
      dolsim::ode::ThreadInit();
      parallel[static_cast<size_t>(t)] = Run60Robots(static_cast<uint64_t>(t));
      dolsim::ode::ThreadCleanup();
    });
  }
  for (auto& th : pool) th.join();
  EXPECT_TRUE(SameResult(parallel[0], first));
  EXPECT_FALSE(SameResult(parallel[1], first));  // another seed, another run
}

}  // namespace
}  // namespace dolsim::foraging

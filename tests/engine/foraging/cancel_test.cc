// Cancel between physics steps (issue 10): a control cycle of many physics sub-steps stops early
// once the cancel flag is set, so a cancel is honoured whatever the step sizes.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>

#include "dolsim/foraging/foraging_run.h"
#include "dolsim/ode/ode_thread.h"
#include "foraging/simulation.h"

namespace dolsim::foraging {
namespace {

// One s-bot searching straight out of the nest; one control cycle of 1 s in 10 us physics steps
// (100 000 sub-steps).
double DistanceInOneCycle(const std::atomic<bool>* cancel) {
  ForagingRunConfig c;
  c.robot = DefaultRobotModel(RobotKind::kSBot);
  c.group_size = 1;
  c.density = 0;
  c.duration_s = 10;
  c.control_step_s = 1;
  c.physics_step_s = 1e-5;
  c.run_seed = 1;
  c.instance_seed = 1;
  ForagingSimulation sim(ResolveDefaults(c), {});
  const Pose2 start = sim.world().RobotPose(0);
  sim.StartSearch(0, start.heading);
  sim.set_cancel(cancel);
  sim.Step();
  const Pose2 end = sim.world().RobotPose(0);
  return std::hypot(end.x - start.x, end.y - start.y);
}

TEST(CancelTest, StopsBetweenPhysicsSteps) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  const std::atomic<bool> go{false}, stop{true};
  const double full = DistanceInOneCycle(&go);
  const double cancelled = DistanceInOneCycle(&stop);
  // A full cycle drives about 0.15 m; a cancelled one stops after 1024 sub-steps (10 ms).
  EXPECT_GT(full, 0.05);
  EXPECT_LT(cancelled, full / 20);
  EXPECT_EQ(DistanceInOneCycle(nullptr), full);  // no flag: the whole cycle, same bits
}

TEST(CancelTest, RunForagingReturnsCancelledAfterOneCycleWhateverTheSubsteps) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  ForagingRunConfig c;
  c.robot = DefaultRobotModel(RobotKind::kSBot);
  c.group_size = 2;
  c.density = 0.01;
  c.duration_s = 100;
  c.control_step_s = 1;
  c.physics_step_s = 1e-5;
  const std::atomic<bool> stop{true};
  std::atomic<double> progress{0};
  const RunResult r = RunForaging(c, nullptr, RunControl{&stop, &progress});
  EXPECT_TRUE(r.cancelled);
  EXPECT_EQ(r.simulated_s, 1);
}

}  // namespace
}  // namespace dolsim::foraging

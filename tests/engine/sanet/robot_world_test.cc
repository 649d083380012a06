// The ODE Robertino: three omni wheels with anisotropic friction move it in any direction.
#include "dolsim/ode/ode_thread.h"
#include "sanet/robot_world.h"

#include <gtest/gtest.h>

#include <cmath>


namespace dolsim::sanet {
namespace {

TEST(RobotWorldTest, OmniDriveMovesAlongTheCommandedDirection) {
  ode::GlobalInit();
  ode::ThreadInit();
  RobotConfig rc;
  RobotWorld w(rc, 1, 2);
  w.Place(0, 10, 10);
  w.Place(1, 50, 50);
  w.SetVelocity(0, 0.6, 0.8);  // 1 m/s, sideways relative to the robot's initial heading
  const int steps = static_cast<int>(10.0 / rc.physics_step_s);
  for (int i = 0; i < steps; ++i) w.Step();
  double x, y;
  w.Position(0, &x, &y);
  EXPECT_NEAR(x, 10 + 6, 1.0);
  EXPECT_NEAR(y, 10 + 8, 1.0);
  double x1, y1;
  w.Position(1, &x1, &y1);  // parked: not simulated, not moved
  EXPECT_DOUBLE_EQ(x1, 50);
  EXPECT_DOUBLE_EQ(y1, 50);
  EXPECT_FALSE(w.active(1));
  w.Park(0);
  EXPECT_FALSE(w.any_active());
  const uint64_t before = w.steps();
  w.Step();
  EXPECT_EQ(w.steps(), before);  // no robot moves: the step is skipped
}

}  // namespace
}  // namespace dolsim::sanet

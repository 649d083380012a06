// The physical world of a SANET run (BARAKA's odesim, Sec. 3.3.2): Robertino-like robots on an
// ODE ground plane. Each robot is a chassis (two cylinder geoms on one body) on three omni wheels,
// simulated as in Sec. 3.2 / Fig. 3.7: spheres on hinges whose axes point at the robot's centre,
// driven by hinge velocity motors, with anisotropic friction (dContactMu2 | dContactFDir1): grip
// along the wheel's rolling direction, almost none along its axis (the Swedish wheel's rollers).
//
// Motes are not physical bodies here (they are points the robots drive to). Idle robots are
// disabled (bodies and geoms): they cost no physics until a help request sets them moving, and
// Step() is a no-op while no robot is active.
#pragma once

#include <ode/ode.h>

#include <array>
#include <cstdint>
#include <vector>

#include "dolsim/sanet/sanet_config.h"

namespace dolsim::sanet {

class RobotWorld {
 public:
  RobotWorld(const RobotConfig& config, uint64_t run_seed, int robots);
  ~RobotWorld();
  RobotWorld(const RobotWorld&) = delete;
  RobotWorld& operator=(const RobotWorld&) = delete;

  int robot_count() const { return static_cast<int>(robots_.size()); }
  void Place(int robot, double x, double y);
  // World-frame velocity command (m/s), held until changed. Also enables the robot.
  void SetVelocity(int robot, double vx, double vy);
  // Stops the robot and disables its bodies (no physics cost).
  void Park(int robot);
  bool active(int robot) const { return robots_[robot].active; }
  bool any_active() const { return active_count_ > 0; }
  void Position(int robot, double* x, double* y) const;
  double Speed(int robot) const;
  // One integration step of config.physics_step_s (collision detection + dWorldQuickStep).
  void Step();
  uint64_t steps() const { return steps_; }

 private:
  struct Robot {
    dBodyID body = nullptr;
    std::array<dGeomID, 2> geoms{};  // lower and upper cylinder
    std::array<dBodyID, 3> wheels{};
    std::array<dGeomID, 3> wheel_geoms{};
    std::array<dJointID, 3> hinges{};
    double vx = 0, vy = 0;
    bool active = false;
  };
  void SetEnabled(Robot& r, bool enabled);
  void ApplyDrive();
  static void NearCallback(void* data, dGeomID a, dGeomID b);

  const RobotConfig cfg_;
  dWorldID world_ = nullptr;
  dThreadingImplementationID threading_ = nullptr;
  dSpaceID space_ = nullptr;
  dGeomID ground_ = nullptr;
  dJointGroupID contacts_ = nullptr;
  std::vector<Robot> robots_;
  int active_count_ = 0;
  uint64_t steps_ = 0;
  double wheel_offset_m_ = 0;  // distance of each wheel's centre from the robot's axis
  double chassis_z_ = 0;
};

}  // namespace dolsim::sanet

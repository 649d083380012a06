// The physics of a prey-retrieval arena on ODE: one world, space set and contact group per run.
// Robots and prey are rigid bodies; robot-robot, robot-prey and robot/prey-wall contacts are ODE
// contact joints, so interference comes from the physics. The circular wall is analytic (a contact
// joint against the static environment whenever a body crosses the radius): one distance test per
// body instead of a ring of boxes.
//
// Two fidelity levels (ForagingRunConfig::fidelity):
//  PLANAR  - no gravity; each body held in z = const by a Plane2D joint; a robot's wheel speeds are
//            turned into linear/angular velocity motors of its Plane2D joint (force-limited, so
//            robots push but cannot pass through each other); prey slide against floor friction
//            modelled by zero-velocity Plane2D motors limited to mu m g (Coulomb).
//  WHEELED - gravity, a ground plane, a chassis on wheels (MindS-miss: six; s-bot: two for its
//            tracks and two casters); friction at the wheel contacts moves the robot. The wheels
//            are spheres fixed to the chassis whose driven ground contacts move at the wheel's
//            surface speed (RobotModel::wheeled_drive kDrivenContacts: one body and 3 constraint
//            rows per driven wheel), or bodies on hinges driven by velocity motors
//            (kHingedWheels: 6 rows per wheel more, and one body each).
// Resting robots are disabled (body and geoms): they rest inside the nest and take no part in the
// physics until they leave.
#pragma once

#include <ode/ode.h>

#include <cstdint>
#include <vector>

#include "dolsim/foraging/foraging_config.h"
#include "foraging/neighbour_grid.h"

namespace dolsim::foraging {

struct Pose2 {
  double x = 0, y = 0, heading = 0;
};

class ForagingWorld {
 public:
  ForagingWorld(const ForagingRunConfig& config);
  ~ForagingWorld();
  ForagingWorld(const ForagingWorld&) = delete;
  ForagingWorld& operator=(const ForagingWorld&) = delete;

  int robot_count() const { return static_cast<int>(robots_.size()); }

  // Prey slots are reused; the returned index is stable until RemovePrey.
  int AddPrey(double x, double y);
  void RemovePrey(int prey);
  bool PreyActive(int prey) const { return prey_[prey].active; }
  int PreyHeldBy(int prey) const { return prey_[prey].held_by; }
  int prey_slots() const { return static_cast<int>(prey_.size()); }
  void PreyPosition(int prey, double* x, double* y) const;

  // Wheel surface speeds in m/s (left, right), applied until changed.
  void SetWheelSpeeds(int robot, double left_mps, double right_mps);
  void SetRobotEnabled(int robot, bool enabled);
  bool RobotEnabled(int robot) const { return robots_[robot].enabled; }
  void PlaceRobot(int robot, double x, double y, double heading);
  Pose2 RobotPose(int robot) const;
  void RobotPosition(int robot, double* x, double* y) const;  // RobotPose without the heading

  // Gripper joint between a robot and a prey (MindS-miss: a temporary joint).
  void Grip(int robot, int prey);
  void Release(int robot);
  int HeldPrey(int robot) const { return robots_[robot].held_prey; }

  // Contact flags accumulated since the last ClearContactFlags (bumpers of the MindS-bot).
  bool BumpFront(int robot) const { return robots_[robot].bump_front; }
  bool BumpBack(int robot) const { return robots_[robot].bump_back; }
  void ClearContactFlags();

  // One physics step of config.physics_step_s.
  void Step();

 private:
  struct Robot {
    dBodyID body = nullptr;
    dGeomID geom = nullptr;
    dJointID plane = nullptr;            // PLANAR
    std::vector<dBodyID> wheels;         // WHEELED, hinged wheels (parallel to wheel_geoms)
    std::vector<dGeomID> wheel_geoms;    // WHEELED
    std::vector<dJointID> hinges;        // WHEELED, hinged wheels
    std::vector<int8_t> wheel_side;      // of each wheel geom: -1 left, +1 right, 0 passive caster
    double left_mps = 0, right_mps = 0;
    bool enabled = true;
    int held_prey = -1;
    dJointID grip = nullptr;
    bool bump_front = false, bump_back = false;
  };
  struct Prey {
    dBodyID body = nullptr;
    dGeomID geom = nullptr;
    dJointID plane = nullptr;
    bool active = false;
    int held_by = -1;
  };

  void BuildPlanarRobot(Robot& r, double x, double y);
  void BuildWheeledRobot(Robot& r, double x, double y);
  void ApplyDrive();
  void Collide();
  void CollideRobotPairs();
  void WallContacts();
  void AddWallContact(dBodyID body, double x, double y, double radius, int robot);
  void PlanarFixup();
  void RecordBump(int robot, double cx, double cy);
  static void NearCallback(void* data, dGeomID a, dGeomID b);

  const ForagingRunConfig& cfg_;
  bool planar_;
  bool driven_contacts_;  // WHEELED with WheeledDrive::kDrivenContacts
  dWorldID world_ = nullptr;
  dThreadingImplementationID threading_ = nullptr;
  dSpaceID robot_space_ = nullptr;
  dSpaceID prey_space_ = nullptr;
  dGeomID ground_ = nullptr;  // WHEELED only
  dJointGroupID contacts_ = nullptr;
  std::vector<Robot> robots_;
  std::vector<Prey> prey_;
  std::vector<int> free_prey_;
  NeighbourGrid pair_grid_;            // CollideRobotPairs
  std::vector<int> pair_candidates_;
  double robot_z_ = 0;
  double prey_z_ = 0;
  double drive_force_per_wheel_n_ = 0;  // driven contacts: the motor force of one wheel
};

}  // namespace dolsim::foraging

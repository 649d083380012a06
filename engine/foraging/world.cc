#include "foraging/world.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>

namespace dolsim::foraging {
namespace {

// Geom user data: kind in the top byte, index below.
enum GeomKind : uintptr_t { kChassis = 1, kWheel = 2, kPrey = 3, kGround = 4 };
// Category / collide bits: wheels touch only the ground, prey touch chassis and ground.
constexpr unsigned long kCatChassis = 1, kCatWheel = 2, kCatPrey = 4, kCatGround = 8;

void* EncodeGeom(GeomKind kind, int index) {
  return reinterpret_cast<void*>((static_cast<uintptr_t>(kind) << 24) |
                                 static_cast<uintptr_t>(index));
}
GeomKind GeomKindOf(dGeomID g) {
  return static_cast<GeomKind>(reinterpret_cast<uintptr_t>(dGeomGetData(g)) >> 24);
}
int GeomIndexOf(dGeomID g) {
  return static_cast<int>(reinterpret_cast<uintptr_t>(dGeomGetData(g)) & 0xFFFFFF);
}

constexpr double kGravity = 9.81;
constexpr double kWheelMassKg = 0.02;
constexpr double kDrivenWheelMu = 1.0;
constexpr double kWheelLateralMu = 0.05;  // tracks/wheels slip sideways when skid-steering
// (at 0.2 the six-wheeled MindS-bot turned on the spot at 59 % of the commanded rate, at 0.05 87 %)
constexpr int kMaxContacts = 4;
constexpr int kSimpleSpaceMaxRobots = 20;  // the thesis's nest (Sec. 4.8.4)

double Yaw(dBodyID body) {
  const dReal* R = dBodyGetRotation(body);
  return std::atan2(R[4], R[0]);  // R is 3x4 row-major: R[4] = R(1,0), R[0] = R(0,0)
}

}  // namespace

ForagingWorld::ForagingWorld(const ForagingRunConfig& config)
    : cfg_(config),
      planar_(config.fidelity == Fidelity::kPlanar),
      driven_contacts_(!planar_ && config.robot.wheeled_drive == WheeledDrive::kDrivenContacts) {
  // dWorldQuickStep reorders constraints with ODE's dRand; ode_random.cc makes that stream
  // thread-local, and each world starts it from its run seed.
  dRandSetSeed(static_cast<unsigned long>(config.run_seed & 0xFFFFFFFFu));
  world_ = dWorldCreate();
  // Worlds without their own threading implementation share ODE's global one, whose job list is
  // not thread-safe: give each world a private self-threaded implementation.
  threading_ = dThreadingAllocateSelfThreadedImplementation();
  dWorldSetStepThreadingImplementation(world_, dThreadingImplementationGetFunctions(threading_),
                                       threading_);
  dWorldSetGravity(world_, 0, 0, planar_ ? 0 : -kGravity);
  dWorldSetERP(world_, 0.2);
  dWorldSetCFM(world_, 1e-5);
  dWorldSetQuickStepNumIterations(world_, config.solver_iterations);
  dWorldSetContactSurfaceLayer(world_, 0.001);
  dWorldSetAutoDisableFlag(world_, 0);
  robot_space_ = dSimpleSpaceCreate(nullptr);
  prey_space_ = dSimpleSpaceCreate(nullptr);
  contacts_ = dJointGroupCreate(0);
  if (!planar_) {
    ground_ = dCreatePlane(nullptr, 0, 0, 1, 0);
    dGeomSetData(ground_, EncodeGeom(kGround, 0));
    dGeomSetCategoryBits(ground_, kCatGround);
    dGeomSetCollideBits(ground_, kCatWheel | kCatPrey | kCatChassis);
  }
  prey_z_ = planar_ ? 0.0 : cfg_.arena.prey_height_m / 2;
  drive_force_per_wheel_n_ =
      cfg_.robot.motor_force_n / (cfg_.robot.kind == RobotKind::kMindSBot ? 3 : 1);
  robots_.resize(static_cast<size_t>(config.group_size));
  for (int i = 0; i < config.group_size; ++i) {
    if (planar_) {
      BuildPlanarRobot(robots_[i], 0, 0);
    } else {
      BuildWheeledRobot(robots_[i], 0, 0);
    }
    dGeomSetData(robots_[i].geom, EncodeGeom(kChassis, i));
    // Wheels: robot index above 8 bits of wheel index.
    for (size_t k = 0; k < robots_[i].wheel_geoms.size(); ++k) {
      dGeomSetData(robots_[i].wheel_geoms[k], EncodeGeom(kWheel, (i << 8) | static_cast<int>(k)));
    }
  }
}

ForagingWorld::~ForagingWorld() {
  dJointGroupDestroy(contacts_);
  if (ground_) dGeomDestroy(ground_);
  dSpaceDestroy(robot_space_);  // destroys the geoms it holds (cleanup mode is on by default)
  dSpaceDestroy(prey_space_);
  dWorldDestroy(world_);        // destroys bodies and joints
  dThreadingFreeImplementation(threading_);
}

void ForagingWorld::BuildPlanarRobot(Robot& r, double x, double y) {
  const RobotModel& m = cfg_.robot;
  r.body = dBodyCreate(world_);
  dMass mass;
  dMassSetCylinderTotal(&mass, m.body_mass_kg, 3, m.body_radius_m, m.body_height_m);
  dBodySetMass(r.body, &mass);
  dBodySetPosition(r.body, x, y, 0);
  dBodySetAutoDisableFlag(r.body, 0);
  // In the plane a sphere is the robot's circular footprint (cheapest ODE collider).
  r.geom = dCreateSphere(robot_space_, m.body_radius_m);
  dGeomSetBody(r.geom, r.body);
  dGeomSetCategoryBits(r.geom, kCatChassis);
  dGeomSetCollideBits(r.geom, kCatChassis | kCatPrey);
  r.plane = dJointCreatePlane2D(world_, nullptr);
  dJointAttach(r.plane, r.body, nullptr);
  const double f = m.motor_force_n;
  dJointSetPlane2DXParam(r.plane, dParamFMax, f);
  dJointSetPlane2DYParam(r.plane, dParamFMax, f);
  dJointSetPlane2DAngleParam(r.plane, dParamFMax, f * m.wheel_base_m / 2);
}

void ForagingWorld::BuildWheeledRobot(Robot& r, double x, double y) {
  const RobotModel& m = cfg_.robot;
  const bool minds = m.kind == RobotKind::kMindSBot;
  const double wr = m.wheel_radius_m;
  // MindS-miss: a box chassis on six wheels (three per side, all driven). s-bot: a cylinder on
  // two driven wheels (its tracks) with two frictionless casters front and back.
  int per_side = minds ? 3 : 1;  // drive_force_per_wheel_n_ divides by it too
  int casters = minds ? 0 : 2;
  int n_wheels = 2 * per_side + casters;
  // Hinged wheels are bodies of their own; fixed ones are part of the chassis's mass.
  double chassis_mass = m.body_mass_kg - (driven_contacts_ ? 0.0 : kWheelMassKg * n_wheels);
  double h = m.body_height_m;
  double cz = 0.5 * wr + h / 2;  // chassis bottom half a wheel radius above the floor
  r.body = dBodyCreate(world_);
  dMass mass;
  if (minds) {
    double len = 2 * m.body_radius_m, wid = 1.6 * m.body_radius_m;
    dMassSetBoxTotal(&mass, chassis_mass, len, wid, h);
    r.geom = dCreateBox(robot_space_, len, wid, h);
  } else {
    dMassSetCylinderTotal(&mass, chassis_mass, 3, m.body_radius_m, h);
    r.geom = dCreateCylinder(robot_space_, m.body_radius_m, h);
  }
  dBodySetMass(r.body, &mass);
  dBodySetPosition(r.body, x, y, cz);
  dBodySetAutoDisableFlag(r.body, 0);
  dGeomSetBody(r.geom, r.body);
  dGeomSetCategoryBits(r.geom, kCatChassis);
  dGeomSetCollideBits(r.geom, kCatChassis | kCatPrey | kCatGround);
  auto add_wheel = [&](double dx, double dy, int side) {
    dGeomID g = dCreateSphere(robot_space_, wr);
    dGeomSetCategoryBits(g, kCatWheel);
    dGeomSetCollideBits(g, kCatGround);
    r.wheel_geoms.push_back(g);
    r.wheel_side.push_back(static_cast<int8_t>(side));
    if (driven_contacts_) {  // part of the chassis: its contacts carry the drive (NearCallback)
      dGeomSetBody(g, r.body);
      dGeomSetOffsetPosition(g, dx, dy, wr - cz);
      return;
    }
    dBodyID w = dBodyCreate(world_);
    dMass wm;
    dMassSetSphereTotal(&wm, kWheelMassKg, wr);
    dBodySetMass(w, &wm);
    dBodySetPosition(w, x + dx, y + dy, wr);
    dBodySetAutoDisableFlag(w, 0);
    dGeomSetBody(g, w);
    dJointID j = dJointCreateHinge(world_, nullptr);
    dJointAttach(j, r.body, w);
    dJointSetHingeAnchor(j, x + dx, y + dy, wr);
    dJointSetHingeAxis(j, 0, 1, 0);
    if (side != 0) {
      dJointSetHingeParam(j, dParamFMax, m.motor_force_n * wr / per_side);
    }
    r.wheels.push_back(w);
    r.hinges.push_back(j);
  };
  const double half_base = m.wheel_base_m / 2;
  for (int k = 0; k < per_side; ++k) {
    double dx = per_side == 1 ? 0.0 : (k - 1) * 0.6 * m.body_radius_m;
    add_wheel(dx, half_base, -1);   // left: +y when heading along +x
    add_wheel(dx, -half_base, +1);  // right
  }
  for (int k = 0; k < casters; ++k) {
    add_wheel((k == 0 ? 0.7 : -0.7) * m.body_radius_m, 0, 0);
  }
}

int ForagingWorld::AddPrey(double x, double y) {
  int idx;
  if (!free_prey_.empty()) {
    idx = free_prey_.back();
    free_prey_.pop_back();
  } else {
    idx = static_cast<int>(prey_.size());
    prey_.emplace_back();
    Prey& p = prey_.back();
    const ArenaParams& a = cfg_.arena;
    p.body = dBodyCreate(world_);
    dMass mass;
    dMassSetCylinderTotal(&mass, a.prey_mass_kg, 3, a.prey_radius_m, a.prey_height_m);
    dBodySetMass(p.body, &mass);
    p.geom = dCreateCylinder(prey_space_, a.prey_radius_m, a.prey_height_m);
    dGeomSetBody(p.geom, p.body);
    dGeomSetData(p.geom, EncodeGeom(kPrey, idx));
    dGeomSetCategoryBits(p.geom, kCatPrey);
    dGeomSetCollideBits(p.geom, kCatChassis | kCatGround);
    // Still prey go to sleep; a contact with an awake robot wakes them (ODE islands).
    dBodySetAutoDisableFlag(p.body, 1);
    dBodySetAutoDisableLinearThreshold(p.body, 0.002);
    dBodySetAutoDisableAngularThreshold(p.body, 0.02);
    dBodySetAutoDisableSteps(p.body, 5);
    dBodySetAutoDisableTime(p.body, 0);
    if (planar_) {
      // Floor friction as force-limited zero-velocity motors (Coulomb: |F| <= mu m g).
      p.plane = dJointCreatePlane2D(world_, nullptr);
      dJointAttach(p.plane, p.body, nullptr);
      const double fmax = a.prey_friction_mu * a.prey_mass_kg * kGravity;
      dJointSetPlane2DXParam(p.plane, dParamVel, 0);
      dJointSetPlane2DYParam(p.plane, dParamVel, 0);
      dJointSetPlane2DAngleParam(p.plane, dParamVel, 0);
      dJointSetPlane2DXParam(p.plane, dParamFMax, fmax);
      dJointSetPlane2DYParam(p.plane, dParamFMax, fmax);
      dJointSetPlane2DAngleParam(p.plane, dParamFMax, fmax * a.prey_radius_m * 0.5);
    }
  }
  Prey& p = prey_[idx];
  p.active = true;
  p.held_by = -1;
  dBodySetPosition(p.body, x, y, prey_z_);
  dBodySetLinearVel(p.body, 0, 0, 0);
  dBodySetAngularVel(p.body, 0, 0, 0);
  dMatrix3 identity;
  dRSetIdentity(identity);
  dBodySetRotation(p.body, identity);
  dBodyEnable(p.body);
  dGeomEnable(p.geom);
  return idx;
}

void ForagingWorld::RemovePrey(int prey) {
  Prey& p = prey_[prey];
  assert(p.active);
  if (p.held_by >= 0) Release(p.held_by);
  p.active = false;
  dBodyDisable(p.body);
  dGeomDisable(p.geom);
  free_prey_.push_back(prey);
}

void ForagingWorld::PreyPosition(int prey, double* x, double* y) const {
  const dReal* pos = dBodyGetPosition(prey_[prey].body);
  *x = pos[0];
  *y = pos[1];
}

void ForagingWorld::SetWheelSpeeds(int robot, double left_mps, double right_mps) {
  robots_[robot].left_mps = left_mps;
  robots_[robot].right_mps = right_mps;
}

void ForagingWorld::SetRobotEnabled(int robot, bool enabled) {
  Robot& r = robots_[robot];
  if (r.enabled == enabled) return;
  r.enabled = enabled;
  if (enabled) {
    dBodyEnable(r.body);
    dGeomEnable(r.geom);
    for (dBodyID w : r.wheels) dBodyEnable(w);
    for (dGeomID g : r.wheel_geoms) dGeomEnable(g);
  } else {
    r.left_mps = r.right_mps = 0;
    dBodySetLinearVel(r.body, 0, 0, 0);
    dBodySetAngularVel(r.body, 0, 0, 0);
    dBodyDisable(r.body);
    dGeomDisable(r.geom);
    for (dBodyID w : r.wheels) {
      dBodySetLinearVel(w, 0, 0, 0);
      dBodySetAngularVel(w, 0, 0, 0);
      dBodyDisable(w);
    }
    for (dGeomID g : r.wheel_geoms) dGeomDisable(g);
  }
}

void ForagingWorld::PlaceRobot(int robot, double x, double y, double heading) {
  Robot& r = robots_[robot];
  const dReal* old = dBodyGetPosition(r.body);
  const double ox = old[0], oy = old[1], oz = old[2];
  const double old_heading = Yaw(r.body);
  dMatrix3 R;
  dRFromAxisAndAngle(R, 0, 0, 1, heading);
  dBodySetPosition(r.body, x, y, oz);
  dBodySetRotation(r.body, R);
  dBodySetLinearVel(r.body, 0, 0, 0);
  dBodySetAngularVel(r.body, 0, 0, 0);
  // Wheels keep their offsets in the robot frame.
  const double dh = heading - old_heading;
  const double c = std::cos(dh), s = std::sin(dh);
  for (size_t k = 0; k < r.wheels.size(); ++k) {
    const dReal* wp = dBodyGetPosition(r.wheels[k]);
    double rx = wp[0] - ox, ry = wp[1] - oy;
    dBodySetPosition(r.wheels[k], x + c * rx - s * ry, y + s * rx + c * ry, wp[2]);
    dMatrix3 WR;
    dRFromAxisAndAngle(WR, 0, 0, 1, heading);
    dBodySetRotation(r.wheels[k], WR);
    dBodySetLinearVel(r.wheels[k], 0, 0, 0);
    dBodySetAngularVel(r.wheels[k], 0, 0, 0);
  }
}

Pose2 ForagingWorld::RobotPose(int robot) const {
  const dReal* p = dBodyGetPosition(robots_[robot].body);
  return Pose2{p[0], p[1], Yaw(robots_[robot].body)};
}

void ForagingWorld::RobotPosition(int robot, double* x, double* y) const {
  const dReal* p = dBodyGetPosition(robots_[robot].body);
  *x = p[0];
  *y = p[1];
}

void ForagingWorld::Grip(int robot, int prey) {
  Robot& r = robots_[robot];
  Prey& p = prey_[prey];
  assert(r.grip == nullptr && p.active && p.held_by < 0);
  dBodyEnable(p.body);
  r.grip = dJointCreateFixed(world_, nullptr);
  dJointAttach(r.grip, r.body, p.body);
  dJointSetFixed(r.grip);
  r.held_prey = prey;
  p.held_by = robot;
}

void ForagingWorld::Release(int robot) {
  Robot& r = robots_[robot];
  if (r.grip == nullptr) return;
  dJointDestroy(r.grip);
  r.grip = nullptr;
  prey_[r.held_prey].held_by = -1;
  r.held_prey = -1;
}

void ForagingWorld::ClearContactFlags() {
  for (Robot& r : robots_) r.bump_front = r.bump_back = false;
}

void ForagingWorld::RecordBump(int robot, double cx, double cy) {
  Robot& r = robots_[robot];
  const dReal* p = dBodyGetPosition(r.body);
  const dReal* R = dBodyGetRotation(r.body);
  // Forward axis of the body is its local x: first column of R.
  const double along = (cx - p[0]) * R[0] + (cy - p[1]) * R[4];
  if (along >= 0) {
    r.bump_front = true;
  } else {
    r.bump_back = true;
  }
}

void ForagingWorld::ApplyDrive() {
  const double half_base = cfg_.robot.wheel_base_m / 2;
  for (Robot& r : robots_) {
    if (!r.enabled) continue;
    const double v = 0.5 * (r.left_mps + r.right_mps);
    const double w = (r.right_mps - r.left_mps) / (2 * half_base);
    if (planar_) {
      const double h = Yaw(r.body);
      dJointSetPlane2DXParam(r.plane, dParamVel, v * std::cos(h));
      dJointSetPlane2DYParam(r.plane, dParamVel, v * std::sin(h));
      dJointSetPlane2DAngleParam(r.plane, dParamVel, w);
    } else if (!driven_contacts_) {  // driven contacts take the speeds in NearCallback
      const double wr = cfg_.robot.wheel_radius_m;
      for (size_t k = 0; k < r.hinges.size(); ++k) {
        if (r.wheel_side[k] == 0) continue;
        const double surface = r.wheel_side[k] < 0 ? r.left_mps : r.right_mps;
        // Hinge (chassis, wheel) about +y: a negative rate rolls the wheel forward.
        dJointSetHingeParam(r.hinges[k], dParamVel, -surface / wr);
      }
    }
  }
}

void ForagingWorld::NearCallback(void* data, dGeomID a, dGeomID b) {
  auto* self = static_cast<ForagingWorld*>(data);
  dBodyID ba = dGeomGetBody(a), bb = dGeomGetBody(b);
  // Skip the held prey against its holder and a robot's own parts.
  if (ba && bb && dAreConnectedExcluding(ba, bb, dJointTypeContact)) return;
  GeomKind ka = GeomKindOf(a), kb = GeomKindOf(b);
  if (ka > kb) {
    std::swap(a, b);
    std::swap(ba, bb);
    std::swap(ka, kb);
  }
  dContact contact[kMaxContacts];
  const int n = dCollide(a, b, kMaxContacts, &contact[0].geom, sizeof(dContact));
  if (n == 0) return;
  const ArenaParams& arena = self->cfg_.arena;
  for (int i = 0; i < n; ++i) {
    dSurfaceParameters& s = contact[i].surface;
    s.mode = dContactApprox1 | dContactSoftCFM | dContactSoftERP;
    s.soft_cfm = 1e-4;
    s.soft_erp = 0.4;
    if (ka == kWheel) {  // wheel on ground: grip along the rolling direction, slip sideways
      const int code = GeomIndexOf(a);
      const Robot& r = self->robots_[code >> 8];
      const size_t w = static_cast<size_t>(code & 0xFF);
      if (r.wheel_side[w] == 0) {
        s.mu = 0;
      } else {
        const dReal* R = dBodyGetRotation(r.body);
        s.mode |= dContactMu2 | dContactFDir1;
        contact[i].fdir1[0] = R[0];
        contact[i].fdir1[1] = R[4];
        contact[i].fdir1[2] = 0;
        s.mu2 = kWheelLateralMu;
        if (self->driven_contacts_) {
          // The contact moves at the wheel's surface speed, pushing with at most the motor's
          // force (per wheel), whatever the wheel's share of the load: a rigid chassis on more
          // than three contacts shares its weight arbitrarily (and a gripped prey on the floor
          // takes much of it), so mu N would leave a robot unable to pull its prey home.
          // Sideways the contact still slips at mu2 N (dContactApprox1_2 only).
          s.mode = dContactApprox1_2 | dContactSoftCFM | dContactSoftERP | dContactMu2 |
                   dContactFDir1 | dContactMotion1;
          s.motion1 = r.wheel_side[w] < 0 ? r.left_mps : r.right_mps;
          s.mu = self->drive_force_per_wheel_n_;
        } else {
          s.mu = kDrivenWheelMu;
        }
      }
    } else if (ka == kPrey && kb == kGround) {
      s.mu = arena.prey_friction_mu;
    } else if (kb == kGround) {
      s.mu = 0.3;
    } else {
      s.mu = arena.robot_friction_mu;
    }
    dJointID j = dJointCreateContact(self->world_, self->contacts_, &contact[i]);
    dJointAttach(j, ba, bb);
  }
  // Bumpers: any chassis contact except with the floor.
  if (ka == kChassis && kb != kGround) {
    self->RecordBump(GeomIndexOf(a), contact[0].geom.pos[0], contact[0].geom.pos[1]);
    if (kb == kChassis) {
      self->RecordBump(GeomIndexOf(b), contact[0].geom.pos[0], contact[0].geom.pos[1]);
    }
  }
}

void ForagingWorld::AddWallContact(dBodyID body, double x, double y, double radius, int robot) {
  const double d = std::hypot(x, y);
  const double pen = d + radius - cfg_.arena.radius_m;
  if (pen <= 0 || d <= 0) return;
  dContact c{};
  c.surface.mode = dContactApprox1 | dContactSoftCFM | dContactSoftERP;
  c.surface.mu = cfg_.arena.wall_friction_mu;
  c.surface.soft_cfm = 1e-4;
  c.surface.soft_erp = 0.4;
  const double ux = x / d, uy = y / d;
  const dReal* p = dBodyGetPosition(body);
  c.geom.pos[0] = ux * cfg_.arena.radius_m;
  c.geom.pos[1] = uy * cfg_.arena.radius_m;
  c.geom.pos[2] = p[2];
  c.geom.normal[0] = -ux;  // pushes the body back inside
  c.geom.normal[1] = -uy;
  c.geom.normal[2] = 0;
  c.geom.depth = pen;
  dJointID j = dJointCreateContact(world_, contacts_, &c);
  dJointAttach(j, body, nullptr);
  if (robot >= 0) RecordBump(robot, c.geom.pos[0], c.geom.pos[1]);
}

void ForagingWorld::WallContacts() {
  const double rr = cfg_.robot.kind == RobotKind::kMindSBot && !planar_
                        ? std::hypot(cfg_.robot.body_radius_m, 0.8 * cfg_.robot.body_radius_m)
                        : cfg_.robot.body_radius_m;
  for (int i = 0; i < robot_count(); ++i) {
    const Robot& r = robots_[i];
    if (!r.enabled) continue;
    const dReal* p = dBodyGetPosition(r.body);
    AddWallContact(r.body, p[0], p[1], rr, i);
  }
  for (const Prey& p : prey_) {
    if (!p.active || !dBodyIsEnabled(p.body)) continue;
    const dReal* pos = dBodyGetPosition(p.body);
    AddWallContact(p.body, pos[0], pos[1], cfg_.arena.prey_radius_m, -1);
  }
}

// Robot-robot pairs above kSimpleSpaceMaxRobots: chassis whose centres are closer than twice the
// chassis's bounding radius, found through a grid of the robots' positions, then dCollide. The
// thesis's groups keep ODE's simple space, whose all-pairs test is cheapest there and which every
// stored result comes from (its pair order orders the contact joints, and so the solver's
// result); all pairs would grow as G^2 (issue 14). Wheels collide only with the ground.
void ForagingWorld::CollideRobotPairs() {
  if (!pair_grid_.initialised()) {
    const double rr = cfg_.robot.kind == RobotKind::kMindSBot && !planar_
                          ? std::hypot(cfg_.robot.body_radius_m, 0.8 * cfg_.robot.body_radius_m)
                          : cfg_.robot.body_radius_m;
    const double reach = 2 * rr + 0.01;
    pair_grid_.Init(cfg_.arena.radius_m + reach, reach, robot_count());
    pair_candidates_.reserve(static_cast<size_t>(robot_count()));
  }
  pair_grid_.Build([this](int j, double* x, double* y) { RobotPosition(j, x, y); });
  for (int i = 0; i < robot_count(); ++i) {
    if (!robots_[i].enabled) continue;
    pair_grid_.Candidates(i, pair_candidates_, /*above_only=*/true);
    dReal a[6];
    dGeomGetAABB(robots_[i].geom, a);
    for (int j : pair_candidates_) {
      if (!robots_[j].enabled) continue;
      dReal b[6];
      dGeomGetAABB(robots_[j].geom, b);
      if (a[0] > b[1] || b[0] > a[1] || a[2] > b[3] || b[2] > a[3] || a[4] > b[5] ||
          b[4] > a[5]) {
        continue;
      }
      NearCallback(this, robots_[i].geom, robots_[j].geom);
    }
  }
}

void ForagingWorld::Collide() {
  if (robot_count() > kSimpleSpaceMaxRobots) {
    CollideRobotPairs();
  } else {
    dSpaceCollide(robot_space_, this, &NearCallback);
  }
  dSpaceCollide2(reinterpret_cast<dGeomID>(robot_space_), reinterpret_cast<dGeomID>(prey_space_),
                 this, &NearCallback);
  if (ground_) {
    dSpaceCollide2(ground_, reinterpret_cast<dGeomID>(robot_space_), this, &NearCallback);
    dSpaceCollide2(ground_, reinterpret_cast<dGeomID>(prey_space_), this, &NearCallback);
  }
  WallContacts();
}

void ForagingWorld::PlanarFixup() {
  // Plane2D keeps z and tilt rates at zero but lets the rotation drift numerically: re-project
  // every awake body onto a pure yaw rotation (as ODE's demo_plane2d does).
  auto fix = [](dBodyID body) {
    const double yaw = Yaw(body);
    dQuaternion q = {std::cos(yaw / 2), 0, 0, std::sin(yaw / 2)};
    dBodySetQuaternion(body, q);
    const dReal* w = dBodyGetAngularVel(body);
    dBodySetAngularVel(body, 0, 0, w[2]);
  };
  for (Robot& r : robots_) {
    if (r.enabled) fix(r.body);
  }
  for (Prey& p : prey_) {
    if (p.active && dBodyIsEnabled(p.body)) fix(p.body);
  }
}

void ForagingWorld::Step() {
  bool any_awake = false;
  for (const Robot& r : robots_) any_awake |= r.enabled;
  if (!any_awake) {
    for (const Prey& p : prey_) any_awake |= p.active && dBodyIsEnabled(p.body);
  }
  if (!any_awake) return;  // nothing can move: skip the solver entirely
  ApplyDrive();
  Collide();
  dWorldQuickStep(world_, cfg_.physics_step_s);
  dJointGroupEmpty(contacts_);
  if (planar_) PlanarFixup();
}

}  // namespace dolsim::foraging

#include "sanet/robot_world.h"

#include <cassert>
#include <cmath>
#include <utility>

namespace dolsim::sanet {
namespace {

enum GeomKind : uintptr_t { kChassis = 1, kWheel = 2, kGround = 3 };
constexpr unsigned long kCatChassis = 1, kCatWheel = 2, kCatGround = 4;
constexpr double kGravity = 9.81;
constexpr int kMaxContacts = 3;
constexpr double kPi = 3.14159265358979323846;

void* Encode(GeomKind kind, int index) {
  return reinterpret_cast<void*>((static_cast<uintptr_t>(kind) << 24) |
                                 static_cast<uintptr_t>(index));
}
GeomKind KindOf(dGeomID g) {
  return static_cast<GeomKind>(reinterpret_cast<uintptr_t>(dGeomGetData(g)) >> 24);
}
int IndexOf(dGeomID g) { return static_cast<int>(reinterpret_cast<uintptr_t>(dGeomGetData(g)) & 0xFFFFFF); }

// Wheel k sits at angle 90 + 120 k degrees in the robot frame.
double WheelAngle(int k) { return kPi / 2 + k * 2 * kPi / 3; }

}  // namespace

RobotWorld::RobotWorld(const RobotConfig& config, uint64_t run_seed, int robots) : cfg_(config) {
  // dWorldQuickStep reorders constraints with dRand (thread-local, engine/ode/ode_random.cc).
  dRandSetSeed(static_cast<unsigned long>(run_seed & 0xFFFFFFFFu));
  world_ = dWorldCreate();
  threading_ = dThreadingAllocateSelfThreadedImplementation();
  dWorldSetStepThreadingImplementation(world_, dThreadingImplementationGetFunctions(threading_),
                                       threading_);
  dWorldSetGravity(world_, 0, 0, -kGravity);
  dWorldSetERP(world_, 0.2);
  dWorldSetCFM(world_, 1e-5);
  dWorldSetQuickStepNumIterations(world_, 20);
  dWorldSetContactSurfaceLayer(world_, 0.001);
  dWorldSetAutoDisableFlag(world_, 0);
  space_ = dSimpleSpaceCreate(nullptr);
  contacts_ = dJointGroupCreate(0);
  ground_ = dCreatePlane(nullptr, 0, 0, 1, 0);
  dGeomSetData(ground_, Encode(kGround, 0));
  dGeomSetCategoryBits(ground_, kCatGround);
  dGeomSetCollideBits(ground_, kCatWheel | kCatChassis);

  const double wr = cfg_.wheel_radius_m;
  wheel_offset_m_ = 0.8 * cfg_.body_radius_m;
  // The chassis' lower cylinder clears the floor by half a wheel radius.
  const double h_low = 0.35 * cfg_.body_height_m, h_up = cfg_.body_height_m - h_low;
  chassis_z_ = 0.5 * wr + h_low / 2;
  robots_.resize(static_cast<size_t>(robots));
  for (int i = 0; i < robots; ++i) {
    Robot& r = robots_[i];
    r.body = dBodyCreate(world_);
    dMass m;
    dMassSetCylinderTotal(&m, cfg_.body_mass_kg, 3, cfg_.body_radius_m, cfg_.body_height_m);
    dBodySetMass(r.body, &m);
    dBodySetAutoDisableFlag(r.body, 0);
    // Two cylinders (Fig. 3.7b): a wide base and a narrower top, both on the one body.
    r.geoms[0] = dCreateCylinder(space_, cfg_.body_radius_m, h_low);
    r.geoms[1] = dCreateCylinder(space_, 0.6 * cfg_.body_radius_m, h_up);
    for (int g = 0; g < 2; ++g) {
      dGeomSetBody(r.geoms[g], r.body);
      dGeomSetData(r.geoms[g], Encode(kChassis, i));
      dGeomSetCategoryBits(r.geoms[g], kCatChassis);
      dGeomSetCollideBits(r.geoms[g], kCatChassis);
    }
    dGeomSetOffsetPosition(r.geoms[1], 0, 0, h_low / 2 + h_up / 2);
    for (int k = 0; k < 3; ++k) {
      dBodyID w = dBodyCreate(world_);
      dMass wm;
      dMassSetSphereTotal(&wm, cfg_.wheel_mass_kg, wr);
      dBodySetMass(w, &wm);
      dBodySetAutoDisableFlag(w, 0);
      dGeomID g = dCreateSphere(space_, wr);
      dGeomSetBody(g, w);
      dGeomSetData(g, Encode(kWheel, (i << 2) | k));
      dGeomSetCategoryBits(g, kCatWheel);
      dGeomSetCollideBits(g, kCatGround);
      dJointID j = dJointCreateHinge(world_, nullptr);
      dJointAttach(j, r.body, w);
      dJointSetHingeParam(j, dParamFMax, cfg_.motor_max_torque_nm);
      r.wheels[k] = w;
      r.wheel_geoms[k] = g;
      r.hinges[k] = j;
    }
    Place(i, 0, 0);
    r.active = true;  // SetEnabled below counts from an enabled state
    ++active_count_;
    Park(i);
  }
}

RobotWorld::~RobotWorld() {
  dJointGroupDestroy(contacts_);
  dGeomDestroy(ground_);
  dSpaceDestroy(space_);
  dWorldDestroy(world_);
  dThreadingFreeImplementation(threading_);
}

void RobotWorld::Place(int robot, double x, double y) {
  Robot& r = robots_[robot];
  const double wr = cfg_.wheel_radius_m;
  dMatrix3 I;
  dRSetIdentity(I);
  dBodySetPosition(r.body, x, y, chassis_z_);
  dBodySetRotation(r.body, I);
  dBodySetLinearVel(r.body, 0, 0, 0);
  dBodySetAngularVel(r.body, 0, 0, 0);
  for (int k = 0; k < 3; ++k) {
    const double a = WheelAngle(k);
    const double wx = x + wheel_offset_m_ * std::cos(a), wy = y + wheel_offset_m_ * std::sin(a);
    dBodySetPosition(r.wheels[k], wx, wy, wr);
    dBodySetRotation(r.wheels[k], I);
    dBodySetLinearVel(r.wheels[k], 0, 0, 0);
    dBodySetAngularVel(r.wheels[k], 0, 0, 0);
    // The hinge axis is radial (Fig. 3.7d): the wheel rolls tangentially.
    dJointSetHingeAnchor(r.hinges[k], wx, wy, wr);
    dJointSetHingeAxis(r.hinges[k], std::cos(a), std::sin(a), 0);
  }
}

void RobotWorld::SetEnabled(Robot& r, bool enabled) {
  if (r.active == enabled) return;
  r.active = enabled;
  active_count_ += enabled ? 1 : -1;
  if (enabled) {
    dBodyEnable(r.body);
    for (dGeomID g : r.geoms) dGeomEnable(g);
    for (int k = 0; k < 3; ++k) {
      dBodyEnable(r.wheels[k]);
      dGeomEnable(r.wheel_geoms[k]);
    }
  } else {
    dBodySetLinearVel(r.body, 0, 0, 0);
    dBodySetAngularVel(r.body, 0, 0, 0);
    dBodyDisable(r.body);
    for (dGeomID g : r.geoms) dGeomDisable(g);
    for (int k = 0; k < 3; ++k) {
      dBodySetLinearVel(r.wheels[k], 0, 0, 0);
      dBodySetAngularVel(r.wheels[k], 0, 0, 0);
      dBodyDisable(r.wheels[k]);
      dGeomDisable(r.wheel_geoms[k]);
    }
  }
}

void RobotWorld::SetVelocity(int robot, double vx, double vy) {
  Robot& r = robots_[robot];
  r.vx = vx;
  r.vy = vy;
  SetEnabled(r, true);
}

void RobotWorld::Park(int robot) {
  Robot& r = robots_[robot];
  r.vx = r.vy = 0;
  SetEnabled(r, false);
}

void RobotWorld::Position(int robot, double* x, double* y) const {
  const dReal* p = dBodyGetPosition(robots_[robot].body);
  *x = p[0];
  *y = p[1];
}

double RobotWorld::Speed(int robot) const {
  const dReal* v = dBodyGetLinearVel(robots_[robot].body);
  return std::hypot(v[0], v[1]);
}

// Omni-wheel inverse kinematics: each wheel's surface speed is the body velocity along its
// rolling direction plus the rotation term; a proportional term on the yaw rate holds the heading.
void RobotWorld::ApplyDrive() {
  const double wr = cfg_.wheel_radius_m;
  for (Robot& r : robots_) {
    if (!r.active) continue;
    const dReal* R = dBodyGetRotation(r.body);
    // Body frame velocity command: R^T v (R is 3x4 row-major).
    const double bvx = R[0] * r.vx + R[4] * r.vy;
    const double bvy = R[1] * r.vx + R[5] * r.vy;
    const double omega = -2.0 * dBodyGetAngularVel(r.body)[2];
    for (int k = 0; k < 3; ++k) {
      const double a = WheelAngle(k);
      const double surface = -std::sin(a) * bvx + std::cos(a) * bvy + wheel_offset_m_ * omega;
      // Hinge (chassis, wheel) about the outward radial axis: rate = -(wheel spin), and a wheel
      // spinning by w about that axis drives the robot by -w r along the rolling direction.
      dJointSetHingeParam(r.hinges[k], dParamVel, surface / wr);
    }
  }
}

void RobotWorld::NearCallback(void* data, dGeomID a, dGeomID b) {
  auto* self = static_cast<RobotWorld*>(data);
  dBodyID ba = dGeomGetBody(a), bb = dGeomGetBody(b);
  if (ba && bb && dAreConnectedExcluding(ba, bb, dJointTypeContact)) return;
  GeomKind ka = KindOf(a), kb = KindOf(b);
  if (ka > kb) {
    std::swap(a, b);
    std::swap(ba, bb);
    std::swap(ka, kb);
  }
  if (ka == kChassis && kb == kChassis && IndexOf(a) == IndexOf(b)) return;
  dContact contact[kMaxContacts];
  const int n = dCollide(a, b, kMaxContacts, &contact[0].geom, sizeof(dContact));
  for (int i = 0; i < n; ++i) {
    dSurfaceParameters& s = contact[i].surface;
    s.mode = dContactApprox1 | dContactSoftCFM | dContactSoftERP;
    s.soft_cfm = 1e-4;
    s.soft_erp = 0.4;
    if (ka == kWheel) {
      // Swedish wheel (Sec. 3.2): mu along the rolling (tangential) direction fdir1, mu2 along
      // the wheel's radial axis.
      const int code = IndexOf(a);
      const Robot& r = self->robots_[code >> 2];
      const double ang = WheelAngle(code & 3);
      const dReal* R = dBodyGetRotation(r.body);
      const double tx = -std::sin(ang), ty = std::cos(ang);
      s.mode |= dContactMu2 | dContactFDir1;
      contact[i].fdir1[0] = R[0] * tx + R[1] * ty;
      contact[i].fdir1[1] = R[4] * tx + R[5] * ty;
      contact[i].fdir1[2] = 0;
      s.mu = self->cfg_.wheel_mu_rolling;
      s.mu2 = self->cfg_.wheel_mu_lateral;
    } else {
      s.mu = 0.5;
    }
    dJointID j = dJointCreateContact(self->world_, self->contacts_, &contact[i]);
    dJointAttach(j, ba, bb);
  }
}

void RobotWorld::Step() {
  if (active_count_ == 0) return;
  ApplyDrive();
  dSpaceCollide(space_, this, &NearCallback);
  dSpaceCollide2(ground_, reinterpret_cast<dGeomID>(space_), this, &NearCallback);
  dWorldQuickStep(world_, cfg_.physics_step_s);
  dJointGroupEmpty(contacts_);
  ++steps_;
}

}  // namespace dolsim::sanet

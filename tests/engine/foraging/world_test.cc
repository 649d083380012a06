// Physics sanity on both fidelity levels: drive straight, turn, grip and pull a prey into the
// nest, and two robots collide instead of passing through each other. PLANAR also at 3, 5 and 7
// QuickStep iterations (timing.solverIterations; the default is 10), the evidence for a lower
// PLANAR count (docs/performance.md, "PLANAR solver iterations: the evidence"); each test records
// its measured quantities as properties (--gtest_output=json) so the margins can be read.
#include "dolsim/ode/ode_thread.h"
#include "foraging/world.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "dolsim/foraging/foraging_run.h"
#include "foraging/simulation.h"

namespace dolsim::foraging {
namespace {

using WorldParam = std::tuple<RobotKind, Fidelity, WheeledDrive, int>;  // int: solver iterations

void Record(const char* key, double value) {
  ::testing::Test::RecordProperty(key, std::to_string(value));
}

class WorldTest : public ::testing::TestWithParam<WorldParam> {
 protected:
  void SetUp() override {
    dolsim::ode::GlobalInit();
    dolsim::ode::ThreadInit();
    config_.robot = DefaultRobotModel(std::get<0>(GetParam()));
    config_.fidelity = std::get<1>(GetParam());
    config_.robot.wheeled_drive = std::get<2>(GetParam());
    config_.group_size = 1;
    config_.solver_iterations = std::get<3>(GetParam());
    config_ = ResolveDefaults(config_);
  }
  void Run(ForagingWorld& w, double seconds) {
    const int steps = static_cast<int>(std::lround(seconds / config_.physics_step_s));
    for (int i = 0; i < steps; ++i) w.Step();
  }
  ForagingRunConfig config_;
};

TEST_P(WorldTest, DrivesStraightAtTheCommandedSpeed) {
  ForagingWorld w(config_);
  w.PlaceRobot(0, -0.5, 0, 0);
  const double v = config_.robot.max_speed_mps;
  w.SetWheelSpeeds(0, v, v);
  Run(w, 4.0);
  const Pose2 p = w.RobotPose(0);
  Record("distance_ratio", (p.x + 0.5) / (4.0 * v));
  Record("y_m", p.y);
  Record("heading_rad", p.heading);
  EXPECT_NEAR(p.x, -0.5 + 4.0 * v, 0.1 * 4.0 * v);  // within 10 % of the commanded distance
  EXPECT_NEAR(p.y, 0, 0.02);
  EXPECT_NEAR(p.heading, 0, 0.05);
}

TEST_P(WorldTest, TurnsOnTheSpotWithOppositeWheelSpeeds) {
  ForagingWorld w(config_);
  w.PlaceRobot(0, 0, 0, 0);
  const double v = 0.5 * config_.robot.max_speed_mps;
  w.SetWheelSpeeds(0, -v, v);  // counter-clockwise
  const double rate = 2 * v / config_.robot.wheel_base_m;
  Run(w, 0.5);
  const Pose2 p = w.RobotPose(0);
  Record("turn_ratio", p.heading / (0.5 * rate));
  Record("drift_m", std::hypot(p.x, p.y));
  EXPECT_GT(p.heading, 0.5 * 0.5 * rate);
  EXPECT_LT(std::hypot(p.x, p.y), 0.03);
}

TEST_P(WorldTest, TwoRobotsCollideInsteadOfPassingThrough) {
  config_.group_size = 2;
  ForagingWorld w(config_);
  w.PlaceRobot(0, -0.4, 0, 0);
  w.PlaceRobot(1, 0.4, 0, 3.14159265358979);
  const double v = config_.robot.max_speed_mps;
  w.SetWheelSpeeds(0, v, v);
  w.SetWheelSpeeds(1, v, v);
  Run(w, 8.0);  // without contacts they would have swapped sides long ago
  const Pose2 a = w.RobotPose(0), b = w.RobotPose(1);
  Record("gap_over_radius", std::hypot(a.x - b.x, a.y - b.y) / config_.robot.body_radius_m);
  EXPECT_LT(a.x, b.x);
  EXPECT_GT(std::hypot(a.x - b.x, a.y - b.y), 1.6 * config_.robot.body_radius_m);
  EXPECT_TRUE(w.BumpFront(0) || w.BumpFront(1));
}

TEST_P(WorldTest, TheWallKeepsRobotsInside) {
  ForagingWorld w(config_);
  w.PlaceRobot(0, 0.8, 0, 0);
  const double v = config_.robot.max_speed_mps;
  w.SetWheelSpeeds(0, v, v);
  Run(w, 10.0);
  const Pose2 p = w.RobotPose(0);
  Record("radius_over_arena", std::hypot(p.x, p.y) / config_.arena.radius_m);
  EXPECT_LT(std::hypot(p.x, p.y), config_.arena.radius_m);
}

TEST_P(WorldTest, GripsAPreyAndPullsItIntoTheNest) {
  // The whole controller: a lone robot leaving the nest towards a prey retrieves it.
  ForagingSimulation sim(config_, {});
  const int prey = sim.AddPrey(0.6, 0.0);
  sim.world().PlaceRobot(0, 0.25, 0, 0);
  sim.StartSearch(0, 0.0);  // explore straight towards the prey
  bool gripped = false;
  for (int i = 0; i < 1200 && sim.last_success_s(0) < 0; ++i) {
    sim.Step();
    gripped |= sim.world().HeldPrey(0) == prey;
    if (gripped && sim.world().PreyActive(prey)) {
      double x, y;
      sim.world().PreyPosition(prey, &x, &y);
      EXPECT_LT(std::hypot(x, y), 0.8);  // it is being pulled towards the nest, not away
    }
  }
  Record("deposited_at_s", sim.last_success_s(0));
  EXPECT_TRUE(gripped);
  EXPECT_GE(sim.last_success_s(0), 0) << "prey not deposited in the nest";
  EXPECT_FALSE(sim.world().PreyActive(prey));  // deposited prey are removed
  EXPECT_EQ(sim.state(0), RobotState::kRest);
}

std::string ParamName(const ::testing::TestParamInfo<WorldParam>& param_info) {
  std::string name = std::string(ToString(std::get<0>(param_info.param))) + "_" +
                     std::string(ToString(std::get<1>(param_info.param)));
  if (std::get<1>(param_info.param) == Fidelity::kWheeled) {
    name += "_" + std::string(ToString(std::get<2>(param_info.param)));
  }
  if (std::get<3>(param_info.param) != ForagingRunConfig{}.solver_iterations) {
    name += "_" + std::to_string(std::get<3>(param_info.param)) + "iterations";
  }
  return name;
}

INSTANTIATE_TEST_SUITE_P(
    RobotsAndFidelities, WorldTest,
    ::testing::Combine(::testing::Values(RobotKind::kSBot, RobotKind::kMindSBot),
                       ::testing::Values(Fidelity::kPlanar, Fidelity::kWheeled),
                       ::testing::Values(WheeledDrive::kDrivenContacts),
                       ::testing::Values(ForagingRunConfig{}.solver_iterations)),
    ParamName);
// With the other WHEELED drive (RobotModel::wheeled_drive: the s-bot's default is driven
// contacts, the MindS-bot's hinged wheels), so both robots are tested on both.
INSTANTIATE_TEST_SUITE_P(
    HingedWheels, WorldTest,
    ::testing::Combine(::testing::Values(RobotKind::kSBot, RobotKind::kMindSBot),
                       ::testing::Values(Fidelity::kWheeled),
                       ::testing::Values(WheeledDrive::kHingedWheels),
                       ::testing::Values(ForagingRunConfig{}.solver_iterations)),
    ParamName);
// PLANAR at fewer QuickStep iterations than the default (the candidates for its default).
INSTANTIATE_TEST_SUITE_P(
    PlanarSolverIterations, WorldTest,
    ::testing::Combine(::testing::Values(RobotKind::kSBot, RobotKind::kMindSBot),
                       ::testing::Values(Fidelity::kPlanar),
                       ::testing::Values(WheeledDrive::kDrivenContacts),
                       ::testing::Values(3, 5, 7)),
    ParamName);

}  // namespace
}  // namespace dolsim::foraging

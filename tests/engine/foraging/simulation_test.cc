// Controller: the transitions of Fig. 4.2 only, successes and failures where the thesis puts them,
// duty time, and the outputs' bookkeeping.
#include "dolsim/ode/ode_thread.h"
#include "foraging/simulation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "dolsim/foraging/foraging_run.h"

namespace dolsim::foraging {
namespace {

class CollectSink : public RunSink {
 public:
  void OnPlChanges(std::span<const PlChange> c) override { pl.insert(pl.end(), c.begin(), c.end()); }
  void OnStateTransitions(std::span<const StateTransition> t) override {
    transitions.insert(transitions.end(), t.begin(), t.end());
  }
  std::vector<PlChange> pl;
  std::vector<StateTransition> transitions;
};

ForagingRunConfig Config(PolicyKind policy, RobotKind robot = RobotKind::kSBot) {
  ForagingRunConfig c;
  c.robot = DefaultRobotModel(robot);
  c.policy.kind = policy;
  c.group_size = 4;
  c.density = 0.02;
  c.duration_s = 1200;
  c.instance_seed = 3;
  c.run_seed = 4;
  return c;
}

class ControllerTest : public ::testing::TestWithParam<PolicyKind> {
 protected:
  void SetUp() override {
    dolsim::ode::GlobalInit();
    dolsim::ode::ThreadInit();
  }
};

TEST_P(ControllerTest, OnlyTheTransitionsOfFigure4_2) {
  const std::set<std::pair<RobotState, RobotState>> allowed = {
      {RobotState::kRest, RobotState::kSearch},     {RobotState::kSearch, RobotState::kRetrieve},
      {RobotState::kRetrieve, RobotState::kDeposit}, {RobotState::kDeposit, RobotState::kRest},
      {RobotState::kSearch, RobotState::kGiveUp},    {RobotState::kGiveUp, RobotState::kRest}};
  CollectSink sink;
  const RunResult r = RunForaging(Config(GetParam()), &sink);
  std::map<int, RobotState> state;
  std::map<int, int> successes, failures;
  std::map<int, double> duty, since;
  ASSERT_FALSE(sink.transitions.empty());
  for (const StateTransition& t : sink.transitions) {
    EXPECT_TRUE(allowed.count({t.from, t.to})) << ToString(t.from) << " -> " << ToString(t.to);
    const RobotState before = state.count(t.robot) ? state[t.robot] : RobotState::kRest;
    EXPECT_EQ(before, t.from) << "transitions of a robot must chain";
    if (t.from == RobotState::kRest) since[t.robot] = t.t_s;
    if (t.to == RobotState::kRest) duty[t.robot] += t.t_s - since[t.robot];
    successes[t.robot] += t.from == RobotState::kDeposit;
    failures[t.robot] += t.to == RobotState::kGiveUp;
    state[t.robot] = t.to;
  }
  int retrieved = 0;
  for (const RobotResult& rr : r.robots) {
    EXPECT_EQ(rr.retrieved, successes[rr.robot]);  // a success is Deposit -> Rest
    EXPECT_EQ(rr.failures, failures[rr.robot]);    // a failure is Search -> GiveUp
    double expected_duty = duty[rr.robot];
    if (state[rr.robot] != RobotState::kRest) expected_duty += r.simulated_s - since[rr.robot];
    EXPECT_NEAR(rr.duty_time_s, expected_duty, 1e-6);  // duty time = time not resting
    retrieved += rr.retrieved;
  }
  EXPECT_EQ(retrieved, r.prey_retrieved);
  EXPECT_LE(r.prey_retrieved, r.prey_appeared);
  EXPECT_GT(r.prey_retrieved, 0);
  EXPECT_NEAR(r.efficiency, r.prey_retrieved / r.group_duty_time_s, 1e-12);
}

TEST_P(ControllerTest, PlTraceStartsAtZeroAndChangesOnlyAtSuccessesAndFailures) {
  CollectSink sink;
  const RunResult r = RunForaging(Config(GetParam()), &sink);
  std::set<std::pair<int, double>> update_times;  // Deposit->Rest and Search->GiveUp
  for (const StateTransition& t : sink.transitions) {
    if (t.from == RobotState::kDeposit || t.to == RobotState::kGiveUp) {
      update_times.insert({t.robot, t.t_s});
    }
  }
  std::map<int, double> last, last_tl;
  for (const PlChange& c : sink.pl) {
    if (!last.count(c.robot)) {
      EXPECT_EQ(c.t_s, 0.0) << "the initial value is reported at t = 0";
    } else {
      EXPECT_TRUE(update_times.count({c.robot, c.t_s})) << "P_l changed at " << c.t_s;
      EXPECT_NE(c.pl, last[c.robot]) << "only changes are reported";
    }
    last[c.robot] = c.pl;
    last_tl[c.robot] = c.tl_s;
  }
  const ClassThresholds t;
  for (const RobotResult& rr : r.robots) {
    EXPECT_EQ(rr.final_pl, last[rr.robot]);
    // The final class: by the last P_l, or by the last T_l for ALLIANCE and Li (Sec. 5.7).
    if (TimeBased(GetParam())) {
      EXPECT_EQ(rr.final_mean_rest_s, last_tl[rr.robot]);
      const RobotClass expected = last_tl[rr.robot] <= t.forager_tl_s  ? RobotClass::kForager
                                  : last_tl[rr.robot] > t.loafer_tl_s ? RobotClass::kLoafer
                                                                       : RobotClass::kUndecided;
      EXPECT_EQ(rr.final_class, expected) << "T_l " << last_tl[rr.robot];
    } else {
      EXPECT_TRUE(std::isnan(last_tl[rr.robot]));
      const RobotClass expected = last[rr.robot] > t.forager_pl  ? RobotClass::kForager
                                  : last[rr.robot] < t.loafer_pl ? RobotClass::kLoafer
                                                                 : RobotClass::kUndecided;
      EXPECT_EQ(rr.final_class, expected) << "P_l " << last[rr.robot];
    }
  }
}

// Li starts at T_init = 30 s (P_l = 1/30 ~ 0.033): a forager by T_l (<= 100 s), where P_l would
// make it undecided; the thresholds come from the config.
TEST(Controller, TimeBasedRulesAreClassifiedByRestTime) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  ForagingRunConfig c = Config(PolicyKind::kLi);
  c.duration_s = 5;  // before the first exit: T_l is still T_init
  RunResult r = RunForaging(c, nullptr);
  ASSERT_EQ(r.robots.size(), 4u);
  for (const RobotResult& rr : r.robots) {
    EXPECT_EQ(rr.final_mean_rest_s, 30.0);
    EXPECT_EQ(rr.final_class, RobotClass::kForager);
  }
  c.thresholds.forager_tl_s = 20;
  r = RunForaging(c, nullptr);
  for (const RobotResult& rr : r.robots) EXPECT_EQ(rr.final_class, RobotClass::kUndecided);
  c.thresholds.loafer_tl_s = 25;
  r = RunForaging(c, nullptr);
  for (const RobotResult& rr : r.robots) EXPECT_EQ(rr.final_class, RobotClass::kLoafer);
  c.policy.kind = PolicyKind::kVariableDelta;  // P_init 0.033: undecided by P_l, thresholds on
  r = RunForaging(c, nullptr);                 // T_l unused
  for (const RobotResult& rr : r.robots) EXPECT_EQ(rr.final_class, RobotClass::kUndecided);
}

INSTANTIATE_TEST_SUITE_P(Policies, ControllerTest,
                         ::testing::Values(PolicyKind::kVariableDelta, PolicyKind::kFixedDelta,
                                           PolicyKind::kAlliance, PolicyKind::kLi,
                                           PolicyKind::kAlwaysOut),
                         [](const ::testing::TestParamInfo<PolicyKind>& param_info) {
                           return std::string(ToString(param_info.param));
                         });

TEST(Controller, TimeoutMakesAFailureAfterTheSearchTimeout) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  ForagingRunConfig c = ResolveDefaults(Config(PolicyKind::kVariableDelta));
  c.group_size = 1;
  ForagingSimulation sim(c, {});  // no prey at all
  sim.StartSearch(0);
  while (sim.state(0) == RobotState::kSearch) sim.Step();
  EXPECT_EQ(sim.state(0), RobotState::kGiveUp);
  EXPECT_NEAR(sim.time_s(), c.robot.search_timeout_s, 2.5 * c.control_step_s);
  EXPECT_DOUBLE_EQ(sim.policy(0).Pl(), 0.033 - 0.005);  // Alg. 2: first failure, fail = 1
}

TEST(Controller, AlwaysOutRobotsLeaveAfterOneSecondOfRest) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  ForagingRunConfig c = ResolveDefaults(Config(PolicyKind::kAlwaysOut));
  ForagingSimulation sim(c, {});
  for (int i = 0; i < 10; ++i) sim.Step();
  for (int i = 0; i < c.group_size; ++i) EXPECT_EQ(sim.state(i), RobotState::kSearch);
}

// arena.resting_robots_in_world: resting robots stay bodies in the nest. They start without
// overlapping (several rings when one does not hold the group), stay enabled and braked, and
// bodies never interpenetrate by more than the contact softness allows.
//
// The crowd (20 robots, half of them leaving through the other half) is also the world test that
// most needs the QuickStep iterations (timing.solverIterations): PLANAR runs here at 3, 5 and 7 as
// well as the default 10 (docs/performance.md, "PLANAR solver iterations: the evidence").
struct CrowdResult {
  double worst_gap_over_touching;  // closest approach of two robots over their touching distance
  bool start_overlaps;
  bool all_enabled_at_start;
  int resting_at_end;
  bool resting_enabled;
};

CrowdResult RunRestingCrowd(RobotKind robot, Fidelity fidelity, int solver_iterations) {
  ForagingRunConfig c = Config(PolicyKind::kVariableDelta, robot);
  c.fidelity = fidelity;
  c.solver_iterations = solver_iterations;
  c.group_size = 20;
  c.arena.resting_robots_in_world = true;
  c = ResolveDefaults(c);
  ForagingSimulation sim(c, {});
  const double min_gap = 2 * c.robot.body_radius_m;
  auto min_distance = [&] {
    double d = 1e9;
    for (int i = 0; i < c.group_size; ++i) {
      for (int j = i + 1; j < c.group_size; ++j) {
        const Pose2 a = sim.world().RobotPose(i), b = sim.world().RobotPose(j);
        d = std::min(d, std::hypot(a.x - b.x, a.y - b.y));
      }
    }
    return d;
  };
  CrowdResult r{};
  r.start_overlaps = min_distance() < min_gap;
  r.all_enabled_at_start = true;
  for (int i = 0; i < c.group_size; ++i) r.all_enabled_at_start &= sim.world().RobotEnabled(i);
  // Half the group goes out at once and comes back through the others.
  for (int i = 0; i < c.group_size; i += 2) sim.StartSearch(i);
  double worst = 1e9;
  for (int t = 0; t < 600; ++t) {
    sim.Step();
    worst = std::min(worst, min_distance());
  }
  // Discs touch at 2 R; the MindS-bot's box (R x 0.8 R, WHEELED) side by side at 1.6 R.
  const double touching =
      robot == RobotKind::kMindSBot && fidelity == Fidelity::kWheeled ? 0.8 * min_gap : min_gap;
  r.worst_gap_over_touching = worst / touching;
  r.resting_enabled = true;
  for (int i = 0; i < c.group_size; ++i) {
    if (sim.state(i) != RobotState::kRest) continue;
    ++r.resting_at_end;
    r.resting_enabled &= sim.world().RobotEnabled(i);
  }
  return r;
}

// The most the bodies may interpenetrate: 5 % of the touching distance.
constexpr double kMinGapOverTouching = 0.95;

class RestingInWorldTest
    : public ::testing::TestWithParam<std::tuple<RobotKind, Fidelity, int>> {
 protected:
  void SetUp() override {
    dolsim::ode::GlobalInit();
    dolsim::ode::ThreadInit();
  }
};

TEST_P(RestingInWorldTest, RestingRobotsAreBodiesThatDoNotOverlap) {
  const auto [robot, fidelity, iterations] = GetParam();
  const CrowdResult r = RunRestingCrowd(robot, fidelity, iterations);
  RecordProperty("worst_gap_over_touching", std::to_string(r.worst_gap_over_touching));
  EXPECT_FALSE(r.start_overlaps) << "start poses overlap";
  EXPECT_TRUE(r.all_enabled_at_start) << "a robot left the world";
  EXPECT_GT(r.worst_gap_over_touching, kMinGapOverTouching) << "bodies interpenetrate";
  EXPECT_GT(r.resting_at_end, 0);
  EXPECT_TRUE(r.resting_enabled);
}

INSTANTIATE_TEST_SUITE_P(
    Kinds, RestingInWorldTest,
    ::testing::Combine(::testing::Values(RobotKind::kSBot, RobotKind::kMindSBot),
                       ::testing::Values(Fidelity::kPlanar, Fidelity::kWheeled),
                       ::testing::Values(ForagingRunConfig{}.solver_iterations)));
// PLANAR at fewer QuickStep iterations than the default: the MindS-bot's crowd holds at 3, 5 and
// 7; the s-bot's from 7 (below, the counts where it does not).
INSTANTIATE_TEST_SUITE_P(
    PlanarSolverIterations, RestingInWorldTest,
    ::testing::Values(std::make_tuple(RobotKind::kMindSBot, Fidelity::kPlanar, 3),
                      std::make_tuple(RobotKind::kMindSBot, Fidelity::kPlanar, 5),
                      std::make_tuple(RobotKind::kMindSBot, Fidelity::kPlanar, 7),
                      std::make_tuple(RobotKind::kSBot, Fidelity::kPlanar, 7)));

// The measured limit of the lever: a PLANAR s-bot crowd at 3 and 5 QuickStep iterations
// interpenetrates by more than the 5 % allowed (7 % at 5, 9 % at 3; 2 % at 10), so neither count
// can be PLANAR's default while resting robots may be bodies in the world. Should this start to
// fail, the contacts changed: redo docs/performance.md's evidence before choosing a count.
TEST(RestingInWorldIterations, ASBotCrowdInterpenetratesAtThreeAndFiveIterations) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  for (const int iterations : {3, 5}) {
    const CrowdResult r = RunRestingCrowd(RobotKind::kSBot, Fidelity::kPlanar, iterations);
    const char* key =
        iterations == 3 ? "worst_gap_over_touching_at_3" : "worst_gap_over_touching_at_5";
    ::testing::Test::RecordProperty(key, std::to_string(r.worst_gap_over_touching));
    EXPECT_LT(r.worst_gap_over_touching, kMinGapOverTouching) << iterations << " iterations";
  }
}

TEST(Controller, RestingRobotsLeaveTheWorldByDefault) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  ForagingRunConfig c = ResolveDefaults(Config(PolicyKind::kVariableDelta));
  ForagingSimulation sim(c, {});
  for (int i = 0; i < c.group_size; ++i) EXPECT_FALSE(sim.world().RobotEnabled(i));
  sim.StartSearch(0);
  EXPECT_TRUE(sim.world().RobotEnabled(0));
}

// arena.spread_rest_points: robots that give up rest inside the nest, not on its edge. A group
// with no prey goes out, times out and comes back; where the robots come to rest is compared with
// the default, in and out of the physics world.
class SpreadRestPointsTest : public ::testing::TestWithParam<bool> {
 protected:
  void SetUp() override {
    dolsim::ode::GlobalInit();
    dolsim::ode::ThreadInit();
  }
};

TEST_P(SpreadRestPointsTest, ReturningRobotsRestInsideTheNest) {
  auto mean_rest_distance = [&](bool spread) {
    ForagingRunConfig c = Config(PolicyKind::kVariableDelta);
    c.group_size = 6;
    c.arena.resting_robots_in_world = GetParam();
    c.arena.spread_rest_points = spread;
    c = ResolveDefaults(c);
    ForagingSimulation sim(c, {});  // no prey: every trip is a failure
    for (int i = 0; i < c.group_size; ++i) sim.StartSearch(i);
    // Each robot gives up after 71.2 s and comes back; stop when all are resting again, before
    // the rest policy (P_l about 0.03 per second) sends many out again.
    std::vector<bool> returned(c.group_size, false);
    std::vector<double> rest_at(c.group_size, 0);
    for (int t = 0; t < 3000; ++t) {
      sim.Step();
      for (int i = 0; i < c.group_size; ++i) {
        if (!returned[i] && sim.state(i) == RobotState::kRest) {
          const Pose2 p = sim.world().RobotPose(i);
          returned[i] = true;
          rest_at[i] = std::hypot(p.x, p.y);
        }
      }
    }
    double sum = 0;
    for (int i = 0; i < c.group_size; ++i) {
      EXPECT_TRUE(returned[i]) << "robot " << i << " never came back";
      EXPECT_LT(rest_at[i], 1.1 * c.arena.nest_radius_m) << "robot " << i << " rests outside";
      sum += rest_at[i];
    }
    return sum / c.group_size / c.arena.nest_radius_m;
  };
  const double edge = mean_rest_distance(false), spread = mean_rest_distance(true);
  EXPECT_GT(edge, 0.85) << "the default rests on the nest's edge";
  // Uniform by area over the disk the mean is 2/3 N_T; robots stopped by a body stop earlier.
  EXPECT_LT(spread, 0.8);
}

INSTANTIATE_TEST_SUITE_P(InAndOutOfTheWorld, SpreadRestPointsTest, ::testing::Bool());

constexpr double kPi = 3.14159265358979323846;

// Two s-bots side by side or one behind the other, robot 0 searching, robot 1 resting as a body.
std::unique_ptr<ForagingSimulation> TwoBodies(ForagingRunConfig c, double bearing_from_heading) {
  c.group_size = 2;
  c.arena.resting_robots_in_world = true;
  c.robot.range_noise_sd_m = 0;
  c = ResolveDefaults(c);
  auto sim = std::make_unique<ForagingSimulation>(c, std::vector<PreyAppearance>{});
  sim->StartSearch(0);
  const double d = 2 * c.robot.body_radius_m + 0.01;  // 1 cm edge to edge, inside the IR range
  sim->world().PlaceRobot(0, 0.6, 0, 0);
  sim->world().PlaceRobot(1, 0.6 + d * std::cos(bearing_from_heading),
                          d * std::sin(bearing_from_heading), 0);
  return sim;
}

// robot.proximity_back_half_angle_rad: a body at the side is "back" by default (every bearing
// outside the front +-90 deg) and neither front nor back with a +-45 deg back sector; a body
// straight behind is "back" either way.
TEST(Controller, BackSectorDecidesWhatIsBehind) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  const double side = 1.75, behind = 3.0;  // rad from the heading: 80 and 8 deg from the rear
  for (const double half : {0.0, 0.785}) {
    ForagingRunConfig c = Config(PolicyKind::kVariableDelta);
    c.robot.proximity_back_half_angle_rad = half;
    const Percept p = TwoBodies(c, side)->Sense(0);
    EXPECT_FALSE(p.object_front) << half;
    EXPECT_EQ(p.object_back, half == 0.0) << half;
    EXPECT_TRUE(TwoBodies(c, behind)->Sense(0).object_back) << half;
  }
}

// robot.avoid_back_turn_rad: the forward move away from a body behind is straight by default and
// an arc that turns the robot otherwise.
TEST(Controller, BackAvoidanceArcTurnsTheRobot) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  for (const double turn : {0.0, 1.0}) {
    ForagingRunConfig c = Config(PolicyKind::kVariableDelta);
    c.robot.avoid_back_turn_rad = turn;
    auto sim = TwoBodies(c, kPi);
    const double before = sim->world().RobotPose(0).heading;
    const int ticks = static_cast<int>(std::lround(c.robot.avoid_backoff_s / c.control_step_s));
    for (int t = 0; t < ticks; ++t) sim->Step();
    const double turned = std::abs(std::remainder(sim->world().RobotPose(0).heading - before, 2 * kPi));
    if (turn == 0) {
      EXPECT_LT(turned, 0.1);
    } else {
      // Asked for 0.5-1 rad; the outer wheel capped at the top speed makes it 0.38-0.63 rad.
      EXPECT_GT(turned, 0.3);
    }
  }
}

// robot.back_bumper_in_search: the MindS-bot's back bumper shares the front light sensor's input
// and is read only where the robot moves backward (Sec. 3.1.3). With it false, a body pressed
// against a searching robot's back is not object_back; once the robot gives up and backs towards
// the nest, the same body is. With it true (Table 4.3), the searching robot feels it too.
TEST(Controller, MindSBotBackBumperInSearchOrOnlyWhenBackingHome) {
  dolsim::ode::GlobalInit();
  dolsim::ode::ThreadInit();
  for (const bool in_search : {true, false}) {
    ForagingRunConfig c = Config(PolicyKind::kVariableDelta, RobotKind::kMindSBot);
    c.robot.back_bumper_in_search = in_search;
    c.robot.scan_rate_per_s = 0;
    c.robot.search_timeout_s = 1.0;
    c.policy.variable_delta.p_init = 0.0015;  // robot 1 stays at rest
    auto sim = TwoBodies(c, kPi);
    // Robot 1 pressed 2 mm into robot 0's back: the first physics step records the contact.
    sim->world().PlaceRobot(1, 0.6 - (2 * c.robot.body_radius_m - 0.002), 0, 0);
    sim->Step();
    ASSERT_EQ(sim->state(0), RobotState::kSearch);
    EXPECT_EQ(sim->Sense(0).object_back, in_search);
    bool backing_bumped = false;
    for (int t = 0; t < 100 && !backing_bumped; ++t) {
      sim->Step();
      if (sim->state(0) == RobotState::kGiveUp) backing_bumped = sim->Sense(0).object_back;
    }
    EXPECT_TRUE(backing_bumped) << in_search;
  }
}

}  // namespace
}  // namespace dolsim::foraging

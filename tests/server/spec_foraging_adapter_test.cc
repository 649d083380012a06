// ToForagingRunConfig (server/spec/foraging_adapter.cc): defaults, factor values and seeds from
// the plan, and every override applied to the engine field of the same name.
#include "dolsim/spec/foraging_adapter.h"

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"

namespace dolsim::spec {
namespace {

namespace fc = dolsim::foraging;
using ::testing::ElementsAre;

// The number of members of an aggregate: the most initializers T{...} accepts. Lets the tests
// notice a field added to an engine config struct that spec.proto and the adapter do not carry.
struct AnyField {
  template <typename T>
  operator T() const {
    return T{};
  }
};
template <typename T, typename... A>
constexpr size_t CountFields() {
  if constexpr (requires { T{A{}..., AnyField{}}; }) {
    return CountFields<T, A..., AnyField>();
  } else {
    return sizeof...(A);
  }
}

v1::ExperimentSpec ValidSpec(const std::string& json) {
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status();
  if (!spec.ok()) return {};
  const absl::Status valid = ValidateSpec(*spec);
  EXPECT_TRUE(valid.ok()) << valid;
  return *spec;
}

TEST(ForagingAdapterTest, EngineStructsHaveNoFieldTheSpecLacks) {
  // If one of these fails, a field was added to foraging_config.h: add it to the overrides
  // message in proto/dolsim/v1/spec.proto (with its range in server/spec/validate.cc), apply it
  // in server/spec/foraging_adapter.cc, and list it in the tables below.
  EXPECT_EQ(CountFields<fc::RobotModel>(), 1 + v1::RobotOverrides::descriptor()->field_count())
      << "RobotModel = kind + RobotOverrides";
  // scaleArenaWithGroup is the adapter's: the engine gets the scaled lengths (ToArenaParams).
  EXPECT_EQ(CountFields<fc::ArenaParams>() + 1, v1::ArenaOverrides::descriptor()->field_count());
  EXPECT_EQ(CountFields<fc::VariableDeltaParams>(),
            v1::VariableDeltaOverrides::descriptor()->field_count());
  EXPECT_EQ(CountFields<fc::FixedDeltaParams>(),
            v1::FixedDeltaOverrides::descriptor()->field_count());
  EXPECT_EQ(CountFields<fc::AllianceParams>(), v1::AllianceOverrides::descriptor()->field_count());
  EXPECT_EQ(CountFields<fc::LiParams>(), v1::LiOverrides::descriptor()->field_count());
  EXPECT_EQ(CountFields<fc::PolicyParams>(), 1 + v1::PolicyOverrides::descriptor()->field_count());
  EXPECT_EQ(CountFields<fc::ClassThresholds>(), v1::ClassThresholds::descriptor()->field_count());
  EXPECT_EQ(CountFields<fc::DensityChange>(), v1::DensityChange::descriptor()->field_count());
  // robot, fidelity, arena, policy, thresholds, group_size, speed_factors, density,
  // density_changes, duration_s, control_step_s, physics_step_s, solver_iterations,
  // instance_seed, run_seed.
  EXPECT_EQ(CountFields<fc::ForagingRunConfig>(), 15u);
}

TEST(ForagingAdapterTest, DefaultsFactorsAndSeeds) {
  const v1::ExperimentSpec spec = ValidSpec(R"({"seed": 5, "instances": 2, "foraging": {
      "robot": "MINDSBOT", "physics": "WHEELED", "groupSizes": [6], "densities": [0.005],
      "densityChanges": [{"atS": 3600, "density": 0.02}, {"atS": 5000, "density": 0.01}],
      "policies": ["ALLIANCE"], "durationS": 7200}})");
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  ASSERT_EQ(runs.size(), 2u);
  const fc::ForagingRunConfig c = ToForagingRunConfig(spec, runs[1]);

  const fc::RobotModel mindsbot = fc::DefaultRobotModel(fc::RobotKind::kMindSBot);
  EXPECT_EQ(c.robot.kind, fc::RobotKind::kMindSBot);
  EXPECT_EQ(c.robot.search_timeout_s, mindsbot.search_timeout_s);
  EXPECT_EQ(c.robot.max_speed_mps, mindsbot.max_speed_mps);
  EXPECT_EQ(c.robot.obstacles_by_contact, mindsbot.obstacles_by_contact);
  EXPECT_EQ(c.fidelity, fc::Fidelity::kWheeled);
  EXPECT_EQ(c.policy.kind, fc::PolicyKind::kAlliance);

  const fc::ForagingRunConfig d;
  EXPECT_EQ(c.arena.radius_m, d.arena.radius_m);
  EXPECT_EQ(c.policy.variable_delta.p_init, d.policy.variable_delta.p_init);
  EXPECT_EQ(c.policy.alliance.min_delay_s, d.policy.alliance.min_delay_s);
  EXPECT_EQ(c.policy.li.factor_minus_max, d.policy.li.factor_minus_max);
  EXPECT_EQ(c.thresholds.forager_pl, d.thresholds.forager_pl);
  EXPECT_EQ(c.control_step_s, d.control_step_s);
  EXPECT_EQ(c.physics_step_s, d.physics_step_s);  // engine picks the fidelity's default
  EXPECT_EQ(c.solver_iterations, d.solver_iterations);

  EXPECT_EQ(c.group_size, 6);
  EXPECT_TRUE(c.speed_factors.empty());
  EXPECT_EQ(c.density, 0.005);
  ASSERT_EQ(c.density_changes.size(), 2u);
  EXPECT_EQ(c.density_changes[0].at_s, 3600);
  EXPECT_EQ(c.density_changes[0].density, 0.02);
  EXPECT_EQ(c.density_changes[1].at_s, 5000);
  EXPECT_EQ(c.density_changes[1].density, 0.01);
  EXPECT_EQ(c.duration_s, 7200);
  EXPECT_EQ(c.instance_seed, runs[1].instance_seed);
  EXPECT_EQ(c.run_seed, runs[1].run_seed);
}

TEST(ForagingAdapterTest, PolicyAndPhysicsMapping) {
  EXPECT_EQ(ToPolicyKind(v1::VARIABLE_DELTA), fc::PolicyKind::kVariableDelta);
  EXPECT_EQ(ToPolicyKind(v1::FIXED_DELTA), fc::PolicyKind::kFixedDelta);
  EXPECT_EQ(ToPolicyKind(v1::ALLIANCE), fc::PolicyKind::kAlliance);
  EXPECT_EQ(ToPolicyKind(v1::LI), fc::PolicyKind::kLi);
  EXPECT_EQ(ToPolicyKind(v1::ALWAYS_OUT), fc::PolicyKind::kAlwaysOut);
  EXPECT_EQ(ToRobotKind(v1::SBOT), fc::RobotKind::kSBot);
  EXPECT_EQ(ToRobotKind(v1::MINDSBOT), fc::RobotKind::kMindSBot);
  EXPECT_EQ(ToFidelity(v1::PHYSICS_UNSPECIFIED), fc::Fidelity::kPlanar);
  EXPECT_EQ(ToFidelity(v1::PLANAR), fc::Fidelity::kPlanar);
  EXPECT_EQ(ToFidelity(v1::WHEELED), fc::Fidelity::kWheeled);
  EXPECT_EQ(ToWheeledDrive(v1::DRIVEN_CONTACTS), fc::WheeledDrive::kDrivenContacts);
  EXPECT_EQ(ToWheeledDrive(v1::HINGED_WHEELS), fc::WheeledDrive::kHingedWheels);
}

TEST(ForagingAdapterTest, SpeedFactorsComeFromThePlan) {
  const v1::ExperimentSpec spec = ValidSpec(R"({"instances": 1, "foraging": {
      "robot": "SBOT", "groupSizes": [4], "speedFactorPool": [0.5, 0.7, 0.9, 1.1, 1.3, 1.5],
      "densities": [0.01], "policies": ["VARIABLE_DELTA"], "durationS": 2400}})");
  const std::vector<RunPlan> runs = ExpandRuns(spec);
  ASSERT_EQ(runs.size(), 15u);
  EXPECT_THAT(ToForagingRunConfig(spec, runs[14]).speed_factors, ElementsAre(0.9, 1.1, 1.3, 1.5));
  EXPECT_EQ(ToForagingRunConfig(spec, runs[14]).group_size, 4);
}

// Engine members by the proto field name that overrides them.
template <typename S>
struct Member {
  std::string_view field;
  double S::*member;
};
const Member<fc::RobotModel> kRobotMembers[] = {
    {"body_radius_m", &fc::RobotModel::body_radius_m},
    {"body_height_m", &fc::RobotModel::body_height_m},
    {"body_mass_kg", &fc::RobotModel::body_mass_kg},
    {"max_speed_mps", &fc::RobotModel::max_speed_mps},
    {"wheel_base_m", &fc::RobotModel::wheel_base_m},
    {"wheel_radius_m", &fc::RobotModel::wheel_radius_m},
    {"motor_force_n", &fc::RobotModel::motor_force_n},
    {"prey_sense_range_m", &fc::RobotModel::prey_sense_range_m},
    {"prey_sense_half_angle_rad", &fc::RobotModel::prey_sense_half_angle_rad},
    {"proximity_range_m", &fc::RobotModel::proximity_range_m},
    {"proximity_front_half_angle_rad", &fc::RobotModel::proximity_front_half_angle_rad},
    {"proximity_back_half_angle_rad", &fc::RobotModel::proximity_back_half_angle_rad},
    {"grip_distance_m", &fc::RobotModel::grip_distance_m},
    {"grip_half_angle_rad", &fc::RobotModel::grip_half_angle_rad},
    {"gripper_delay_s", &fc::RobotModel::gripper_delay_s},
    {"deposit_time_s", &fc::RobotModel::deposit_time_s},
    {"search_timeout_s", &fc::RobotModel::search_timeout_s},
    {"scan_rate_per_s", &fc::RobotModel::scan_rate_per_s},
    {"turn_speed_fraction", &fc::RobotModel::turn_speed_fraction},
    {"avoid_backoff_s", &fc::RobotModel::avoid_backoff_s},
    {"avoid_turn_min_rad", &fc::RobotModel::avoid_turn_min_rad},
    {"avoid_turn_max_rad", &fc::RobotModel::avoid_turn_max_rad},
    {"avoid_back_turn_rad", &fc::RobotModel::avoid_back_turn_rad},
    {"wheel_noise_rel_sd", &fc::RobotModel::wheel_noise_rel_sd},
    {"range_noise_sd_m", &fc::RobotModel::range_noise_sd_m},
    {"bearing_noise_sd_rad", &fc::RobotModel::bearing_noise_sd_rad},
    {"light_noise_rel_sd", &fc::RobotModel::light_noise_rel_sd}};
const Member<fc::ArenaParams> kArenaMembers[] = {
    {"radius_m", &fc::ArenaParams::radius_m},
    {"nest_radius_m", &fc::ArenaParams::nest_radius_m},
    {"prey_min_r_m", &fc::ArenaParams::prey_min_r_m},
    {"prey_max_r_m", &fc::ArenaParams::prey_max_r_m},
    {"prey_radius_m", &fc::ArenaParams::prey_radius_m},
    {"prey_height_m", &fc::ArenaParams::prey_height_m},
    {"prey_mass_kg", &fc::ArenaParams::prey_mass_kg},
    {"prey_friction_mu", &fc::ArenaParams::prey_friction_mu},
    {"wall_friction_mu", &fc::ArenaParams::wall_friction_mu},
    {"robot_friction_mu", &fc::ArenaParams::robot_friction_mu}};
const Member<fc::VariableDeltaParams> kVariableDeltaMembers[] = {
    {"delta", &fc::VariableDeltaParams::delta},
    {"p_min", &fc::VariableDeltaParams::p_min},
    {"p_max", &fc::VariableDeltaParams::p_max},
    {"p_init", &fc::VariableDeltaParams::p_init}};
const Member<fc::FixedDeltaParams> kFixedDeltaMembers[] = {
    {"delta_plus", &fc::FixedDeltaParams::delta_plus},
    {"delta_minus", &fc::FixedDeltaParams::delta_minus},
    {"p_min", &fc::FixedDeltaParams::p_min},
    {"p_max", &fc::FixedDeltaParams::p_max},
    {"p_init", &fc::FixedDeltaParams::p_init}};
const Member<fc::AllianceParams> kAllianceMembers[] = {
    {"theta", &fc::AllianceParams::theta},
    {"m0_fraction", &fc::AllianceParams::m0_fraction},
    {"t_max_s", &fc::AllianceParams::t_max_s},
    {"min_delay_s", &fc::AllianceParams::min_delay_s},
    {"max_delay_s", &fc::AllianceParams::max_delay_s},
    {"low_s", &fc::AllianceParams::low_s},
    {"high_s", &fc::AllianceParams::high_s}};
const Member<fc::LiParams> kLiMembers[] = {
    {"t_init_s", &fc::LiParams::t_init_s},
    {"t_min_s", &fc::LiParams::t_min_s},
    {"t_max_s", &fc::LiParams::t_max_s},
    {"e", &fc::LiParams::e},
    {"f", &fc::LiParams::f},
    {"u", &fc::LiParams::u},
    {"v", &fc::LiParams::v},
    {"offset_plus_init", &fc::LiParams::offset_plus_init},
    {"offset_plus_min", &fc::LiParams::offset_plus_min},
    {"offset_plus_max", &fc::LiParams::offset_plus_max},
    {"offset_minus_init", &fc::LiParams::offset_minus_init},
    {"offset_minus_min", &fc::LiParams::offset_minus_min},
    {"offset_minus_max", &fc::LiParams::offset_minus_max},
    {"factor_plus_init", &fc::LiParams::factor_plus_init},
    {"factor_plus_min", &fc::LiParams::factor_plus_min},
    {"factor_plus_max", &fc::LiParams::factor_plus_max},
    {"factor_minus_init", &fc::LiParams::factor_minus_init},
    {"factor_minus_min", &fc::LiParams::factor_minus_min},
    {"factor_minus_max", &fc::LiParams::factor_minus_max}};
const Member<fc::ClassThresholds> kThresholdMembers[] = {
    {"forager_pl", &fc::ClassThresholds::forager_pl},
    {"loafer_pl", &fc::ClassThresholds::loafer_pl},
    {"forager_tl_s", &fc::ClassThresholds::forager_tl_s},
    {"loafer_tl_s", &fc::ClassThresholds::loafer_tl_s},
    {"most_active_max_s", &fc::ClassThresholds::most_active_max_s},
    {"alliance_most_active_min_s", &fc::ClassThresholds::alliance_most_active_min_s},
    {"alliance_most_active_max_s", &fc::ClassThresholds::alliance_most_active_max_s}};
const Member<fc::ForagingRunConfig> kTimingMembers[] = {
    {"control_step_s", &fc::ForagingRunConfig::control_step_s},
    {"physics_step_s", &fc::ForagingRunConfig::physics_step_s}};

// A value no default has: 1000 + a running number.
double Marker(int n) { return 1000.0 + n; }

// Sets every double field of `overrides` to Marker(next++), in field order.
void SetEveryDouble(google::protobuf::Message& overrides, int& next) {
  const google::protobuf::Descriptor& type = *overrides.GetDescriptor();
  for (int i = 0; i < type.field_count(); ++i) {
    const google::protobuf::FieldDescriptor& field = *type.field(i);
    if (field.cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE) {
      overrides.GetReflection()->SetDouble(&overrides, &field, Marker(next++));
    }
  }
}

// Each double field of `overrides` arrived in the engine member of the same name.
template <typename S, size_t N>
void ExpectApplied(const google::protobuf::Message& overrides, const Member<S> (&members)[N],
                   const S& engine) {
  const google::protobuf::Descriptor& type = *overrides.GetDescriptor();
  size_t doubles = 0;
  for (int i = 0; i < type.field_count(); ++i) {
    const google::protobuf::FieldDescriptor& field = *type.field(i);
    if (field.cpp_type() != google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE) continue;
    ++doubles;
    const Member<S>* m = nullptr;
    for (const Member<S>& candidate : members) {
      if (candidate.field == field.name()) m = &candidate;
    }
    ASSERT_NE(m, nullptr) << field.full_name() << " has no entry in the test's member table";
    EXPECT_EQ(engine.*(m->member), overrides.GetReflection()->GetDouble(overrides, &field))
        << field.full_name() << " was not applied";
  }
  EXPECT_EQ(doubles, N) << type.full_name();
}

TEST(ForagingAdapterTest, AppliesEveryOverride) {
  v1::ExperimentSpec spec = ValidSpec(R"({"instances": 1, "foraging": {
      "robot": "SBOT", "groupSizes": [2], "densities": [0.01], "policies": ["LI"],
      "durationS": 100}})");
  const RunPlan plan = ExpandRuns(spec)[0];
  v1::ForagingSpec& f = *spec.mutable_foraging();
  int next = 0;
  SetEveryDouble(*f.mutable_robot_overrides(), next);
  f.mutable_robot_overrides()->set_obstacles_by_contact(true);
  f.mutable_robot_overrides()->set_back_bumper_in_search(false);  // the default is true
  f.mutable_robot_overrides()->set_wheeled_drive(v1::HINGED_WHEELS);
  f.mutable_arena_overrides()->set_resting_robots_in_world(true);
  f.mutable_arena_overrides()->set_spread_rest_points(true);
  SetEveryDouble(*f.mutable_arena_overrides(), next);
  SetEveryDouble(*f.mutable_policy_overrides()->mutable_variable_delta(), next);
  SetEveryDouble(*f.mutable_policy_overrides()->mutable_fixed_delta(), next);
  SetEveryDouble(*f.mutable_policy_overrides()->mutable_alliance(), next);
  SetEveryDouble(*f.mutable_policy_overrides()->mutable_li(), next);
  SetEveryDouble(*f.mutable_class_thresholds(), next);
  SetEveryDouble(*f.mutable_timing(), next);
  f.mutable_timing()->set_solver_iterations(37);
  // Not a valid spec any more (the markers are out of range): the adapter copies regardless.

  const fc::ForagingRunConfig c = ToForagingRunConfig(spec, plan);
  ExpectApplied(f.robot_overrides(), kRobotMembers, c.robot);
  EXPECT_TRUE(c.robot.obstacles_by_contact);
  EXPECT_FALSE(c.robot.back_bumper_in_search);
  EXPECT_EQ(c.robot.wheeled_drive, fc::WheeledDrive::kHingedWheels);
  EXPECT_TRUE(c.arena.resting_robots_in_world);
  EXPECT_TRUE(c.arena.spread_rest_points);
  EXPECT_EQ(c.robot.kind, fc::RobotKind::kSBot);
  ExpectApplied(f.arena_overrides(), kArenaMembers, c.arena);
  ExpectApplied(f.policy_overrides().variable_delta(), kVariableDeltaMembers,
                c.policy.variable_delta);
  ExpectApplied(f.policy_overrides().fixed_delta(), kFixedDeltaMembers, c.policy.fixed_delta);
  ExpectApplied(f.policy_overrides().alliance(), kAllianceMembers, c.policy.alliance);
  ExpectApplied(f.policy_overrides().li(), kLiMembers, c.policy.li);
  ExpectApplied(f.class_thresholds(), kThresholdMembers, c.thresholds);
  ExpectApplied(f.timing(), kTimingMembers, c);
  EXPECT_EQ(c.solver_iterations, 37);
  EXPECT_EQ(c.policy.kind, fc::PolicyKind::kLi);
  EXPECT_EQ(next, 27 + 10 + 4 + 5 + 7 + 19 + 7 + 2);
}

TEST(ForagingAdapterTest, ScaleArenaWithGroupScalesTheLayoutBySqrtOfGOver8) {
  const auto arena = [](int g, bool scale) {
    const v1::ExperimentSpec spec = ValidSpec(absl::StrCat(
        R"({"instances": 1, "foraging": {"robot": "SBOT", "groupSizes": [)", g,
        R"(], "densities": [0.01], "policies": ["ALWAYS_OUT"], "durationS": 100,
        "arenaOverrides": {"radiusM": 1.5, "preyMaxRM": 1.3, "scaleArenaWithGroup": )",
        scale ? "true" : "false", "}}}"));
    return ToForagingRunConfig(spec, ExpandRuns(spec)[0]).arena;
  };
  // Up to 8 robots, and without the option, the arena is the spec's, bit for bit.
  for (int g : {1, 4, 8}) {
    EXPECT_EQ(arena(g, true).radius_m, 1.5) << g;
    EXPECT_EQ(arena(g, true).nest_radius_m, 0.30) << g;
  }
  EXPECT_EQ(arena(20, false).radius_m, 1.5);
  // 200 robots: lengths x sqrt(200 / 8) = 5, so every area is 25 times the 8-robot one.
  const fc::ArenaParams big = arena(200, true);
  EXPECT_DOUBLE_EQ(big.radius_m, 7.5);
  EXPECT_DOUBLE_EQ(big.nest_radius_m, 1.5);
  EXPECT_DOUBLE_EQ(big.prey_min_r_m, 2.5);
  EXPECT_DOUBLE_EQ(big.prey_max_r_m, 6.5);
  EXPECT_EQ(big.prey_radius_m, 0.03);  // bodies keep their size
  // Robots per area of the nest and of the foraging area equal those of 8 robots.
  const fc::ArenaParams ref = arena(8, true), g32 = arena(32, true);
  const auto area = [](double r) { return r * r; };
  EXPECT_DOUBLE_EQ(32 / area(g32.nest_radius_m), 8 / area(ref.nest_radius_m));
  EXPECT_DOUBLE_EQ(32 / (area(g32.radius_m) - area(g32.nest_radius_m)),
                   8 / (area(ref.radius_m) - area(ref.nest_radius_m)));
  EXPECT_DOUBLE_EQ(32 / (area(g32.prey_max_r_m) - area(g32.prey_min_r_m)),
                   8 / (area(ref.prey_max_r_m) - area(ref.prey_min_r_m)));
}

TEST(ForagingAdapterTest, AllianceTaskTime) {
  const auto task_time = [](const char* overrides) {
    const v1::ExperimentSpec spec = ValidSpec(std::string(R"({"instances": 1, "foraging": {
        "robot": "MINDSBOT", "groupSizes": [2], "densities": [0.01], "policies": ["ALLIANCE"],
        "durationS": 100, "policyOverrides": {"alliance": {)") + overrides + "}}}}");
    return ToForagingRunConfig(spec, ExpandRuns(spec)[0]).policy.alliance.task_time;
  };
  EXPECT_EQ(task_time(""), fc::AllianceTaskTime::kSearchTime);  // Alg. 3, the default
  EXPECT_EQ(task_time(R"("taskTime": "SEARCH_TIME")"), fc::AllianceTaskTime::kSearchTime);
  EXPECT_EQ(task_time(R"("taskTime": "TRIP_TIME")"), fc::AllianceTaskTime::kTripTime);
}

TEST(ForagingAdapterTest, WheeledDrive) {
  const auto drive = [](const char* robot, const char* overrides) {
    const v1::ExperimentSpec spec = ValidSpec(std::string(R"({"instances": 1, "foraging": {
        "robot": ")") + robot + R"(", "physics": "WHEELED", "groupSizes": [2],
        "densities": [0.01], "policies": ["ALWAYS_OUT"], "durationS": 100,
        "robotOverrides": {)" + overrides + "}}}");
    return ToForagingRunConfig(spec, ExpandRuns(spec)[0]).robot.wheeled_drive;
  };
  // The defaults since issue 14: the s-bot on driven contacts, the MindS-bot on hinged wheels.
  EXPECT_EQ(drive("SBOT", ""), fc::WheeledDrive::kDrivenContacts);
  EXPECT_EQ(drive("MINDSBOT", ""), fc::WheeledDrive::kHingedWheels);
  EXPECT_EQ(drive("MINDSBOT", R"("wheeledDrive": "WHEELED_DRIVE_UNSPECIFIED")"),
            fc::WheeledDrive::kHingedWheels);
  EXPECT_EQ(drive("SBOT", R"("wheeledDrive": "HINGED_WHEELS")"), fc::WheeledDrive::kHingedWheels);
  EXPECT_EQ(drive("MINDSBOT", R"("wheeledDrive": "DRIVEN_CONTACTS")"),
            fc::WheeledDrive::kDrivenContacts);
}

TEST(ForagingAdapterTest, UnsetOverridesKeepTheModelDefaults) {
  const v1::ExperimentSpec spec = ValidSpec(R"({"instances": 1, "foraging": {
      "robot": "MINDSBOT", "groupSizes": [2], "densities": [0.01], "policies": ["VARIABLE_DELTA"],
      "durationS": 100, "robotOverrides": {"searchTimeoutS": 100, "obstaclesByContact": false},
      "policyOverrides": {"variableDelta": {"pInit": 0.04}}}})");
  const fc::ForagingRunConfig c = ToForagingRunConfig(spec, ExpandRuns(spec)[0]);
  const fc::RobotModel mindsbot = fc::DefaultRobotModel(fc::RobotKind::kMindSBot);
  EXPECT_EQ(c.robot.search_timeout_s, 100);
  EXPECT_FALSE(c.robot.obstacles_by_contact);  // an override to false is still an override
  EXPECT_EQ(c.robot.max_speed_mps, mindsbot.max_speed_mps);
  EXPECT_EQ(c.robot.scan_rate_per_s, mindsbot.scan_rate_per_s);
  EXPECT_EQ(c.policy.variable_delta.p_init, 0.04);
  EXPECT_EQ(c.policy.variable_delta.p_min, fc::VariableDeltaParams{}.p_min);
}

}  // namespace
}  // namespace dolsim::spec

// The prey-retrieval task's model (Ch. 4-5): the validation of a spec's `foraging` part and its
// expansion into runs over group sizes, speed groups, densities and policies (run_plan.h has the
// order and the seeds). No engine run, no storage: dolsim_task_foraging_model.
#include "foraging/foraging_model.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "dolsim/core/random.h"
#include "dolsim/foraging/arena_geometry.h"
#include "dolsim/foraging/foraging_config.h"
#include "dolsim/spec/checks.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/params.h"
#include "dolsim/spec/plan.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"

namespace dolsim::tasks {
namespace {

using dolsim::v1::ForagingSpec;
using google::protobuf::Message;
using spec::AllowedNames;
using spec::CheckEnum;
using spec::CheckNoDuplicates;
using spec::CheckOrdered;
using spec::CheckOverrideRanges;
using spec::CheckRange;
using spec::Effective;
using spec::Errors;
using spec::FormatNumber;
using spec::Index;
using spec::kMaxDurationS;
using spec::kMaxGroupSize;
using spec::kMaxRuns;
using spec::kMaxSpeedFactorPool;
using spec::OverridesInRange;
using spec::Range;
using spec::ToArenaParams;
using spec::ToFidelity;
using spec::ToRobotKind;
using spec::ToRobotModel;
using spec::ZeroValue;

// ---- Validation. ----

// C(n, k) as a double (exact for the sizes allowed here).
double Binomial(int n, int k) {
  double c = 1;
  for (int i = 1; i <= k; ++i) c = c * (n - k + i) / i;
  return std::round(c);
}

void ValidatePolicyOverrides(Errors& errors, const ForagingSpec& f,
                             const dolsim::foraging::RobotModel* robot) {
  const std::string base = "foraging.policyOverrides";
  const dolsim::v1::PolicyOverrides& o = f.policy_overrides();
  const auto listed = [&f](dolsim::v1::RestPolicy p) {
    for (int v : f.policies()) {
      if (v == p) return true;
    }
    return false;
  };
  const dolsim::foraging::PolicyParams defaults;
  // Overrides of a policy the experiment does not run would change nothing: refused, as a sign
  // of a mistake (issue 13, item 5), naming the policies run. An empty object is no override.
  const auto not_run = [&](const google::protobuf::Message& overrides, dolsim::v1::RestPolicy p,
                           const std::string& path) {
    if (listed(p) || overrides.ByteSizeLong() == 0) return;
    std::vector<std::string> run;
    for (int v : f.policies()) {
      run.push_back(dolsim::v1::RestPolicy_IsValid(v) ? dolsim::v1::RestPolicy_Name(
                                                            static_cast<dolsim::v1::RestPolicy>(v))
                                                      : std::to_string(v));
    }
    errors.Add(absl::StrCat(path, ": overrides ", dolsim::v1::RestPolicy_Name(p),
                            ", which the experiment does not run (foraging.policies: ",
                            run.empty() ? std::string("none") : absl::StrJoin(run, ", "), ")"));
  };

  const std::string vd_path = base + ".variableDelta";
  size_t before = errors.size();
  CheckOverrideRanges(errors, o.variable_delta(), vd_path);
  if (errors.size() == before) not_run(o.variable_delta(), dolsim::v1::VARIABLE_DELTA, vd_path);
  if (errors.size() == before && listed(dolsim::v1::VARIABLE_DELTA)) {
    const auto& v = o.variable_delta();
    const auto& d = defaults.variable_delta;
    CheckOrdered(errors, vd_path,
                 {DOLSIM_EFFECTIVE(v, d, p_min), DOLSIM_EFFECTIVE(v, d, p_init),
                  DOLSIM_EFFECTIVE(v, d, p_max)});
  }

  const std::string fd_path = base + ".fixedDelta";
  before = errors.size();
  CheckOverrideRanges(errors, o.fixed_delta(), fd_path);
  if (errors.size() == before) not_run(o.fixed_delta(), dolsim::v1::FIXED_DELTA, fd_path);
  if (errors.size() == before && listed(dolsim::v1::FIXED_DELTA)) {
    const auto& v = o.fixed_delta();
    const auto& d = defaults.fixed_delta;
    CheckOrdered(errors, fd_path,
                 {DOLSIM_EFFECTIVE(v, d, p_min), DOLSIM_EFFECTIVE(v, d, p_init),
                  DOLSIM_EFFECTIVE(v, d, p_max)});
  }

  const std::string al_path = base + ".alliance";
  before = errors.size();
  CheckOverrideRanges(errors, o.alliance(), al_path);
  if (errors.size() == before) not_run(o.alliance(), dolsim::v1::ALLIANCE, al_path);
  if (errors.size() == before && listed(dolsim::v1::ALLIANCE) && robot != nullptr) {
    // Eq. 5.4-5.5: scale_factor = (max_delay - min_delay) / (high - low); max_delay 0 = T_L,
    // low < 0 = min_delay, high < 0 = max_delay.
    const auto& v = o.alliance();
    const auto& d = defaults.alliance;
    // min_delay 0 is the robot's measured value (the engine's ResolveDefaults): a max_delay or
    // high below it reached the engine's assertion high > low (found by fuzz_engine).
    Effective min_delay = DOLSIM_EFFECTIVE(v, d, min_delay_s);
    if (min_delay.value <= 0) {
      min_delay.value = dolsim::foraging::DefaultAllianceMinDelayS(robot->kind);
      min_delay.name += " (= the robot model's)";
    }
    Effective max_delay = DOLSIM_EFFECTIVE(v, d, max_delay_s);
    if (max_delay.value <= 0) {
      max_delay.value = robot->search_timeout_s;
      max_delay.name += " (= searchTimeoutS)";
    }
    Effective low = DOLSIM_EFFECTIVE(v, d, low_s);
    if (low.value < 0) {
      low.value = min_delay.value;
      low.name += " (= minDelayS)";
    }
    Effective high = DOLSIM_EFFECTIVE(v, d, high_s);
    if (high.value < 0) {
      high.value = max_delay.value;
      high.name += " (= maxDelayS)";
    }
    CheckOrdered(errors, al_path, {min_delay, max_delay});
    CheckOrdered(errors, al_path, {low, high}, /*strict=*/true);
  }

  const std::string li_path = base + ".li";
  before = errors.size();
  CheckOverrideRanges(errors, o.li(), li_path);
  if (errors.size() == before) not_run(o.li(), dolsim::v1::LI, li_path);
  if (errors.size() == before && listed(dolsim::v1::LI)) {
    const auto& v = o.li();
    const auto& d = defaults.li;
    CheckOrdered(errors, li_path,
                 {DOLSIM_EFFECTIVE(v, d, t_min_s), DOLSIM_EFFECTIVE(v, d, t_init_s),
                  DOLSIM_EFFECTIVE(v, d, t_max_s)});
    CheckOrdered(errors, li_path,
                 {DOLSIM_EFFECTIVE(v, d, offset_plus_min), DOLSIM_EFFECTIVE(v, d, offset_plus_init),
                  DOLSIM_EFFECTIVE(v, d, offset_plus_max)});
    CheckOrdered(errors, li_path,
                 {DOLSIM_EFFECTIVE(v, d, offset_minus_min),
                  DOLSIM_EFFECTIVE(v, d, offset_minus_init),
                  DOLSIM_EFFECTIVE(v, d, offset_minus_max)});
    CheckOrdered(errors, li_path,
                 {DOLSIM_EFFECTIVE(v, d, factor_plus_min), DOLSIM_EFFECTIVE(v, d, factor_plus_init),
                  DOLSIM_EFFECTIVE(v, d, factor_plus_max)});
    CheckOrdered(errors, li_path,
                 {DOLSIM_EFFECTIVE(v, d, factor_minus_min),
                  DOLSIM_EFFECTIVE(v, d, factor_minus_init),
                  DOLSIM_EFFECTIVE(v, d, factor_minus_max)});
  }
}

// What the nest holds (dolsim/foraging/arena_geometry.h): the largest group that fits, when the
// robot and arena overrides that set the nest's and the robots' sizes are in range (out of range,
// they are refused on their own and the group sizes are checked against kMaxGroupSize only).
struct NestLimit {
  int largest_group = 0;  // in [0, kMaxGroupSize]
  // " (the nest holds ...)": why group size g is refused.
  std::string Explain(const ForagingSpec& f, int g) const {
    const dolsim::foraging::ArenaParams arena = ToArenaParams(f, g);
    const dolsim::foraging::RobotModel robot = ToRobotModel(f);
    const dolsim::foraging::ArenaParams defaults;
    const auto& a = f.arena_overrides();
    const auto& r = f.robot_overrides();
    const bool scaled =
        a.scale_arena_with_group() && g > dolsim::foraging::kArenaReferenceGroupSize;
    std::string nest_radius = absl::StrCat(
        "nestRadiusM ",
        FormatNumber(a.has_nest_radius_m() ? a.nest_radius_m() : defaults.nest_radius_m),
        a.has_nest_radius_m() ? "" : " (default)");
    if (scaled) {
      absl::StrAppend(&nest_radius, " x sqrt(", g, " / ",
                      dolsim::foraging::kArenaReferenceGroupSize, ") = ",
                      FormatNumber(arena.nest_radius_m), " (scaleArenaWithGroup)");
    }
    return absl::StrCat(
        " (the nest", scaled ? absl::StrCat(" scaled for ", g, " robots") : "", " holds ",
        dolsim::foraging::NestCapacity(arena, robot),
        " robots: floor(pi N_T^2 / ((sqrt(3) / 2) (2.2 r)^2)) with N_T = ", nest_radius,
        ", r = robotOverrides.bodyRadiusM ", FormatNumber(robot.body_radius_m),
        r.has_body_radius_m() ? "" : " (the robot model's)", ")");
  }
};

std::optional<NestLimit> NestLimitOf(const ForagingSpec& f) {
  if (!OverridesInRange(f.robot_overrides()) ||
      !OverridesInRange(f.arena_overrides())) {
    return std::nullopt;
  }
  const dolsim::foraging::RobotModel robot = ToRobotModel(f);
  // Without scaling the nest is the same for every group size. With it, it grows with G beyond
  // kArenaReferenceGroupSize: floor(G / 8 x c) >= G for every G > 8 exactly when c >= 8 for the
  // capacity c of the unscaled nest, so the groups that fit are again one interval.
  const int capacity = dolsim::foraging::NestCapacity(ToArenaParams(f, 1), robot);
  NestLimit limit;
  if (f.arena_overrides().scale_arena_with_group() &&
      capacity >= dolsim::foraging::kArenaReferenceGroupSize) {
    limit.largest_group = kMaxGroupSize;
  } else {
    limit.largest_group = std::min(capacity, kMaxGroupSize);
  }
  return limit;
}

// factor_cells: the combinations of the spec's factor levels (1 without factors), which multiply
// the runs.
void ValidateForaging(Errors& errors, const ForagingSpec& f, int instances, double factor_cells) {
  const google::protobuf::EnumDescriptor& policy_type = *dolsim::v1::RestPolicy_descriptor();

  // Robot and physics.
  const size_t robot_errors = errors.size();
  CheckEnum(errors, "foraging.robot", f.robot(), *dolsim::v1::RobotModel_descriptor(),
            ZeroValue::kMissing);
  const bool robot_ok = errors.size() == robot_errors;
  const size_t physics_errors = errors.size();
  CheckEnum(errors, "foraging.physics", f.physics(), *dolsim::v1::Physics_descriptor(),
            ZeroValue::kAllowed);  // PHYSICS_UNSPECIFIED means PLANAR
  const bool physics_ok = errors.size() == physics_errors;

  // Factor lists. Group sizes: at most kMaxGroupSize, and at most what the nest holds.
  const std::string kGroupSizes = "foraging.groupSizes";
  const std::optional<NestLimit> nest =
      robot_ok ? NestLimitOf(f) : std::optional<NestLimit>{};
  const Range group_range = Range::Closed(1, nest ? nest->largest_group : kMaxGroupSize);
  if (f.group_sizes().empty()) {
    errors.Add(absl::StrCat(kGroupSizes, ": empty; give at least one group size in ",
                            group_range.ToString()));
  }
  for (int i = 0; i < f.group_sizes_size(); ++i) {
    const int g = f.group_sizes(i);
    if (group_range.Contains(g)) continue;
    std::string why;
    if (nest && g >= 1 && g <= kMaxGroupSize) why = nest->Explain(f, g);
    errors.Add(absl::StrCat(Index(kGroupSizes, i), ": ", g, " is out of range; allowed ",
                            group_range.ToString(), why));
  }
  CheckNoDuplicates(errors, kGroupSizes, f.group_sizes());

  const std::string kDensities = "foraging.densities";
  const Range density_range = Range::Closed(0, 1);
  if (f.densities().empty()) {
    errors.Add(absl::StrCat(kDensities, ": empty; give at least one prey density (1/s) in ",
                            density_range.ToString()));
  }
  for (int i = 0; i < f.densities_size(); ++i) {
    CheckRange(errors, Index(kDensities, i), f.densities(i), density_range);
  }
  CheckNoDuplicates(errors, kDensities, f.densities());

  const std::string kPolicies = "foraging.policies";
  if (f.policies().empty()) {
    errors.Add(absl::StrCat(kPolicies, ": empty; give at least one of ",
                            AllowedNames(policy_type)));
  }
  for (int i = 0; i < f.policies_size(); ++i) {
    CheckEnum(errors, Index(kPolicies, i), f.policies(i), policy_type, ZeroValue::kRefused);
  }
  for (int i = 1; i < f.policies_size(); ++i) {
    for (int j = 0; j < i; ++j) {
      if (f.policies(i) == f.policies(j)) {
        const auto* v = policy_type.FindValueByNumber(f.policies(i));
        errors.Add(absl::StrCat(Index(kPolicies, i), ": ",
                                v != nullptr ? v->name() : absl::StrCat(f.policies(i)),
                                " duplicates ", Index(kPolicies, j)));
        break;
      }
    }
  }

  // Duration and density changes.
  const Range duration_range = Range::OpenClosed(0, kMaxDurationS);
  CheckRange(errors, "foraging.durationS", f.duration_s(), duration_range);
  const double duration =
      duration_range.Contains(f.duration_s()) ? f.duration_s() : kMaxDurationS;
  for (int i = 0; i < f.density_changes_size(); ++i) {
    const std::string path = Index("foraging.densityChanges", i);
    const dolsim::v1::DensityChange& c = f.density_changes(i);
    CheckRange(errors, path + ".atS", c.at_s(), Range::Open(0, duration));
    CheckRange(errors, path + ".density", c.density(), density_range);
    if (i > 0 && !(c.at_s() > f.density_changes(i - 1).at_s())) {
      errors.Add(absl::StrCat(path, ".atS: ", FormatNumber(c.at_s()), " is not after ",
                              Index("densityChanges", i - 1), ".atS ",
                              FormatNumber(f.density_changes(i - 1).at_s()),
                              "; changes must be in strictly increasing time"));
    }
  }

  // Heterogeneous groups (Sec. 4.10).
  double speed_groups = 1;
  if (!f.speed_factor_pool().empty()) {
    const std::string kPool = "foraging.speedFactorPool";
    const int pool = f.speed_factor_pool_size();
    if (pool > kMaxSpeedFactorPool) {
      errors.Add(absl::StrCat(kPool, ": ", pool, " robots is too many; allowed at most ",
                              kMaxSpeedFactorPool));
    }
    for (int i = 0; i < pool; ++i) {
      CheckRange(errors, Index(kPool, i), f.speed_factor_pool(i), Range::OpenClosed(0, 10));
    }
    if (f.group_sizes_size() > 1) {
      errors.Add(absl::StrCat(kGroupSizes, ": ", f.group_sizes_size(),
                              " sizes given; with speedFactorPool give exactly one"));
    } else if (f.group_sizes_size() == 1) {
      const int k = f.group_sizes(0);
      if (k > pool) {
        errors.Add(absl::StrCat(Index(kGroupSizes, 0), ": ", k, " is larger than speedFactorPool (",
                                pool, " robots); allowed [1, ", pool, "]"));
      } else if (k >= 1 && pool <= kMaxSpeedFactorPool) {
        speed_groups = Binomial(pool, k);
      }
    }
  }

  // Size of the expansion.
  const double runs = static_cast<double>(f.group_sizes_size()) * speed_groups *
                      f.densities_size() * f.policies_size() * factor_cells * instances;
  if (runs > static_cast<double>(kMaxRuns)) {
    errors.Add(absl::StrCat(
        "instances: the spec expands into ", FormatNumber(runs), " runs (", f.group_sizes_size(),
        " group sizes", speed_groups > 1 ? absl::StrCat(" x ", speed_groups, " speed groups") : "",
        " x ", f.densities_size(), " densities x ", f.policies_size(), " policies x ",
        factor_cells > 1 ? absl::StrCat(FormatNumber(factor_cells), " factor levels x ") : "",
        instances, " instances); allowed at most ", kMaxRuns));
  }

  // Overrides. Cross-field checks that need the robot's defaults run only with a valid robot.
  dolsim::foraging::RobotModel robot;
  if (robot_ok) {
    robot = dolsim::foraging::DefaultRobotModel(ToRobotKind(f.robot()));
    const dolsim::v1::RobotOverrides& ro = f.robot_overrides();
    const std::string path = "foraging.robotOverrides";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, ro, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(ro, robot, avoid_turn_min_rad),
                    DOLSIM_EFFECTIVE(ro, robot, avoid_turn_max_rad)});
      if (ro.has_search_timeout_s()) robot.search_timeout_s = ro.search_timeout_s();
      // WHEELED: the chassis gets the body mass less its wheels' (engine/foraging/world.cc: 0.02 kg
      // each; s-bot 2 wheels + 2 casters, MindS-bot 6), which must stay positive, else ODE's
      // dMassCheck aborts (found by fuzz_engine).
      if (f.physics() == dolsim::v1::WHEELED) {
        constexpr double kWheelMassKg = 0.02;
        const int wheels = robot.kind == dolsim::foraging::RobotKind::kMindSBot ? 6 : 4;
        const Effective body = DOLSIM_EFFECTIVE(ro, robot, body_mass_kg);
        if (!(body.value > kWheelMassKg * wheels)) {
          errors.Add(absl::StrCat(path, ".bodyMassKg: ", FormatNumber(body.value),
                                  " is not above the mass of the WHEELED robot's ", wheels,
                                  " wheels (", FormatNumber(kWheelMassKg * wheels), " kg)"));
        }
      }
    }
  } else {
    CheckOverrideRanges(errors, f.robot_overrides(), "foraging.robotOverrides");
  }
  ValidatePolicyOverrides(errors, f, robot_ok ? &robot : nullptr);

  {
    const dolsim::v1::ArenaOverrides& a = f.arena_overrides();
    const dolsim::foraging::ArenaParams d;
    const std::string path = "foraging.arenaOverrides";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, a, path);
    if (errors.size() == before) {
      const Effective radius = DOLSIM_EFFECTIVE(a, d, radius_m);
      CheckOrdered(errors, path, {DOLSIM_EFFECTIVE(a, d, nest_radius_m), radius}, true);
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(a, d, prey_min_r_m), DOLSIM_EFFECTIVE(a, d, prey_max_r_m)},
                   true);
      const Effective prey_radius = DOLSIM_EFFECTIVE(a, d, prey_radius_m);
      const Effective prey_max = DOLSIM_EFFECTIVE(a, d, prey_max_r_m);
      if (!(prey_max.value + prey_radius.value <= radius.value)) {
        errors.Add(absl::StrCat(path, ": requires preyMaxRM + preyRadiusM <= radiusM (prey inside "
                                      "the wall); got ",
                                prey_max.ToString(), ", ", prey_radius.ToString(), ", ",
                                radius.ToString()));
      }
    }
  }
  {
    const dolsim::v1::ClassThresholds& t = f.class_thresholds();
    const dolsim::foraging::ClassThresholds d;
    const std::string path = "foraging.classThresholds";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, t, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(t, d, loafer_pl), DOLSIM_EFFECTIVE(t, d, forager_pl)});
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(t, d, forager_tl_s), DOLSIM_EFFECTIVE(t, d, loafer_tl_s)});
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(t, d, alliance_most_active_min_s),
                    DOLSIM_EFFECTIVE(t, d, alliance_most_active_max_s)});
    }
  }
  {
    const dolsim::v1::SimulationTiming& t = f.timing();
    const dolsim::foraging::ForagingRunConfig d;
    const std::string path = "foraging.timing";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, t, path);
    if (errors.size() == before && physics_ok) {
      const Effective control = DOLSIM_EFFECTIVE(t, d, control_step_s);
      Effective physics = DOLSIM_EFFECTIVE(t, d, physics_step_s);
      if (!t.has_physics_step_s() && !(physics.value > 0)) {
        physics.value = dolsim::foraging::DefaultPhysicsStepS(ToFidelity(f.physics()));
      }
      const double ratio = control.value / physics.value;
      const double n = std::round(ratio);
      if (n < 1 || std::abs(ratio - n) > 1e-9 * n) {
        errors.Add(absl::StrCat(path, ": requires controlStepS to be a whole multiple (>= 1) of "
                                      "physicsStepS; got ",
                                control.ToString(), ", ", physics.ToString()));
      }
      // The rest policies decide once per second of rest (Alg. 1-4), counted in control cycles.
      const double per_second = 1 / control.value;
      const double k = std::round(per_second);
      if (k < 1 || std::abs(per_second - k) > 1e-9 * k) {
        errors.Add(absl::StrCat(path, ".controlStepS: ", FormatNumber(control.value),
                                " does not divide 1 s (the rest policies decide once per second); "
                                "allowed 1 / n s for a whole n in [1, 1000], e.g. 1, 0.5, 0.1"));
      }
    }
  }
}

// ---- Expansion. ----

// Every k-subset of {0, ..., n-1} as sorted positions, in lexicographic order.
std::vector<std::vector<int>> Combinations(int n, int k) {
  std::vector<std::vector<int>> out;
  std::vector<int> c(k);
  for (int i = 0; i < k; ++i) c[i] = i;
  while (true) {
    out.push_back(c);
    int i = k - 1;
    while (i >= 0 && c[i] == n - k + i) --i;
    if (i < 0) break;
    ++c[i];
    for (int j = i + 1; j < k; ++j) c[j] = c[j - 1] + 1;
  }
  return out;
}

// Identifies a speed group by its robots' pool positions, not by its index among the groups.
uint64_t SpeedGroupKey(const std::vector<int>& pool_indices) {
  uint64_t key = 0x73706565642D6770ull;  // "speed-gp"
  for (int i : pool_indices) key = MixSeed({key, static_cast<uint64_t>(i)});
  return key;
}

void ExpandRuns(const dolsim::v1::ExperimentSpec& spec, int instances,
                std::span<const spec::LevelCell> level_cells,
                std::vector<spec::RunPlan>& runs) {
  assert(spec.has_foraging());
  assert(instances >= 1);
  const dolsim::v1::ForagingSpec& f = spec.foraging();

  const dolsim::v1::Physics physics =
      f.physics() == dolsim::v1::PHYSICS_UNSPECIFIED ? dolsim::v1::PLANAR : f.physics();
  const std::string robot_name = dolsim::v1::RobotModel_Name(f.robot());
  const std::string fidelity_name = dolsim::v1::Physics_Name(physics);

  // One "speed group" without a pool: all robots at factor 1, key 0.
  struct SpeedGroup {
    int index;
    std::vector<int> pool_indices;
    std::vector<double> factors;
    uint64_t key;
  };

  for (const int group_size : f.group_sizes()) {
    std::vector<SpeedGroup> groups;
    if (f.speed_factor_pool().empty()) {
      groups.push_back({-1, {}, {}, 0});
    } else {
      const std::vector<std::vector<int>> combinations =
          Combinations(f.speed_factor_pool_size(), group_size);
      for (size_t g = 0; g < combinations.size(); ++g) {
        SpeedGroup group{static_cast<int>(g), combinations[g], {}, SpeedGroupKey(combinations[g])};
        for (int i : group.pool_indices) group.factors.push_back(f.speed_factor_pool(i));
        groups.push_back(std::move(group));
      }
    }
    for (const SpeedGroup& group : groups) {
      for (const double density : f.densities()) {
        for (const int policy : f.policies()) {
          for (const spec::LevelCell& cell : level_cells) {
            for (int k = 0; k < instances; ++k) {
              spec::RunPlan run = spec::PlanAt(static_cast<int>(runs.size()), k, cell, spec);
              spec::ForagingFactors& ff = run.factors.emplace<spec::ForagingFactors>();
              ff.robot = f.robot();
              ff.physics = physics;
              ff.policy = static_cast<dolsim::v1::RestPolicy>(policy);
              ff.robot_name = robot_name;
              ff.fidelity_name = fidelity_name;
              ff.policy_name = dolsim::v1::RestPolicy_Name(ff.policy);
              ff.group_size = group_size;
              ff.density = density;
              ff.speed_group = group.index;
              ff.speed_pool_indices = group.pool_indices;
              ff.speed_factors = group.factors;
              run.run_seed = MixSeed({spec.seed(), static_cast<uint64_t>(k),
                                      static_cast<uint64_t>(policy),
                                      static_cast<uint64_t>(group_size),
                                      spec::DensityBits(density), group.key, spec::kRunSeedTag});
              runs.push_back(std::move(run));
            }
          }
        }
      }
    }
  }
}

class Model final : public TaskModel {
 public:
  spec::RunKind kind() const override { return spec::RunKind::kForaging; }
  std::string_view name() const override { return "foraging"; }
  dolsim::v1::ExperimentSpec::KindCase spec_case() const override {
    return dolsim::v1::ExperimentSpec::kForaging;
  }
  const Message& KindMessage(const dolsim::v1::ExperimentSpec& spec) const override {
    return spec.foraging();
  }
  void Validate(Errors& errors, const dolsim::v1::ExperimentSpec& spec,
                double factor_cells) const override {
    ValidateForaging(errors, spec.foraging(), spec.instances(), factor_cells);
  }
  void Expand(const dolsim::v1::ExperimentSpec& spec, int instances,
              std::span<const spec::LevelCell> cells,
              std::vector<spec::RunPlan>& runs) const override {
    ExpandRuns(spec, instances, cells, runs);
  }
  double RunDurationS(const dolsim::v1::ExperimentSpec& spec) const override {
    return spec.foraging().duration_s();
  }
  // Physics and control per robot: a run of G robots costs about G times a run of one.
  WorkWeights WorkPerSimulatedSecond(const dolsim::v1::ExperimentSpec&) const override {
    return WorkWeights{0, 1};
  }
};

}  // namespace

const TaskModel& ForagingModel() {
  static const Model model;
  return model;
}

}  // namespace dolsim::tasks

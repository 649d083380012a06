#include "dolsim/spec/validate.h"

#include <cassert>
#include <cmath>
#include <initializer_list>
#include <algorithm>
#include <limits>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "dolsim/foraging/arena_geometry.h"
#include "dolsim/foraging/foraging_config.h"
#include "dolsim/sanet/sanet_config.h"
#include "dolsim/spec/factors.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/params.h"
#include "dolsim/spec/run_plan.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"
#include "google/protobuf/repeated_field.h"

namespace dolsim::spec {
namespace {

using dolsim::v1::ForagingSpec;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;

// At most this many problems are listed; the rest are counted.
constexpr size_t kMaxListedErrors = 20;

class Errors {
 public:
  void Add(std::string error) { errors_.push_back(std::move(error)); }
  size_t size() const { return errors_.size(); }
  const std::vector<std::string>& list() const { return errors_; }
  absl::Status ToStatus() const {
    if (errors_.empty()) return absl::OkStatus();
    std::string message;
    if (errors_.size() <= kMaxListedErrors) {
      message = absl::StrJoin(errors_, "; ");
    } else {
      message = absl::StrCat(
          absl::StrJoin(std::span(errors_).first(kMaxListedErrors), "; "), "; and ",
          errors_.size() - kMaxListedErrors, " more");
    }
    return absl::InvalidArgumentError(message);
  }

 private:
  std::vector<std::string> errors_;
};

std::string Index(const std::string& path, int i) { return absl::StrCat(path, "[", i, "]"); }

// "allowed" for an enum: its names without the *_UNSPECIFIED zero value.
std::string AllowedNames(const google::protobuf::EnumDescriptor& type) {
  std::vector<std::string> names;
  for (int i = 0; i < type.value_count(); ++i) {
    if (type.value(i)->number() != 0) names.push_back(type.value(i)->name());
  }
  return absl::StrJoin(names, ", ");
}

// What a zero (*_UNSPECIFIED) enum value means where it is found.
enum class ZeroValue { kAllowed, kMissing, kRefused };

// An enum field holds a known value (JSON may give any number), and zero only if allowed.
void CheckEnum(Errors& errors, const std::string& path, int value,
               const google::protobuf::EnumDescriptor& type, ZeroValue zero) {
  const google::protobuf::EnumValueDescriptor* v = type.FindValueByNumber(value);
  if (v == nullptr) {
    errors.Add(absl::StrCat(path, ": ", value, " is not a ", type.name(), "; allowed ",
                            AllowedNames(type)));
  } else if (value == 0 && zero == ZeroValue::kMissing) {
    errors.Add(absl::StrCat(path, ": missing; allowed ", AllowedNames(type)));
  } else if (value == 0 && zero == ZeroValue::kRefused) {
    errors.Add(absl::StrCat(path, ": ", v->name(), " is not allowed; allowed ",
                            AllowedNames(type)));
  }
}

void CheckRange(Errors& errors, const std::string& path, double value, const Range& range) {
  if (!range.Contains(value)) {
    errors.Add(absl::StrCat(path, ": ", FormatNumber(value), " is out of range; allowed ",
                            range.ToString()));
  }
}

// Duplicates in a factor list: each later copy is named with its first occurrence.
template <typename T>
void CheckNoDuplicates(Errors& errors, const std::string& path,
                       const google::protobuf::RepeatedField<T>& values) {
  for (int i = 1; i < values.size(); ++i) {
    for (int j = 0; j < i; ++j) {
      if (values[i] == values[j]) {
        errors.Add(absl::StrCat(Index(path, i), ": ", FormatNumber(static_cast<double>(values[i])),
                                " duplicates ", Index(path, j)));
        break;
      }
    }
  }
}

// ---- Override messages: every field's range declared on it in spec.proto. ----

// Every set scalar field of `message` against the range its (dolsim.v1.param) option declares
// (params.h). Bool fields have none. A numeric field without a declaration is reported, so a
// field added to spec.proto without one fails the tests (every field is exercised there) instead
// of passing unchecked.
void CheckOverrideRanges(Errors& errors, const Message& message, const std::string& path) {
  const google::protobuf::Descriptor& type = *message.GetDescriptor();
  const google::protobuf::Reflection& reflection = *message.GetReflection();
  for (int i = 0; i < type.field_count(); ++i) {
    const FieldDescriptor& field = *type.field(i);
    if (field.cpp_type() == FieldDescriptor::CPPTYPE_BOOL) continue;  // any value is allowed
    if (!reflection.HasField(message, &field)) continue;
    const std::string field_path = absl::StrCat(path, ".", field.json_name());
    if (field.cpp_type() == FieldDescriptor::CPPTYPE_ENUM) {  // a known value; 0 = the default
      CheckEnum(errors, field_path, reflection.GetEnumValue(message, &field), *field.enum_type(),
                ZeroValue::kAllowed);
      continue;
    }
    double value = 0;
    switch (field.cpp_type()) {
      case FieldDescriptor::CPPTYPE_DOUBLE:
        value = reflection.GetDouble(message, &field);
        break;
      case FieldDescriptor::CPPTYPE_INT32:
        value = reflection.GetInt32(message, &field);
        break;
      default:
        errors.Add(absl::StrCat(field_path, ": internal error: unsupported field type"));
        continue;
    }
    const std::optional<ParamInfo> param = ParamOf(field);
    if (!param) {
      errors.Add(absl::StrCat(field_path, ": internal error: no allowed range declared"));
      continue;
    }
    CheckRange(errors, field_path, value, param->range);
  }
}

// One step of a cross-field check: a field's effective value (override, or engine default).
struct Effective {
  std::string name;  // JSON name
  double value;
  bool is_default;
  std::string ToString() const {
    return absl::StrCat(name, " ", FormatNumber(value), is_default ? " (default)" : "");
  }
};

// The effective value of optional scalar `field` of `overrides`, the default from `defaults`.
#define DOLSIM_EFFECTIVE(overrides, defaults, field)                                     \
  (Effective{(overrides).GetDescriptor()->FindFieldByName(#field)->json_name(),          \
             (overrides).has_##field() ? static_cast<double>((overrides).field())        \
                                       : static_cast<double>((defaults).field),          \
             !(overrides).has_##field()})

// Requires chain[0] <= chain[1] <= ... (or < when `strict`).
void CheckOrdered(Errors& errors, const std::string& path, std::initializer_list<Effective> chain,
                  bool strict = false) {
  const Effective* prev = nullptr;
  bool ok = true;
  for (const Effective& e : chain) {
    if (prev != nullptr && (strict ? !(prev->value < e.value) : !(prev->value <= e.value))) {
      ok = false;
    }
    prev = &e;
  }
  if (ok) return;
  std::vector<std::string> names, values;
  for (const Effective& e : chain) {
    names.push_back(e.name);
    values.push_back(e.ToString());
  }
  errors.Add(absl::StrCat(path, ": requires ", absl::StrJoin(names, strict ? " < " : " <= "),
                          "; got ", absl::StrJoin(values, ", ")));
}

// ---- The foraging task. ----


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

bool OverridesInRange(const Message& overrides, const std::string& path) {
  Errors scratch;
  CheckOverrideRanges(scratch, overrides, path);
  return scratch.size() == 0;
}

std::optional<NestLimit> NestLimitOf(const ForagingSpec& f) {
  if (!OverridesInRange(f.robot_overrides(), "") ||
      !OverridesInRange(f.arena_overrides(), "")) {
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

// ---- The SANET task (Ch. 6). ----

inline constexpr int kMaxSanetRobots = 200;
inline constexpr double kMaxSamplesPerRun = 100000;

void ValidateSanet(Errors& errors, const dolsim::v1::SanetSpec& s, int instances,
                   double factor_cells) {
  // Factor lists (empty = the thesis's levels).
  const std::string kRobots = "sanet.robots";
  const Range robots_range = Range::Closed(4, kMaxSanetRobots);
  for (int i = 0; i < s.robots_size(); ++i) {
    const int r = s.robots(i);
    if (!robots_range.Contains(r)) {
      CheckRange(errors, Index(kRobots, i), r, robots_range);
    } else if (r % 4 != 0) {
      errors.Add(absl::StrCat(Index(kRobots, i), ": ", r,
                              " is not a multiple of 4 (robots / 4 start at each corner); allowed "
                              "4, 8, 12, ... up to ",
                              kMaxSanetRobots));
    }
  }
  CheckNoDuplicates(errors, kRobots, s.robots());
  const std::string kHelp = "sanet.helpDensities";
  for (int i = 0; i < s.help_densities_size(); ++i) {
    CheckRange(errors, Index(kHelp, i), s.help_densities(i), Range::Closed(0, 1));
  }
  CheckNoDuplicates(errors, kHelp, s.help_densities());

  const Range duration_range = Range::OpenClosed(0, kMaxDurationS);
  if (s.has_duration_s()) CheckRange(errors, "sanet.durationS", s.duration_s(), duration_range);
  const double duration = s.has_duration_s() && duration_range.Contains(s.duration_s())
                              ? s.duration_s()
                              : kDefaultSanetDurationS;

  const double robot_levels = s.robots().empty() ? std::size(kDefaultSanetRobots) : s.robots_size();
  const double help_levels =
      s.help_densities().empty() ? std::size(kDefaultHelpDensities) : s.help_densities_size();
  const double runs = robot_levels * help_levels * factor_cells * instances;
  if (runs > static_cast<double>(kMaxRuns)) {
    errors.Add(absl::StrCat(
        "instances: the spec expands into ", FormatNumber(runs), " runs (", robot_levels,
        " robot counts x ", help_levels, " help densities x ",
        factor_cells > 1 ? absl::StrCat(FormatNumber(factor_cells), " factor levels x ") : "",
        instances, " instances); allowed at most ", kMaxRuns));
  }

  const dolsim::sanet::SanetRunConfig d;
  {
    const auto& o = s.scenario();
    const std::string path = "sanet.scenario";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      const Effective side = DOLSIM_EFFECTIVE(o, d.scenario, area_side_m);
      const Effective grid = DOLSIM_EFFECTIVE(o, d.scenario, mote_grid_n);
      const Effective jitter = DOLSIM_EFFECTIVE(o, d.scenario, mote_jitter_m);
      if (!(jitter.value <= side.value / (2 * grid.value))) {
        errors.Add(absl::StrCat(path, ": requires moteJitterM <= areaSideM / (2 moteGridN) (a mote "
                                      "stays in its grid cell); got ",
                                jitter.ToString(), ", ", side.ToString(), ", ", grid.ToString()));
      }
      const Effective inset = DOLSIM_EFFECTIVE(o, d.scenario, corner_inset_m);
      if (!(inset.value < side.value / 2)) {
        errors.Add(absl::StrCat(path, ": requires cornerInsetM < areaSideM / 2; got ",
                                inset.ToString(), ", ", side.ToString()));
      }
    }
  }
  {
    const auto& o = s.radio();
    const std::string path = "sanet.radio";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.radio, cw_min), DOLSIM_EFFECTIVE(o, d.radio, cw_max)});
    }
  }
  {
    const auto& o = s.network();
    const std::string path = "sanet.network";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.network, hello_period_robot_s),
                    DOLSIM_EFFECTIVE(o, d.network, hello_timeout_mobile_s)});
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.network, hello_period_mote_s),
                    DOLSIM_EFFECTIVE(o, d.network, hello_timeout_static_s)});
    }
  }
  {
    const auto& o = s.filter();
    const std::string path = "sanet.filter";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.filter, q_min), DOLSIM_EFFECTIVE(o, d.filter, q_init),
                    DOLSIM_EFFECTIVE(o, d.filter, q_max)});
    }
  }
  {
    const auto& o = s.app();
    const std::string path = "sanet.app";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.app, tau_min), DOLSIM_EFFECTIVE(o, d.app, tau_init),
                    DOLSIM_EFFECTIVE(o, d.app, tau_max)});
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.app, rd_reach_m), DOLSIM_EFFECTIVE(o, d.app, rd_appr_m)});
    }
  }
  {
    const auto& o = s.robot();
    const std::string path = "sanet.robot";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.robot, physics_step_s),
                    DOLSIM_EFFECTIVE(o, d.robot, control_period_s)});
    }
  }
  {
    const auto& o = s.measurement();
    const std::string path = "sanet.measurement";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      for (const Effective& period : {DOLSIM_EFFECTIVE(o, d.measurement, entropy_period_s),
                                      DOLSIM_EFFECTIVE(o, d.measurement, snapshot_period_s)}) {
        const double samples = duration / period.value;
        if (samples > kMaxSamplesPerRun) {
          errors.Add(absl::StrCat(path, ".", period.name, ": ", FormatNumber(period.value),
                                  " gives ", FormatNumber(std::floor(samples)),
                                  " samples per run of ", FormatNumber(duration),
                                  " s; allowed at most ", FormatNumber(kMaxSamplesPerRun),
                                  " (>= ", FormatNumber(duration / kMaxSamplesPerRun), " s)"));
        }
      }
    }
  }
}

// Everything but the factors, for a spec whose factors (if any) have been applied.
void ValidateUnfactored(Errors& errors, const dolsim::v1::ExperimentSpec& spec,
                        double factor_cells) {
  if (spec.name().size() > static_cast<size_t>(kMaxNameBytes)) {
    errors.Add(absl::StrCat("name: ", spec.name().size(), " bytes is too long; allowed at most ",
                            kMaxNameBytes));
  }
  CheckRange(errors, "instances", spec.instances(), Range::Closed(1, kMaxInstances));
  switch (spec.kind_case()) {
    case dolsim::v1::ExperimentSpec::kForaging:
      ValidateForaging(errors, spec.foraging(), spec.instances(), factor_cells);
      break;
    case dolsim::v1::ExperimentSpec::kSanet:
      ValidateSanet(errors, spec.sanet(), spec.instances(), factor_cells);
      break;
    case dolsim::v1::ExperimentSpec::KIND_NOT_SET:
      errors.Add("foraging: missing; a spec needs its task (allowed: foraging, sanet)");
      break;
  }
}

// Whether the field at `chain` is set in `kind` (every message on the way set too).
bool IsSet(const Message& kind, const FactorField& field) {
  const Message* m = &kind;
  for (size_t i = 0; i + 1 < field.chain.size(); ++i) {
    if (!m->GetReflection()->HasField(*m, field.chain[i])) return false;
    m = &m->GetReflection()->GetMessage(*m, field.chain[i]);
  }
  return m->GetReflection()->HasField(*m, &field.field());
}

// The factors' paths and values: each path an optional scalar override field, once, not set in
// the overrides too; each value of the field's type, once. True when they are all well-formed (so
// that the spec can be expanded into its combinations).
bool CheckFactorShapes(Errors& errors, const dolsim::v1::ExperimentSpec& spec) {
  const size_t before = errors.size();
  if (spec.factors_size() > kMaxFactors) {
    errors.Add(absl::StrCat("factors: ", spec.factors_size(), " factors; allowed at most ",
                            kMaxFactors));
    return false;
  }
  const Message& kind = spec.has_sanet() ? static_cast<const Message&>(spec.sanet())
                                         : static_cast<const Message&>(spec.foraging());
  const std::string kind_name = spec.has_sanet() ? "sanet" : "foraging";
  std::vector<std::string> paths;
  for (int i = 0; i < spec.factors_size(); ++i) {
    const dolsim::v1::Factor& factor = spec.factors(i);
    const std::string at = absl::StrCat("factors[", i, "]");
    absl::StatusOr<FactorField> field = ResolveFactorPath(spec, factor.path());
    if (!field.ok()) {
      errors.Add(absl::StrCat(at, ".path: ", field.status().message()));
      continue;
    }
    bool duplicate = false;
    for (size_t j = 0; j < paths.size(); ++j) {
      if (paths[j] == field->path) {
        errors.Add(absl::StrCat(at, ".path: ", field->path, " duplicates factors[", j, "].path"));
        duplicate = true;
      }
    }
    paths.push_back(field->path);
    if (duplicate) continue;
    if (IsSet(kind, *field)) {
      errors.Add(absl::StrCat(at, ".path: ", kind_name, ".", field->path,
                              " is also set in the spec; give its levels here only"));
    }
    if (factor.values().empty()) {
      errors.Add(absl::StrCat(at, ".values: empty; give 1 to ", kMaxFactorValues, " levels of ",
                              kind_name, ".", field->path));
      continue;
    }
    if (factor.values_size() > kMaxFactorValues) {
      errors.Add(absl::StrCat(at, ".values: ", factor.values_size(),
                              " levels; allowed at most ", kMaxFactorValues));
      continue;
    }
    std::vector<std::string> texts;
    for (int j = 0; j < factor.values_size(); ++j) {
      absl::StatusOr<LevelValue> level = CheckLevelType(*field, factor.values(j));
      if (!level.ok()) {
        errors.Add(absl::StrCat(at, ".values[", j, "]: ", level.status().message()));
        texts.emplace_back();
        continue;
      }
      // Each level within the field's declared range (params.h), named by its own index
      // whatever the other factors: "factors[1].values[0]: foraging.radio.rangeM: -3 is out of
      // range; allowed (0, 100000]".
      const FieldDescriptor::CppType type = field->field().cpp_type();
      if (type == FieldDescriptor::CPPTYPE_DOUBLE || type == FieldDescriptor::CPPTYPE_INT32) {
        if (const std::optional<ParamInfo> param = ParamOf(field->field())) {
          CheckRange(errors, absl::StrCat(at, ".values[", j, "]: ", kind_name, ".", field->path),
                     level->number, param->range);
        }
      }
      for (size_t k = 0; k < texts.size(); ++k) {
        if (texts[k] == level->text) {
          errors.Add(absl::StrCat(at, ".values[", j, "]: ", level->text, " duplicates ", at,
                                  ".values[", k, "]"));
          break;
        }
      }
      texts.push_back(level->text);
    }
  }
  if (errors.size() == before && FactorCells(spec) > kMaxFactorCells) {
    std::vector<std::string> sizes;
    for (const dolsim::v1::Factor& f : spec.factors()) sizes.push_back(absl::StrCat(f.values_size()));
    errors.Add(absl::StrCat("factors: ", absl::StrJoin(sizes, " x "), " = ",
                            FactorCells(spec), " combinations of levels; allowed at most ",
                            kMaxFactorCells));
  }
  return errors.size() == before;
}

// Validates the spec at every combination of factor levels. An error every combination has does
// not come from a factor and is listed as it is; another is listed once, behind the first
// combination that has it: "factors[0].values[2] (delta 0.2): ..." with one factor,
// "factors at pMin=0.01, pMax=0.02: ..." with more.
void ValidateFactored(Errors& errors, const dolsim::v1::ExperimentSpec& spec) {
  const std::vector<std::vector<int>> combinations = FactorCombinations(spec);
  const double cells = static_cast<double>(combinations.size());
  struct Seen {
    size_t count = 0;
    size_t first = 0;
  };
  std::vector<std::string> order;
  std::map<std::string, Seen> seen;
  for (size_t c = 0; c < combinations.size(); ++c) {
    Errors at;
    ValidateUnfactored(at, SpecAtLevels(spec, combinations[c]), cells);
    for (const std::string& e : at.list()) {
      auto [it, inserted] = seen.try_emplace(e, Seen{0, c});
      if (inserted) order.push_back(e);
      ++it->second.count;
    }
  }
  for (const std::string& e : order) {
    const Seen& s = seen[e];
    if (s.count == combinations.size()) {
      errors.Add(e);
      continue;
    }
    const std::vector<int>& levels = combinations[s.first];
    if (spec.factors_size() == 1) {
      errors.Add(absl::StrCat("factors[0].values[", levels[0], "]: ", e));
    } else {
      errors.Add(absl::StrCat("factors at ", FactorLevelsLabel(FactorLevelsAt(spec, levels)),
                              ": ", e));
    }
  }
}

}  // namespace

absl::Status ValidateSpec(const dolsim::v1::ExperimentSpec& spec) {
  Errors errors;
  if (spec.factors_size() == 0 || spec.kind_case() == dolsim::v1::ExperimentSpec::KIND_NOT_SET) {
    ValidateUnfactored(errors, spec, 1);
  } else if (!CheckFactorShapes(errors, spec)) {
    // The rest of the spec, without the factors: their paths or values cannot be applied.
    dolsim::v1::ExperimentSpec unfactored = spec;
    unfactored.clear_factors();
    ValidateUnfactored(errors, unfactored, 1);
  } else {
    ValidateFactored(errors, spec);
  }
  return errors.ToStatus();
}

}  // namespace dolsim::spec

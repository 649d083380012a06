// Expansion of a spec's factorial design into runs.
//
// Order (deterministic, run_index 0..n-1): nested loops, outermost first,
//   group size (as listed) > speed-factor group (lexicographic in pool positions; only with a
//   pool) > density (as listed) > policy (as listed) > instance k (0..instances-1),
// so the runs of one factor cell are contiguous. The robot model and the physics are one value
// per spec.
//
// Seeds depend on factor values, never on run_index, so adding a factor level leaves every other
// run bit-identical:
//   instance_seed = MixSeed({seed, k, kInstanceSeedTag})  -- the prey schedule, shared by every
//                   policy, group size, density and speed group of instance k (paired design,
//                   Sec. 4.8 and 4.10);
//   run_seed      = MixSeed({seed, k, policy, group_size, bits of density, speed-group key,
//                   kRunSeedTag})  -- robots' decisions and noise. The speed-group key hashes the
//                   group's pool positions (0 without a pool), so appending to the pool does not
//                   change existing groups' seeds.
//
// SANET specs (Ch. 6) expand as robots (as listed, default [4, 8, 12]) > help density (as listed,
// default [12.5e-6, 25e-6, 50e-6]) > instance k, with
//   instance_seed = MixSeed({seed, k, kInstanceSeedTag})  -- mote jitter and help events, shared
//                   by every group size and help density of instance k (paired, Sec. 6.7);
//   run_seed      = MixSeed({seed, k, robots, bits of help density, kSanetRunSeedTag}).
//
// Factors over override fields (ExperimentSpec.factors, factors.h) loop inside the built-in ones
// and outside the instances: ... > policy (SANET: help density) > factor 0's levels > factor 1's
// levels > ... > instance k. Neither seed depends on a factor level: the instance seed keeps the
// prey schedule (mote jitter, help events) of instance k across every level, and the run seed
// keeps the robots' random streams, so the run at level v is the run of the same spec with the
// override v and no factor (common random numbers across levels). Without factors the expansion
// is the one above, run for run.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "dolsim/v1/spec.pb.h"

namespace dolsim::spec {

inline constexpr uint64_t kInstanceSeedTag = 0x696E7374616E6365ull;  // "instance"
inline constexpr uint64_t kRunSeedTag = 0x72756E2D73656564ull;       // "run-seed"
inline constexpr uint64_t kSanetRunSeedTag = 0x73616E65742D7273ull;  // "sanet-rs"

// The SANET factor defaults used when the spec's lists are empty (Sec. 6.7).
inline constexpr int kDefaultSanetRobots[] = {4, 8, 12};
inline constexpr double kDefaultHelpDensities[] = {12.5e-6, 25e-6, 50e-6};
inline constexpr double kDefaultSanetDurationS = 3600;

enum class RunKind { kForaging, kSanet };

// The built-in factors of a prey-retrieval run (Ch. 4-5).
struct ForagingFactors {
  dolsim::v1::RobotModel robot = dolsim::v1::SBOT;
  dolsim::v1::Physics physics = dolsim::v1::PLANAR;  // never PHYSICS_UNSPECIFIED
  dolsim::v1::RestPolicy policy = dolsim::v1::VARIABLE_DELTA;
  // The factor values by their spec (JSON) names: "SBOT", "PLANAR", "VARIABLE_DELTA".
  std::string robot_name;
  std::string fidelity_name;
  std::string policy_name;
  int group_size = 0;
  double density = 0;  // initial prey density (1/s); density changes come from the spec
  // Heterogeneous groups (Sec. 4.10); without a pool: speed_group = -1 and both vectors empty.
  int speed_group = -1;                 // index of the combination in lexicographic order
  std::vector<int> speed_pool_indices;  // robot i is pool robot speed_pool_indices[i]
  std::vector<double> speed_factors;    // robot i's speed factor, one per robot
};

// The built-in factors of a SANET run (Ch. 6).
struct SanetFactors {
  int robots = 0;
  double help_density = 0;  // help requests per mote per second (1/s)
};

// One run of an expansion: what every kind has (run_index, instance, the levels of the spec's
// factors over override fields, the seeds) and the built-in factors of its kind, a variant whose
// alternative is the run's kind (default: foraging).
struct RunPlan {
  int run_index = 0;
  int instance = 0;  // k, in [0, instances)
  std::variant<ForagingFactors, SanetFactors> factors;
  // Factor levels (spec.factors, both kinds): the index of each factor's level in its values, and
  // the levels as path, text and number, in the spec's order; both empty without factors.
  std::vector<int> factor_level_indices;
  std::vector<dolsim::v1::FactorLevel> factor_levels;
  uint64_t instance_seed = 0;
  uint64_t run_seed = 0;

  RunKind kind() const {
    return std::holds_alternative<SanetFactors>(factors) ? RunKind::kSanet : RunKind::kForaging;
  }
  // The kind's factors. REQUIRES: kind() is that kind.
  ForagingFactors& foraging() { return std::get<ForagingFactors>(factors); }
  const ForagingFactors& foraging() const { return std::get<ForagingFactors>(factors); }
  SanetFactors& sanet() { return std::get<SanetFactors>(factors); }
  const SanetFactors& sanet() const { return std::get<SanetFactors>(factors); }
};

// The factor levels of a SANET spec, the defaults applied. REQUIRES: spec.has_sanet().
std::vector<int> SanetRobotLevels(const dolsim::v1::SanetSpec& sanet);
std::vector<double> SanetHelpDensityLevels(const dolsim::v1::SanetSpec& sanet);

// The simulated duration of each run of the spec (s): foraging.durationS, or sanet.durationS
// (default 3600).
double RunDurationS(const dolsim::v1::ExperimentSpec& spec);

// The task's name as stored with the experiment: "foraging" or "sanet".
const char* KindName(const dolsim::v1::ExperimentSpec& spec);

// REQUIRES: ValidateSpec(spec).ok(); instances_override, if given, in [1, kMaxInstances]
// (it replaces spec.instances()).
std::vector<RunPlan> ExpandRuns(const dolsim::v1::ExperimentSpec& spec,
                                std::optional<int> instances_override = std::nullopt);

}  // namespace dolsim::spec

// The plan of one run of an expansion (RunPlan): what every kind has and a variant of the kinds'
// built-in factors, with what the kinds' expansions (server/tasks/<kind>/*_model.cc) share: the
// seed tags, the factor-level cells and the default SANET levels. ExpandRuns (run_plan.h) is the
// whole-spec call.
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
// sanet.durationS, default kDefaultSanetDurationS.
double SanetDurationS(const dolsim::v1::SanetSpec& sanet);

// The combinations of the spec's factor levels (factors.h), the first factor outermost, each with
// its level indices and its levels; one empty cell without factors.
struct LevelCell {
  std::vector<int> indices;
  std::vector<dolsim::v1::FactorLevel> levels;
};
std::vector<LevelCell> LevelCells(const dolsim::v1::ExperimentSpec& spec);

// A density's bits for a seed, -0.0 folded into +0.0.
uint64_t DensityBits(double density);

// MixSeed({seed, k, kInstanceSeedTag}): what instance k of every run of the spec shares (the prey
// schedule; SANET: mote jitter and help events).
uint64_t InstanceSeed(const dolsim::v1::ExperimentSpec& spec, int k);

// A plan of run `run_index` of instance k at `cell`, with that instance seed and no factors or
// run seed (the kind sets them).
RunPlan PlanAt(int run_index, int k, const LevelCell& cell, const dolsim::v1::ExperimentSpec& spec);

}  // namespace dolsim::spec

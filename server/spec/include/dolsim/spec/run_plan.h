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
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "dolsim/v1/spec.pb.h"

namespace dolsim::spec {

inline constexpr uint64_t kInstanceSeedTag = 0x696E7374616E6365ull;  // "instance"
inline constexpr uint64_t kRunSeedTag = 0x72756E2D73656564ull;       // "run-seed"

struct RunPlan {
  int run_index = 0;
  dolsim::v1::RobotModel robot = dolsim::v1::SBOT;
  dolsim::v1::Physics physics = dolsim::v1::PLANAR;  // never PHYSICS_UNSPECIFIED
  dolsim::v1::RestPolicy policy = dolsim::v1::VARIABLE_DELTA;
  // The factor values by their spec (JSON) names: "SBOT", "PLANAR", "VARIABLE_DELTA".
  std::string robot_name;
  std::string fidelity_name;
  std::string policy_name;
  int group_size = 0;
  double density = 0;  // initial prey density (1/s); density changes come from the spec
  int instance = 0;    // k, in [0, instances)
  // Heterogeneous groups (Sec. 4.10); without a pool: speed_group = -1 and both vectors empty.
  int speed_group = -1;                 // index of the combination in lexicographic order
  std::vector<int> speed_pool_indices;  // robot i is pool robot speed_pool_indices[i]
  std::vector<double> speed_factors;    // robot i's speed factor, one per robot
  uint64_t instance_seed = 0;
  uint64_t run_seed = 0;
};

// REQUIRES: ValidateSpec(spec).ok(); instances_override, if given, in [1, kMaxInstances]
// (it replaces spec.instances()).
std::vector<RunPlan> ExpandRuns(const dolsim::v1::ExperimentSpec& spec,
                                std::optional<int> instances_override = std::nullopt);

}  // namespace dolsim::spec

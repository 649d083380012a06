// Expansion of a spec's factorial design into runs. ExpandRuns and RunDurationS are the
// whole-spec calls; the loops over a kind's built-in factors are the kind's
// (tasks::TaskModel::Expand in server/tasks/<kind>/*_model.cc), chosen by the registry.
//
// Prey retrieval: order (deterministic, run_index 0..n-1): nested loops, outermost first,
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

#include <optional>
#include <vector>

#include "dolsim/spec/plan.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::spec {

// The simulated duration of each run of the spec (s), by its kind (tasks::TaskModel::RunDurationS):
// foraging.durationS, or sanet.durationS (default 3600).
double RunDurationS(const dolsim::v1::ExperimentSpec& spec);

// The runs of the spec, by its kind (tasks::TaskModel::Expand), in the order above.
// REQUIRES: ValidateSpec(spec).ok(); instances_override, if given, in [1, kMaxInstances]
// (it replaces spec.instances()).
std::vector<RunPlan> ExpandRuns(const dolsim::v1::ExperimentSpec& spec,
                                std::optional<int> instances_override = std::nullopt);

}  // namespace dolsim::spec

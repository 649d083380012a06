// Validation of an experiment spec, once, at the edge: everything the engine asserts is checked
// here first, so a bad spec is refused before anything runs or is written.
#pragma once

#include <cstdint>

#include "absl/status/status.h"
#include "dolsim/foraging/arena_geometry.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::spec {

// Limits that are not physics: they keep an experiment to a size one machine can store.
inline constexpr int kMaxInstances = 100000;
// Robots per run, whatever the arena; whether they fit in the nest is checked from its geometry
// (dolsim::foraging::NestCapacity: 20 s-bots in the thesis's nest).
inline constexpr int kMaxGroupSize = dolsim::foraging::kMaxRobotsPerRun;  // 200
inline constexpr double kMaxDurationS = 1e6;
inline constexpr int kMaxSpeedFactorPool = 20;
inline constexpr int64_t kMaxRuns = 1000000;      // runs one spec may expand into
inline constexpr int kMaxNameBytes = 256;

// OK, or InvalidArgument listing every problem found, joined by "; ". Each names the field path in
// JSON spelling, the value and what is allowed, e.g.
//   foraging.densities[1]: -0.01 is out of range; allowed [0, 1]
// Cross-field checks (P_min <= P_init <= P_max, ...) use the engine default for a field that is
// not set and mark it "(default)". Overrides are range-checked whatever policies are listed; the
// cross-field checks of a policy's constants run only when the policy is listed.
// A spec with factors (ExperimentSpec.factors, factors.h) is checked for its factors' paths and
// value types, then validated at every combination of levels, each level applied as an override:
// an error of one combination is listed behind it ("factors[0].values[2]: ..." with one factor,
// "factors at PATH=V, PATH=V: ..." with more), an error of every combination as it is.
absl::Status ValidateSpec(const dolsim::v1::ExperimentSpec& spec);

}  // namespace dolsim::spec

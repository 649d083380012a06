// Validation of an experiment spec, once, at the edge: everything the engine asserts is checked
// here first, so a bad spec is refused before anything runs or is written. The kind's part of
// the checks is the kind's (tasks::TaskModel::Validate, server/tasks/<kind>/<kind>_model.cc).
#pragma once

#include "absl/status/status.h"
#include "dolsim/spec/checks.h"  // the limits (kMaxInstances, kMaxRuns, ...)
#include "dolsim/v1/spec.pb.h"

namespace dolsim::spec {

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

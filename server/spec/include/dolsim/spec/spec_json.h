// Experiment specs as JSON, in protobuf's JSON mapping (lowerCamelCase field names, enum values by
// name). The message is dolsim.v1.ExperimentSpec (proto/dolsim/v1/spec.proto).
#pragma once

#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::spec {

// Parses a spec document. Its syntax is checked strictly first (CheckStrictJson: trailing commas,
// single quotes, bare or duplicate keys, invalid UTF-8 and nesting beyond 32 levels are
// InvalidArgument `spec JSON at line L, column C (byte B): ...`). Unknown fields are errors. A malformed document, an unknown field, an
// unknown enum name or a value of the wrong type gives InvalidArgument naming the field in JSON
// spelling, e.g. `foraging.densityChanges[0].dens: unknown field`. Does not validate ranges: call
// ValidateSpec() on the result. A -0 in any number is read as 0 (the canonical JSON could not
// keep its sign).
absl::StatusOr<dolsim::v1::ExperimentSpec> ParseSpecJson(std::string_view json);

// The spec as compact JSON for storage: lowerCamelCase names, fields at their default omitted,
// enums by name. Parsing it back gives an equal message.
std::string CanonicalSpecJson(const dolsim::v1::ExperimentSpec& spec);

}  // namespace dolsim::spec

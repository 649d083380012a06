// Experiment specs as JSON, in protobuf's JSON mapping (lowerCamelCase field names, enum values by
// name). The message is dolsim.v1.ExperimentSpec (proto/dolsim/v1/spec.proto).
#pragma once

#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "dolsim/v1/spec.pb.h"
#include "google/protobuf/descriptor.h"

namespace dolsim::spec {

// Parses a spec document. Its syntax is checked strictly first (CheckStrictJson: trailing commas,
// single quotes, bare or duplicate keys, invalid UTF-8 and nesting beyond 32 levels are
// InvalidArgument `spec JSON at line L, column C (byte B): ...`). Unknown fields are errors. A malformed document, an unknown field, an
// unknown enum name or a value of the wrong type gives InvalidArgument naming the field in JSON
// spelling, e.g. `foraging.densityChanges[0].dens: unknown field`. Does not validate ranges: call
// ValidateSpec() on the result. A -0 in any number is read as 0 (the canonical JSON could not
// keep its sign).
absl::StatusOr<dolsim::v1::ExperimentSpec> ParseSpecJson(std::string_view json);

// Rewrites an error of protobuf's JSON parser (3.21) on a message of type `root` into "path:
// problem" with JSON field names: `foraging.groupSize: unknown field; did you mean groupSizes?`,
// `foraging.policies[0]: "alliance" is not a RestPolicy; allowed ...; did you mean ALLIANCE? (names
// are case-sensitive)`. What it does not
// recognise is passed through behind "spec JSON: ". Used wherever a spec is parsed from JSON:
// spec files (ParseSpecJson) and REST bodies (server/rest/request_binder.cc).
std::string ExplainParseError(const std::string& message,
                              const google::protobuf::Descriptor& root);

// "; did you mean groupSizes?" when a field of `type` (by JSON name) is within max(2, a third of
// its length) edits of `name`, case ignored (then " (names are case-sensitive)" is added when only
// the case differs); else "".
std::string DidYouMeanField(const google::protobuf::Descriptor& type, std::string_view name);
// The same among an enum's value names: "; did you mean ALLIANCE?" or "".
std::string DidYouMeanEnum(const google::protobuf::EnumDescriptor& type, std::string_view name);

// The spec as compact JSON for storage: lowerCamelCase names, fields at their default omitted,
// enums by name. Parsing it back gives an equal message.
std::string CanonicalSpecJson(const dolsim::v1::ExperimentSpec& spec);

}  // namespace dolsim::spec

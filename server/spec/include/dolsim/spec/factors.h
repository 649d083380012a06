// Factors over any scalar override field (issue 11 item 7): `ExperimentSpec.factors`.
//
// A factor names an optional scalar field of the kind's override messages by its JSON path,
// relative to the kind (`policyOverrides.variableDelta.delta` for `foraging`, `radio.rangeM` for
// `sanet`; a leading `foraging.` / `sanet.` is accepted and dropped), and lists its levels. Its
// levels cross the built-in factors (group sizes, densities, policies; SANET robots and help
// densities) and each other as a full factorial. A run of a factor level is the run of the spec
// with that override set: the adapters apply the levels to a copy of the spec (SpecOfRun).
//
// Instances stay paired across every level: the seeds of a run (run_plan.h) never depend on
// factor levels, so the run of level v is bit-identical to the run of the same spec without the
// factor and with the override set to v (common random numbers across levels).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "dolsim/v1/spec.pb.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/struct.pb.h"

namespace dolsim::spec {

inline constexpr int kMaxFactors = 8;             // factors one spec may carry
inline constexpr int kMaxFactorValues = 100;      // levels of one factor
inline constexpr int64_t kMaxFactorCells = 1000;  // combinations of the levels of all factors

// A factor's path resolved against the kind's message.
struct FactorField {
  std::string path;  // canonical: relative to the kind, JSON names ("policyOverrides.variableDelta.delta")
  // From ForagingSpec / SanetSpec down to the scalar: singular messages, then the scalar field.
  std::vector<const google::protobuf::FieldDescriptor*> chain;
  const google::protobuf::FieldDescriptor& field() const { return *chain.back(); }
};

// Resolves `path` for the spec's kind. InvalidArgument (without a prefix) naming the path and why:
// an unknown field (with "did you mean"), a built-in factor, a field that is not an optional scalar
// of an override message, or classThresholds (the classes are read once per experiment).
// REQUIRES: spec.has_foraging() or spec.has_sanet().
absl::StatusOr<FactorField> ResolveFactorPath(const dolsim::v1::ExperimentSpec& spec,
                                              std::string_view path);

// A level's text and number: numbers in their shortest round-trip form ("0.001", "30"), true /
// false, enum names; number is the value, 1 / 0, or the enum's number.
struct LevelValue {
  std::string text;
  double number = 0;
};

// The level `value` for `field`, checked for the field's type only (a number for double fields, a
// whole number in int32 range for int32 fields, true / false for bool fields, a value name other
// than *_UNSPECIFIED for enum fields). InvalidArgument (without a prefix) naming what is allowed.
absl::StatusOr<LevelValue> CheckLevelType(const FactorField& field,
                                          const google::protobuf::Value& value);

// Sets field to value in `kind` (the ForagingSpec or SanetSpec message). REQUIRES: the value passed
// CheckLevelType for the field.
void SetLevel(google::protobuf::Message& kind, const FactorField& field,
              const google::protobuf::Value& value);

// The number of combinations of the spec's factor levels (1 without factors).
int64_t FactorCells(const dolsim::v1::ExperimentSpec& spec);

// Every combination of the factors' level indices, the first factor outermost, the last one
// varying fastest ({{}} without factors). REQUIRES: FactorCells(spec) <= kMaxFactorCells.
std::vector<std::vector<int>> FactorCombinations(const dolsim::v1::ExperimentSpec& spec);

// The spec with factor i set to its level levels[i] and no factors. REQUIRES: every path and
// value valid (ValidateSpec(spec).ok(), or checked by the caller); levels.size() == factors_size().
dolsim::v1::ExperimentSpec SpecAtLevels(const dolsim::v1::ExperimentSpec& spec,
                                        std::span<const int> levels);

// The factor levels of a combination, in the order of the spec's factors.
std::vector<dolsim::v1::FactorLevel> FactorLevelsAt(const dolsim::v1::ExperimentSpec& spec,
                                                    std::span<const int> levels);

// The stored form of a run's factor levels (runs.factor_levels): a JSON array of
// {"path": ..., "value": ..., "number": ...} in the order of the spec's factors; "[]" without
// factors. Equal levels give equal text, so the text is a grouping key.
std::string FactorLevelsJson(std::span<const dolsim::v1::FactorLevel> levels);
// The reverse; an empty or malformed text gives no levels.
std::vector<dolsim::v1::FactorLevel> ParseFactorLevelsJson(std::string_view json);

// "policyOverrides.variableDelta.delta=0.001, radio.rangeM=120" ("" without levels).
std::string FactorLevelsLabel(std::span<const dolsim::v1::FactorLevel> levels);

// The level index of each of the spec's factors in `levels` (matched by path and text).
// InvalidArgument when a factor has no level there or the level is not one of its values.
absl::StatusOr<std::vector<int>> LevelIndices(const dolsim::v1::ExperimentSpec& spec,
                                              std::span<const dolsim::v1::FactorLevel> levels);

// Levels named in a request (an analysis selector, a distribution's cell), each "path=value":
// the path of one of the spec's factors (a leading "foraging." / "sanet." accepted), the value one
// of its levels by text ("0.005", "true", "TRIP_TIME") or, for number fields, by value ("5e-3").
// The result has one entry per factor of the spec, in its order: the level index, or -1 for a
// factor not named. InvalidArgument naming `field` ("factor_levels[1]: ..."), the text and what
// is allowed: not "path=value", not a factor of the spec, a factor named twice, not a level.
absl::StatusOr<std::vector<int>> MatchFactorLevels(const dolsim::v1::ExperimentSpec& spec,
                                                   std::span<const std::string> named,
                                                   std::string_view field);

// InvalidArgument naming `field` and the first factor without a level in `indices` (from
// MatchFactorLevels) with its levels, for calls that read one cell (one level of every factor).
absl::Status RequireEveryFactor(const dolsim::v1::ExperimentSpec& spec,
                                std::span<const int> indices, std::string_view field);

// True when `levels` (a run's, from ParseFactorLevelsJson) holds level indices[i] of factor i for
// every i with indices[i] >= 0 (matched by path and text).
bool HasFactorLevels(const dolsim::v1::ExperimentSpec& spec, std::span<const int> indices,
                     std::span<const dolsim::v1::FactorLevel> levels);

// "[0.001, 0.005, 0.02]": the levels of factor i as text, for messages.
std::string FactorValuesText(const dolsim::v1::ExperimentSpec& spec, int factor);

}  // namespace dolsim::spec

// What every kind's validation uses (server/tasks/<kind>/*_model.cc, behind tasks::TaskModel):
// the spec's size limits, the list of problems found, and the checks whose wording every
// validation message shares ("PATH: VALUE is out of range; allowed [LO, HI]"). The whole-spec
// driver (name, instances, factors; the kind by the registry) is ValidateSpec (validate.h).
#pragma once

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "dolsim/foraging/arena_geometry.h"
#include "dolsim/spec/params.h"
#include "google/protobuf/descriptor.h"
#include "google/protobuf/message.h"
#include "google/protobuf/repeated_field.h"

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

// The problems found in a spec, in the order found. At most kMaxListedErrors are listed by
// ToStatus; the rest are counted.
class Errors {
 public:
  static constexpr size_t kMaxListedErrors = 20;

  void Add(std::string error) { errors_.push_back(std::move(error)); }
  size_t size() const { return errors_.size(); }
  const std::vector<std::string>& list() const { return errors_; }
  // OK when empty, else InvalidArgument with the problems joined by "; ".
  absl::Status ToStatus() const;

 private:
  std::vector<std::string> errors_;
};

// "path[i]".
std::string Index(const std::string& path, int i);

// "allowed" for an enum: its names without the *_UNSPECIFIED zero value.
std::string AllowedNames(const google::protobuf::EnumDescriptor& type);

// What a zero (*_UNSPECIFIED) enum value means where it is found.
enum class ZeroValue { kAllowed, kMissing, kRefused };

// An enum field holds a known value (JSON may give any number), and zero only if allowed.
void CheckEnum(Errors& errors, const std::string& path, int value,
               const google::protobuf::EnumDescriptor& type, ZeroValue zero);

void CheckRange(Errors& errors, const std::string& path, double value, const Range& range);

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

// Every set scalar field of `message` against the range its (dolsim.v1.param) option declares
// (params.h). Bool fields have none. A numeric field without a declaration is reported, so a
// field added to spec.proto without one fails the tests (every field is exercised there) instead
// of passing unchecked.
void CheckOverrideRanges(Errors& errors, const google::protobuf::Message& message,
                         const std::string& path);
// Whether CheckOverrideRanges finds nothing in `overrides`.
bool OverridesInRange(const google::protobuf::Message& overrides);

// One step of a cross-field check: a field's effective value (override, or engine default).
struct Effective {
  std::string name;  // JSON name
  double value;
  bool is_default;
  std::string ToString() const;
};

// The effective value of optional scalar `field` of `overrides`, the default from `defaults`.
#define DOLSIM_EFFECTIVE(overrides, defaults, field)                                     \
  (::dolsim::spec::Effective{                                                            \
      (overrides).GetDescriptor()->FindFieldByName(#field)->json_name(),                 \
      (overrides).has_##field() ? static_cast<double>((overrides).field())               \
                                : static_cast<double>((defaults).field),                 \
      !(overrides).has_##field()})

// Requires chain[0] <= chain[1] <= ... (or < when `strict`).
void CheckOrdered(Errors& errors, const std::string& path, std::initializer_list<Effective> chain,
                  bool strict = false);

}  // namespace dolsim::spec

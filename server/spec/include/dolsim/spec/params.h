// The declared model parameters: unit, allowed range and default of a spec field, read from its
// (dolsim.v1.param) option (proto/dolsim/v1/param.proto). Validation, the error messages, the
// generated docs/parameters.md and the sweeps' factor checks all read them from here.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "google/protobuf/descriptor.h"

namespace dolsim::spec {

// A closed, open or half-open interval of allowed values (infinite bounds allowed).
struct Range {
  double lo, hi;
  bool lo_open, hi_open;
  static constexpr Range Closed(double lo, double hi) { return {lo, hi, false, false}; }
  static constexpr Range Open(double lo, double hi) { return {lo, hi, true, true}; }
  static constexpr Range OpenClosed(double lo, double hi) { return {lo, hi, true, false}; }
  static constexpr Range ClosedOpen(double lo, double hi) { return {lo, hi, false, true}; }
  bool Contains(double v) const {  // false for NaN
    return (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
  }
  // "[0, 1]", "(0, 1000000]", "(-inf, 1000000]": validation's wording.
  std::string ToString() const;
};

// Whole numbers without exponent or decimals, others in their shortest round-trip form; "inf",
// "-inf", "NaN". The number format of every validation message.
std::string FormatNumber(double v);

// A field's declaration.
struct ParamInfo {
  std::string unit;                    // "" for a pure number
  Range range;                         // min absent = -inf, max absent = +inf
  std::optional<double> default_value; // absent: see default_note
  std::string default_note;            // meaning of a sentinel default, or where it comes from
};

// The declaration of `field`, or nullopt when it has no (dolsim.v1.param) option (bool and enum
// fields, messages, repeated factor lists).
std::optional<ParamInfo> ParamOf(const google::protobuf::FieldDescriptor& field);

// "[0, 1] 1/s" (the range, then the unit if any); "" when the field has no declaration.
std::string AllowedRange(const google::protobuf::FieldDescriptor& field);

// The engine's value of one override field when the spec leaves it unset, read through the
// adapters' own field lines (server/spec/*_adapter.cc), so every field an adapter maps is here.
struct EngineDefault {
  const google::protobuf::FieldDescriptor* field;
  double value;         // bools as 0 / 1
  std::string context;  // "" or, for the robot model's constants, the model ("SBOT", "MINDSBOT")
};

// Every override field the adapters map, with the engine's default (robot constants once per
// model), in the adapters' order.
std::vector<EngineDefault> EngineDefaults();

// docs/parameters.md: every override field of both kinds (JSON path relative to the kind, as a
// factor's path), its type, unit, allowed range and default, from the declarations and, for the
// robot models' constants, EngineDefaults(). Written by the `parameters_md` target; a test
// fails when the checked-in file differs.
std::string ParameterReference();

}  // namespace dolsim::spec

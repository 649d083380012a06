// A strict syntax pass over a JSON document before protobuf's JSON mapping reads it. protobuf
// 3.21's parser is lenient: it accepts trailing commas, single quotes, unquoted keys and duplicate
// keys (the last wins), and it has no depth or size limits of its own. RapidJSON's SAX reader
// (rapidjson-dev) checks RFC 8259 syntax and UTF-8; this pass adds duplicate keys, nesting depth
// and array lengths, so that a document is refused before anything is allocated for it.
#pragma once

#include <cstddef>
#include <string_view>

#include "absl/status/status.h"

namespace dolsim::spec {

struct JsonLimits {
  // Objects and arrays nested deeper than this are refused (a spec nests 4 levels).
  int max_depth = 32;
  // Arrays with more elements than this are refused (a spec's factor lists have tens).
  size_t max_array_elements = 4096;
};

// OK when `json` is exactly one JSON value (RFC 8259: double-quoted strings and keys, no trailing
// commas, no comments, no NaN; valid UTF-8, surrogates paired) whose objects have no duplicate key
// and that is within `limits`. Otherwise InvalidArgument naming the position and the problem:
//   `JSON at line 3, column 14 (byte 52): trailing comma`
//   `JSON at line 1, column 30 (byte 29): duplicate key "seed"`
absl::Status CheckStrictJson(std::string_view json, const JsonLimits& limits = {});

}  // namespace dolsim::spec

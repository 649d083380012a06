// google.api.http path templates (google/api/http.proto): parsing and matching request paths.
//   Template = "/" Segments [ Verb ] ;  Segment = "*" | "**" | LITERAL | Variable ;
//   Variable = "{" FieldPath [ "=" Segments ] "}" ;  Verb = ":" LITERAL ;
// "**" is accepted only as the template's last segment (as in every HttpRule in practice).
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"

namespace dolsim::rest {

// (field path, value), e.g. ("experiment_id", "42"); values are percent-decoded.
using PathBindings = std::vector<std::pair<std::string, std::string>>;

class PathTemplate {
 public:
  // InvalidArgument for text that is not a template, naming the problem.
  static absl::StatusOr<PathTemplate> Parse(std::string_view text);

  // Matches `segments` (the request path split at '/', percent-decoded, without the verb when
  // verb() is not empty). On a match appends each variable's value to *bindings.
  bool Match(const std::vector<std::string>& segments, PathBindings* bindings) const;

  const std::string& verb() const { return verb_; }
  const std::string& text() const { return text_; }

 private:
  enum class Kind { kLiteral, kWildcard, kDoubleWildcard };
  struct Segment {
    Kind kind;
    std::string literal;
  };
  // Segments [begin, end) bind to field_path; a variable that ends in "**" runs to the path's end.
  struct Variable {
    std::string field_path;
    size_t begin;
    size_t end;
  };

  std::string text_;
  std::vector<Segment> segments_;
  std::vector<Variable> variables_;
  std::string verb_;
};

// Splits a raw request path ("/v1/experiments/7:cancel", no query) into percent-decoded segments.
// If the last segment holds a ':', *verb receives what follows the last one and
// *segments_without_verb the segments with it cut off; otherwise both stay empty.
// False when the path does not start with '/'.
bool SplitRequestPath(std::string_view path, std::vector<std::string>* segments,
                      std::vector<std::string>* segments_without_verb, std::string* verb);

// Percent-decoding ("%2F" -> "/"); a malformed escape is kept as it is.
std::string PercentDecode(std::string_view text);

}  // namespace dolsim::rest

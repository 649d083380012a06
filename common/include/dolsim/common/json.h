// JSON written by hand (error bodies, CLI tables as JSON).
#pragma once

#include <string>
#include <string_view>

namespace dolsim {

// `text` as a JSON string literal, quotes included: '"', '\\' and control characters escaped
// (\n, \r, \t, else \u00XX); other bytes, UTF-8 included, pass through unchanged. Callers that may
// hold bytes that are not UTF-8 make them valid first (server/rest/http_status.cc does).
std::string JsonQuote(std::string_view text);

}  // namespace dolsim

// Opaque page tokens (AIP-158) of the list and trace calls: their encoding and the parsing of
// their fields. Private to dolsim_service (service_util.h includes it), on its own so that the
// page-token fuzzer (fuzz/page_token_fuzzer.cc) builds without the service.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace dolsim::service::internal {

// Web-safe base64 of "kind|field|field|...". Fields must not hold '|'. Decode checks the kind and
// the field count; anything else is InvalidArgument naming page_token.
std::string EncodePageToken(std::string_view kind, const std::vector<std::string>& fields);
absl::StatusOr<std::vector<std::string>> DecodePageToken(std::string_view token,
                                                         std::string_view kind, size_t fields);
// One field of a decoded token; InvalidArgument "page_token: malformed" unless the whole text is
// the number (ParseDoubleField also takes "inf" and "-inf", as FormatDouble writes them).
absl::StatusOr<int64_t> ParseInt64Field(std::string_view text);
absl::StatusOr<double> ParseDoubleField(std::string_view text);

}  // namespace dolsim::service::internal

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

// Page tokens of the lists over one experiment's runs in run_index order (ListRuns,
// ListRunResults, ListEntropySamples): "KIND|experiment id|last run_index of the page".
// RunPageStart gives the run_index the next page starts after: -1 for an empty token;
// InvalidArgument naming page_token for a malformed one, or one issued for another experiment
// ("was issued for the KIND of experiment 3, not 4").
std::string RunPageToken(std::string_view kind, int64_t experiment_id, int64_t last_run_index);
absl::StatusOr<int64_t> RunPageStart(std::string_view token, std::string_view kind,
                                     int64_t experiment_id);

}  // namespace dolsim::service::internal

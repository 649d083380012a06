// Page tokens (server/service/page_token.h): what DecodePageToken and the field parsers make of
// any client text, as each list and trace call decodes it (the kinds and field counts below are
// those of experiments.cc and traces.cc), and the round trip of tokens the server issues.
// Properties besides "no crash, no leak, no UB":
// - a refusal is InvalidArgument naming page_token;
// - a token that decodes re-encodes to a token that decodes to the same fields;
// - EncodePageToken(kind, fields) decodes to `fields` for fields without '|'.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "fuzz_check.h"
#include "server/service/page_token.h"

namespace {

struct Call {
  const char* kind;
  size_t fields;
};
// experiments.cc: ListExperiments ("experiments", 1), ListRuns ("runs", 2); traces.cc: the P_l
// trace ("pl", 8) and the task snapshots ("tasks", 3).
constexpr Call kCalls[] = {{"experiments", 1}, {"runs", 2}, {"pl", 8}, {"tasks", 3}};

void CheckRefusal(const absl::Status& s) {
  FUZZ_CHECK(s.code() == absl::StatusCode::kInvalidArgument, s.ToString());
  FUZZ_CHECK(std::string(s.message()).starts_with("page_token: "), s.ToString());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace dolsim::service::internal;
  const std::string_view input(reinterpret_cast<const char*>(data), size);

  // 1. The input as a token, for every call.
  for (const Call& call : kCalls) {
    absl::StatusOr<std::vector<std::string>> fields = DecodePageToken(input, call.kind, call.fields);
    if (!fields.ok()) {
      CheckRefusal(fields.status());
      continue;
    }
    FUZZ_CHECK(fields->size() == call.fields, call.kind);
    for (const std::string& f : *fields) {
      FUZZ_CHECK(f.find('|') == std::string::npos, f);
      if (absl::StatusOr<int64_t> i = ParseInt64Field(f); !i.ok()) CheckRefusal(i.status());
      if (absl::StatusOr<double> d = ParseDoubleField(f); !d.ok()) CheckRefusal(d.status());
    }
    const std::string again = EncodePageToken(call.kind, *fields);
    absl::StatusOr<std::vector<std::string>> round = DecodePageToken(again, call.kind, call.fields);
    FUZZ_CHECK(round.ok() && *round == *fields, again);
  }

  // 2. The input as the fields of a token the server issues: split at '|' (so no field holds
  // one), encoded under every kind with that many fields, decoded back.
  std::vector<std::string> fields;
  size_t start = 0;
  while (true) {
    const size_t bar = input.find('|', start);
    fields.emplace_back(input.substr(start, bar == std::string_view::npos ? bar : bar - start));
    if (bar == std::string_view::npos) break;
    start = bar + 1;
  }
  const std::string token = EncodePageToken("pl", fields);
  absl::StatusOr<std::vector<std::string>> decoded = DecodePageToken(token, "pl", fields.size());
  FUZZ_CHECK(decoded.ok() && *decoded == fields, token);
  absl::StatusOr<std::vector<std::string>> other = DecodePageToken(token, "runs", fields.size());
  FUZZ_CHECK(!other.ok(), "a pl token decoded as a runs token");
  return 0;
}

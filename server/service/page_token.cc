#include "server/service/page_token.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <system_error>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"

namespace dolsim::service::internal {

std::string EncodePageToken(std::string_view kind, const std::vector<std::string>& fields) {
  std::string text(kind);
  for (const std::string& f : fields) absl::StrAppend(&text, "|", f);
  return absl::WebSafeBase64Escape(text);
}

absl::StatusOr<std::vector<std::string>> DecodePageToken(std::string_view token,
                                                         std::string_view kind, size_t fields) {
  std::string text;
  const auto bad = [&] {
    return absl::InvalidArgumentError(absl::StrCat(
        "page_token: '", absl::string_view(token.data(), std::min<size_t>(token.size(), 64)),
        "' is not a page token of this call (use next_page_token as returned)"));
  };
  if (!absl::WebSafeBase64Unescape(absl::string_view(token.data(), token.size()), &text)) {
    return bad();
  }
  std::vector<std::string> parts = absl::StrSplit(text, '|');
  if (parts.size() != fields + 1 || parts[0] != kind) return bad();
  parts.erase(parts.begin());
  return parts;
}

absl::StatusOr<int64_t> ParseInt64Field(std::string_view text) {
  int64_t v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || end != text.data() + text.size() || text.empty()) {
    return absl::InvalidArgumentError("page_token: malformed");
  }
  return v;
}

absl::StatusOr<double> ParseDoubleField(std::string_view text) {
  if (text == "inf") return INFINITY;
  if (text == "-inf") return -INFINITY;
  double v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || end != text.data() + text.size() || text.empty()) {
    return absl::InvalidArgumentError("page_token: malformed");
  }
  return v;
}

std::string RunPageToken(std::string_view kind, int64_t experiment_id, int64_t last_run_index) {
  return EncodePageToken(kind, {absl::StrCat(experiment_id), absl::StrCat(last_run_index)});
}

absl::StatusOr<int64_t> RunPageStart(std::string_view token, std::string_view kind,
                                     int64_t experiment_id) {
  if (token.empty()) return -1;
  absl::StatusOr<std::vector<std::string>> fields = DecodePageToken(token, kind, 2);
  if (!fields.ok()) return fields.status();
  absl::StatusOr<int64_t> experiment = ParseInt64Field((*fields)[0]);
  if (!experiment.ok()) return experiment.status();
  absl::StatusOr<int64_t> after = ParseInt64Field((*fields)[1]);
  if (!after.ok()) return after.status();
  if (*experiment != experiment_id) {
    return absl::InvalidArgumentError(
        absl::StrCat("page_token: was issued for the ", absl::string_view(kind.data(), kind.size()),
                     " of experiment ", *experiment, ", not ", experiment_id));
  }
  return *after;
}

}  // namespace dolsim::service::internal

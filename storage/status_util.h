// Status helpers private to dolsim_storage: RETURN_IF_ERROR / ASSIGN_OR_RETURN, and Cat, an
// absl::StrCat that also takes std::string_view (Debian's Abseil is built with its own
// absl::string_view, which std::string_view does not convert to).
#pragma once

#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

namespace dolsim::storage {

inline absl::string_view ToAbsl(std::string_view s) {
  return absl::string_view(s.data(), s.size());
}

namespace internal {
inline absl::string_view CatArg(std::string_view s) { return ToAbsl(s); }
template <typename T>
const T& CatArg(const T& v) {
  return v;
}
}  // namespace internal

template <typename... T>
std::string Cat(const T&... v) {
  return absl::StrCat(internal::CatArg(v)...);
}

// The prefixes that SqliteStatus puts in front of storage faults. They stay first when context
// is added, so that a client reads "database disk is full: ..." whatever the call.
inline constexpr std::string_view kFaultPrefixes[] = {
    "database disk is full: ", "database I/O error: ", "database file is corrupt: "};

// Adds context in front of a status message (after a fault prefix), keeping its code.
inline absl::Status Annotate(const absl::Status& st, std::string_view context) {
  if (st.ok()) return st;
  const std::string_view message(st.message().data(), st.message().size());
  for (std::string_view prefix : kFaultPrefixes) {
    if (message.substr(0, prefix.size()) == prefix) {
      return absl::Status(st.code(), Cat(prefix, context, ": ", message.substr(prefix.size())));
    }
  }
  return absl::Status(st.code(), Cat(context, ": ", message));
}

}  // namespace dolsim::storage

#define DOLSIM_STORAGE_CONCAT_INNER(a, b) a##b
#define DOLSIM_STORAGE_CONCAT(a, b) DOLSIM_STORAGE_CONCAT_INNER(a, b)

// Returns expr's status from the calling function if it is not OK.
#define RETURN_IF_ERROR(expr)                               \
  do {                                                      \
    if (absl::Status _st = (expr); !_st.ok()) return _st;   \
  } while (0)

// Evaluates a StatusOr expression; on error returns its status, else moves its value into lhs
// (which may be a declaration: `ASSIGN_OR_RETURN(auto x, F());`).
#define ASSIGN_OR_RETURN(lhs, expr) \
  ASSIGN_OR_RETURN_IMPL(DOLSIM_STORAGE_CONCAT(_status_or_, __LINE__), lhs, expr)
#define ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr)     \
  auto tmp = (expr);                              \
  if (!tmp.ok()) return std::move(tmp).status();  \
  lhs = std::move(tmp).value()

// RETURN_IF_ERROR / ASSIGN_OR_RETURN for absl::Status and absl::StatusOr, for every layer above
// engine/ (storage, server, clients). Debian 12's Abseil has no public status macros.
#pragma once

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define DOLSIM_STATUS_CONCAT_INNER(a, b) a##b
#define DOLSIM_STATUS_CONCAT(a, b) DOLSIM_STATUS_CONCAT_INNER(a, b)

// Returns expr's status from the calling function if it is not OK.
#define RETURN_IF_ERROR(expr)                             \
  do {                                                    \
    if (absl::Status _st = (expr); !_st.ok()) return _st; \
  } while (0)

// Evaluates a StatusOr expression; on error returns its status, else moves its value into lhs
// (which may be a declaration: `ASSIGN_OR_RETURN(auto x, F());`). lhs must not contain a comma
// outside parentheses (write `auto` for such types).
#define ASSIGN_OR_RETURN(lhs, expr) \
  DOLSIM_ASSIGN_OR_RETURN_IMPL(DOLSIM_STATUS_CONCAT(_status_or_, __LINE__), lhs, expr)
#define DOLSIM_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                 \
  if (!tmp.ok()) return std::move(tmp).status();     \
  lhs = std::move(tmp).value()

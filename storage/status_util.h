// Status helpers private to dolsim_storage: the fault prefixes and Annotate. RETURN_IF_ERROR /
// ASSIGN_OR_RETURN, ToAbsl and Cat come from common/ (dolsim/common/status_macros.h, strings.h).
#pragma once

#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/common/strings.h"

namespace dolsim::storage {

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

#include "dolsim/common/strings.h"

#include "absl/strings/match.h"

namespace dolsim {

bool EqualsIgnoreCase(std::string_view a, std::string_view b) {
  return absl::EqualsIgnoreCase(ToAbsl(a), ToAbsl(b));
}

}  // namespace dolsim

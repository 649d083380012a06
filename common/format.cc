#include "dolsim/common/format.h"

#include <charconv>
#include <cmath>
#include <system_error>

namespace dolsim {

std::string FormatDouble(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[64];  // the shortest round-trip form of a double has at most 24 characters
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, ec == std::errc() ? end : buf);
}

}  // namespace dolsim

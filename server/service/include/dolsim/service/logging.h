// The service's log: spdlog's default logger, one structured (key=value) line per request and
// per job state change. For callers that do not use spdlog themselves (tests).
#pragma once

#include <string_view>

namespace dolsim::service {

// Sets the level of every spdlog logger: "trace", "debug", "info", "warn", "error",
// "critical" or "off" (anything else: "off").
void SetLogLevel(std::string_view level);

}  // namespace dolsim::service

#include "dolsim/service/logging.h"

#include <spdlog/spdlog.h>

#include <string>

namespace dolsim::service {

void SetLogLevel(std::string_view level) {
  spdlog::set_level(spdlog::level::from_str(std::string(level)));
}

}  // namespace dolsim::service

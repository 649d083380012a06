// Names of the configuration enums: the same spellings as the protobuf enum values, so that logs,
// stored specs and the wire agree.
#include <string_view>

#include "dolsim/foraging/foraging_config.h"

namespace dolsim::foraging {

std::string_view ToString(RobotKind kind) {
  switch (kind) {
    case RobotKind::kSBot: return "SBOT";
    case RobotKind::kMindSBot: return "MINDSBOT";
  }
  return "UNKNOWN";
}

std::string_view ToString(Fidelity fidelity) {
  switch (fidelity) {
    case Fidelity::kPlanar: return "PLANAR";
    case Fidelity::kWheeled: return "WHEELED";
  }
  return "UNKNOWN";
}

std::string_view ToString(PolicyKind kind) {
  switch (kind) {
    case PolicyKind::kVariableDelta: return "VARIABLE_DELTA";
    case PolicyKind::kFixedDelta: return "FIXED_DELTA";
    case PolicyKind::kAlliance: return "ALLIANCE";
    case PolicyKind::kLi: return "LI";
    case PolicyKind::kAlwaysOut: return "ALWAYS_OUT";
  }
  return "UNKNOWN";
}

std::string_view ToString(WheeledDrive drive) {
  switch (drive) {
    case WheeledDrive::kDrivenContacts: return "DRIVEN_CONTACTS";
    case WheeledDrive::kHingedWheels: return "HINGED_WHEELS";
  }
  return "UNKNOWN";
}

}  // namespace dolsim::foraging

// Names of the SANET's enums: the same spellings as the protobuf enum values. In
// dolsim_sanet_model (no ODE), with the configuration.
#include <string_view>

#include "dolsim/sanet/sanet_config.h"
#include "dolsim/sanet/sanet_run.h"

namespace dolsim::sanet {

std::string_view ToString(PropagationModel m) {
  switch (m) {
    case PropagationModel::kUnitDisk: return "UNIT_DISK";
    case PropagationModel::kLogDistance: return "LOG_DISTANCE";
  }
  return "?";
}
std::string_view ToString(EntropyMethod m) {
  switch (m) {
    case EntropyMethod::kSingleLinkage: return "SINGLE_LINKAGE";
    case EntropyMethod::kBalchCu: return "BALCH_CU";
  }
  return "?";
}
std::string_view ToString(PacketType t) {
  switch (t) {
    case PacketType::kBaseHello: return "BASE_HELLO";
    case PacketType::kTemperature: return "TEMPERATURE";
    case PacketType::kSound: return "SOUND";
    case PacketType::kVideo: return "VIDEO";
    case PacketType::kHelpRequest: return "HELP_REQUEST";
    case PacketType::kHello: return "HELLO";
    case PacketType::kRouteDiscovery: return "ROUTE_DISCOVERY";
    case PacketType::kRouteDiscoveryResponse: return "ROUTE_DISCOVERY_RESPONSE";
    case PacketType::kRouteFailure: return "ROUTE_FAILURE";
  }
  return "?";
}
std::string_view ToString(AgentKind k) {
  switch (k) {
    case AgentKind::kMote: return "MOTE";
    case AgentKind::kRobot: return "ROBOT";
  }
  return "?";
}

}  // namespace dolsim::sanet

// The names of a robot's states and classes, and the classification rules (ClassThresholds): plain
// functions of the configuration, in dolsim_foraging_model (no ODE).
#include "dolsim/foraging/classes.h"

namespace dolsim::foraging {

std::string_view ToString(RobotState state) {
  switch (state) {
    case RobotState::kRest: return "REST";
    case RobotState::kSearch: return "SEARCH";
    case RobotState::kRetrieve: return "RETRIEVE";
    case RobotState::kDeposit: return "DEPOSIT";
    case RobotState::kGiveUp: return "GIVE_UP";
  }
  return "?";
}

std::string_view ToString(RobotClass c) {
  switch (c) {
    case RobotClass::kForager: return "FORAGER";
    case RobotClass::kUndecided: return "UNDECIDED";
    case RobotClass::kLoafer: return "LOAFER";
  }
  return "?";
}

RobotClass Classify(PolicyKind kind, double pl, double tl_s, const ClassThresholds& t) {
  if (TimeBased(kind)) {
    if (tl_s <= t.forager_tl_s) return RobotClass::kForager;
    if (tl_s > t.loafer_tl_s) return RobotClass::kLoafer;
    return RobotClass::kUndecided;
  }
  if (pl > t.forager_pl) return RobotClass::kForager;
  if (pl < t.loafer_pl) return RobotClass::kLoafer;
  return RobotClass::kUndecided;
}

bool MostActive(PolicyKind kind, double mean_rest_s, const ClassThresholds& t) {
  if (kind == PolicyKind::kAlliance) {
    return mean_rest_s > t.alliance_most_active_min_s &&
           mean_rest_s <= t.alliance_most_active_max_s;
  }
  return mean_rest_s >= 0 && mean_rest_s <= t.most_active_max_s;
}

}  // namespace dolsim::foraging

// A robot's states and classes (Sec. 4.9.2, Fig. 5.11) and the rules that classify it: what the
// analysis needs of the foraging model without the simulation (dolsim_foraging_model, no ODE).
#pragma once

#include <cstdint>
#include <string_view>

#include "dolsim/foraging/foraging_config.h"

namespace dolsim::foraging {

enum class RobotState : uint8_t { kRest = 0, kSearch = 1, kRetrieve = 2, kDeposit = 3, kGiveUp = 4 };
std::string_view ToString(RobotState state);

enum class RobotClass : uint8_t { kForager = 0, kUndecided = 1, kLoafer = 2 };
std::string_view ToString(RobotClass c);
// The class of a robot (ClassThresholds): by P_l for probability rules, by T_l (tl_s, the rest
// time; ignored for probability rules) for ALLIANCE and Li.
RobotClass Classify(PolicyKind kind, double pl, double tl_s, const ClassThresholds& thresholds);
// Fig. 5.11: whether a robot whose mean rest time (T_l, or 1 / P_l) is mean_rest_s is among the
// most active ones of its rule.
bool MostActive(PolicyKind kind, double mean_rest_s, const ClassThresholds& thresholds);

}  // namespace dolsim::foraging

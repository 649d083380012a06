#include "dolsim/storage/rows.h"

#include "storage/status_util.h"

namespace dolsim::storage {

std::string_view ToString(RunState state) {
  switch (state) {
    case RunState::kQueued: return "QUEUED";
    case RunState::kRunning: return "RUNNING";
    case RunState::kSucceeded: return "SUCCEEDED";
    case RunState::kFailed: return "FAILED";
    case RunState::kCancelled: return "CANCELLED";
  }
  return "UNKNOWN";
}

absl::StatusOr<RunState> ParseRunState(std::string_view text) {
  for (RunState s : {RunState::kQueued, RunState::kRunning, RunState::kSucceeded,
                     RunState::kFailed, RunState::kCancelled}) {
    if (ToString(s) == text) return s;
  }
  return absl::InvalidArgumentError(Cat("unknown run state '", text, "'"));
}

bool IsTerminal(RunState state) {
  return state == RunState::kSucceeded || state == RunState::kFailed ||
         state == RunState::kCancelled;
}

std::string_view ToString(RobotClass c) {
  switch (c) {
    case RobotClass::kForager: return "FORAGER";
    case RobotClass::kUndecided: return "UNDECIDED";
    case RobotClass::kLoafer: return "LOAFER";
  }
  return "UNKNOWN";
}

absl::StatusOr<RobotClass> ParseRobotClass(std::string_view text) {
  for (RobotClass c : {RobotClass::kForager, RobotClass::kUndecided, RobotClass::kLoafer}) {
    if (ToString(c) == text) return c;
  }
  return absl::InvalidArgumentError(Cat("unknown robot class '", text, "'"));
}

}  // namespace dolsim::storage

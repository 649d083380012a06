// The SANET task (Ch. 3.3, 6) behind the Task seam.
#pragma once

#include "dolsim/tasks/task.h"

namespace dolsim::tasks {

const Task& SanetTask();

}  // namespace dolsim::tasks

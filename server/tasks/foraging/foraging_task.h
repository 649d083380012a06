// The prey-retrieval task (Ch. 4-5) behind the Task seam.
#pragma once

#include "dolsim/tasks/task.h"

namespace dolsim::tasks {

const Task& ForagingTask();

}  // namespace dolsim::tasks

// The SANET task's model (validation, expansion) behind tasks::TaskModel.
#pragma once

#include "dolsim/tasks/model.h"

namespace dolsim::tasks {

const TaskModel& SanetModel();

}  // namespace dolsim::tasks

// The summary of a SANET experiment (Task::Summarize; private to server/tasks/sanet/).
#pragma once

#include <vector>

#include "absl/status/statusor.h"
#include "dolsim/storage/database.h"
#include "dolsim/storage/rows.h"
#include "dolsim/v1/summary.pb.h"

namespace dolsim::tasks {

// The summary of `experiment` from its runs (in run_index order; only the SUCCEEDED ones count).
absl::StatusOr<dolsim::v1::ExperimentSummary> SummarizeSanet(
    storage::Database& db, const storage::ExperimentRow& experiment,
    const std::vector<storage::RunRow>& runs);

}  // namespace dolsim::tasks

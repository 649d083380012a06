// Helpers private to dolsim_service: page tokens, number formatting, storage rows to protos.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "dolsim/common/format.h"
#include "dolsim/common/strings.h"
#include "dolsim/service/job_manager.h"
#include "dolsim/storage/database.h"
#include "dolsim/v1/service.pb.h"
#include "server/service/page_token.h"

namespace dolsim::service::internal {

// ToAbsl (Debian's Abseil has its own absl::string_view) and FormatDouble come from common/.
using dolsim::FormatDouble;
using dolsim::ToAbsl;

// The effective page size: default when 0, at most max; InvalidArgument when negative.
absl::StatusOr<int> PageSize(int32_t requested, int default_size, int max_size,
                             std::string_view field = "page_size");

dolsim::v1::JobState ToProto(storage::RunState state);
bool IsTerminal(dolsim::v1::JobState state);

// The proto of a run's placement (issue 12).
void FillPlacement(const storage::Placement& p, dolsim::v1::Placement* out);

// The Experiment message of a stored experiment: its spec, run counts (reader), the progress of
// its runs in flight (jobs), where its RUNNING runs execute, and a QUEUED one's queue_position
// (from `positions` when given, as RunsAheadInQueue gives them for a page of experiments; else
// read for this one).
absl::StatusOr<dolsim::v1::Experiment> ExperimentProto(
    JobManager& jobs, storage::Database& reader, const storage::ExperimentRow& row,
    const std::map<int64_t, int64_t>* positions = nullptr);

// The spec of a stored experiment. DataLoss if the stored JSON does not parse.
absl::StatusOr<dolsim::v1::ExperimentSpec> SpecOf(const storage::ExperimentRow& row);

// The experiment's row; NOT_FOUND "experiment ID not found" if there is none.
absl::StatusOr<storage::ExperimentRow> FindExperiment(storage::Database& reader, int64_t id);

// InvalidArgument naming `field` unless id >= 1.
absl::Status RequireId(int64_t id, std::string_view field);

}  // namespace dolsim::service::internal

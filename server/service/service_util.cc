#include "server/service/service_util.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <system_error>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/spec/spec_json.h"

namespace dolsim::service::internal {

absl::StatusOr<int> PageSize(int32_t requested, int default_size, int max_size,
                             std::string_view field) {
  if (requested < 0) {
    return absl::InvalidArgumentError(absl::StrCat(ToAbsl(field), ": ", requested,
                                                   " is out of range; allowed [0, ", max_size,
                                                   "] (0 = default ", default_size, ")"));
  }
  if (requested == 0) return default_size;
  return std::min(requested, max_size);
}

dolsim::v1::JobState ToProto(storage::RunState state) {
  switch (state) {
    case storage::RunState::kQueued:
      return dolsim::v1::QUEUED;
    case storage::RunState::kRunning:
      return dolsim::v1::RUNNING;
    case storage::RunState::kSucceeded:
      return dolsim::v1::SUCCEEDED;
    case storage::RunState::kFailed:
      return dolsim::v1::FAILED;
    case storage::RunState::kCancelled:
      return dolsim::v1::CANCELLED;
  }
  return dolsim::v1::JOB_STATE_UNSPECIFIED;
}

bool IsTerminal(dolsim::v1::JobState state) {
  return state == dolsim::v1::SUCCEEDED || state == dolsim::v1::FAILED ||
         state == dolsim::v1::CANCELLED;
}

absl::StatusOr<storage::ExperimentRow> FindExperiment(storage::Database& reader, int64_t id) {
  absl::StatusOr<storage::ExperimentRow> row = reader.GetExperiment(id);
  if (!row.ok() && row.status().code() == absl::StatusCode::kNotFound) {
    return absl::NotFoundError(absl::StrCat("experiment ", id, " not found"));
  }
  return row;
}

absl::StatusOr<dolsim::v1::ExperimentSpec> SpecOf(const storage::ExperimentRow& row) {
  absl::StatusOr<dolsim::v1::ExperimentSpec> spec = spec::ParseSpecJson(row.spec_json);
  if (!spec.ok()) {
    return absl::DataLossError(absl::StrCat(
        "experiment ", row.id, ": stored spec does not parse: ", spec.status().message()));
  }
  return spec;
}

absl::StatusOr<dolsim::v1::Experiment> ExperimentProto(
    JobManager& jobs, storage::Database& reader, const storage::ExperimentRow& row,
    const std::map<int64_t, int64_t>* positions) {
  ASSIGN_OR_RETURN(storage::RunCounts counts, reader.CountRuns(row.id));
  ASSIGN_OR_RETURN(dolsim::v1::ExperimentSpec spec, SpecOf(row));
  dolsim::v1::Experiment e;
  e.set_id(row.id);
  e.set_name(row.name);
  e.set_state(ToProto(row.state));
  *e.mutable_spec() = std::move(spec);
  e.set_request_id(row.request_id.value_or(""));
  e.set_runs_total(static_cast<int32_t>(counts.total()));
  e.set_runs_succeeded(static_cast<int32_t>(counts.succeeded));
  e.set_runs_failed(static_cast<int32_t>(counts.failed));
  e.set_runs_cancelled(static_cast<int32_t>(counts.cancelled));
  e.set_runs_running(static_cast<int32_t>(counts.running));
  double progress = 1;
  if (counts.total() > 0) {
    const double done = static_cast<double>(counts.succeeded + counts.failed + counts.cancelled);
    const double in_flight = counts.running > 0 ? jobs.Progress(row.id).runs_fraction : 0;
    progress = std::clamp((done + in_flight) / static_cast<double>(counts.total()), 0.0, 1.0);
  }
  if (storage::IsTerminal(row.state)) progress = 1;
  e.set_progress(progress);
  e.set_created_at_ms(row.created_at_ms);
  e.set_finished_at_ms(row.finished_at_ms.value_or(0));
  e.set_owner(row.owner);
  if (row.state == storage::RunState::kQueued) {
    std::map<int64_t, int64_t> own;
    if (positions == nullptr) {
      ASSIGN_OR_RETURN(own, reader.RunsAheadInQueue({row.id}));
      positions = &own;
    }
    if (auto it = positions->find(row.id); it != positions->end()) {
      e.set_queue_position(it->second);
    }
  }
  if (counts.running > 0) {
    ASSIGN_OR_RETURN(std::vector<storage::PlacementCount> where,
                     reader.ListRunningPlacements(row.id));
    for (const storage::PlacementCount& c : where) {
      dolsim::v1::PlacementCount& out = *e.add_running_on();
      FillPlacement(c.placement, out.mutable_placement());
      out.set_runs(static_cast<int32_t>(c.runs));
    }
  }
  return e;
}

void FillPlacement(const storage::Placement& p, dolsim::v1::Placement* out) {
  out->set_kind(p.kind);
  out->set_host(p.host);
  out->set_pid(p.pid);
  out->set_slurm_job_id(p.slurm_job_id);
  out->set_slurm_array_job_id(p.slurm_array_job_id);
  out->set_slurm_array_task_id(p.slurm_array_task_id);
}

absl::Status RequireId(int64_t id, std::string_view field) {
  if (id >= 1) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat(ToAbsl(field), ": ", id, " is not an id; ids are >= 1"));
}

}  // namespace dolsim::service::internal

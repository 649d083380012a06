#include "dolsim/service/experiments.h"

#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/spec/factors.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/tasks/task.h"
#include "server/service/service_util.h"

namespace dolsim::service {

using internal::ExperimentProto;
using internal::RequireId;

namespace {

absl::StatusOr<dolsim::v1::Experiment> ReadExperiment(JobManager& jobs, int64_t id) {
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  ASSIGN_OR_RETURN(storage::ExperimentRow row, internal::FindExperiment(*reader, id));
  return ExperimentProto(jobs, *reader, row);
}

}  // namespace

absl::StatusOr<dolsim::v1::Experiment> SubmitExperiment(
    JobManager& jobs, const dolsim::v1::SubmitExperimentRequest& request,
    const std::string& client, const std::string& owner) {
  if (!request.has_spec()) return absl::InvalidArgumentError("spec: required");
  ASSIGN_OR_RETURN(SubmitResult submitted,
      jobs.Submit(request.spec(), request.request_id(), client, owner));
  return ReadExperiment(jobs, submitted.experiment_id);
}

std::string ClientKeyFromPeer(std::string_view peer) {
  const auto consume = [&peer](std::string_view prefix) {
    if (peer.substr(0, prefix.size()) != prefix) return false;
    peer.remove_prefix(prefix.size());
    return true;
  };
  if (consume("unix:") || consume("unix-abstract:")) return "peer:unix";
  if (consume("ipv4:") || consume("ipv6:")) {
    const size_t colon = peer.rfind(':');
    const size_t bracket = peer.rfind(']');
    if (colon != std::string_view::npos && (bracket == std::string_view::npos || colon > bracket)) {
      peer = peer.substr(0, colon);
    }
  }
  return "peer:" + std::string(peer);
}

absl::StatusOr<dolsim::v1::Experiment> GetExperiment(
    JobManager& jobs, const dolsim::v1::GetExperimentRequest& request) {
  RETURN_IF_ERROR(RequireId(request.id(), "id"));
  return ReadExperiment(jobs, request.id());
}

absl::StatusOr<dolsim::v1::ListExperimentsResponse> ListExperiments(
    JobManager& jobs, const dolsim::v1::ListExperimentsRequest& request) {
  ASSIGN_OR_RETURN(int page_size, internal::PageSize(request.page_size(),
                                                    kDefaultExperimentsPageSize,
                                                    kMaxExperimentsPageSize));
  int64_t after_id = 0;
  if (!request.page_token().empty()) {
    ASSIGN_OR_RETURN(std::vector<std::string> fields,
        internal::DecodePageToken(request.page_token(), "experiments", 1));
    ASSIGN_OR_RETURN(int64_t after, internal::ParseInt64Field(fields[0]));
    after_id = after;
  }
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  // One row more than the page: whether a next page exists.
  ASSIGN_OR_RETURN(std::vector<storage::ExperimentRow> rows,
      reader->ListExperiments(after_id, page_size + 1));
  dolsim::v1::ListExperimentsResponse response;
  const bool more = rows.size() > static_cast<size_t>(page_size);
  if (more) rows.resize(static_cast<size_t>(page_size));
  // The queue positions of the page's QUEUED experiments, in one pass over the queue.
  std::vector<int64_t> queued;
  for (const storage::ExperimentRow& row : rows) {
    if (row.state == storage::RunState::kQueued) queued.push_back(row.id);
  }
  ASSIGN_OR_RETURN(auto positions, reader->RunsAheadInQueue(queued));
  for (const storage::ExperimentRow& row : rows) {
    ASSIGN_OR_RETURN(dolsim::v1::Experiment e, ExperimentProto(jobs, *reader, row, &positions));
    *response.add_experiments() = std::move(e);
  }
  if (more) {
    response.set_next_page_token(
        internal::EncodePageToken("experiments", {absl::StrCat(rows.back().id)}));
  }
  return response;
}

absl::StatusOr<dolsim::v1::Experiment> CancelExperiment(
    JobManager& jobs, const dolsim::v1::CancelExperimentRequest& request, const Caller* caller) {
  RETURN_IF_ERROR(RequireId(request.id(), "id"));
  if (caller != nullptr && caller->role != auth::Role::kAdmin) {
    ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
    ASSIGN_OR_RETURN(storage::ExperimentRow row, internal::FindExperiment(*reader, request.id()));
    if (!caller->MayCancel(row.owner)) {
      return absl::PermissionDeniedError(absl::StrCat(
          "experiment ", request.id(), " is owned by ",
          row.owner.empty() ? std::string("no principal (submitted without authentication)")
                             : absl::StrCat("'", row.owner, "'"),
          "; only its owner or an admin may cancel it (caller '", caller->principal, "', role ",
          auth::RoleName(caller->role), ")"));
    }
  }
  if (absl::Status s = jobs.Cancel(request.id()); !s.ok()) {
    if (s.code() == absl::StatusCode::kNotFound) {
      return absl::NotFoundError(absl::StrCat("experiment ", request.id(), " not found"));
    }
    return s;
  }
  return ReadExperiment(jobs, request.id());
}

absl::StatusOr<dolsim::v1::ListRunsResponse> ListRuns(JobManager& jobs,
                                                      const dolsim::v1::ListRunsRequest& request) {
  RETURN_IF_ERROR(RequireId(request.experiment_id(), "experiment_id"));
  ASSIGN_OR_RETURN(int page_size,
      internal::PageSize(request.page_size(), kDefaultRunsPageSize, kMaxRunsPageSize));
  ASSIGN_OR_RETURN(int64_t after_index,
      internal::RunPageStart(request.page_token(), "runs", request.experiment_id()));
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  ASSIGN_OR_RETURN(storage::ExperimentRow experiment,
      internal::FindExperiment(*reader, request.experiment_id()));
  ASSIGN_OR_RETURN(dolsim::v1::ExperimentSpec spec, internal::SpecOf(experiment));
  const double duration_s = spec::RunDurationS(spec);
  const tasks::Task& kind = tasks::TaskFor(spec);
  ASSIGN_OR_RETURN(std::vector<storage::RunRow> rows,
      reader->ListRuns(request.experiment_id(), after_index, page_size + 1));
  const bool more = rows.size() > static_cast<size_t>(page_size);
  if (more) rows.resize(static_cast<size_t>(page_size));

  std::map<int64_t, double> reached;  // runs in flight: simulated seconds so far
  for (const auto& [run_id, s] : jobs.Progress(request.experiment_id()).simulated_s) {
    reached[run_id] = s;
  }
  dolsim::v1::ListRunsResponse response;
  for (const storage::RunRow& r : rows) {
    dolsim::v1::Run* run = response.add_runs();
    run->set_id(r.id);
    run->set_experiment_id(r.experiment_id);
    run->set_run_index(r.run_index);
    run->set_state(internal::ToProto(r.state));
    run->set_kind(std::string(kind.name()));
    kind.SetRunFactors(r, *run);
    run->set_instance(r.instance);
    for (const dolsim::v1::FactorLevel& level : spec::ParseFactorLevelsJson(r.factor_levels)) {
      *run->add_factor_levels() = level;
    }
    if (r.state == storage::RunState::kRunning) {
      if (auto it = reached.find(r.id); it != reached.end()) run->set_simulated_s(it->second);
    } else if (r.simulated_s.has_value()) {  // SUCCEEDED, or CANCELLED while it ran
      run->set_simulated_s(*r.simulated_s);
    } else if (r.state == storage::RunState::kSucceeded) {  // rows from before schema version 3
      run->set_simulated_s(duration_s);
    }
    run->set_wall_seconds(r.wall_seconds.value_or(0));
    run->set_error(r.error);
    if (r.state != storage::RunState::kQueued && !r.placement.kind.empty()) {
      internal::FillPlacement(r.placement, run->mutable_placement());
    }
  }
  if (more) {
    response.set_next_page_token(
        internal::RunPageToken("runs", request.experiment_id(), rows.back().run_index));
  }
  return response;
}

absl::StatusOr<dolsim::v1::ExperimentEvent> ExperimentEventNow(JobManager& jobs,
                                                               int64_t experiment_id) {
  RETURN_IF_ERROR(RequireId(experiment_id, "id"));
  ASSIGN_OR_RETURN(dolsim::v1::Experiment e, ReadExperiment(jobs, experiment_id));
  dolsim::v1::ExperimentEvent event;
  if (e.state() == dolsim::v1::RUNNING || e.state() == dolsim::v1::QUEUED) {
    event.set_eta_s(jobs.EtaSeconds(experiment_id));
  }
  *event.mutable_experiment() = std::move(e);
  return event;
}

}  // namespace dolsim::service

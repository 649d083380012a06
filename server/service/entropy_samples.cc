// ListEntropySamples (issue 13): the entropy of an experiment's SANET runs at given times, a page
// of runs a call, for the dashboard's Fig. 6.9 box plots (one request per 1,000 runs instead of
// one GetEntropyTrace per run).
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/common/strings.h"
#include "dolsim/service/traces.h"
#include "dolsim/tasks/task.h"
#include "server/service/service_util.h"

namespace dolsim::service {

absl::StatusOr<dolsim::v1::ListEntropySamplesResponse> ListEntropySamples(
    JobManager& jobs, const dolsim::v1::ListEntropySamplesRequest& request) {
  RETURN_IF_ERROR(internal::RequireId(request.experiment_id(), "experiment_id"));
  const int n_times = request.times_s_size();
  if (n_times < 1 || n_times > kMaxEntropySampleTimes) {
    return absl::InvalidArgumentError(absl::StrCat("times_s: ", n_times,
                                                   " times is out of range; allowed [1, ",
                                                   kMaxEntropySampleTimes, "]"));
  }
  double last_time = 0;
  for (int i = 0; i < n_times; ++i) {
    const double t = request.times_s(i);
    if (!std::isfinite(t) || t < 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          "times_s[", i, "]: ", internal::FormatDouble(t), " is out of range; allowed [0, inf)"));
    }
    last_time = std::max(last_time, t);
  }
  ASSIGN_OR_RETURN(int page_size, internal::PageSize(request.page_size(),
                                                     kDefaultEntropySamplesPageSize,
                                                     kMaxEntropySamplesPageSize));
  ASSIGN_OR_RETURN(int64_t after_index, internal::RunPageStart(request.page_token(),
                                                               "entropy samples",
                                                               request.experiment_id()));
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  ASSIGN_OR_RETURN(storage::ExperimentRow experiment,
                   internal::FindExperiment(*reader, request.experiment_id()));
  // Entropy samples are samples of GetEntropyTrace: experiments of the kind whose runs it reads.
  ASSIGN_OR_RETURN(const tasks::Task* kind, tasks::TaskNamed(experiment.kind));
  const tasks::Task* serving = tasks::TaskServing("GetEntropyTrace");
  if (kind != serving) {
    return absl::FailedPreconditionError(absl::StrCat(
        "experiment ", experiment.id, " is a ", ToAbsl(kind->RunsAdjective()),
        " experiment: entropy samples exist for ",
        serving != nullptr ? ToAbsl(serving->Title()) : "no", " experiments (use ListRunResults)"));
  }
  ASSIGN_OR_RETURN(std::vector<storage::RunRow> rows,
                   reader->ListRuns(request.experiment_id(), after_index, page_size + 1));
  const bool more = rows.size() > static_cast<size_t>(page_size);
  if (more) rows.resize(static_cast<size_t>(page_size));
  dolsim::v1::ListEntropySamplesResponse response;
  for (const storage::RunRow& r : rows) {
    if (r.state != storage::RunState::kSucceeded) continue;
    // One range scan of the run's trace, up to the last time asked for.
    ASSIGN_OR_RETURN(std::vector<storage::EntropyRow> trace,
                     reader->GetEntropyTrace(r.id, -std::numeric_limits<double>::infinity(),
                                             last_time));
    dolsim::v1::RunEntropySamples* out = response.add_runs();
    out->set_run_id(r.id);
    out->set_robots(r.group_size);  // a SANET run's robots and help density (storage/rows.h)
    out->set_help_density(r.density);
    for (int i = 0; i < n_times; ++i) {
      const double t = request.times_s(i);
      // The last sample at or before t (the trace is in time order).
      auto it = std::upper_bound(trace.begin(), trace.end(), t,
                                 [](double v, const storage::EntropyRow& e) { return v < e.t_s; });
      if (it == trace.begin()) continue;
      --it;
      dolsim::v1::EntropyPoint* p = out->add_points();
      p->set_t_s(t);
      p->set_single_linkage(it->single_linkage);
      p->set_balch_cu(it->balch_cu);
    }
  }
  if (more) {
    response.set_next_page_token(internal::RunPageToken("entropy samples", request.experiment_id(),
                                                        rows.back().run_index));
  }
  return response;
}

}  // namespace dolsim::service

#include "dolsim/service/traces.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/sanet/sanet_config.h"
#include "dolsim/spec/factors.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/tasks/task.h"
#include "dolsim/service/experiments.h"
#include "server/service/page_token.h"
#include "server/service/service_util.h"

namespace dolsim::service {

using internal::FormatDouble;
using internal::RequireId;

namespace {

constexpr double kMaxGridPoints = 1e7;  // storage's ResamplePl limit
constexpr double kDefaultTimeBinS = 100;
constexpr int kDefaultValueBins = 20;
constexpr double kDefaultMeanRestMaxS = 700;
constexpr double kDefaultTaskTimeBinS = 600;

struct RunAndSpec {
  storage::RunRow run;
  dolsim::v1::ExperimentSpec spec;
};

absl::StatusOr<RunAndSpec> FindRun(storage::Database& reader, int64_t run_id) {
  absl::StatusOr<storage::RunRow> run = reader.GetRun(run_id);
  if (!run.ok()) {
    if (run.status().code() == absl::StatusCode::kNotFound) {
      return absl::NotFoundError(absl::StrCat("run ", run_id, " not found"));
    }
    return run.status();
  }
  ASSIGN_OR_RETURN(storage::ExperimentRow experiment, reader.GetExperiment(run->experiment_id));
  ASSIGN_OR_RETURN(dolsim::v1::ExperimentSpec spec, internal::SpecOf(experiment));
  return RunAndSpec{*std::move(run), std::move(spec)};
}

// The spec the run ran: its experiment's at the run's factor levels (sweeps), so that a swept
// field (the mote grid, say) is the run's own value. DataLoss if the stored levels do not match.
absl::StatusOr<dolsim::v1::ExperimentSpec> SpecOfRun(const RunAndSpec& found) {
  if (found.spec.factors_size() == 0) return found.spec;
  const std::vector<dolsim::v1::FactorLevel> levels =
      spec::ParseFactorLevelsJson(found.run.factor_levels);
  absl::StatusOr<std::vector<int>> indices = spec::LevelIndices(found.spec, levels);
  if (!indices.ok()) {
    return absl::DataLossError(absl::StrCat("run ", found.run.id, ": stored factor levels ",
                                            found.run.factor_levels, ": ",
                                            indices.status().message()));
  }
  return spec::SpecAtLevels(found.spec, *indices);
}

// A distribution's cell of a sweep, named by the request's factor_levels ("path=value" each):
// none, the runs of every level (the answer of a release before sweeps could be asked, kept for
// old clients and databases), or one level of every factor. The level indices (empty when none
// are named) and the text the cell's runs store (unset when none are named).
struct CellLevels {
  std::vector<int> indices;
  std::optional<std::string> stored;
};
absl::StatusOr<CellLevels> CellLevelsOf(
    const dolsim::v1::ExperimentSpec& spec,
    const google::protobuf::RepeatedPtrField<std::string>& named) {
  const std::vector<std::string> texts(named.begin(), named.end());
  ASSIGN_OR_RETURN(std::vector<int> indices,
                   spec::MatchFactorLevels(spec, texts, "factor_levels"));
  CellLevels out;
  if (named.empty()) return out;
  RETURN_IF_ERROR(spec::RequireEveryFactor(spec, indices, "factor_levels"));
  out.stored = spec::FactorLevelsJson(spec::FactorLevelsAt(spec, indices));
  out.indices = std::move(indices);
  return out;
}

// InvalidArgument naming run_id unless the run's kind serves the call (Task::TraceCalls).
absl::Status RequireKind(const RunAndSpec& found, std::string_view call) {
  return tasks::RequireTraceCall(tasks::TaskFor(found.spec), found.run.id, call);
}

std::string_view StateName(int32_t state) {
  switch (state) {
    case 0:
      return "REST";
    case 1:
      return "SEARCH";
    case 2:
      return "RETRIEVE";
    case 3:
      return "DEPOSIT";
    case 4:
      return "GIVE_UP";
    default:
      return "UNKNOWN";
  }
}

std::string RobotField(const std::optional<int32_t>& robot) {
  return robot.has_value() ? absl::StrCat(*robot) : std::string();
}

// Appends up to `want` of rows (PlSample or PlChangeRow, read with limit want + 1) to chunk, drops
// the rest from rows, and says whether there was more.
template <typename Row>
bool AppendPoints(std::vector<Row>& rows, int want, dolsim::v1::PlTraceChunk* chunk) {
  const bool more = rows.size() > static_cast<size_t>(want);
  if (more) rows.resize(static_cast<size_t>(want));
  for (const Row& r : rows) {
    dolsim::v1::PlPoint* p = chunk->add_points();
    p->set_robot(r.robot);
    p->set_t_s(r.t_s);
    p->set_pl(r.pl);
    if (!std::isnan(r.tl_s)) p->set_tl_s(r.tl_s);
  }
  return more;
}

}  // namespace

// --- GetPlTrace ---

absl::StatusOr<std::unique_ptr<PlTraceCursor>> PlTraceCursor::Open(
    JobManager& jobs, const dolsim::v1::GetPlTraceRequest& request) {
  RETURN_IF_ERROR(RequireId(request.run_id(), "run_id"));
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  ASSIGN_OR_RETURN(RunAndSpec found, FindRun(*reader, request.run_id()));
  RETURN_IF_ERROR(RequireKind(found, "GetPlTrace"));
  const storage::RunRow& run = found.run;

  std::unique_ptr<PlTraceCursor> c(new PlTraceCursor(jobs));
  c->run_id_ = run.id;
  if (request.has_robot()) {
    if (request.robot() < 0 || request.robot() >= run.group_size) {
      return absl::InvalidArgumentError(absl::StrCat("robot: ", request.robot(),
                                                     " is out of range; allowed [0, ",
                                                     run.group_size - 1, "] for run ", run.id));
    }
    c->robot_ = request.robot();
  }
  const double step = request.step_s();
  if (!std::isfinite(step) || step < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "step_s: ", FormatDouble(step),
        " is out of range; allowed >= 0 (0 = the change points, > 0 = resampling step in s)"));
  }
  c->step_s_ = step;
  const double duration = spec::RunDurationS(found.spec);
  const double inf = std::numeric_limits<double>::infinity();
  c->from_s_ = request.has_from_s() ? request.from_s() : (step > 0 ? 0.0 : -inf);
  c->to_s_ = request.has_to_s() ? request.to_s() : (step > 0 ? duration : inf);
  if (std::isnan(c->from_s_)) return absl::InvalidArgumentError("from_s: NaN is not a time");
  if (std::isnan(c->to_s_)) return absl::InvalidArgumentError("to_s: NaN is not a time");
  if (c->from_s_ > c->to_s_) {
    return absl::InvalidArgumentError(absl::StrCat("from_s: ", FormatDouble(c->from_s_),
                                                   " is after to_s ", FormatDouble(c->to_s_)));
  }
  if (step > 0) {
    if (!std::isfinite(c->from_s_)) {
      return absl::InvalidArgumentError("from_s: must be finite when resampling (step_s > 0)");
    }
    if (!std::isfinite(c->to_s_)) {
      return absl::InvalidArgumentError("to_s: must be finite when resampling (step_s > 0)");
    }
    if ((c->to_s_ - c->from_s_) / step >= kMaxGridPoints) {
      return absl::InvalidArgumentError(absl::StrCat(
          "step_s: ", FormatDouble(step), " gives more than ", kMaxGridPoints,
          " grid points over [", FormatDouble(c->from_s_), ", ", FormatDouble(c->to_s_), "]"));
    }
  }
  ASSIGN_OR_RETURN(int page_size,
      internal::PageSize(request.page_size(), kMaxPlTracePageSize, kMaxPlTracePageSize));
  c->page_size_ = page_size;

  if (!request.page_token().empty()) {
    ASSIGN_OR_RETURN(std::vector<std::string> f,
        internal::DecodePageToken(request.page_token(), "pl", 8));
    const std::vector<std::string>& v = f;
    if (v[0] != absl::StrCat(c->run_id_) || v[1] != RobotField(c->robot_) ||
        v[2] != FormatDouble(c->from_s_) || v[3] != FormatDouble(c->to_s_) ||
        v[4] != FormatDouble(c->step_s_)) {
      return absl::InvalidArgumentError(
          "page_token: was issued for another request (run_id, robot, from_s, to_s and step_s "
          "must stay the same across pages)");
    }
    ASSIGN_OR_RETURN(int64_t robot, internal::ParseInt64Field(v[5]));
    if (step > 0) {
      ASSIGN_OR_RETURN(int64_t index, internal::ParseInt64Field(v[6]));
      c->after_grid_ = storage::PlGridKey{static_cast<int32_t>(robot), index};
    } else {
      absl::StatusOr<double> t = internal::ParseDoubleField(v[6]);
      absl::StatusOr<int64_t> seq = internal::ParseInt64Field(v[7]);
      if (!t.ok()) return t.status();
      if (!seq.ok()) return seq.status();
      c->after_change_ = storage::PlKey{static_cast<int32_t>(robot), *t, *seq};
    }
  }
  return c;
}

std::string PlTraceCursor::Token() const {
  std::vector<std::string> f = {absl::StrCat(run_id_), RobotField(robot_), FormatDouble(from_s_),
                                FormatDouble(to_s_), FormatDouble(step_s_)};
  if (after_grid_.has_value()) {
    f.push_back(absl::StrCat(after_grid_->robot));
    f.push_back(absl::StrCat(after_grid_->index));
    f.push_back("");
  } else {
    f.push_back(absl::StrCat(after_change_->robot));
    f.push_back(FormatDouble(after_change_->t_s));
    f.push_back(absl::StrCat(after_change_->seq));
  }
  return internal::EncodePageToken("pl", f);
}

absl::StatusOr<bool> PlTraceCursor::Next(dolsim::v1::PlTraceChunk* chunk) {
  chunk->Clear();
  if (done_) return false;
  const int want = std::min(kMaxPlTraceChunk, page_size_ - sent_);
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs_.readers().Acquire());
  bool more = false;
  if (step_s_ > 0) {
    storage::ResampleQuery q;
    q.run_id = run_id_;
    q.robot = robot_;
    q.from_s = from_s_;
    q.to_s = to_s_;
    q.step_s = step_s_;
    q.after = after_grid_;
    q.limit = want + 1;  // one more: whether anything follows
    ASSIGN_OR_RETURN(std::vector<storage::PlSample> rows, reader->ResamplePlPage(q));
    more = AppendPoints(rows, want, chunk);
    if (!rows.empty()) after_grid_ = storage::KeyOf(rows.back());
  } else {
    storage::PlQuery q;
    q.run_id = run_id_;
    q.robot = robot_;
    q.from_s = from_s_;
    q.to_s = to_s_;
    q.after = after_change_;
    q.limit = want + 1;
    ASSIGN_OR_RETURN(std::vector<storage::PlChangeRow> rows, reader->GetPlChanges(q));
    more = AppendPoints(rows, want, chunk);
    if (!rows.empty()) after_change_ = storage::KeyOf(rows.back());
  }
  sent_ += chunk->points_size();
  if (!more) {
    done_ = true;
  } else if (sent_ >= page_size_) {
    chunk->set_next_page_token(Token());
    done_ = true;
  }
  return true;
}

// --- ExportTrace ---

absl::StatusOr<std::unique_ptr<TraceCsvCursor>> TraceCsvCursor::Open(
    JobManager& jobs, const dolsim::v1::ExportTraceRequest& request) {
  RETURN_IF_ERROR(RequireId(request.run_id(), "run_id"));
  if (!dolsim::v1::ExportTraceRequest::Kind_IsValid(request.kind())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "kind: ", request.kind(), " is not a trace kind; allowed PL, TRANSITIONS, ENTROPY, TASKS"));
  }
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  absl::StatusOr<storage::RunRow> run = reader->GetRun(request.run_id());
  if (!run.ok()) {
    if (run.status().code() == absl::StatusCode::kNotFound) {
      return absl::NotFoundError(absl::StrCat("run ", request.run_id(), " not found"));
    }
    return run.status();
  }
  std::unique_ptr<TraceCsvCursor> c(new TraceCsvCursor(jobs));
  c->run_id_ = run->id;
  c->transitions_ = request.kind() == dolsim::v1::ExportTraceRequest::TRANSITIONS;
  c->entropy_ = request.kind() == dolsim::v1::ExportTraceRequest::ENTROPY;
  c->tasks_ = request.kind() == dolsim::v1::ExportTraceRequest::TASKS;
  return c;
}

absl::StatusOr<bool> TraceCsvCursor::Next(std::string* csv) {
  csv->clear();
  if (done_) return false;
  if (!header_sent_) {
    header_sent_ = true;
    *csv = transitions_ ? "robot,seq,t_s,from_state,to_state\n"
           : entropy_   ? "t_s,single_linkage,balch_cu\n"
           : tasks_     ? "t_s,agent,kind,x_m,y_m,p1,p2,p3,p4\n"
                        : "robot,t_s,pl,tl_s\n";
  }
  if (entropy_) {  // a few hundred samples at most: one read
    ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs_.readers().Acquire());
    ASSIGN_OR_RETURN(std::vector<storage::EntropyRow> rows, reader->GetEntropyTrace(run_id_));
    for (const storage::EntropyRow& e : rows) {
      absl::StrAppend(csv, FormatDouble(e.t_s), ",", FormatDouble(e.single_linkage), ",",
                      FormatDouble(e.balch_cu), "\n");
    }
    done_ = true;
    return true;
  }
  if (tasks_) {
    ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs_.readers().Acquire());
    storage::SnapshotQuery q;
    q.run_id = run_id_;
    q.after = after_snapshot_;
    q.limit = kCsvChunkRows;
    ASSIGN_OR_RETURN(std::vector<storage::TaskSnapshotRow> rows, reader->GetTaskSnapshots(q));
    for (const storage::TaskSnapshotRow& t : rows) {
      absl::StrAppend(csv, FormatDouble(t.t_s), ",", t.agent, ",", t.kind == 1 ? "ROBOT" : "MOTE",
                      ",", FormatDouble(t.x_m), ",", FormatDouble(t.y_m));
      for (double p : t.p) absl::StrAppend(csv, ",", FormatDouble(p));
      absl::StrAppend(csv, "\n");
    }
    if (!rows.empty()) after_snapshot_ = storage::KeyOf(rows.back());
    if (rows.size() < static_cast<size_t>(kCsvChunkRows)) done_ = true;
    return true;
  }
  if (transitions_) {
    if (next_transition_ == 0 && transitions_rows_.empty()) {
      ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs_.readers().Acquire());
      ASSIGN_OR_RETURN(std::vector<storage::TransitionRow> rows,
          reader->GetTransitions(run_id_, std::nullopt));
      transitions_rows_ = std::move(rows);
    }
    const size_t end =
        std::min(transitions_rows_.size(), next_transition_ + static_cast<size_t>(kCsvChunkRows));
    for (; next_transition_ < end; ++next_transition_) {
      const storage::TransitionRow& t = transitions_rows_[next_transition_];
      absl::StrAppend(csv, t.robot, ",", t.seq, ",", FormatDouble(t.t_s), ",",
                      internal::ToAbsl(StateName(t.from_state)), ",",
                      internal::ToAbsl(StateName(t.to_state)), "\n");
    }
    if (next_transition_ >= transitions_rows_.size()) done_ = true;
    return true;
  }
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs_.readers().Acquire());
  storage::PlQuery q;
  q.run_id = run_id_;
  q.after = after_;
  q.limit = kCsvChunkRows;
  ASSIGN_OR_RETURN(std::vector<storage::PlChangeRow> rows, reader->GetPlChanges(q));
  for (const storage::PlChangeRow& r : rows) {
    absl::StrAppend(csv, r.robot, ",", FormatDouble(r.t_s), ",", FormatDouble(r.pl), ",",
                    std::isnan(r.tl_s) ? std::string() : FormatDouble(r.tl_s), "\n");
  }
  if (!rows.empty()) after_ = storage::KeyOf(rows.back());
  if (rows.size() < static_cast<size_t>(kCsvChunkRows)) done_ = true;
  return true;
}

namespace {

// The stored result of a SUCCEEDED run (GetRunResult, ListRunResults), by its kind.
absl::StatusOr<dolsim::v1::RunResult> StoredRunResult(storage::Database& reader,
                                                      const storage::RunRow& run,
                                                      const storage::ExperimentRow& experiment) {
  ASSIGN_OR_RETURN(const tasks::Task* kind, tasks::TaskNamed(experiment.kind));
  return kind->StoredResult(reader, run);
}

}  // namespace

// --- GetRunResult ---

absl::StatusOr<dolsim::v1::RunResult> GetRunResult(JobManager& jobs,
                                                   const dolsim::v1::GetRunResultRequest& request) {
  RETURN_IF_ERROR(RequireId(request.run_id(), "run_id"));
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  absl::StatusOr<storage::RunRow> run = reader->GetRun(request.run_id());
  if (!run.ok()) {
    if (run.status().code() == absl::StatusCode::kNotFound) {
      return absl::NotFoundError(absl::StrCat("run ", request.run_id(), " not found"));
    }
    return run.status();
  }
  if (run->state != storage::RunState::kSucceeded) {
    return absl::FailedPreconditionError(
        absl::StrCat("run ", run->id, " is ", internal::ToAbsl(storage::ToString(run->state)),
                     ": a result exists once it has SUCCEEDED"));
  }
  ASSIGN_OR_RETURN(storage::ExperimentRow experiment, reader->GetExperiment(run->experiment_id));
  return StoredRunResult(*reader, *run, experiment);
}

absl::StatusOr<dolsim::v1::ListRunResultsResponse> ListRunResults(
    JobManager& jobs, const dolsim::v1::ListRunResultsRequest& request) {
  RETURN_IF_ERROR(RequireId(request.experiment_id(), "experiment_id"));
  ASSIGN_OR_RETURN(int page_size, internal::PageSize(request.page_size(), kDefaultResultsPageSize,
                                                     kMaxResultsPageSize));
  ASSIGN_OR_RETURN(int64_t after_index,
                   internal::RunPageStart(request.page_token(), "results", request.experiment_id()));
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  ASSIGN_OR_RETURN(storage::ExperimentRow experiment,
                   internal::FindExperiment(*reader, request.experiment_id()));
  ASSIGN_OR_RETURN(std::vector<storage::RunRow> rows,
                   reader->ListRuns(request.experiment_id(), after_index, page_size + 1));
  const bool more = rows.size() > static_cast<size_t>(page_size);
  if (more) rows.resize(static_cast<size_t>(page_size));
  dolsim::v1::ListRunResultsResponse response;
  for (const storage::RunRow& r : rows) {
    if (r.state != storage::RunState::kSucceeded) continue;
    ASSIGN_OR_RETURN(*response.add_results(),
                     StoredRunResult(*reader, r, experiment));
  }
  if (more) {
    response.set_next_page_token(
        internal::RunPageToken("results", request.experiment_id(), rows.back().run_index));
  }
  return response;
}

// --- GetExperimentSummary ---

absl::StatusOr<dolsim::v1::ExperimentSummary> GetExperimentSummary(
    JobManager& jobs, const dolsim::v1::GetExperimentSummaryRequest& request) {
  RETURN_IF_ERROR(RequireId(request.experiment_id(), "experiment_id"));
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  ASSIGN_OR_RETURN(storage::ExperimentRow e,
      internal::FindExperiment(*reader, request.experiment_id()));
  return tasks::SummarizeExperiment(*reader, e.id);
}

namespace {

// The time and value bins of a distribution request (GetPlDistribution, GetTaskDistribution):
// 0 means the default; the messages name the request's fields.
struct HistogramBins {
  double time_bin_s;
  double duration_s;
  int time_bins;
  int value_bins;
};
absl::StatusOr<HistogramBins> ParseHistogramBins(double requested_time_bin_s,
                                                 double default_time_bin_s, double duration_s,
                                                 int requested_value_bins) {
  HistogramBins b{requested_time_bin_s, duration_s, 0, requested_value_bins};
  if (b.time_bin_s == 0) b.time_bin_s = default_time_bin_s;
  if (!std::isfinite(b.time_bin_s) || b.time_bin_s < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("time_bin_s: ", FormatDouble(b.time_bin_s),
                     " is out of range; allowed > 0 (0 = default ",
                     FormatDouble(default_time_bin_s), ")"));
  }
  const double bins_exact = duration_s / b.time_bin_s;
  if (bins_exact > kMaxDistributionTimeBins) {
    return absl::InvalidArgumentError(absl::StrCat(
        "time_bin_s: ", FormatDouble(b.time_bin_s), " gives more than ",
        kMaxDistributionTimeBins, " time bins over ", FormatDouble(duration_s), " s"));
  }
  b.time_bins = std::max(1, static_cast<int>(std::ceil(bins_exact - 1e-9)));
  if (b.value_bins == 0) b.value_bins = kDefaultValueBins;
  if (b.value_bins < 0 || b.value_bins > kMaxDistributionValueBins) {
    return absl::InvalidArgumentError(
        absl::StrCat("value_bins: ", requested_value_bins, " is out of range; allowed [1, ",
                     kMaxDistributionValueBins, "] (0 = default ", kDefaultValueBins, ")"));
  }
  return b;
}

}  // namespace

// --- GetPlDistribution ---

absl::StatusOr<dolsim::v1::PlDistribution> GetPlDistribution(
    JobManager& jobs, const dolsim::v1::GetPlDistributionRequest& request) {
  using Request = dolsim::v1::GetPlDistributionRequest;
  RETURN_IF_ERROR(RequireId(request.experiment_id(), "experiment_id"));
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  ASSIGN_OR_RETURN(storage::ExperimentRow e,
      internal::FindExperiment(*reader, request.experiment_id()));
  ASSIGN_OR_RETURN(dolsim::v1::ExperimentSpec spec, internal::SpecOf(e));
  RETURN_IF_ERROR(
      tasks::RequireDistributionCall(tasks::TaskFor(spec), e.id, "GetPlDistribution"));
  const dolsim::v1::ForagingSpec& f = spec.foraging();

  // The cell: each factor must be one of the experiment's levels.
  dolsim::v1::RestPolicy policy = dolsim::v1::REST_POLICY_UNSPECIFIED;
  std::vector<std::string> policies;
  for (int p : f.policies()) {
    policies.push_back(dolsim::v1::RestPolicy_Name(static_cast<dolsim::v1::RestPolicy>(p)));
  }
  if (!dolsim::v1::RestPolicy_Parse(request.policy(), &policy) ||
      std::find(f.policies().begin(), f.policies().end(), policy) == f.policies().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("policy: '", request.policy(), "' is not a level of experiment ", e.id,
                     "; allowed [", absl::StrJoin(policies, ", "), "]"));
  }
  if (std::find(f.group_sizes().begin(), f.group_sizes().end(), request.group_size()) ==
      f.group_sizes().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("group_size: ", request.group_size(), " is not a level of experiment ", e.id,
                     "; allowed [", absl::StrJoin(f.group_sizes(), ", "), "]"));
  }
  std::optional<double> density;
  for (double d : f.densities()) {
    if (std::abs(d - request.density()) <= 1e-12 * std::max(1.0, std::abs(d))) density = d;
  }
  if (!density.has_value()) {
    std::vector<std::string> levels;
    for (double d : f.densities()) levels.push_back(FormatDouble(d));
    return absl::InvalidArgumentError(
        absl::StrCat("density: ", FormatDouble(request.density()), " is not a level of experiment ",
                     e.id, "; allowed [", absl::StrJoin(levels, ", "), "]"));
  }
  ASSIGN_OR_RETURN(const CellLevels levels, CellLevelsOf(spec, request.factor_levels()));
  if (!Request::Value_IsValid(request.value())) {
    return absl::InvalidArgumentError(
        absl::StrCat("value: ", request.value(), " is not a value kind; allowed PL, MEAN_REST_S"));
  }
  const bool mean_rest = request.value() == Request::MEAN_REST_S;

  ASSIGN_OR_RETURN(HistogramBins bins,
      ParseHistogramBins(
      request.time_bin_s(), kDefaultTimeBinS, f.duration_s(), request.value_bins()));
  const double time_bin = bins.time_bin_s;
  const double duration = bins.duration_s;
  const int time_bins = bins.time_bins;
  const int value_bins = bins.value_bins;
  // Default value range: P_min .. P_max of the cell's rule (the variable-delta bounds for rules
  // without them), or 0 .. 700 s for the mean rest time.
  double value_min = 0, value_max = kDefaultMeanRestMaxS;
  if (!mean_rest) {
    std::vector<spec::RunPlan> plans = spec::ExpandRuns(spec, 1);
    const auto plan = std::find_if(plans.begin(), plans.end(), [&](const spec::RunPlan& p) {
      const spec::ForagingFactors& factors = p.foraging();
      return factors.policy == policy && factors.group_size == request.group_size() &&
             factors.density == *density &&
             (levels.indices.empty() || p.factor_level_indices == levels.indices);
    });
    foraging::ForagingRunConfig config = spec::ToForagingRunConfig(spec, *plan);
    value_min = config.policy.variable_delta.p_min;
    value_max = config.policy.variable_delta.p_max;
    if (policy == dolsim::v1::FIXED_DELTA) {
      value_min = config.policy.fixed_delta.p_min;
      value_max = config.policy.fixed_delta.p_max;
    }
  }
  if (request.has_value_min()) value_min = request.value_min();
  if (request.has_value_max()) value_max = request.value_max();
  if (!std::isfinite(value_min) || !std::isfinite(value_max) || value_min >= value_max) {
    return absl::InvalidArgumentError(absl::StrCat("value_min: ", FormatDouble(value_min),
                                                   " must be finite and below value_max ",
                                                   FormatDouble(value_max)));
  }

  dolsim::v1::PlDistribution out;
  for (int k = 0; k < time_bins; ++k) out.add_time_edges_s(k * time_bin);
  out.add_time_edges_s(duration);
  const double width = (value_max - value_min) / value_bins;
  for (int v = 0; v < value_bins; ++v) out.add_value_edges(value_min + v * width);
  out.add_value_edges(value_max);

  storage::CellKey cell;
  cell.policy = dolsim::v1::RestPolicy_Name(policy);
  cell.robot_kind = dolsim::v1::RobotModel_Name(f.robot());
  cell.group_size = request.group_size();
  cell.density = *density;
  cell.factor_levels = levels.stored;
  std::set<int64_t> runs;
  std::vector<int32_t> counts(static_cast<size_t>(value_bins));
  for (int k = 0; k < time_bins; ++k) {
    ASSIGN_OR_RETURN(std::vector<storage::CellSample> samples,
        reader->PlAtTime(e.id, cell, k * time_bin));
    std::fill(counts.begin(), counts.end(), 0);
    for (const storage::CellSample& s : samples) {
      runs.insert(s.run_id);
      double v = s.pl;
      if (mean_rest) {
        v = !std::isnan(s.tl_s) ? s.tl_s
            : s.pl > 0          ? 1.0 / s.pl
                                : std::numeric_limits<double>::infinity();
      }
      int bin = 0;
      if (v >= value_max) {
        bin = value_bins - 1;
      } else if (v > value_min) {
        bin = std::clamp(static_cast<int>((v - value_min) / width), 0, value_bins - 1);
      }
      ++counts[static_cast<size_t>(bin)];
    }
    dolsim::v1::PlDistribution::Row* row = out.add_counts();
    for (int32_t c : counts) row->add_counts(c);
  }
  out.set_runs(static_cast<int32_t>(runs.size()));
  return out;
}

// --- SANET: GetEntropyTrace, GetTaskSnapshots, GetTaskDistribution ---

namespace {

// The window of a SANET trace call; an absent bound is -inf / +inf (so `from_s > to_s` only
// refuses two given bounds). Doubles, not optionals: GCC's -Wmaybe-uninitialized took an
// optional's payload for uninitialised here.
absl::Status CheckWindow(double from_s, double to_s) {
  if (std::isnan(from_s)) return absl::InvalidArgumentError("from_s: NaN is not a time");
  if (std::isnan(to_s)) return absl::InvalidArgumentError("to_s: NaN is not a time");
  if (from_s > to_s) {
    return absl::InvalidArgumentError(absl::StrCat("from_s: ", FormatDouble(from_s),
                                                   " is after to_s ", FormatDouble(to_s)));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<dolsim::v1::EntropyTrace> GetEntropyTrace(
    JobManager& jobs, const dolsim::v1::GetEntropyTraceRequest& request) {
  RETURN_IF_ERROR(RequireId(request.run_id(), "run_id"));
  const double inf = std::numeric_limits<double>::infinity();
  const double from_s = request.has_from_s() ? request.from_s() : -inf;
  const double to_s = request.has_to_s() ? request.to_s() : inf;
  RETURN_IF_ERROR(CheckWindow(from_s, to_s));
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  ASSIGN_OR_RETURN(RunAndSpec found, FindRun(*reader, request.run_id()));
  RETURN_IF_ERROR(RequireKind(found, "GetEntropyTrace"));
  ASSIGN_OR_RETURN(std::vector<storage::EntropyRow> rows,
      reader->GetEntropyTrace(found.run.id, from_s, to_s));
  dolsim::v1::EntropyTrace out;
  out.set_run_id(found.run.id);
  for (const storage::EntropyRow& e : rows) {
    dolsim::v1::EntropyPoint* p = out.add_points();
    p->set_t_s(e.t_s);
    p->set_single_linkage(e.single_linkage);
    p->set_balch_cu(e.balch_cu);
  }
  return out;
}

absl::StatusOr<dolsim::v1::TaskSnapshots> GetTaskSnapshots(
    JobManager& jobs, const dolsim::v1::GetTaskSnapshotsRequest& request) {
  RETURN_IF_ERROR(RequireId(request.run_id(), "run_id"));
  const double inf = std::numeric_limits<double>::infinity();
  const double from_s = request.has_from_s() ? request.from_s() : -inf;
  const double to_s = request.has_to_s() ? request.to_s() : inf;
  RETURN_IF_ERROR(CheckWindow(from_s, to_s));
  ASSIGN_OR_RETURN(int page_size, internal::PageSize(request.page_size(),
                                                    kMaxTaskSnapshotsPageSize,
                                                    kMaxTaskSnapshotsPageSize));
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  ASSIGN_OR_RETURN(RunAndSpec found, FindRun(*reader, request.run_id()));
  RETURN_IF_ERROR(RequireKind(found, "GetTaskSnapshots"));
  const storage::RunRow& run = found.run;
  if (request.has_agent()) {
    // The run's own grid: a sweep over scenario.moteGridN gives each level another.
    ASSIGN_OR_RETURN(const dolsim::v1::ExperimentSpec run_spec, SpecOfRun(found));
    const int grid = run_spec.sanet().scenario().has_mote_grid_n()
                         ? run_spec.sanet().scenario().mote_grid_n()
                         : sanet::ScenarioConfig{}.mote_grid_n;
    const int agents = grid * grid + run.group_size;
    if (request.agent() < 0 || request.agent() >= agents) {
      return absl::InvalidArgumentError(absl::StrCat("agent: ", request.agent(),
                                                     " is out of range; allowed [0, ", agents - 1,
                                                     "] for run ", run.id));
    }
  }
  storage::SnapshotQuery q;
  q.run_id = run.id;
  if (request.has_agent()) q.agent = request.agent();
  q.from_s = from_s;
  q.to_s = to_s;
  q.limit = page_size + 1;  // one more: whether a next page exists
  const std::string request_key =
      absl::StrCat(run.id, ",", request.has_agent() ? absl::StrCat(request.agent()) : "", ",",
                   FormatDouble(q.from_s), ",", FormatDouble(q.to_s));
  if (!request.page_token().empty()) {
    ASSIGN_OR_RETURN(std::vector<std::string> f,
        internal::DecodePageToken(request.page_token(), "tasks", 3));
    if (f[0] != request_key) {
      return absl::InvalidArgumentError(
          "page_token: was issued for another request (run_id, agent, from_s and to_s must stay "
          "the same across pages)");
    }
    absl::StatusOr<double> t = internal::ParseDoubleField(f[1]);
    absl::StatusOr<int64_t> agent = internal::ParseInt64Field(f[2]);
    if (!t.ok()) return t.status();
    if (!agent.ok()) return agent.status();
    q.after = storage::SnapshotKey{*t, static_cast<int32_t>(*agent)};
  }
  ASSIGN_OR_RETURN(std::vector<storage::TaskSnapshotRow> rows, reader->GetTaskSnapshots(q));
  const bool more = rows.size() > static_cast<size_t>(page_size);
  if (more) rows.resize(static_cast<size_t>(page_size));
  dolsim::v1::TaskSnapshots out;
  for (const storage::TaskSnapshotRow& t : rows) {
    dolsim::v1::TaskSnapshot* p = out.add_snapshots();
    p->set_t_s(t.t_s);
    p->set_agent(t.agent);
    p->set_kind(t.kind == 1 ? "ROBOT" : "MOTE");
    p->set_x_m(t.x_m);
    p->set_y_m(t.y_m);
    for (double v : t.p) p->add_p(v);
  }
  if (more) {
    out.set_next_page_token(internal::EncodePageToken(
        "tasks", {request_key, FormatDouble(rows.back().t_s), absl::StrCat(rows.back().agent)}));
  }
  return out;
}

absl::StatusOr<dolsim::v1::TaskDistribution> GetTaskDistribution(
    JobManager& jobs, const dolsim::v1::GetTaskDistributionRequest& request) {
  using Request = dolsim::v1::GetTaskDistributionRequest;
  RETURN_IF_ERROR(RequireId(request.experiment_id(), "experiment_id"));
  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, jobs.readers().Acquire());
  ASSIGN_OR_RETURN(storage::ExperimentRow e,
      internal::FindExperiment(*reader, request.experiment_id()));
  ASSIGN_OR_RETURN(dolsim::v1::ExperimentSpec spec, internal::SpecOf(e));
  RETURN_IF_ERROR(
      tasks::RequireDistributionCall(tasks::TaskFor(spec), e.id, "GetTaskDistribution"));
  // The cell: each factor must be one of the experiment's levels.
  const std::vector<int> robot_levels = spec::SanetRobotLevels(spec.sanet());
  if (std::find(robot_levels.begin(), robot_levels.end(), request.robots()) ==
      robot_levels.end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("robots: ", request.robots(), " is not a level of experiment ", e.id,
                     "; allowed [", absl::StrJoin(robot_levels, ", "), "]"));
  }
  std::optional<double> help_density;
  std::vector<std::string> levels;
  for (double d : spec::SanetHelpDensityLevels(spec.sanet())) {
    levels.push_back(FormatDouble(d));
    if (std::abs(d - request.help_density()) <= 1e-12 * std::max(1e-6, std::abs(d))) {
      help_density = d;
    }
  }
  if (!help_density.has_value()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "help_density: ", FormatDouble(request.help_density()), " is not a level of experiment ",
        e.id, "; allowed [", absl::StrJoin(levels, ", "), "]"));
  }
  ASSIGN_OR_RETURN(const CellLevels cell_levels, CellLevelsOf(spec, request.factor_levels()));
  if (!Request::Agents_IsValid(request.agents())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "agents: ", request.agents(), " is not an agent kind; allowed ALL, MOTES, ROBOTS"));
  }
  ASSIGN_OR_RETURN(HistogramBins bins,
      ParseHistogramBins(
      request.time_bin_s(), kDefaultTaskTimeBinS, spec::RunDurationS(spec), request.value_bins()));
  const double time_bin = bins.time_bin_s;
  const double duration = bins.duration_s;
  const int time_bins = bins.time_bins;
  const int value_bins = bins.value_bins;
  if (static_cast<int64_t>(time_bins) * value_bins > 10'000'000) {
    return absl::InvalidArgumentError(absl::StrCat(
        "value_bins: ", value_bins, " x ", time_bins, " time bins is more than 10000000 cells"));
  }
  const double value_min = request.has_value_min() ? request.value_min() : 0.0;
  const double value_max = request.has_value_max() ? request.value_max() : 1.0;
  if (!std::isfinite(value_min) || !std::isfinite(value_max) || value_min >= value_max) {
    return absl::InvalidArgumentError(absl::StrCat("value_min: ", FormatDouble(value_min),
                                                   " must be finite and below value_max ",
                                                   FormatDouble(value_max)));
  }

  storage::TaskHistogramQuery q;
  q.experiment_id = e.id;
  q.robots = request.robots();
  q.help_density = *help_density;
  q.factor_levels = cell_levels.stored;
  if (request.agents() == Request::MOTES) q.kind = 0;
  if (request.agents() == Request::ROBOTS) q.kind = 1;
  q.time_bin_s = time_bin;
  q.time_bins = time_bins;
  q.value_min = value_min;
  q.value_max = value_max;
  q.value_bins = value_bins;
  ASSIGN_OR_RETURN(storage::TaskHistograms h, reader->GetTaskHistograms(q));

  dolsim::v1::TaskDistribution out;
  for (int k = 0; k < time_bins; ++k) out.add_time_edges_s(k * time_bin);
  out.add_time_edges_s(duration);
  const double width = (value_max - value_min) / value_bins;
  for (int v = 0; v < value_bins; ++v) out.add_value_edges(value_min + v * width);
  out.add_value_edges(value_max);
  static constexpr const char* kTaskNames[] = {"T1_TEMPERATURE", "T2_SOUND", "T3_VIDEO",
                                               "T4_HELP"};
  for (int task = 0; task < storage::kSanetTasks; ++task) {
    dolsim::v1::TaskDistribution::Task* t = out.add_tasks();
    t->set_task(kTaskNames[task]);
    const std::vector<int32_t>& c = h.counts[static_cast<size_t>(task)];
    for (int k = 0; k < time_bins; ++k) {
      dolsim::v1::TaskDistribution::Row* row = t->add_counts();
      for (int v = 0; v < value_bins; ++v) {
        row->add_counts(c[static_cast<size_t>(k) * static_cast<size_t>(value_bins) +
                          static_cast<size_t>(v)]);
      }
    }
  }
  out.set_runs(h.runs);
  return out;
}

}  // namespace dolsim::service

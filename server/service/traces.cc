#include "dolsim/service/traces.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/summary/experiment_summary.h"
#include "server/service/service_util.h"

namespace dolsim::service {

using internal::FormatDouble;
using internal::RequireId;

namespace {

constexpr double kMaxGridPoints = 1e7;  // storage's ResamplePl limit
constexpr double kDefaultTimeBinS = 100;
constexpr int kDefaultValueBins = 20;
constexpr double kDefaultMeanRestMaxS = 700;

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
  absl::StatusOr<storage::ExperimentRow> experiment = reader.GetExperiment(run->experiment_id);
  if (!experiment.ok()) return experiment.status();
  absl::StatusOr<dolsim::v1::ExperimentSpec> spec = internal::SpecOf(*experiment);
  if (!spec.ok()) return spec.status();
  return RunAndSpec{*std::move(run), *std::move(spec)};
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

}  // namespace

// --- GetPlTrace ---

absl::StatusOr<std::unique_ptr<PlTraceCursor>> PlTraceCursor::Open(
    JobManager& jobs, const dolsim::v1::GetPlTraceRequest& request) {
  if (absl::Status s = RequireId(request.run_id(), "run_id"); !s.ok()) return s;
  absl::StatusOr<ReaderPool::Lease> reader = jobs.readers().Acquire();
  if (!reader.ok()) return reader.status();
  absl::StatusOr<RunAndSpec> found = FindRun(**reader, request.run_id());
  if (!found.ok()) return found.status();
  const storage::RunRow& run = found->run;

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
  const double duration = found->spec.foraging().duration_s();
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
  absl::StatusOr<int> page_size =
      internal::PageSize(request.page_size(), kMaxPlTracePageSize, kMaxPlTracePageSize);
  if (!page_size.ok()) return page_size.status();
  c->page_size_ = *page_size;

  if (!request.page_token().empty()) {
    absl::StatusOr<std::vector<std::string>> f =
        internal::DecodePageToken(request.page_token(), "pl", 8);
    if (!f.ok()) return f.status();
    const std::vector<std::string>& v = *f;
    if (v[0] != absl::StrCat(c->run_id_) || v[1] != RobotField(c->robot_) ||
        v[2] != FormatDouble(c->from_s_) || v[3] != FormatDouble(c->to_s_) ||
        v[4] != FormatDouble(c->step_s_)) {
      return absl::InvalidArgumentError(
          "page_token: was issued for another request (run_id, robot, from_s, to_s and step_s "
          "must stay the same across pages)");
    }
    absl::StatusOr<int64_t> robot = internal::ParseInt64Field(v[5]);
    if (!robot.ok()) return robot.status();
    if (step > 0) {
      absl::StatusOr<int64_t> index = internal::ParseInt64Field(v[6]);
      if (!index.ok()) return index.status();
      c->after_grid_ = storage::PlGridKey{static_cast<int32_t>(*robot), *index};
    } else {
      absl::StatusOr<double> t = internal::ParseDoubleField(v[6]);
      absl::StatusOr<int64_t> seq = internal::ParseInt64Field(v[7]);
      if (!t.ok()) return t.status();
      if (!seq.ok()) return seq.status();
      c->after_change_ = storage::PlKey{static_cast<int32_t>(*robot), *t, *seq};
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
  absl::StatusOr<ReaderPool::Lease> reader = jobs_.readers().Acquire();
  if (!reader.ok()) return reader.status();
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
    absl::StatusOr<std::vector<storage::PlSample>> rows = (*reader)->ResamplePlPage(q);
    if (!rows.ok()) return rows.status();
    more = rows->size() > static_cast<size_t>(want);
    if (more) rows->resize(static_cast<size_t>(want));
    for (const storage::PlSample& s : *rows) {
      dolsim::v1::PlPoint* p = chunk->add_points();
      p->set_robot(s.robot);
      p->set_t_s(s.t_s);
      p->set_pl(s.pl);
      if (!std::isnan(s.tl_s)) p->set_tl_s(s.tl_s);
    }
    if (!rows->empty()) after_grid_ = storage::KeyOf(rows->back());
  } else {
    storage::PlQuery q;
    q.run_id = run_id_;
    q.robot = robot_;
    q.from_s = from_s_;
    q.to_s = to_s_;
    q.after = after_change_;
    q.limit = want + 1;
    absl::StatusOr<std::vector<storage::PlChangeRow>> rows = (*reader)->GetPlChanges(q);
    if (!rows.ok()) return rows.status();
    more = rows->size() > static_cast<size_t>(want);
    if (more) rows->resize(static_cast<size_t>(want));
    for (const storage::PlChangeRow& r : *rows) {
      dolsim::v1::PlPoint* p = chunk->add_points();
      p->set_robot(r.robot);
      p->set_t_s(r.t_s);
      p->set_pl(r.pl);
      if (!std::isnan(r.tl_s)) p->set_tl_s(r.tl_s);
    }
    if (!rows->empty()) after_change_ = storage::KeyOf(rows->back());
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
  if (absl::Status s = RequireId(request.run_id(), "run_id"); !s.ok()) return s;
  if (!dolsim::v1::ExportTraceRequest::Kind_IsValid(request.kind())) {
    return absl::InvalidArgumentError(
        absl::StrCat("kind: ", request.kind(), " is not a trace kind; allowed PL, TRANSITIONS"));
  }
  absl::StatusOr<ReaderPool::Lease> reader = jobs.readers().Acquire();
  if (!reader.ok()) return reader.status();
  absl::StatusOr<storage::RunRow> run = (*reader)->GetRun(request.run_id());
  if (!run.ok()) {
    if (run.status().code() == absl::StatusCode::kNotFound) {
      return absl::NotFoundError(absl::StrCat("run ", request.run_id(), " not found"));
    }
    return run.status();
  }
  std::unique_ptr<TraceCsvCursor> c(new TraceCsvCursor(jobs));
  c->run_id_ = run->id;
  c->transitions_ = request.kind() == dolsim::v1::ExportTraceRequest::TRANSITIONS;
  return c;
}

absl::StatusOr<bool> TraceCsvCursor::Next(std::string* csv) {
  csv->clear();
  if (done_) return false;
  if (!header_sent_) {
    header_sent_ = true;
    *csv = transitions_ ? "robot,seq,t_s,from_state,to_state\n" : "robot,t_s,pl,tl_s\n";
  }
  if (transitions_) {
    if (next_transition_ == 0 && transitions_rows_.empty()) {
      absl::StatusOr<ReaderPool::Lease> reader = jobs_.readers().Acquire();
      if (!reader.ok()) return reader.status();
      absl::StatusOr<std::vector<storage::TransitionRow>> rows =
          (*reader)->GetTransitions(run_id_, std::nullopt);
      if (!rows.ok()) return rows.status();
      transitions_rows_ = *std::move(rows);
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
  absl::StatusOr<ReaderPool::Lease> reader = jobs_.readers().Acquire();
  if (!reader.ok()) return reader.status();
  storage::PlQuery q;
  q.run_id = run_id_;
  q.after = after_;
  q.limit = kCsvChunkRows;
  absl::StatusOr<std::vector<storage::PlChangeRow>> rows = (*reader)->GetPlChanges(q);
  if (!rows.ok()) return rows.status();
  for (const storage::PlChangeRow& r : *rows) {
    absl::StrAppend(csv, r.robot, ",", FormatDouble(r.t_s), ",", FormatDouble(r.pl), ",",
                    std::isnan(r.tl_s) ? std::string() : FormatDouble(r.tl_s), "\n");
  }
  if (!rows->empty()) after_ = storage::KeyOf(rows->back());
  if (rows->size() < static_cast<size_t>(kCsvChunkRows)) done_ = true;
  return true;
}

// --- GetRunResult ---

absl::StatusOr<dolsim::v1::RunResult> GetRunResult(JobManager& jobs,
                                                   const dolsim::v1::GetRunResultRequest& request) {
  if (absl::Status s = RequireId(request.run_id(), "run_id"); !s.ok()) return s;
  absl::StatusOr<ReaderPool::Lease> reader = jobs.readers().Acquire();
  if (!reader.ok()) return reader.status();
  absl::StatusOr<storage::RunRow> run = (*reader)->GetRun(request.run_id());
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
  absl::StatusOr<storage::RunResultRow> r = (*reader)->GetRunResult(run->id);
  if (!r.ok()) return r.status();
  dolsim::v1::RunResult out;
  out.set_run_id(run->id);
  out.set_prey_appeared(r->prey_appeared);
  out.set_prey_retrieved(r->prey_retrieved);
  out.set_group_duty_time_s(r->group_duty_time_s);
  out.set_efficiency(r->efficiency);
  out.set_simulated_s(r->simulated_s);
  for (const storage::RobotResultRow& rr : r->robots) {
    dolsim::v1::RobotResult* p = out.add_robots();
    p->set_robot(rr.robot);
    p->set_speed_factor(rr.speed_factor);
    p->set_retrieved(rr.retrieved);
    p->set_failures(rr.failures);
    p->set_duty_time_s(rr.duty_time_s);
    p->set_final_pl(rr.final_pl);
    p->set_final_mean_rest_s(rr.final_mean_rest_s);
    p->set_final_class(std::string(storage::ToString(rr.final_class)));
  }
  return out;
}

// --- GetExperimentSummary ---

absl::StatusOr<dolsim::v1::ExperimentSummary> GetExperimentSummary(
    JobManager& jobs, const dolsim::v1::GetExperimentSummaryRequest& request) {
  if (absl::Status s = RequireId(request.experiment_id(), "experiment_id"); !s.ok()) return s;
  absl::StatusOr<ReaderPool::Lease> reader = jobs.readers().Acquire();
  if (!reader.ok()) return reader.status();
  absl::StatusOr<storage::ExperimentRow> e = (*reader)->GetExperiment(request.experiment_id());
  if (!e.ok()) {
    if (e.status().code() == absl::StatusCode::kNotFound) {
      return absl::NotFoundError(
          absl::StrCat("experiment ", request.experiment_id(), " not found"));
    }
    return e.status();
  }
  return summary::SummarizeExperiment(**reader, e->id);
}

// --- GetPlDistribution ---

absl::StatusOr<dolsim::v1::PlDistribution> GetPlDistribution(
    JobManager& jobs, const dolsim::v1::GetPlDistributionRequest& request) {
  using Request = dolsim::v1::GetPlDistributionRequest;
  if (absl::Status s = RequireId(request.experiment_id(), "experiment_id"); !s.ok()) return s;
  absl::StatusOr<ReaderPool::Lease> reader = jobs.readers().Acquire();
  if (!reader.ok()) return reader.status();
  absl::StatusOr<storage::ExperimentRow> e = (*reader)->GetExperiment(request.experiment_id());
  if (!e.ok()) {
    if (e.status().code() == absl::StatusCode::kNotFound) {
      return absl::NotFoundError(
          absl::StrCat("experiment ", request.experiment_id(), " not found"));
    }
    return e.status();
  }
  absl::StatusOr<dolsim::v1::ExperimentSpec> spec = internal::SpecOf(*e);
  if (!spec.ok()) return spec.status();
  const dolsim::v1::ForagingSpec& f = spec->foraging();

  // The cell: each factor must be one of the experiment's levels.
  dolsim::v1::RestPolicy policy = dolsim::v1::REST_POLICY_UNSPECIFIED;
  std::vector<std::string> policies;
  for (int p : f.policies()) {
    policies.push_back(dolsim::v1::RestPolicy_Name(static_cast<dolsim::v1::RestPolicy>(p)));
  }
  if (!dolsim::v1::RestPolicy_Parse(request.policy(), &policy) ||
      std::find(f.policies().begin(), f.policies().end(), policy) == f.policies().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("policy: '", request.policy(), "' is not a level of experiment ", e->id,
                     "; allowed [", absl::StrJoin(policies, ", "), "]"));
  }
  if (std::find(f.group_sizes().begin(), f.group_sizes().end(), request.group_size()) ==
      f.group_sizes().end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("group_size: ", request.group_size(), " is not a level of experiment ", e->id,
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
                     e->id, "; allowed [", absl::StrJoin(levels, ", "), "]"));
  }
  if (!Request::Value_IsValid(request.value())) {
    return absl::InvalidArgumentError(
        absl::StrCat("value: ", request.value(), " is not a value kind; allowed PL, MEAN_REST_S"));
  }
  const bool mean_rest = request.value() == Request::MEAN_REST_S;

  double time_bin = request.time_bin_s();
  if (time_bin == 0) time_bin = kDefaultTimeBinS;
  if (!std::isfinite(time_bin) || time_bin < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "time_bin_s: ", FormatDouble(time_bin), " is out of range; allowed > 0 (0 = default 100)"));
  }
  const double duration = f.duration_s();
  const double bins_exact = duration / time_bin;
  if (bins_exact > kMaxDistributionTimeBins) {
    return absl::InvalidArgumentError(
        absl::StrCat("time_bin_s: ", FormatDouble(time_bin), " gives more than ",
                     kMaxDistributionTimeBins, " time bins over ", FormatDouble(duration), " s"));
  }
  const int time_bins = std::max(1, static_cast<int>(std::ceil(bins_exact - 1e-9)));
  int value_bins = request.value_bins();
  if (value_bins == 0) value_bins = kDefaultValueBins;
  if (value_bins < 0 || value_bins > kMaxDistributionValueBins) {
    return absl::InvalidArgumentError(
        absl::StrCat("value_bins: ", request.value_bins(), " is out of range; allowed [1, ",
                     kMaxDistributionValueBins, "] (0 = default 20)"));
  }
  // Default value range: P_min .. P_max of the cell's rule (the variable-delta bounds for rules
  // without them), or 0 .. 700 s for the mean rest time.
  double value_min = 0, value_max = kDefaultMeanRestMaxS;
  if (!mean_rest) {
    std::vector<spec::RunPlan> plans = spec::ExpandRuns(*spec, 1);
    const auto plan = std::find_if(plans.begin(), plans.end(), [&](const spec::RunPlan& p) {
      return p.policy == policy && p.group_size == request.group_size() && p.density == *density;
    });
    foraging::ForagingRunConfig config = spec::ToForagingRunConfig(*spec, *plan);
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
  std::set<int64_t> runs;
  std::vector<int32_t> counts(static_cast<size_t>(value_bins));
  for (int k = 0; k < time_bins; ++k) {
    absl::StatusOr<std::vector<storage::CellSample>> samples =
        (*reader)->PlAtTime(e->id, cell, k * time_bin);
    if (!samples.ok()) return samples.status();
    std::fill(counts.begin(), counts.end(), 0);
    for (const storage::CellSample& s : *samples) {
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

}  // namespace dolsim::service

#include "server/analysis/experiment_data.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <set>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/spec/factors.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/spec_json.h"

namespace dolsim::analysis_service::internal {

absl::StatusOr<ExperimentData> LoadExperiment(storage::Database& db, int64_t experiment_id,
                                              std::string_view call) {
  if (experiment_id < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("experiment_id: ", experiment_id, " is out of range; allowed >= 1"));
  }
  ExperimentData data;
  absl::StatusOr<storage::ExperimentRow> row = db.GetExperiment(experiment_id);
  if (!row.ok()) {
    if (row.status().code() == absl::StatusCode::kNotFound) {
      return absl::NotFoundError(absl::StrCat("experiment ", experiment_id, " not found"));
    }
    return row.status();
  }
  data.row = *std::move(row);
  absl::StatusOr<dolsim::v1::ExperimentSpec> spec = spec::ParseSpecJson(data.row.spec_json);
  if (!spec.ok()) {
    return absl::DataLossError(absl::StrCat("experiment ", experiment_id,
                                            ": stored spec does not parse: ",
                                            spec.status().message()));
  }
  data.spec = *std::move(spec);
  if (data.spec.has_sanet() || data.row.kind == "sanet") {
    return absl::FailedPreconditionError(absl::StrCat(
        "experiment ", experiment_id, " is a SANET experiment; ", ToAbsl(call),
        " analyses prey-retrieval experiments (Ch. 4-5)"));
  }
  data.duration_s = data.spec.foraging().duration_s();
  for (int p : data.spec.foraging().policies()) {
    data.policies.push_back(dolsim::v1::RestPolicy_Name(static_cast<dolsim::v1::RestPolicy>(p)));
  }
  ASSIGN_OR_RETURN(std::vector<storage::RunRow> runs, db.ListRuns(experiment_id));
  data.runs_total = static_cast<int64_t>(runs.size());
  for (storage::RunRow& run : runs) {
    if (run.state != storage::RunState::kSucceeded) continue;
    ASSIGN_OR_RETURN(storage::RunResultRow result, db.GetRunResult(run.id));
    std::vector<dolsim::v1::FactorLevel> levels = FactorLevelsOf(run);
    data.runs.push_back({std::move(run), std::move(result), std::move(levels)});
  }
  if (data.runs.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "experiment ", experiment_id, " has no SUCCEEDED runs yet (state ",
        ToAbsl(storage::ToString(data.row.state)), ", ", data.runs_total,
        " runs): nothing to analyse"));
  }
  return data;
}

std::vector<dolsim::v1::FactorLevel> FactorLevelsOf(const storage::RunRow& run) {
  return spec::ParseFactorLevelsJson(run.factor_levels);
}

const std::string& FactorKeyOf(const RunData& r) { return r.run.factor_levels; }

absl::StatusOr<std::vector<int>> NamedLevels(
    const ExperimentData& data, const google::protobuf::RepeatedPtrField<std::string>& named,
    std::string_view field) {
  const std::vector<std::string> texts(named.begin(), named.end());
  return spec::MatchFactorLevels(data.spec, texts, field);
}

bool AtLevels(const ExperimentData& data, const RunData& r, const std::vector<int>& indices) {
  return spec::HasFactorLevels(data.spec, indices, r.levels);
}

std::vector<const RunData*> FactorCells(const ExperimentData& data,
                                        const std::vector<int>& indices) {
  std::vector<const RunData*> cells;
  std::set<std::string> seen;
  for (const RunData& r : data.runs) {
    if (AtLevels(data, r, indices) && seen.insert(FactorKeyOf(r)).second) cells.push_back(&r);
  }
  return cells;
}

std::string AtLabel(const std::vector<dolsim::v1::FactorLevel>& levels) {
  return levels.empty() ? std::string() : absl::StrCat(" at ", spec::FactorLevelsLabel(levels));
}

absl::Status RequirePairedDesigns(const ExperimentData& a, const ExperimentData& b,
                                  std::string_view field) {
  if (a.spec.seed() == b.spec.seed() && a.spec.instances() == b.spec.instances()) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(absl::StrCat(
      ToAbsl(field), ": experiment ", b.row.id, " was run with seed ", b.spec.seed(), " and ",
      b.spec.instances(), " instances, experiment ", a.row.id, " with seed ", a.spec.seed(),
      " and ", a.spec.instances(), "; groups of two experiments are compared only when both "
      "were run with the same seed and instances (instance k then has the same prey schedule "
      "in both)"));
}

std::optional<double> DensityLevel(const dolsim::v1::ExperimentSpec& spec, double density) {
  for (double d : spec.foraging().densities()) {
    if (std::abs(d - density) <= 1e-12 * std::max(1.0, std::abs(d))) return d;
  }
  return std::nullopt;
}

std::string Levels(const std::vector<std::string>& levels) {
  return absl::StrCat("[", absl::StrJoin(levels, ", "), "]");
}

std::string DensityLevels(const dolsim::v1::ExperimentSpec& spec) {
  std::vector<std::string> v;
  for (double d : spec.foraging().densities()) v.push_back(FormatDouble(d));
  return Levels(v);
}

std::string GroupSizeLevels(const dolsim::v1::ExperimentSpec& spec) {
  return absl::StrCat("[", absl::StrJoin(spec.foraging().group_sizes(), ", "), "]");
}

absl::Status RequirePolicy(const ExperimentData& data, const std::string& name,
                           std::string_view field) {
  if (std::find(data.policies.begin(), data.policies.end(), name) != data.policies.end()) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(absl::StrCat(ToAbsl(field), ": '", name,
                                                 "' is not a policy of experiment ", data.row.id,
                                                 "; allowed ", Levels(data.policies)));
}

double MeanRestS(double pl, double tl_s) {
  if (!std::isnan(tl_s)) return tl_s;
  return pl > 0 ? 1.0 / pl : std::numeric_limits<double>::infinity();
}

absl::StatusOr<std::map<std::pair<int64_t, int32_t>, RobotValue>> ValuesAt(
    storage::Database& db, const ExperimentData& data, const std::vector<const RunData*>& runs,
    double t_s) {
  std::set<std::tuple<std::string, int32_t, double, std::string>> cells;
  std::set<int64_t> wanted;
  for (const RunData* r : runs) {
    cells.insert({r->run.policy, r->run.group_size, r->run.density, FactorKeyOf(*r)});
    wanted.insert(r->run.id);
  }
  std::map<std::pair<int64_t, int32_t>, RobotValue> out;
  for (const auto& [policy, group_size, density, levels] : cells) {
    storage::CellKey key;
    key.policy = policy;
    key.robot_kind = dolsim::v1::RobotModel_Name(data.spec.foraging().robot());
    key.group_size = group_size;
    key.density = density;
    if (data.spec.factors_size() > 0) key.factor_levels = levels;
    ASSIGN_OR_RETURN(std::vector<storage::CellSample> samples, db.PlAtTime(data.row.id, key, t_s));
    for (const storage::CellSample& s : samples) {
      if (wanted.count(s.run_id) == 0) continue;
      out[{s.run_id, s.robot}] = RobotValue{s.pl, s.tl_s};
    }
  }
  return out;
}

dolsim::v1::TestOutcome ToProto(const stats::TestResult& r) {
  dolsim::v1::TestOutcome o;
  o.set_test(r.test);
  o.set_method(r.method);
  o.set_statistic_name(r.statistic_name);
  o.set_statistic(r.statistic);
  o.set_p_value(r.p_value);
  o.set_p_value_unadjusted(r.p_value);
  o.set_n(r.n);
  o.set_alternative(std::string(stats::ToString(r.alternative)));
  o.set_df(r.df);
  o.set_df2(r.df2);
  o.set_effect_size(r.effect_size);
  o.set_effect_size_name(r.effect_size_name);
  return o;
}

}  // namespace dolsim::analysis_service::internal

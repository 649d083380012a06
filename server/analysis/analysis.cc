#include "dolsim/analysis_service/analysis.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <numeric>
#include <set>
#include <span>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/foraging/classes.h"
#include "dolsim/foraging/division_of_labour.h"
#include "dolsim/foraging/samples.h"
#include "dolsim/spec/factors.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/stats/efficiency_model.h"
#include "dolsim/stats/samples.h"
#include "dolsim/stats/statistical_tests.h"
#include "server/analysis/experiment_data.h"

namespace dolsim::analysis_service {

using internal::ExperimentData;
using internal::FormatDouble;
using internal::RunData;
using internal::ToAbsl;

namespace {

constexpr double kDefaultConfidence = 0.95;   // Table 4.4
constexpr double kDefaultOutlierThreshold = 3.5;
constexpr int kDefaultOutlierPasses = 1;
constexpr int kMaxOutlierPasses = 10;
constexpr double kTableForagerAbove = 0.025;  // Sec. 4.10
constexpr int kMaxComparisons = 100;
constexpr int kDefaultPermutations = 10000;
constexpr int kMinPermutations = 100;
constexpr int kMaxPermutations = 1000000;
constexpr double kDefaultStepS = 100;   // Fig. 5.11's resolution
constexpr double kDefaultTlBinS = 100;  // Fig. 5.8
constexpr double kMaxRestTimeS = 1e5;   // the T_l thresholds' range (spec.proto), [0, 100000]
constexpr int kMaxTimes = 1000;
constexpr double kMaxGridPoints = 10000;

// --- FitEfficiencyModel ---

dolsim::v1::ParameterEstimate ToProto(const stats::ParameterEstimate& p) {
  dolsim::v1::ParameterEstimate o;
  o.set_value(p.value);
  o.set_lower(p.lower);
  o.set_upper(p.upper);
  o.set_std_error(p.std_error);
  return o;
}

dolsim::v1::EfficiencyModelPoint PointOf(const RunData& r) {
  dolsim::v1::EfficiencyModelPoint p;
  p.set_run_id(r.run.id);
  p.set_density(r.run.density);
  p.set_group_size(r.run.group_size);
  p.set_efficiency(r.result.efficiency);
  return p;
}

}  // namespace

absl::StatusOr<dolsim::v1::EfficiencyModel> FitEfficiencyModel(
    storage::ReaderPool& readers, const dolsim::v1::FitEfficiencyModelRequest& request) {
  stats::EfficiencyFitOptions options;
  options.confidence = request.has_confidence() ? request.confidence() : kDefaultConfidence;
  if (!(options.confidence > 0 && options.confidence < 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "confidence: ", FormatDouble(options.confidence), " is out of range; allowed (0, 1)"));
  }
  options.outlier_threshold =
      request.has_outlier_threshold() ? request.outlier_threshold() : kDefaultOutlierThreshold;
  if (!(options.outlier_threshold > 0) || !std::isfinite(options.outlier_threshold)) {
    return absl::InvalidArgumentError(absl::StrCat("outlier_threshold: ",
                                                   FormatDouble(options.outlier_threshold),
                                                   " is out of range; allowed > 0"));
  }
  options.outlier_passes =
      request.has_outlier_passes() ? request.outlier_passes() : kDefaultOutlierPasses;
  if (options.outlier_passes < 0 || options.outlier_passes > kMaxOutlierPasses) {
    return absl::InvalidArgumentError(absl::StrCat("outlier_passes: ", options.outlier_passes,
                                                   " is out of range; allowed [0, ",
                                                   kMaxOutlierPasses, "]"));
  }
  if (request.crossover_size() != 0 && request.crossover_size() != 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "crossover: ", request.crossover_size(), " policies given; allowed exactly 2 (A, B)"));
  }

  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, readers.Acquire());
  ASSIGN_OR_RETURN(ExperimentData data,
      internal::LoadExperiment(*reader, request.experiment_id(), "FitEfficiencyModel"));

  std::vector<std::string> policies(request.policies().begin(), request.policies().end());
  for (size_t i = 0; i < policies.size(); ++i) {
    RETURN_IF_ERROR(internal::RequirePolicy(data, policies[i], absl::StrCat("policies[", i, "]")));
  }
  if (policies.empty()) policies = data.policies;
  for (int i = 0; i < request.crossover_size(); ++i) {
    if (std::find(policies.begin(), policies.end(), request.crossover(i)) == policies.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat("crossover[", i, "]: '", request.crossover(i),
                       "' is not among the fitted policies; allowed ", internal::Levels(policies)));
    }
  }
  if (request.crossover_size() == 2 && request.crossover(0) == request.crossover(1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("crossover: '", request.crossover(0), "' given twice; name two policies"));
  }

  dolsim::v1::EfficiencyModel out;
  out.set_experiment_id(data.row.id);
  out.set_confidence(options.confidence);
  out.set_outlier_threshold(options.outlier_threshold);
  out.set_outlier_passes(options.outlier_passes);
  out.set_outlier_rule(
      options.outlier_passes == 0
          ? "no outlier rejection"
          : absl::StrCat("points with |internally studentised residual| > ",
                         FormatDouble(options.outlier_threshold),
                         " dropped and the model refitted, ", options.outlier_passes,
                         options.outlier_passes == 1 ? " pass" : " passes",
                         "; runs with nu = 0 (no prey retrieved) are left out (ln 0)"));

  // Sweeps: one fit per policy and factor cell (the runs at one combination of the factors'
  // levels), the cells in run order; a fit across levels would pool different models.
  ASSIGN_OR_RETURN(const std::vector<int> wanted,
                   internal::NamedLevels(data, request.factor_levels(), "factor_levels"));
  const std::vector<const RunData*> cells = internal::FactorCells(data, wanted);
  if (cells.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "factor_levels: experiment ", data.row.id, " has no SUCCEEDED runs at ",
        absl::StrJoin(request.factor_levels(), ", "), " yet"));
  }

  std::map<std::pair<std::string, std::string>, stats::EfficiencyModelFit> fits;
  for (const std::string& policy : policies) {
    for (const RunData* cell : cells) {
      const std::string& key = internal::FactorKeyOf(*cell);
      const std::string at = internal::AtLabel(cell->levels);
      std::vector<const RunData*> runs;
      std::vector<stats::EfficiencyPoint> points;
      std::set<double> densities;
      std::set<int32_t> sizes;
      for (const RunData& r : data.runs) {
        if (r.run.policy != policy || internal::FactorKeyOf(r) != key) continue;
        runs.push_back(&r);
        points.push_back(
            {r.run.density, static_cast<double>(r.run.group_size), r.result.efficiency});
        densities.insert(r.run.density);
        sizes.insert(r.run.group_size);
      }
      if (runs.empty()) {
        return absl::FailedPreconditionError(absl::StrCat("policy ", policy, at, ": experiment ",
                                                          data.row.id,
                                                          " has no SUCCEEDED runs of it yet"));
      }
      stats::EfficiencyModelFit fit = stats::FitEfficiencyModel(points, options);
      if (!fit.ok()) {
        return absl::FailedPreconditionError(absl::StrCat(
            "policy ", policy, at, ": the efficiency model cannot be fitted: ", fit.error,
            " (", runs.size(), " SUCCEEDED runs over ", densities.size(), " densities ",
            internal::DensityLevels(data.spec), " and ", sizes.size(), " group sizes ",
            internal::GroupSizeLevels(data.spec),
            "; Eq. 4.5 needs at least 2 densities, 2 group sizes and 4 runs with nu > 0)"));
      }
      dolsim::v1::PolicyEfficiencyFit* f = out.add_fits();
      f->set_policy(policy);
      for (const dolsim::v1::FactorLevel& l : cell->levels) *f->add_factor_levels() = l;
      *f->mutable_alpha() = ToProto(fit.alpha);
      *f->mutable_beta() = ToProto(fit.beta);
      *f->mutable_delta() = ToProto(fit.delta);
      *f->mutable_gamma() = ToProto(fit.gamma);
      f->set_n_input(static_cast<int32_t>(fit.n_input));
      f->set_n_used(static_cast<int32_t>(fit.n_used));
      f->set_n_zero_efficiency(static_cast<int32_t>(fit.n_zero_efficiency));
      f->set_n_invalid(static_cast<int32_t>(fit.n_invalid));
      f->set_n_outliers(static_cast<int32_t>(fit.n_outliers));
      for (size_t i : fit.outlier_indices) *f->add_outliers() = PointOf(*runs[i]);
      f->set_degrees_of_freedom(fit.degrees_of_freedom);
      f->set_r_squared(fit.r_squared);
      f->set_adjusted_r_squared(fit.adjusted_r_squared);
      f->set_residual_std_error(fit.residual_std_error);
      for (const stats::QQPoint& q : fit.qq) {
        dolsim::v1::QuantilePoint* p = f->add_qq();
        p->set_theoretical(q.theoretical);
        p->set_sample(q.sample);
      }
      if (request.include_points()) {
        for (size_t k = 0; k < fit.used_indices.size(); ++k) {
          dolsim::v1::EfficiencyModelPoint* p = f->add_points();
          *p = PointOf(*runs[fit.used_indices[k]]);
          p->set_fitted_ln(fit.fitted[k]);
          p->set_residual(fit.residuals[k]);
          p->set_standardised_residual(fit.standardised_residuals[k]);
        }
      }
      fits.emplace(std::make_pair(policy, key), std::move(fit));
    }
  }

  std::string a, b;
  if (request.crossover_size() == 2) {
    a = request.crossover(0);
    b = request.crossover(1);
  } else if (policies.size() == 2 && (policies[0] == "ALWAYS_OUT" || policies[1] == "ALWAYS_OUT")) {
    b = "ALWAYS_OUT";
    a = policies[0] == "ALWAYS_OUT" ? policies[1] : policies[0];
  }
  // Eq. 4.6 per factor cell: both fits at the same levels.
  for (const RunData* cell : a.empty() ? std::vector<const RunData*>() : cells) {
    const std::string& key = internal::FactorKeyOf(*cell);
    const std::string at = internal::AtLabel(cell->levels);
    const stats::EfficiencyCrossover c =
        stats::CrossoverOf(fits.at({a, key}), fits.at({b, key}));
    if (!c.ok()) {
      if (request.crossover_size() == 2) {
        return absl::FailedPreconditionError(
            absl::StrCat("crossover: ", a, " vs ", b, at, ": ", c.error));
      }
      continue;
    }
    dolsim::v1::EfficiencyCrossover* x = out.add_crossovers();
    x->set_policy_a(a);
    x->set_policy_b(b);
    x->set_c(c.c);
    x->set_k(c.k);
    x->set_a_better_below(c.a_better_below);
    x->set_description(absl::StrFormat(
        "%s is more efficient than %s where D %s %.3g G^%.3g (Eq. 4.6)%s", a, b,
        c.a_better_below ? "<" : ">", c.c, c.k, at));
    for (const dolsim::v1::FactorLevel& l : cell->levels) *x->add_factor_levels() = l;
  }
  if (cells.size() == 1 && out.crossovers_size() == 1) *out.mutable_crossover() = out.crossovers(0);
  return out;
}

// --- CompareGroups ---

namespace {

enum class Shape { kPaired, kUnpaired, kBlocks, kForagers };

Shape ShapeOf(dolsim::v1::StatisticalTest t, bool paired_permutation) {
  switch (t) {
    case dolsim::v1::SIGN:
    case dolsim::v1::WILCOXON_SIGNED_RANK:
      return Shape::kPaired;
    case dolsim::v1::PERMUTATION:
      return paired_permutation ? Shape::kPaired : Shape::kUnpaired;
    case dolsim::v1::FRIEDMAN:
      return Shape::kBlocks;
    case dolsim::v1::CHI_SQUARED:
    case dolsim::v1::TWO_WAY_ANOVA:
      return Shape::kForagers;
    default:
      return Shape::kUnpaired;
  }
}

foraging::Metric MetricOf(dolsim::v1::Metric m) {
  switch (m) {
    case dolsim::v1::PREY_RETRIEVED: return foraging::Metric::kPreyRetrieved;
    case dolsim::v1::RELATIVE_PERFORMANCE: return foraging::Metric::kRelativePerformance;
    case dolsim::v1::GROUP_DUTY_TIME: return foraging::Metric::kGroupDutyTime;
    case dolsim::v1::FINAL_PL: return foraging::Metric::kFinalPl;
    case dolsim::v1::FINAL_MEAN_REST: return foraging::Metric::kFinalMeanRest;
    case dolsim::v1::FORAGERS: return foraging::Metric::kForagers;
    default: return foraging::Metric::kEfficiency;
  }
}

std::string MetricName(dolsim::v1::Metric m) {
  return m == dolsim::v1::METRIC_UNSPECIFIED ? "EFFICIENCY" : dolsim::v1::Metric_Name(m);
}

// A group's runs and how it is named.
struct Group {
  dolsim::v1::GroupSelector selector;
  const ExperimentData* data = nullptr;  // the experiment of the runs
  std::vector<int> levels;               // per factor of data->spec: the level fixed, or -1
  std::vector<dolsim::v1::FactorLevel> fixed;  // the levels fixed, in the spec's order
  std::string label;
  std::vector<const RunData*> runs;
};

// `other`: the group's experiment is not the request's (its label names it).
absl::StatusOr<Group> ResolveGroup(const ExperimentData& data,
                                   const dolsim::v1::GroupSelector& sel, const std::string& field,
                                   bool other) {
  Group g;
  g.selector = sel;
  g.data = &data;
  std::vector<std::string> parts;
  if (sel.policy().empty() && !sel.has_group_size() && !sel.has_density() &&
      sel.factor_levels().empty() && !other) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": empty; name a policy, a group_size, a density, factor_levels or another "
               "experiment_id"));
  }
  if (!sel.policy().empty()) {
    RETURN_IF_ERROR(internal::RequirePolicy(data, sel.policy(), field + ".policy"));
    parts.push_back(sel.policy());
  }
  if (sel.has_group_size()) {
    const auto& sizes = data.spec.foraging().group_sizes();
    if (std::find(sizes.begin(), sizes.end(), sel.group_size()) == sizes.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".group_size: ", sel.group_size(), " is not a level of experiment ",
                       data.row.id, "; allowed ", internal::GroupSizeLevels(data.spec)));
    }
    parts.push_back(absl::StrCat("G=", sel.group_size()));
  }
  std::optional<double> density;
  if (sel.has_density()) {
    density = internal::DensityLevel(data.spec, sel.density());
    if (!density) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ".density: ", FormatDouble(sel.density()), " is not a level of experiment ",
          data.row.id, "; allowed ", internal::DensityLevels(data.spec)));
    }
    parts.push_back(absl::StrCat("D=", FormatDouble(*density)));
  }
  ASSIGN_OR_RETURN(g.levels,
                   internal::NamedLevels(data, sel.factor_levels(), field + ".factor_levels"));
  std::vector<int> one(g.levels.size(), 0);
  for (size_t i = 0; i < g.levels.size(); ++i) {
    if (g.levels[i] >= 0) one[i] = g.levels[i];
  }
  const std::vector<dolsim::v1::FactorLevel> at = spec::FactorLevelsAt(data.spec, one);
  for (size_t i = 0; i < g.levels.size() && i < at.size(); ++i) {
    if (g.levels[i] < 0) continue;
    g.fixed.push_back(at[i]);
    parts.push_back(absl::StrCat(at[i].path(), "=", at[i].value()));
  }
  g.label = absl::StrJoin(parts, " ");
  if (other) {
    g.label = absl::StrCat("experiment ", data.row.id, g.label.empty() ? "" : ": ", g.label);
  }
  for (const RunData& r : data.runs) {
    if (!sel.policy().empty() && r.run.policy != sel.policy()) continue;
    if (sel.has_group_size() && r.run.group_size != sel.group_size()) continue;
    if (density && r.run.density != *density) continue;
    if (!internal::AtLevels(data, r, g.levels)) continue;
    g.runs.push_back(&r);
  }
  if (g.runs.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat(field, " (", g.label, "): no SUCCEEDED runs in experiment ", data.row.id));
  }
  return g;
}

// A group's runs as the plain records foraging::SampleOf reads: the robots' P_l and mean rest
// time at `at` when set (the values holding then; robots without one are left out), else their
// final ones. Robots are read only for the metrics that need them.
absl::StatusOr<std::vector<foraging::RunRecord>> RunRecordsOf(storage::Database& db,
                                                              const Group& g,
                                                              foraging::Metric metric,
                                                              std::optional<double> at) {
  std::map<std::pair<int64_t, int32_t>, internal::RobotValue> at_values;
  const bool robots = foraging::ReadsRobots(metric);
  if (at.has_value() && robots) {
    ASSIGN_OR_RETURN(at_values, internal::ValuesAt(db, *g.data, g.runs, *at));
  }
  std::vector<foraging::RunRecord> out;
  out.reserve(g.runs.size());
  for (const RunData* r : g.runs) {
    foraging::RunRecord& rec = out.emplace_back();
    rec.instance = r->run.instance;
    rec.policy = r->run.policy;
    rec.group_size = r->run.group_size;
    rec.density = r->run.density;
    rec.speed_factors = absl::StrJoin(r->run.speed_factors, ",");
    rec.efficiency = r->result.efficiency;
    rec.prey_appeared = r->result.prey_appeared;
    rec.prey_retrieved = r->result.prey_retrieved;
    rec.group_duty_time_s = r->result.group_duty_time_s;
    for (const dolsim::v1::FactorLevel& l : r->levels) {
      rec.factor_levels.emplace_back(l.path(), l.value());
    }
    if (!robots) continue;
    for (const storage::RobotResultRow& rr : r->result.robots) {
      if (at.has_value()) {
        auto it = at_values.find({r->run.id, rr.robot});
        if (it == at_values.end()) continue;
        rec.robots.push_back(
            {rr.robot, it->second.pl, internal::MeanRestS(it->second.pl, it->second.tl_s)});
      } else {
        // final_mean_rest_s is 1 / P_l or T_l already.
        rec.robots.push_back({rr.robot, rr.final_pl, rr.final_mean_rest_s});
      }
    }
  }
  return out;
}

dolsim::v1::GroupValues Describe(const Group& group, const std::vector<double>& v) {
  dolsim::v1::GroupValues g;
  g.set_label(group.label);
  g.set_experiment_id(group.data->row.id);
  for (const dolsim::v1::FactorLevel& l : group.fixed) *g.add_factor_levels() = l;
  g.set_n(static_cast<int32_t>(v.size()));
  if (!v.empty()) {
    const stats::Description d = stats::Describe(v);
    g.set_median(d.median);
    g.set_mean(d.mean);
  }
  return g;
}

// Sec. 4.10: robots of a heterogeneous run are identified by their position in the pool.
std::vector<int> PoolPositions(const dolsim::v1::ExperimentSpec& spec,
                               const std::vector<double>& factors) {
  const auto& pool = spec.foraging().speed_factor_pool();
  return foraging::PoolPositions(std::span<const double>(pool.data(), pool.size()), factors);
}

// Table 4.6's records over runs: group = speed-factor combination (or factor cell for
// homogeneous groups) in run order, robot = pool position (or robot index).
struct ForagerRecords {
  std::vector<foraging::ForagerRecord> records;
  std::vector<std::string> group_labels;
  std::vector<double> robot_speeds;  // by robot id (pool position), heterogeneous only
};

// with_levels: a row per factor cell too (the label names the levels); Table 4.6 of one
// factor cell leaves them out.
ForagerRecords RecordsOf(const ExperimentData& data, const std::vector<const RunData*>& runs,
                         double forager_above,
                         const std::map<std::pair<int64_t, int32_t>, internal::RobotValue>* at,
                         bool with_levels) {
  ForagerRecords out;
  const bool pool = data.spec.foraging().speed_factor_pool_size() > 0;
  std::map<std::string, int> group_ids;
  for (const RunData* r : runs) {
    std::string label =
        pool ? absl::StrJoin(r->run.speed_factors, ",")
             : absl::StrCat(r->run.policy, " G=", r->run.group_size, " D=",
                            FormatDouble(r->run.density));
    if (with_levels && !r->levels.empty()) {
      label = absl::StrCat(label, " ", spec::FactorLevelsLabel(r->levels));
    }
    auto [it, inserted] = group_ids.emplace(label, static_cast<int>(group_ids.size()));
    if (inserted) out.group_labels.push_back(label);
    std::vector<int> positions = pool ? PoolPositions(data.spec, r->run.speed_factors)
                                      : std::vector<int>();
    for (const storage::RobotResultRow& rr : r->result.robots) {
      double pl = rr.final_pl;
      if (at != nullptr) {
        auto v = at->find({r->run.id, rr.robot});
        if (v == at->end()) continue;
        pl = v->second.pl;
      }
      const int robot = static_cast<size_t>(rr.robot) < positions.size() ? positions[rr.robot]
                                                                          : rr.robot;
      out.records.push_back({it->second, robot, pl > forager_above});
    }
  }
  if (pool) {
    out.robot_speeds.assign(data.spec.foraging().speed_factor_pool().begin(),
                            data.spec.foraging().speed_factor_pool().end());
  }
  return out;
}

absl::Status Precondition(const std::string& field, const std::string& what,
                          const std::string& error) {
  return absl::FailedPreconditionError(absl::StrCat(field, " (", what, "): ", error));
}

}  // namespace

absl::StatusOr<dolsim::v1::GroupComparisons> CompareGroups(
    storage::ReaderPool& readers, const dolsim::v1::CompareGroupsRequest& request) {
  using Request = dolsim::v1::CompareGroupsRequest;
  if (request.comparisons_size() < 1 || request.comparisons_size() > kMaxComparisons) {
    return absl::InvalidArgumentError(absl::StrCat("comparisons: ", request.comparisons_size(),
                                                   " given; allowed [1, ", kMaxComparisons, "]"));
  }
  if (!Request::Correction_IsValid(request.correction())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "correction: ", request.correction(), " is not a correction; allowed BONFERRONI, NONE"));
  }
  const int permutations = request.permutations() == 0 ? kDefaultPermutations
                                                       : request.permutations();
  if (permutations < kMinPermutations || permutations > kMaxPermutations) {
    return absl::InvalidArgumentError(absl::StrCat("permutations: ", request.permutations(),
                                                   " is out of range; allowed [", kMinPermutations,
                                                   ", ", kMaxPermutations, "] (0 = default ",
                                                   kDefaultPermutations, ")"));
  }
  // Check every comparison's arguments before reading anything.
  for (int i = 0; i < request.comparisons_size(); ++i) {
    const dolsim::v1::Comparison& c = request.comparisons(i);
    const std::string field = absl::StrCat("comparisons[", i, "]");
    if (!dolsim::v1::StatisticalTest_IsValid(c.test()) ||
        c.test() == dolsim::v1::STATISTICAL_TEST_UNSPECIFIED) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ".test: ", c.test(),
          " is not a test; allowed SIGN, WILCOXON_SIGNED_RANK, RANK_SUM, PERMUTATION, FRIEDMAN, "
          "KOLMOGOROV_SMIRNOV, CHI_SQUARED, TWO_WAY_ANOVA"));
    }
    if (!dolsim::v1::Metric_IsValid(c.metric())) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ".metric: ", c.metric(),
          " is not a metric; allowed EFFICIENCY, PREY_RETRIEVED, RELATIVE_PERFORMANCE, "
          "GROUP_DUTY_TIME, FINAL_PL, FINAL_MEAN_REST, FORAGERS"));
    }
    if (!dolsim::v1::TestAlternative_IsValid(c.alternative())) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".alternative: ", c.alternative(),
                       " is not an alternative; allowed TWO_SIDED, LESS, GREATER"));
    }
    const Shape shape = ShapeOf(c.test(), c.paired());
    const int n = c.groups_size();
    const std::string test_name = dolsim::v1::StatisticalTest_Name(c.test());
    if (shape == Shape::kForagers && n > 1) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ".groups: ", n, " groups given; ", test_name,
          " takes 0 or 1 (the runs whose forager counts are tested; default every run)"));
    }
    if (shape == Shape::kBlocks && n < 2) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".groups: ", n, " groups given; FRIEDMAN needs at least 2"));
    }
    if ((shape == Shape::kPaired || shape == Shape::kUnpaired) && n != 2) {
      return absl::InvalidArgumentError(absl::StrCat(field, ".groups: ", n, " groups given; ",
                                                     test_name, " compares exactly 2"));
    }
    const bool one_sided = c.alternative() == dolsim::v1::LESS ||
                           c.alternative() == dolsim::v1::GREATER;
    if (one_sided && (shape == Shape::kBlocks || shape == Shape::kForagers)) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".alternative: ", dolsim::v1::TestAlternative_Name(c.alternative()),
                       " is not defined for ", test_name, "; allowed TWO_SIDED"));
    }
    if (c.has_at_s() && !(std::isfinite(c.at_s()) && c.at_s() >= 0)) {
      return absl::InvalidArgumentError(absl::StrCat(field, ".at_s: ", FormatDouble(c.at_s()),
                                                     " is out of range; allowed >= 0"));
    }
    if (c.has_forager_above() && !(c.forager_above() >= 0 && c.forager_above() <= 1)) {
      return absl::InvalidArgumentError(absl::StrCat(field, ".forager_above: ",
                                                     FormatDouble(c.forager_above()),
                                                     " is out of range; allowed [0, 1]"));
    }
  }

  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, readers.Acquire());
  ASSIGN_OR_RETURN(ExperimentData data,
      internal::LoadExperiment(*reader, request.experiment_id(), "CompareGroups"));
  // Groups of other experiments (GroupSelector.experiment_id), each read once.
  std::map<int64_t, std::unique_ptr<ExperimentData>> others;
  auto data_of = [&](const dolsim::v1::GroupSelector& sel,
                     const std::string& field) -> absl::StatusOr<const ExperimentData*> {
    if (!sel.has_experiment_id() || sel.experiment_id() == data.row.id) return &data;
    auto it = others.find(sel.experiment_id());
    if (it == others.end()) {
      absl::StatusOr<ExperimentData> other =
          internal::LoadExperiment(*reader, sel.experiment_id(), "CompareGroups");
      if (!other.ok()) {
        return absl::Status(other.status().code(),
                            absl::StrCat(field, ".experiment_id: ", other.status().message()));
      }
      RETURN_IF_ERROR(internal::RequirePairedDesigns(data, *other, field + ".experiment_id"));
      it = others.emplace(sel.experiment_id(), std::make_unique<ExperimentData>(*std::move(other)))
               .first;
    }
    return it->second.get();
  };

  std::vector<stats::TestResult> results;
  std::vector<dolsim::v1::TestOutcome> outcomes;  // the rest of each result
  for (int i = 0; i < request.comparisons_size(); ++i) {
    const dolsim::v1::Comparison& c = request.comparisons(i);
    const std::string field = absl::StrCat("comparisons[", i, "]");
    const Shape shape = ShapeOf(c.test(), c.paired());
    const dolsim::v1::Metric metric =
        c.metric() == dolsim::v1::METRIC_UNSPECIFIED ? dolsim::v1::EFFICIENCY : c.metric();
    const stats::Alternative alt = c.alternative() == dolsim::v1::LESS ? stats::Alternative::kLess
                                      : c.alternative() == dolsim::v1::GREATER
                                          ? stats::Alternative::kGreater
                                          : stats::Alternative::kTwoSided;
    const std::optional<double> at = c.has_at_s() ? std::optional<double>(c.at_s()) : std::nullopt;
    const double forager_above = c.has_forager_above() ? c.forager_above() : kTableForagerAbove;

    std::vector<Group> groups;
    for (int k = 0; k < c.groups_size(); ++k) {
      const std::string group_field = absl::StrCat(field, ".groups[", k, "]");
      ASSIGN_OR_RETURN(const ExperimentData* of, data_of(c.groups(k), group_field));
      ASSIGN_OR_RETURN(Group g, ResolveGroup(*of, c.groups(k), group_field, of != &data));
      groups.push_back(std::move(g));
    }
    for (const Group& g : groups) {
      if (c.has_at_s() && c.at_s() > g.data->duration_s) {
        return absl::InvalidArgumentError(absl::StrCat(
            field, ".at_s: ", FormatDouble(c.at_s()), " is out of range; allowed [0, ",
            FormatDouble(g.data->duration_s), "] (the duration of experiment ", g.data->row.id,
            ")"));
      }
    }
    if (groups.empty() && c.has_at_s() && c.at_s() > data.duration_s) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ".at_s: ", FormatDouble(c.at_s()), " is out of range; allowed [0, ",
          FormatDouble(data.duration_s), "] (the duration of experiment ", data.row.id, ")"));
    }
    const std::string what = absl::StrCat(dolsim::v1::StatisticalTest_Name(c.test()), " on ",
                                          MetricName(metric));

    if (shape == Shape::kForagers) {
      Group all;
      if (groups.empty()) {
        all.label = "every run";
        all.data = &data;
        for (const RunData& r : data.runs) all.runs.push_back(&r);
      } else {
        all = groups[0];
      }
      std::map<std::pair<int64_t, int32_t>, internal::RobotValue> at_values;
      if (at) {
        ASSIGN_OR_RETURN(auto v, internal::ValuesAt(*reader, *all.data, all.runs, *at));
        at_values = std::move(v);
      }
      // A row (group) per speed-factor combination, or built-in cell, and factor cell.
      const ForagerRecords rec =
          RecordsOf(*all.data, all.runs, forager_above, at ? &at_values : nullptr, true);
      const foraging::ForagerMatrix m = foraging::ForagerCountsByGroupAndRobot(rec.records);
      std::vector<std::pair<stats::TestResult, std::string>> parts;
      if (c.test() == dolsim::v1::CHI_SQUARED) {
        parts.push_back({foraging::ForagerHomogeneityTest(m), ""});
      } else {
        const stats::TwoWayAnovaResult anova = foraging::ForagerCountAnova(m);
        if (!anova.ok()) return Precondition(field, what, anova.error);
        const std::vector<stats::TestResult> tests = anova.AsTests();
        for (size_t t = 0; t < tests.size(); ++t) {
          parts.push_back({tests[t], t == 0 ? "group" : t == 1 ? "robot" : "group:robot"});
        }
      }
      for (auto& [r, term] : parts) {
        if (!r.ok()) return Precondition(field, what, r.error);
        dolsim::v1::TestOutcome o;
        o.set_label(c.label());
        o.set_metric(absl::StrCat("FORAGERS (P_l > ", FormatDouble(forager_above), ")"));
        o.set_term(term);
        *o.add_groups() = Describe(all, {});
        o.mutable_groups(0)->set_n(static_cast<int32_t>(rec.records.size()));
        results.push_back(r);
        outcomes.push_back(o);
      }
      continue;
    }

    // Which factors identify a pair: those some group leaves free, the swept ones too (by
    // path, over the groups' experiments).
    foraging::FreeFactors free;
    for (const Group& g : groups) {
      free.policy |= g.selector.policy().empty();
      free.group_size |= !g.selector.has_group_size();
      free.density |= !g.selector.has_density();
      const std::vector<dolsim::v1::FactorLevel> paths =
          spec::FactorLevelsAt(g.data->spec, std::vector<int>(g.levels.size(), 0));
      for (size_t f = 0; f < paths.size() && f < g.levels.size(); ++f) {
        if (g.levels[f] >= 0) continue;
        if (std::find(free.factors.begin(), free.factors.end(), paths[f].path()) ==
            free.factors.end()) {
          free.factors.push_back(paths[f].path());
        }
      }
    }
    std::vector<stats::Sample> samples;
    for (const Group& g : groups) {
      ASSIGN_OR_RETURN(std::vector<foraging::RunRecord> records,
                       RunRecordsOf(*reader, g, MetricOf(metric), at));
      stats::Sample s = foraging::SampleOf(records, MetricOf(metric), forager_above, free);
      if (s.empty()) {
        return Precondition(field, what, absl::StrCat("group '", g.label, "' has no values of ",
                                                      MetricName(metric)));
      }
      samples.push_back(std::move(s));
    }

    dolsim::v1::TestOutcome o;
    o.set_label(c.label());
    o.set_metric(MetricName(metric) + (at ? absl::StrCat(" at ", FormatDouble(*at), " s") : ""));
    for (size_t k = 0; k < groups.size(); ++k) {
      *o.add_groups() = Describe(groups[k], stats::ValuesOf(samples[k]));
    }

    stats::TestResult r;
    const uint64_t seed = request.seed() == 0 ? 1 : request.seed();
    const stats::PermutationStatistic statistic =
        c.median() ? stats::PermutationStatistic::kMedianDifference
                   : stats::PermutationStatistic::kMeanDifference;
    if (shape == Shape::kUnpaired) {
      const std::vector<double> x = stats::ValuesOf(samples[0]);
      const std::vector<double> y = stats::ValuesOf(samples[1]);
      switch (c.test()) {
        case dolsim::v1::RANK_SUM:
          r = stats::WilcoxonRankSum(x, y, alt);
          break;
        case dolsim::v1::KOLMOGOROV_SMIRNOV:
          r = stats::TwoSampleKolmogorovSmirnov(x, y, alt);
          break;
        default: {  // PERMUTATION, relabelling
          stats::PermutationOptions po;
          po.permutations = permutations;
          po.seed = seed;
          po.statistic = statistic;
          r = stats::PermutationTest(x, y, alt, po);
        }
      }
    } else {
      // Paired / blocked: keys present in every group; a key twice in a group is ambiguous.
      const stats::PairedSamples paired = stats::PairByKey(samples);
      if (!paired.ok()) {
        return Precondition(field, what,
                            absl::StrCat("group '", groups[paired.duplicate_sample].label,
                                         "' has two runs of instance ", paired.duplicate.instance,
                                         " in the same factor cell; cannot pair"));
      }
      o.set_pairs(static_cast<int32_t>(paired.keys.size()));
      if (paired.keys.empty()) {
        return Precondition(field, what,
                            "no instance is present in every group: nothing to pair (pairs are "
                            "runs of the same instance at equal levels of the factors the groups "
                            "leave free)");
      }
      if (shape == Shape::kBlocks) {
        r = stats::FriedmanTest(stats::BlocksOf(paired), static_cast<int>(paired.keys.size()),
                                static_cast<int>(groups.size()));
      } else {
        const std::vector<double>& x = paired.values[0];
        const std::vector<double>& y = paired.values[1];
        if (c.test() == dolsim::v1::SIGN) {
          r = stats::SignTest(x, y, alt);
        } else if (c.test() == dolsim::v1::WILCOXON_SIGNED_RANK) {
          r = stats::WilcoxonSignedRank(x, y, alt);
        } else {
          stats::PermutationOptions po;
          po.permutations = permutations;
          po.seed = seed;
          po.paired = true;
          po.statistic = statistic;
          r = stats::PermutationTest(x, y, alt, po);
        }
      }
    }
    if (!r.ok()) return Precondition(field, what, r.error);
    results.push_back(r);
    outcomes.push_back(o);
  }

  const bool correct = request.correction() == Request::BONFERRONI ||
                       (request.correction() == Request::CORRECTION_UNSPECIFIED &&
                        results.size() > 1);
  std::vector<double> unadjusted;
  for (const stats::TestResult& r : results) unadjusted.push_back(r.p_value);
  if (correct) stats::BonferroniAdjust(results);

  dolsim::v1::GroupComparisons out;
  out.set_experiment_id(data.row.id);
  out.set_correction(correct ? absl::StrCat("bonferroni (m = ", results.size(), ")") : "none");
  for (size_t i = 0; i < results.size(); ++i) {
    dolsim::v1::TestOutcome* o = out.add_results();
    *o = internal::ToProto(results[i]);
    o->MergeFrom(outcomes[i]);
    o->set_p_value_unadjusted(unadjusted[i]);
  }
  return out;
}

// --- GetDivisionOfLabour ---

absl::StatusOr<dolsim::v1::DivisionOfLabour> GetDivisionOfLabour(
    storage::ReaderPool& readers, const dolsim::v1::GetDivisionOfLabourRequest& request) {
  if (request.times_s_size() > kMaxTimes) {
    return absl::InvalidArgumentError(absl::StrCat("times_s: ", request.times_s_size(),
                                                   " times given; allowed at most ", kMaxTimes));
  }
  for (const auto& [has, v, name] :
       {std::tuple{request.has_loafer_below(), request.loafer_below(), "loafer_below"},
        std::tuple{request.has_forager_above(), request.forager_above(), "forager_above"},
        std::tuple{request.has_table_forager_above(), request.table_forager_above(),
                   "table_forager_above"}}) {
    if (has && !(v >= 0 && v <= 1)) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": ", FormatDouble(v), " is out of range; allowed [0, 1] (1/s)"));
    }
  }
  for (const auto& [has, v, name] :
       {std::tuple{request.has_forager_tl_s(), request.forager_tl_s(), "forager_tl_s"},
        std::tuple{request.has_loafer_tl_s(), request.loafer_tl_s(), "loafer_tl_s"}}) {
    if (has && !(v >= 0 && v <= kMaxRestTimeS)) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": ", FormatDouble(v),
                                                     " is out of range; allowed [0, 100000] (s)"));
    }
  }
  const double tl_bin = request.has_tl_bin_s() ? request.tl_bin_s() : kDefaultTlBinS;
  if (!(tl_bin > 0) || !std::isfinite(tl_bin)) {
    return absl::InvalidArgumentError(
        absl::StrCat("tl_bin_s: ", FormatDouble(tl_bin), " is out of range; allowed > 0 (s)"));
  }

  ASSIGN_OR_RETURN(storage::ReaderPool::Lease reader, readers.Acquire());
  ASSIGN_OR_RETURN(ExperimentData data,
      internal::LoadExperiment(*reader, request.experiment_id(), "GetDivisionOfLabour"));
  const dolsim::v1::ForagingSpec& f = data.spec.foraging();
  const double duration = data.duration_s;

  foraging::ClassThresholds thresholds = spec::ToClassThresholds(f.class_thresholds());
  if (request.has_loafer_below()) thresholds.loafer_pl = request.loafer_below();
  if (request.has_forager_above()) thresholds.forager_pl = request.forager_above();
  if (request.has_forager_tl_s()) thresholds.forager_tl_s = request.forager_tl_s();
  if (request.has_loafer_tl_s()) thresholds.loafer_tl_s = request.loafer_tl_s();
  if (thresholds.loafer_pl > thresholds.forager_pl) {
    return absl::InvalidArgumentError(absl::StrCat(
        "loafer_below: ", FormatDouble(thresholds.loafer_pl), " is above forager_above ",
        FormatDouble(thresholds.forager_pl), "; allowed loafer_below <= forager_above"));
  }
  if (thresholds.forager_tl_s > thresholds.loafer_tl_s) {
    return absl::InvalidArgumentError(absl::StrCat(
        "forager_tl_s: ", FormatDouble(thresholds.forager_tl_s), " is above loafer_tl_s ",
        FormatDouble(thresholds.loafer_tl_s), "; allowed forager_tl_s <= loafer_tl_s"));
  }
  std::vector<double> times(request.times_s().begin(), request.times_s().end());
  for (size_t i = 0; i < times.size(); ++i) {
    if (!(times[i] >= 0 && times[i] <= duration)) {
      return absl::InvalidArgumentError(absl::StrCat("times_s[", i, "]: ", FormatDouble(times[i]),
                                                     " is out of range; allowed [0, ",
                                                     FormatDouble(duration), "] (the duration)"));
    }
  }
  if (times.empty()) {
    for (const dolsim::v1::DensityChange& c : f.density_changes()) times.push_back(c.at_s());
    times.push_back(duration);
  }
  // The default adapts to the runs: 100 s, but no longer than a run (one grid step over a
  // 60 s run) and no finer than kMaxGridPoints steps.
  const double step =
      request.has_most_active_step_s()
          ? request.most_active_step_s()
          : std::max(std::min(kDefaultStepS, std::max(1.0, duration)),
                     std::ceil(duration / kMaxGridPoints));
  if (!(step >= 1 && step <= std::max(1.0, duration)) || duration / step > kMaxGridPoints) {
    return absl::InvalidArgumentError(absl::StrCat(
        "most_active_step_s: ", FormatDouble(step), " is out of range; allowed [",
        FormatDouble(std::max(1.0, duration / kMaxGridPoints)), ", ",
        FormatDouble(std::max(1.0, duration)), "] (s): from 1 s, or fewer than ",
        FormatDouble(kMaxGridPoints), " grid points, up to the runs' duration (",
        FormatDouble(duration), " s)"));
  }
  const double table_above =
      request.has_table_forager_above() ? request.table_forager_above() : kTableForagerAbove;

  dolsim::v1::DivisionOfLabour out;
  out.set_experiment_id(data.row.id);
  out.set_loafer_below(thresholds.loafer_pl);
  out.set_forager_above(thresholds.forager_pl);
  out.set_forager_tl_s(thresholds.forager_tl_s);
  out.set_loafer_tl_s(thresholds.loafer_tl_s);

  ASSIGN_OR_RETURN(const std::vector<int> wanted,
                   internal::NamedLevels(data, request.factor_levels(), "factor_levels"));
  // Cells (policy, group size, density, factor levels) in run order of first appearance.
  using CellKey = std::tuple<std::string, int32_t, double, std::string>;
  std::vector<CellKey> cell_keys;
  std::map<CellKey, std::vector<const RunData*>> cells;
  for (const RunData& r : data.runs) {
    if (!internal::AtLevels(data, r, wanted)) continue;
    const CellKey key{r.run.policy, r.run.group_size, r.run.density, internal::FactorKeyOf(r)};
    auto [it, inserted] = cells.try_emplace(key);
    if (inserted) cell_keys.push_back(key);
    it->second.push_back(&r);
  }
  if (cell_keys.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "factor_levels: experiment ", data.row.id, " has no SUCCEEDED runs at ",
        absl::StrJoin(request.factor_levels(), ", "), " yet"));
  }
  for (const auto& key : cell_keys) {
    const std::vector<const RunData*>& runs = cells.at(key);
    const auto& [policy, group_size, density, levels] = key;
    dolsim::v1::CellDivisionOfLabour* cell = out.add_cells();
    cell->set_policy(policy);
    cell->set_group_size(group_size);
    cell->set_density(density);
    for (const dolsim::v1::FactorLevel& l : runs.front()->levels) *cell->add_factor_levels() = l;
    cell->set_runs(static_cast<int32_t>(runs.size()));
    const foraging::PolicyKind kind = spec::ToPolicyKind(policy);
    cell->set_classified_by(foraging::TimeBased(kind) ? "T_L" : "P_L");
    for (double t : times) {
      ASSIGN_OR_RETURN(auto v, internal::ValuesAt(*reader, data, runs, t));
      std::vector<foraging::RobotClass> classes;
      for (const auto& [robot, value] : v) {
        classes.push_back(foraging::Classify(kind, value.pl, value.tl_s, thresholds));
      }
      const foraging::ActivityProportions a = foraging::CountClasses(classes);
      dolsim::v1::ClassProportions* p = cell->add_proportions();
      p->set_t_s(t);
      p->set_n(a.n);
      p->set_foragers(a.foragers);
      p->set_undecided(a.undecided);
      p->set_loafers(a.loafers);
      p->set_forager_fraction(a.forager_fraction);
      p->set_undecided_fraction(a.undecided_fraction);
      p->set_loafer_fraction(a.loafer_fraction);
    }
    // Fig. 5.11 (Sec. 5.8): the ranges of the bottom bands of Fig. 5.10.
    const bool alliance = kind == foraging::PolicyKind::kAlliance;
    cell->set_most_active_min_s(alliance ? thresholds.alliance_most_active_min_s : 0.0);
    cell->set_most_active_max_s(alliance ? thresholds.alliance_most_active_max_s
                                         : thresholds.most_active_max_s);
    for (int k = 0;; ++k) {
      const double t = k * step;
      if (t > duration + 1e-9 * step) break;
      ASSIGN_OR_RETURN(auto v, internal::ValuesAt(*reader, data, runs, t));
      int n = 0, in = 0;
      for (const auto& [robot, value] : v) {
        ++n;
        in += foraging::MostActive(kind, internal::MeanRestS(value.pl, value.tl_s), thresholds);
      }
      dolsim::v1::MostActiveShare* m = cell->add_most_active();
      m->set_t_s(t);
      m->set_n(n);
      m->set_fraction(n > 0 ? static_cast<double>(in) / n : 0.0);
    }
    // Fig. 5.8: final mean rest time (T_l, or 1 / P_l for the probability rules).
    std::vector<double> rest;
    for (const RunData* r : runs) {
      for (const storage::RobotResultRow& rr : r->result.robots) {
        if (std::isfinite(rr.final_mean_rest_s)) rest.push_back(rr.final_mean_rest_s);
      }
    }
    const foraging::Histogram h = foraging::FixedWidthHistogram(rest, tl_bin, 0.0);
    cell->set_tl_bin_s(tl_bin);
    for (int c : h.counts) {
      cell->add_tl_counts(c);
      cell->add_tl_fractions(rest.empty() ? 0.0 : static_cast<double>(c) / rest.size());
    }
  }

  // Table 4.6: heterogeneous experiments only; per policy, one table per factor cell (a table
  // pooled over levels would count one robot's trials at different levels as one).
  if (f.speed_factor_pool_size() > 0) {
    const std::vector<const RunData*> level_cells = internal::FactorCells(data, wanted);
    for (const std::string& policy : data.policies) {
      for (const RunData* level_cell : level_cells) {
        std::vector<const RunData*> runs;
        for (const RunData& r : data.runs) {
          if (r.run.policy == policy &&
              internal::FactorKeyOf(r) == internal::FactorKeyOf(*level_cell)) {
            runs.push_back(&r);
          }
        }
        if (runs.empty()) continue;
        const ForagerRecords rec = RecordsOf(data, runs, table_above, nullptr, false);
        const foraging::ForagerMatrix m = foraging::ForagerCountsByGroupAndRobot(rec.records);
        dolsim::v1::ForagerTable* t = out.add_forager_tables();
        t->set_policy(policy);
        t->set_forager_above(table_above);
        for (const dolsim::v1::FactorLevel& l : level_cell->levels) *t->add_factor_levels() = l;
        for (int g : m.groups) t->add_groups(rec.group_labels[static_cast<size_t>(g)]);
        for (int r : m.robots) {
          t->add_robots(static_cast<size_t>(r) < rec.robot_speeds.size() ? rec.robot_speeds[r]
                                                                         : r);
        }
        for (size_t g = 0; g < m.groups.size(); ++g) {
          dolsim::v1::ForagerTable::Row* row = t->add_rows();
          for (size_t r = 0; r < m.robots.size(); ++r) {
            const size_t i = g * m.robots.size() + r;
            row->add_trials(m.trials[i]);
            row->add_foragers(m.trials[i] == 0 ? -1 : m.foragers[i]);
          }
        }
        std::vector<std::string> errors;
        const stats::TestResult chi = foraging::ForagerHomogeneityTest(m);
        if (chi.ok()) {
          *t->mutable_chi_squared() = internal::ToProto(chi);
        } else {
          errors.push_back("chi-squared: " + chi.error);
        }
        const stats::TwoWayAnovaResult anova = foraging::ForagerCountAnova(m);
        if (anova.ok()) {
          const std::vector<stats::TestResult> tests = anova.AsTests();
          for (size_t k = 0; k < tests.size(); ++k) {
            dolsim::v1::TestOutcome* o = t->add_anova();
            *o = internal::ToProto(tests[k]);
            o->set_term(k == 0 ? "group" : k == 1 ? "robot" : "group:robot");
          }
        } else {
          errors.push_back("ANOVA: " + anova.error);
        }
        t->set_error(absl::StrJoin(errors, "; "));
      }
    }
  }
  return out;
}

}  // namespace dolsim::analysis_service

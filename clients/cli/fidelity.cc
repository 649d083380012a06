#include "fidelity.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <set>
#include <span>
#include <utility>

#include <boost/math/special_functions/beta.hpp>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "dolsim/stats/statistical_tests.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"
#include "thesis_comparisons.h"
#include "thesis_values.h"

namespace dolsim::cli {
namespace {

using dolsim::v1::CellDivisionOfLabour;
using dolsim::v1::ClassProportions;
using dolsim::v1::DivisionOfLabour;
using dolsim::v1::EfficiencyModel;
using dolsim::v1::PolicyEfficiencyFit;
using dolsim::v1::TestOutcome;

constexpr double kLevel = 0.05;  // the thesis's 95 %
constexpr double kCentreDensity = 0.01, kCentreGroup = 4;  // the design's centre (issue 9)

double NormalUpperTail(double z) { return 0.5 * std::erfc(z / std::sqrt(2.0)); }

RowOutcome NotEvaluated(std::string why) {
  RowOutcome o;
  o.note = std::move(why);
  return o;
}

const ForagingData* Experiment(const FidelityInputs& in, const char* name) {
  const auto it = in.foraging.find(name);
  return it == in.foraging.end() ? nullptr : &it->second;
}

// The thesis's design has no factors (ExperimentSpec.factors), so the sheet reads only the fits,
// cells and tables without factor levels: a sweep's cells at override levels are other
// experiments, never the thesis's cell, and taking the first of them would confuse its levels.
template <typename T>
bool InThesisDesign(const T& cell) {
  return cell.factor_levels_size() == 0;
}

const PolicyEfficiencyFit* FindFit(const EfficiencyModel& m, std::string_view policy) {
  for (const auto& f : m.fits()) {
    if (f.policy() == policy && InThesisDesign(f)) return &f;
  }
  return nullptr;
}

// The first forager table of the design (Table 4.6), or nullptr.
const dolsim::v1::ForagerTable* DesignForagerTable(const DivisionOfLabour& d) {
  for (const auto& t : d.forager_tables()) {
    if (InThesisDesign(t)) return &t;
  }
  return nullptr;
}

// The three Table 5.5 fits of ch5-comparison, or why a row cannot be evaluated.
struct Ch5Fits {
  const PolicyEfficiencyFit* vd = nullptr;
  const PolicyEfficiencyFit* alliance = nullptr;
  const PolicyEfficiencyFit* li = nullptr;
};
std::optional<RowOutcome> FindCh5Fits(const FidelityInputs& in, Ch5Fits* out) {
  const ForagingData* e = Experiment(in, "ch5-comparison");
  if (e == nullptr) return NotEvaluated("ch5-comparison not run");
  if (!e->model) return NotEvaluated("not fitted: " + e->model_note);
  out->vd = FindFit(*e->model, "VARIABLE_DELTA");
  out->alliance = FindFit(*e->model, "ALLIANCE");
  out->li = FindFit(*e->model, "LI");
  if (!out->vd || !out->alliance || !out->li) return NotEvaluated("missing fits");
  return std::nullopt;
}

bool SameDensity(double a, double b) { return std::abs(a - b) <= 1e-9 * std::max(1.0, b); }

const CellDivisionOfLabour* FindCell(const DivisionOfLabour& d, std::string_view policy, int g,
                                     double density) {
  for (const auto& c : d.cells()) {
    if (c.policy() == policy && c.group_size() == g && SameDensity(c.density(), density) &&
        InThesisDesign(c)) {
      return &c;
    }
  }
  return nullptr;
}

const ClassProportions* At(const CellDivisionOfLabour& c, double t_s) {
  for (const auto& p : c.proportions()) {
    if (std::abs(p.t_s() - t_s) < 0.5) return &p;
  }
  return nullptr;
}

std::string WithInterval(double v, double lo, double hi) {
  return absl::StrFormat("%.3g [%.3g, %.3g]", v, lo, hi);
}

// ---- numeric helpers ----

// |ours - thesis| <= tol.
RowOutcome Absolute(double ours, double lo, double hi, double thesis, double tol) {
  RowOutcome o;
  o.evaluated = true;
  o.value = ours;
  o.lower = lo;
  o.upper = hi;
  o.ours = WithInterval(ours, lo, hi);
  o.holds = std::abs(ours - thesis) <= tol + 1e-12;
  o.note = absl::StrFormat("difference %+.3f", ours - thesis);
  return o;
}

// |ours - thesis| <= max(rel |thesis|, floor).
RowOutcome Relative(double ours, double lo, double hi, double thesis, double rel, double floor) {
  RowOutcome o = Absolute(ours, lo, hi, thesis, std::max(rel * std::abs(thesis), floor));
  o.note = absl::StrFormat("ours / thesis = %.2f", ours / thesis);
  return o;
}

// ---- Table 4.4 / 5.5 rows ----

enum class Param { kAlpha, kBeta, kNuCentre };

RowOutcome FitRow(const FidelityInputs& in, const char* experiment, const ThesisFit& thesis,
                  Param param) {
  const ForagingData* e = Experiment(in, experiment);
  if (e == nullptr) return NotEvaluated(std::string(experiment) + " not run");
  if (!e->model) return NotEvaluated("not fitted: " + e->model_note);
  const PolicyEfficiencyFit* f = FindFit(*e->model, thesis.policy);
  if (f == nullptr) return NotEvaluated(std::string("no fit for ") + thesis.policy);
  switch (param) {
    case Param::kAlpha:
      return Absolute(f->alpha().value(), f->alpha().lower(), f->alpha().upper(),
                      thesis.alpha.value, 0.10);
    case Param::kBeta:
      return Absolute(f->beta().value(), f->beta().lower(), f->beta().upper(), thesis.beta.value,
                      0.10);
    case Param::kNuCentre: {
      const double ours = f->gamma().value() * std::pow(kCentreDensity, f->alpha().value()) /
                          std::pow(kCentreGroup, f->beta().value());
      const double theirs = ThesisEfficiency(thesis, kCentreDensity, kCentreGroup);
      RowOutcome o = Relative(ours, NAN, NAN, theirs, 0.25, 0);
      o.ours = absl::StrFormat("%.3g (gamma %.3g [%.3g, %.3g])", ours, f->gamma().value(),
                               f->gamma().lower(), f->gamma().upper());
      return o;
    }
  }
  return {};
}

void AddFitRows(std::vector<FidelityRow>& rows, const char* table, const char* experiment,
                const char* chapter, const ThesisFit& t, const char* label) {
  const std::string source = std::string(table);
  const std::string p = t.policy;
  auto interval = [](const ThesisValue& v) {
    return absl::StrFormat("%.2f [%.2f, %.2f]", v.value, v.lower, v.upper);
  };
  rows.push_back({absl::StrFormat("%s/%s/alpha", table, p), chapter, source,
                  absl::StrFormat("alpha of Eq. 4.5, %s", label), RowKind::kNumeric,
                  interval(t.alpha), t.alpha.value, t.alpha.lower, t.alpha.upper,
                  "|ours - thesis| <= 0.10",
                  absl::StrFormat("FitEfficiencyModel on %s, policy %s (95 %% interval)",
                                  experiment, p),
                  [experiment, &t](const FidelityInputs& in) {
                    return FitRow(in, experiment, t, Param::kAlpha);
                  }});
  rows.push_back({absl::StrFormat("%s/%s/beta", table, p), chapter, source,
                  absl::StrFormat("beta of Eq. 4.5, %s", label), RowKind::kNumeric,
                  interval(t.beta), t.beta.value, t.beta.lower, t.beta.upper,
                  "|ours - thesis| <= 0.10",
                  absl::StrFormat("FitEfficiencyModel on %s, policy %s (95 %% interval)",
                                  experiment, p),
                  [experiment, &t](const FidelityInputs& in) {
                    return FitRow(in, experiment, t, Param::kBeta);
                  }});
  const double nu = ThesisEfficiency(t, kCentreDensity, kCentreGroup);
  rows.push_back(
      {absl::StrFormat("%s/%s/gamma", table, p), chapter, source,
       absl::StrFormat("gamma of Eq. 4.5, %s, judged by nu = gamma D^alpha / G^beta at D = 0.01, "
                       "G = 4",
                       label),
       RowKind::kNumeric,
       absl::StrFormat("gamma %s; nu(0.01, 4) = %.3g", interval(t.gamma), nu), nu, NAN, NAN,
       "ours within 25 % of the thesis model's nu at (0.01, 4)",
       absl::StrFormat("nu of our fitted model at (0.01, 4), %s, policy %s (our gamma with its "
                       "interval beside it)",
                       experiment, p),
       [experiment, &t](const FidelityInputs& in) {
         return FitRow(in, experiment, t, Param::kNuCentre);
       }});
}

// ---- class proportions ----

struct Count {
  int k = 0, n = 0;
};
// Foragers of a cell at t (robot-runs).
std::optional<Count> Foragers(const DivisionOfLabour& d, const char* policy, int g, double density,
                              double t) {
  const CellDivisionOfLabour* c = FindCell(d, policy, g, density);
  if (c == nullptr) return std::nullopt;
  const ClassProportions* p = At(*c, t);
  if (p == nullptr || p->n() == 0) return std::nullopt;
  return Count{p->foragers(), p->n()};
}

std::optional<std::array<double, 3>> Classes(const DivisionOfLabour& d, const char* policy, int g,
                                             double density, double t) {
  const CellDivisionOfLabour* c = FindCell(d, policy, g, density);
  if (c == nullptr) return std::nullopt;
  const ClassProportions* p = At(*c, t);
  if (p == nullptr || p->n() == 0) return std::nullopt;
  return std::array<double, 3>{static_cast<double>(p->foragers()),
                               static_cast<double>(p->undecided()),
                               static_cast<double>(p->loafers())};
}

// Chi-squared homogeneity of two class-count rows (columns with no robot in either row dropped).
double ClassesDifferP(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  std::vector<double> table;
  int cols = 0;
  for (int j = 0; j < 3; ++j) {
    if (a[j] + b[j] > 0) ++cols;
  }
  if (cols < 2) return 1;
  for (const auto* row : {&a, &b}) {
    for (int j = 0; j < 3; ++j) {
      if (a[j] + b[j] > 0) table.push_back((*row)[j]);
    }
  }
  const stats::TestResult r = stats::ChiSquaredIndependence(table, 2, cols, cols == 2);
  return r.ok() ? r.p_value : 1;
}

RowOutcome ForagersPerGroup(const FidelityInputs& in, int g, double thesis) {
  const ForagingData* e = Experiment(in, "ch4-efficiency");
  if (e == nullptr) return NotEvaluated("ch4-efficiency not run");
  if (!e->division_of_labour) return NotEvaluated("no division of labour");
  const double end = e->spec.foraging().duration_s();
  const auto c = Foragers(*e->division_of_labour, "VARIABLE_DELTA", g, 0.04, end);
  if (!c) return NotEvaluated(absl::StrFormat("no cell VD G=%d D=0.04", g));
  const auto [lo, hi] = ClopperPearson(c->k, c->n);
  RowOutcome o = Relative(g * static_cast<double>(c->k) / c->n, g * lo, g * hi, thesis, 0.20, 0.8);
  o.note += absl::StrFormat("; %d of %d robot-runs", c->k, c->n);
  return o;
}

// ---- Ch. 5 orderings from the fits ----

// z for the difference a - b of two independent estimates.
double DifferenceZ(const dolsim::v1::ParameterEstimate& a, const dolsim::v1::ParameterEstimate& b) {
  const double se = std::hypot(a.std_error(), b.std_error());
  return se > 0 ? (a.value() - b.value()) / se : 0;
}

// ---- comparisons ----

const TestOutcome* FindOutcome(const dolsim::v1::GroupComparisons& c, std::string_view label,
                               std::string_view first_policy = {}) {
  for (const auto& r : c.results()) {
    if (r.label() != label) continue;
    if (first_policy.empty()) return &r;
    if (r.groups_size() > 0 && r.groups(0).label().rfind(first_policy, 0) == 0) return &r;
  }
  return nullptr;
}

std::string Medians(const TestOutcome& t) {
  std::vector<std::string> parts;
  for (const auto& g : t.groups()) parts.push_back(absl::StrFormat("%s %.3g", g.label(), g.median()));
  return absl::StrJoin(parts, ", ");
}

// Significant (p < 0.05) for `significant`, not significant otherwise, for every labelled test.
RowOutcome TestsRow(const FidelityInputs& in, std::vector<std::pair<std::string, std::string>> tests,
                    bool significant) {
  const ForagingData* e = Experiment(in, "ch5-comparison");
  if (e == nullptr) return NotEvaluated("ch5-comparison not run");
  RowOutcome o;
  o.evaluated = true;
  o.holds = true;
  std::vector<std::string> ps, notes;
  for (const auto& [label, first] : tests) {
    const TestOutcome* t = FindOutcome(e->comparisons, label, first);
    if (t == nullptr) return NotEvaluated("no result for " + label);
    const bool sig = t->p_value() < kLevel;
    o.holds = o.holds && sig == significant;
    ps.push_back(absl::StrFormat("p = %.3g", t->p_value()));
    notes.push_back(absl::StrFormat("%s %s (%s): %s", label, t->test(), t->alternative(), Medians(*t)));
    o.value = t->p_value();
  }
  o.ours = absl::StrJoin(ps, "; ");
  o.note = absl::StrJoin(notes, "; ");
  return o;
}

// ---- Ch. 5 division of labour ----

RowOutcome AlliancePeak(const FidelityInputs& in) {
  const ForagingData* e = Experiment(in, "ch5-comparison");
  if (e == nullptr) return NotEvaluated("ch5-comparison not run");
  if (!e->division_of_labour) return NotEvaluated("no division of labour");
  int k = 0, n = 0, cells = 0, mode_cells = 0;
  for (const auto& c : e->division_of_labour->cells()) {
    if (c.policy() != "ALLIANCE" || c.tl_bin_s() <= 0 || !InThesisDesign(c)) continue;
    ++cells;
    int best = -1, best_count = -1, cell_n = 0;
    for (int i = 0; i < c.tl_counts_size(); ++i) {
      const double lo = i * c.tl_bin_s();
      if (lo >= 200 - 1e-9 && lo + c.tl_bin_s() <= 300 + 1e-9) k += c.tl_counts(i);
      cell_n += c.tl_counts(i);
      if (c.tl_counts(i) > best_count) {
        best_count = c.tl_counts(i);
        best = i;
      }
    }
    n += cell_n;
    if (best >= 0 && best * c.tl_bin_s() >= 200 - 1e-9 && (best + 1) * c.tl_bin_s() <= 300 + 1e-9) {
      ++mode_cells;
    }
  }
  if (n == 0) return NotEvaluated("no ALLIANCE robots");
  const auto [lo, hi] = ClopperPearson(k, n);
  RowOutcome o;
  o.evaluated = true;
  o.value = static_cast<double>(k) / n;
  o.lower = lo;
  o.upper = hi;
  o.ours = absl::StrFormat("%.3g [%.3g, %.3g] of robot-runs in [200, 300) s; mode there in %d of %d "
                           "cells",
                           o.value, lo, hi, mode_cells, cells);
  o.holds = lo > 0.5;
  o.note = absl::StrFormat("%d of %d robot-runs; holds if the 95 %% interval is above one half", k, n);
  return o;
}

// Most-active share at the last grid point <= t.
std::optional<Count> MostActive(const CellDivisionOfLabour& c, double t) {
  const dolsim::v1::MostActiveShare* best = nullptr;
  for (const auto& m : c.most_active()) {
    if (m.t_s() <= t + 1e-9) best = &m;
  }
  if (best == nullptr || best->n() == 0) return std::nullopt;
  return Count{static_cast<int>(std::lround(best->fraction() * best->n())), best->n()};
}

RowOutcome Adaptation(const FidelityInputs& in, bool alliance) {
  const ForagingData* e = Experiment(in, "ch5-dynamic");
  if (e == nullptr) return NotEvaluated("ch5-dynamic not run");
  if (!e->division_of_labour) return NotEvaluated("no division of labour");
  const auto& f = e->spec.foraging();
  if (f.density_changes_size() == 0) return NotEvaluated("no density change");
  const double change = f.density_changes(0).at_s(), end = f.duration_s();
  RowOutcome o;
  o.evaluated = true;
  o.holds = true;
  std::vector<std::string> parts;
  int tests = 0;
  for (const auto& c : e->division_of_labour->cells()) {
    const bool is_alliance = c.policy() == "ALLIANCE";
    if (is_alliance != alliance || !InThesisDesign(c)) continue;
    if (!alliance && c.policy() != "VARIABLE_DELTA" && c.policy() != "LI") continue;
    const auto before = MostActive(c, change), after = MostActive(c, end);
    if (!before || !after) return NotEvaluated("no most-active share for " + c.policy());
    if (!alliance && before->k == before->n) {
      // Every robot already most active before the change: no room to rise, nothing to test.
      parts.push_back(absl::StrFormat("%s G=%d 100%% before the change (not tested)", c.policy(),
                                      c.group_size()));
      continue;
    }
    const double p = TwoProportionGreaterP(after->k, after->n, before->k, before->n);
    const bool rises = p < kLevel;
    o.holds = o.holds && (alliance ? !rises : rises);
    ++tests;
    parts.push_back(absl::StrFormat("%s G=%d %.0f%%->%.0f%% (p %.2g)", c.policy(), c.group_size(),
                                    100.0 * before->k / before->n, 100.0 * after->k / after->n, p));
  }
  if (tests == 0) return NotEvaluated("no cells");
  o.ours = absl::StrJoin(parts, "; ");
  o.note = "most-active share at the change vs at the end, one-sided two-proportion z test";
  return o;
}

// ---- Ch. 6 ----

// Per robot count, pooled over help densities: paired Wilcoxon of S(t1) vs S(t0).
// Paired Wilcoxon of S(t1) against scale x S(t0), per robot count: the row holds when the test is
// significant (significant = true) or not (false) for every robot count. scale < 1 tests a fall
// of more than (1 - scale), so "kept" tolerates a fall of up to that much.
RowOutcome EntropyRow(const FidelityInputs& in, int t0, int t1, stats::Alternative alt,
                      bool significant, double scale = 1.0) {
  if (!in.sanet) return NotEvaluated("ch6-sanet not run");
  std::map<int, std::pair<std::vector<double>, std::vector<double>>> by_robots;
  for (const auto& r : in.sanet->runs) {
    const auto a = r.s.find(t1), b = r.s.find(t0);
    if (a == r.s.end() || b == r.s.end()) continue;
    by_robots[r.robots].first.push_back(a->second);
    by_robots[r.robots].second.push_back(b->second);
  }
  if (by_robots.empty()) return NotEvaluated("no entropy samples");
  RowOutcome o;
  o.evaluated = true;
  o.holds = true;
  std::vector<std::string> parts;
  for (const auto& [robots, xy] : by_robots) {
    const auto& [x, y] = xy;
    std::vector<double> scaled = y;
    for (double& v : scaled) v *= scale;
    const stats::TestResult t = stats::WilcoxonSignedRank(x, scaled, alt);
    const double p = t.ok() ? t.p_value : 1;
    o.holds = o.holds && ((p < kLevel) == significant);
    auto median = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      const size_t n = v.size();
      return n % 2 ? v[n / 2] : (v[n / 2 - 1] + v[n / 2]) / 2;
    };
    parts.push_back(absl::StrFormat("%d robots: S(%d) %.3f vs S(%d) %.3f (p %.2g, n %zu)", robots,
                                    t1, median(x), t0, median(y), p, x.size()));
  }
  o.ours = absl::StrJoin(parts, "; ");
  o.note = absl::StrFormat("paired Wilcoxon signed-rank (%s) per robot count, help densities pooled",
                           stats::ToString(alt));
  if (scale != 1.0) {
    absl::StrAppend(&o.note, absl::StrFormat(", against %.2f S(%d)", scale, t0));
  }
  return o;
}

RowOutcome MultimodalRow(const FidelityInputs& in) {
  if (!in.sanet) return NotEvaluated("ch6-sanet not run");
  if (in.sanet->final_tasks.empty()) return NotEvaluated("no task distributions");
  int multimodal = 0, total = 0;
  std::vector<std::string> fails;
  for (const auto& h : in.sanet->final_tasks) {
    ++total;
    if (IsMultimodal(h.counts)) {
      ++multimodal;
    } else {
      fails.push_back(absl::StrFormat("%d robots %.3g %s", h.robots, h.help_density, h.task));
    }
  }
  RowOutcome o;
  o.evaluated = true;
  o.value = static_cast<double>(multimodal) / total;
  o.ours = absl::StrFormat("%d of %d final histograms multimodal", multimodal, total);
  o.holds = multimodal == total;
  o.note = fails.empty() ? "" : "unimodal: " + absl::StrJoin(fails, ", ");
  return o;
}

// ---- the table ----

std::vector<FidelityRow> BuildRows() {
  std::vector<FidelityRow> rows;
  const char* kCh4 = "ch4";
  const char* kCh5 = "ch5";
  const char* kCh6 = "ch6";

  // Table 4.4 and Eq. 4.6.
  AddFitRows(rows, "Table 4.4", "ch4-efficiency", kCh4, kTable44[0], "VD (learning), s-bots");
  AddFitRows(rows, "Table 4.4", "ch4-efficiency", kCh4, kTable44[1], "always out (control), s-bots");
  {
    // The thesis prints D < 0.52 G^0.53, but its Table 4.4 gives c = (0.33 / 0.85)^(1 / 0.32).
    const double c = std::pow(kTable44[0].gamma.value / kTable44[1].gamma.value,
                              1 / (kTable44[1].alpha.value - kTable44[0].alpha.value));
    const double k = (kTable44[1].beta.value - kTable44[0].beta.value) /
                     (kTable44[1].alpha.value - kTable44[0].alpha.value);
    const double at4 = c * std::pow(4.0, k);
    rows.push_back(
        {"eq4.6/crossover", kCh4, "Eq. 4.6 (Sec. 4.8.4)",
         "VD is more efficient than the control where D < c G^k; the crossover density at G = 4",
         RowKind::kNumeric,
         absl::StrFormat("D < 0.052 G^0.53 (printed 0.52; Table 4.4 gives %.3f G^%.2f): %.3g at G = 4",
                         c, k, at4),
         at4, NAN, NAN, "within 25 % (a ratio of two models' nu, as for gamma)",
         "the crossover FitEfficiencyModel returns (VD vs ALWAYS_OUT) at G = 4",
         [at4](const FidelityInputs& in) {
           const ForagingData* e = Experiment(in, "ch4-efficiency");
           if (e == nullptr) return NotEvaluated("ch4-efficiency not run");
           if (!e->model || !e->model->has_crossover()) return NotEvaluated("no crossover");
           const auto& x = e->model->crossover();
           RowOutcome o = Relative(x.c() * std::pow(4.0, x.k()), NAN, NAN, at4, 0.25, 0);
           o.ours = absl::StrFormat("%.3g (D %s %.3g G^%.3g)", o.value,
                                    x.a_better_below() ? "<" : ">", x.c(), x.k());
           if (!x.a_better_below()) {
             o.holds = false;
             o.note += "; VD better ABOVE the crossover";
           }
           return o;
         }});
  }

  // Fig. 4.11 (Sec. 4.9.1, 4.9.3).
  rows.push_back(
      {"fig4.11/above-0.025", kCh4, "Fig. 4.11, Sec. 4.9.3",
       "share of MindS-bot P_l observations above 0.025 at 2400 s (4 robots, D = 0.006, VD)",
       RowKind::kNumeric, "40 %", 0.40, NAN, NAN, "within 20 % (0.32-0.48)",
       "GetDivisionOfLabour on ch4-mindsbots at 2400 s, forager threshold 0.025: forager share of "
       "VD robot-runs (Clopper-Pearson 95 %)",
       [](const FidelityInputs& in) {
         const ForagingData* e = Experiment(in, "ch4-mindsbots");
         if (e == nullptr) return NotEvaluated("ch4-mindsbots not run");
         if (!e->division_of_labour) return NotEvaluated("no division of labour");
         const auto c = Foragers(*e->division_of_labour, "VARIABLE_DELTA", 4, 0.006, 2400);
         if (!c) return NotEvaluated("no cell VD G=4 D=0.006 at 2400 s");
         const auto [lo, hi] = ClopperPearson(c->k, c->n);
         RowOutcome o = Relative(static_cast<double>(c->k) / c->n, lo, hi, 0.40, 0.20, 0);
         o.note += absl::StrFormat("; %d of %d robot-runs", c->k, c->n);
         return o;
       }});

  // Fig. 4.15, footnote 11.
  rows.push_back({"fig4.15/fn11/g6", kCh4, "Sec. 4.9.3 footnote 11 (Fig. 4.15)",
                  "mean foragers (P_l > 0.042) in groups of 6 s-bots, D = 0.04, 2400 s",
                  RowKind::kNumeric, "3.98", 3.98, NAN, NAN, "within 20 % or 0.8 robots",
                  "forager share of the cell x 6 (GetDivisionOfLabour on ch4-efficiency, end)",
                  [](const FidelityInputs& in) { return ForagersPerGroup(in, 6, 3.98); }});
  rows.push_back({"fig4.15/fn11/g8", kCh4, "Sec. 4.9.3 footnote 11 (Fig. 4.15)",
                  "mean foragers (P_l > 0.042) in groups of 8 s-bots, D = 0.04, 2400 s",
                  RowKind::kNumeric, "4.23", 4.23, NAN, NAN, "within 20 % or 0.8 robots",
                  "forager share of the cell x 8 (GetDivisionOfLabour on ch4-efficiency, end)",
                  [](const FidelityInputs& in) { return ForagersPerGroup(in, 8, 4.23); }});
  rows.push_back(
      {"fig4.15/6-vs-8", kCh4, "Sec. 4.9.3 (Fig. 4.15)",
       "for most densities the forager proportions of groups of 6 and 8 are nearly the same",
       RowKind::kQualitative, "same at most densities", NAN, NAN, NAN,
       "no difference at 95 % (chi-squared, Yates) at >= 3 of the 4 densities",
       "forager vs other robot-runs of VD G=6 and G=8 at 2400 s, per density (ch4-efficiency)",
       [](const FidelityInputs& in) {
         const ForagingData* e = Experiment(in, "ch4-efficiency");
         if (e == nullptr) return NotEvaluated("ch4-efficiency not run");
         if (!e->division_of_labour) return NotEvaluated("no division of labour");
         const double end = e->spec.foraging().duration_s();
         int same = 0, densities = 0;
         std::vector<std::string> parts;
         for (double d : e->spec.foraging().densities()) {
           const auto a = Foragers(*e->division_of_labour, "VARIABLE_DELTA", 6, d, end);
           const auto b = Foragers(*e->division_of_labour, "VARIABLE_DELTA", 8, d, end);
           if (!a || !b) continue;
           ++densities;
           const std::array<double, 3> x = {double(a->k), double(a->n - a->k), 0};
           const std::array<double, 3> y = {double(b->k), double(b->n - b->k), 0};
           const double p = ClassesDifferP(x, y);
           if (p >= kLevel) ++same;
           parts.push_back(absl::StrFormat("D=%g: %.2f vs %.2f (p %.2g)", d, double(a->k) / a->n,
                                           double(b->k) / b->n, p));
         }
         if (densities == 0) return NotEvaluated("no G=6 and G=8 cells");
         RowOutcome o;
         o.evaluated = true;
         o.value = same;
         o.ours = absl::StrFormat("same at %d of %d densities", same, densities);
         o.holds = 4 * same >= 3 * densities;
         o.note = absl::StrJoin(parts, "; ");
         return o;
       }});

  // Table 4.6 (Sec. 4.10).
  auto forager_share = [](const FidelityInputs& in, int column, double thesis) {
    const ForagingData* e = Experiment(in, "ch4-heterogeneous");
    if (e == nullptr) return NotEvaluated("ch4-heterogeneous not run");
    const dolsim::v1::ForagerTable* table =
        e->division_of_labour ? DesignForagerTable(*e->division_of_labour) : nullptr;
    if (table == nullptr) return NotEvaluated("no forager table");
    const auto& t = *table;
    if (column < 0) column += t.robots_size();
    int k = 0, n = 0;
    for (const auto& r : t.rows()) {
      if (column >= r.foragers_size() || r.foragers(column) < 0) continue;
      k += r.foragers(column);
      n += column < r.trials_size() ? r.trials(column) : 0;
    }
    if (n == 0) return NotEvaluated("no trials");
    const auto [lo, hi] = ClopperPearson(k, n);
    RowOutcome o = Relative(static_cast<double>(k) / n, lo, hi, thesis, 0.20, 0);
    o.note += absl::StrFormat("; %d of %d", k, n);
    return o;
  };
  rows.push_back({"table4.6/slowest", kCh4, "Table 4.6 (Sec. 4.10.2)",
                  "forager share (P_l > 0.025) of the slowest s-bot (speed 0.5) over its 10 groups",
                  RowKind::kNumeric, "53 / 500 = 0.106", 0.106, NAN, NAN, "within 20 %",
                  "ForagerTable of ch4-heterogeneous: foragers / trials of the first column",
                  [forager_share](const FidelityInputs& in) { return forager_share(in, 0, 0.106); }});
  rows.push_back({"table4.6/fastest", kCh4, "Table 4.6 (Sec. 4.10.2)",
                  "forager share (P_l > 0.025) of the fastest s-bot (speed 1.5) over its 10 groups",
                  RowKind::kNumeric, "222 / 500 = 0.444", 0.444, NAN, NAN, "within 20 %",
                  "ForagerTable of ch4-heterogeneous: foragers / trials of the last column",
                  [forager_share](const FidelityInputs& in) { return forager_share(in, -1, 0.444); }});
  rows.push_back(
      {"table4.6/trend", kCh4, "Sec. 4.10.3 footnote 14 (Table 4.6)",
       "P_f(i) increases with the speed of s-bot i", RowKind::kQualitative,
       "P_f(1) < ... < P_f(6), 95 %", NAN, NAN, NAN, "Page's trend test, p < 0.05",
       "Page's L test over the 15 groups (blocks), robots ordered by speed, forager counts ranked "
       "within each group. The thesis's paired Wilcoxon tests with Bonferroni cannot reach 95 % "
       "with the 6 groups two robots share (smallest p 1/64, times 5), so the same ordered "
       "alternative is tested at once",
       [](const FidelityInputs& in) {
         const ForagingData* e = Experiment(in, "ch4-heterogeneous");
         if (e == nullptr) return NotEvaluated("ch4-heterogeneous not run");
         const dolsim::v1::ForagerTable* table =
             e->division_of_labour ? DesignForagerTable(*e->division_of_labour) : nullptr;
         if (table == nullptr) return NotEvaluated("no forager table");
         const auto& t = *table;
         std::vector<std::vector<std::pair<int, double>>> blocks;
         for (const auto& r : t.rows()) {
           std::vector<std::pair<int, double>> b;
           for (int j = 0; j < r.foragers_size(); ++j) {
             if (r.foragers(j) >= 0) b.emplace_back(j, r.foragers(j));
           }
           if (b.size() >= 2) blocks.push_back(std::move(b));
         }
         if (blocks.empty()) return NotEvaluated("no groups");
         RowOutcome o;
         o.evaluated = true;
         o.value = PageTrendP(blocks);
         o.holds = o.value < kLevel;
         o.ours = absl::StrFormat("p = %.3g over %zu groups", o.value, blocks.size());
         return o;
       }});

  // Fig. 4.16 (Sec. 4.11).
  auto per_group = [](const FidelityInputs& in, auto&& test) -> RowOutcome {
    const ForagingData* dyn = Experiment(in, "ch4-dynamic");
    if (dyn == nullptr) return NotEvaluated("ch4-dynamic not run");
    if (!dyn->division_of_labour) return NotEvaluated("no division of labour");
    RowOutcome o;
    o.evaluated = true;
    o.holds = true;
    std::vector<std::string> parts;
    for (int g : dyn->spec.foraging().group_sizes()) {
      std::string part;
      const std::optional<bool> ok = test(*dyn, g, &part);
      if (!ok) return NotEvaluated(part);
      o.holds = o.holds && *ok;
      parts.push_back(part);
    }
    o.ours = absl::StrJoin(parts, "; ");
    return o;
  };
  rows.push_back(
      {"fig4.16/bar1-to-bar2", kCh4, "Fig. 4.16, Sec. 4.11",
       "after the change from 0.005 to 0.04 the number of foragers increases, in all group sizes",
       RowKind::kQualitative, "increases in all cases", NAN, NAN, NAN,
       "one-sided two-proportion z test, p < 0.05 for every group size",
       "forager robot-runs of ch4-dynamic at 3600 s (bar 1) and 7200 s (bar 2)",
       [per_group](const FidelityInputs& in) {
         return per_group(in, [](const ForagingData& dyn, int g, std::string* part) -> std::optional<bool> {
           const auto& f = dyn.spec.foraging();
           if (f.density_changes_size() == 0) {
             *part = "no density change";
             return std::nullopt;
           }
           const auto a = Foragers(*dyn.division_of_labour, "VARIABLE_DELTA", g, f.densities(0),
                                   f.density_changes(0).at_s());
           const auto b = Foragers(*dyn.division_of_labour, "VARIABLE_DELTA", g, f.densities(0),
                                   f.duration_s());
           if (!a || !b) {
             *part = absl::StrFormat("no proportions for G=%d", g);
             return std::nullopt;
           }
           const double p = TwoProportionGreaterP(b->k, b->n, a->k, a->n);
           *part = absl::StrFormat("G=%d %.2f->%.2f (p %.2g)", g, double(a->k) / a->n,
                                   double(b->k) / b->n, p);
           return p < kLevel;
         });
       }});
  rows.push_back(
      {"fig4.16/bar2-vs-bar3", kCh4, "Fig. 4.16, Sec. 4.11 footnote 15",
       "the classes at 7200 s (dynamic) show no relevant difference from a group at 0.04 from the "
       "start, at 3600 s (static)",
       RowKind::kQualitative, "no relevant difference", NAN, NAN, NAN,
       "chi-squared homogeneity of the three class counts, p >= 0.05 for every group size",
       "classes of ch4-dynamic at 7200 s vs ch4-static at 3600 s (the thesis's fn. 15 compares "
       "P_l distributions; the bars show the classes)",
       [per_group](const FidelityInputs& in) {
         const ForagingData* st = Experiment(in, "ch4-static");
         if (st == nullptr || !st->division_of_labour) return NotEvaluated("ch4-static not run");
         return per_group(in, [st](const ForagingData& dyn, int g, std::string* part) -> std::optional<bool> {
           const auto& f = dyn.spec.foraging();
           const auto a = Classes(*dyn.division_of_labour, "VARIABLE_DELTA", g, f.densities(0),
                                  f.duration_s());
           const auto& sf = st->spec.foraging();
           const auto b = Classes(*st->division_of_labour, "VARIABLE_DELTA", g, sf.densities(0),
                                  sf.duration_s());
           if (!a || !b) {
             *part = absl::StrFormat("no classes for G=%d", g);
             return std::nullopt;
           }
           const double p = ClassesDifferP(*a, *b);
           auto share = [](const std::array<double, 3>& c) { return c[0] / (c[0] + c[1] + c[2]); };
           *part = absl::StrFormat("G=%d foragers %.2f vs %.2f (p %.2g)", g, share(*a), share(*b), p);
           return p >= kLevel;
         });
       }});
  rows.push_back(
      {"fig4.16/bar1-vs-fig4.15", kCh4, "Fig. 4.16, Sec. 4.11",
       "the classes at 3600 s (D = 0.005) correspond to Fig. 4.15 at the same density",
       RowKind::kQualitative, "corresponds", NAN, NAN, NAN,
       "chi-squared homogeneity of the three class counts, p >= 0.05 for every group size",
       "classes of ch4-dynamic at 3600 s vs ch4-efficiency at D = 0.005, 2400 s",
       [per_group](const FidelityInputs& in) {
         const ForagingData* eff = Experiment(in, "ch4-efficiency");
         if (eff == nullptr || !eff->division_of_labour) return NotEvaluated("ch4-efficiency not run");
         return per_group(in, [eff](const ForagingData& dyn, int g, std::string* part) -> std::optional<bool> {
           const auto& f = dyn.spec.foraging();
           if (f.density_changes_size() == 0) {
             *part = "no density change";
             return std::nullopt;
           }
           const auto a = Classes(*dyn.division_of_labour, "VARIABLE_DELTA", g, f.densities(0),
                                  f.density_changes(0).at_s());
           const auto b = Classes(*eff->division_of_labour, "VARIABLE_DELTA", g, f.densities(0),
                                  eff->spec.foraging().duration_s());
           if (!a || !b) {
             *part = absl::StrFormat("no classes for G=%d", g);
             return std::nullopt;
           }
           const double p = ClassesDifferP(*a, *b);
           auto share = [](const std::array<double, 3>& c) { return c[0] / (c[0] + c[1] + c[2]); };
           *part = absl::StrFormat("G=%d foragers %.2f vs %.2f (p %.2g)", g, share(*a), share(*b), p);
           return p >= kLevel;
         });
       }});

  // Table 5.5 and Sec. 5.6.4's orderings.
  AddFitRows(rows, "Table 5.5", "ch5-comparison", kCh5, kTable55[0], "VD, MindS-bots");
  AddFitRows(rows, "Table 5.5", "ch5-comparison", kCh5, kTable55[1], "ALLIANCE, MindS-bots");
  AddFitRows(rows, "Table 5.5", "ch5-comparison", kCh5, kTable55[2], "Li, MindS-bots");
  rows.push_back(
      {"sec5.6.4/alpha-order", kCh5, "Sec. 5.6.3 (after Table 5.5)",
       "alpha_ALLIANCE < alpha_Li = alpha_VD (ALLIANCE exploits high densities best)",
       RowKind::kQualitative, "alpha_ALLIANCE < alpha_Li = alpha_VD", NAN, NAN, NAN,
       "z tests on the fitted alphas: ALLIANCE below each other (one-sided p < 0.05), VD vs Li "
       "not different (two-sided p >= 0.05)",
       "differences of the fitted alphas over their standard errors (ch5-comparison)",
       [](const FidelityInputs& in) {
         Ch5Fits f;
         if (auto missing = FindCh5Fits(in, &f)) return *missing;
         const auto *vd = f.vd, *al = f.alliance, *li = f.li;
         const double p_vd = NormalUpperTail(DifferenceZ(vd->alpha(), al->alpha()));
         const double p_li = NormalUpperTail(DifferenceZ(li->alpha(), al->alpha()));
         const double p_eq = 2 * NormalUpperTail(std::abs(DifferenceZ(vd->alpha(), li->alpha())));
         RowOutcome o;
         o.evaluated = true;
         o.holds = p_vd < kLevel && p_li < kLevel && p_eq >= kLevel;
         o.ours = absl::StrFormat("ALLIANCE %.2f, Li %.2f, VD %.2f", al->alpha().value(),
                                  li->alpha().value(), vd->alpha().value());
         o.note = absl::StrFormat("p(A < VD) %.2g, p(A < Li) %.2g, p(VD = Li) %.2g", p_vd, p_li, p_eq);
         return o;
       }});
  rows.push_back(
      {"sec5.6.4/beta-equal", kCh5, "Sec. 5.6.3 (after Table 5.5)",
       "beta_ALLIANCE = beta_Li = beta_VD (the three react the same way to group size)",
       RowKind::kQualitative, "all three equal", NAN, NAN, NAN,
       "z tests on the fitted betas: no pair differs (two-sided p >= 0.05)",
       "differences of the fitted betas over their standard errors (ch5-comparison)",
       [](const FidelityInputs& in) {
         Ch5Fits f;
         if (auto missing = FindCh5Fits(in, &f)) return *missing;
         const auto *vd = f.vd, *al = f.alliance, *li = f.li;
         auto p = [](const PolicyEfficiencyFit* a, const PolicyEfficiencyFit* b) {
           return 2 * NormalUpperTail(std::abs(DifferenceZ(a->beta(), b->beta())));
         };
         const double p1 = p(al, vd), p2 = p(al, li), p3 = p(vd, li);
         RowOutcome o;
         o.evaluated = true;
         o.holds = p1 >= kLevel && p2 >= kLevel && p3 >= kLevel;
         o.ours = absl::StrFormat("ALLIANCE %.2f, Li %.2f, VD %.2f", al->beta().value(),
                                  li->beta().value(), vd->beta().value());
         o.note = absl::StrFormat("p(A = VD) %.2g, p(A = Li) %.2g, p(VD = Li) %.2g", p1, p2, p3);
         return o;
       }});

  // Sec. 5.6.3's rankings (footnotes 9-14), the tests of ThesisComparisons.
  struct Ranking {
    const char* id;
    const char* source;
    const char* claim;
    const char* thesis;
    std::vector<std::pair<std::string, std::string>> tests;
    bool significant;
  };
  const Ranking rankings[] = {
      {"sec5.6.3/fn9", "Sec. 5.6.3 footnote 9", "the efficiencies of the three rules differ",
       "different, 95 %", {{"5.6.3 fn.9", ""}}, true},
      {"sec5.6.3/fn10", "Sec. 5.6.3 footnote 10", "ALLIANCE is more efficient than VD and Li",
       "greater, 95 %", {{"5.6.3 fn.10", ""}, {"5.6.3 fn.10#2", ""}}, true},
      {"sec5.6.3/fn11", "Sec. 5.6.3 footnote 11", "no difference in efficiency between VD and Li",
       "p = 0.6426", {{"5.6.3 fn.11", ""}}, false},
      {"sec5.6.3/fn12", "Sec. 5.6.3 footnote 12", "the performances of the three rules differ",
       "different, 95 %", {{"5.6.3 fn.12", ""}}, true},
      {"sec5.6.3/fn13", "Sec. 5.6.3 footnote 13", "ALLIANCE retrieves fewer prey than VD and Li",
       "less, 95 %", {{"5.6.3 fn.13", ""}, {"5.6.3 fn.13#2", ""}}, true},
      {"sec5.6.3/fn14", "Sec. 5.6.3 footnote 14", "no difference in performance between VD and Li",
       "p = 0.8858", {{"5.6.3 fn.14", ""}}, false},
  };
  for (const Ranking& r : rankings) {
    rows.push_back({r.id, kCh5, r.source, r.claim, RowKind::kQualitative, r.thesis, NAN, NAN, NAN,
                    r.significant ? "p < 0.05" : "p >= 0.05 (no difference at 95 %)",
                    "CompareGroups on ch5-comparison, the thesis's test, every cell pooled, no "
                    "multiple-test correction (the thesis applies none here)",
                    [tests = r.tests, sig = r.significant](const FidelityInputs& in) {
                      return TestsRow(in, tests, sig);
                    }});
  }

  rows.push_back({"fig5.8/alliance-peak", kCh5, "Sec. 5.7.3 (Fig. 5.8)",
                  "ALLIANCE's final T_l has one peak, the majority of robots between 200 and 300 s",
                  RowKind::kQualitative, "majority in 200-300 s", NAN, NAN, NAN,
                  "the share's 95 % interval above one half",
                  "GetDivisionOfLabour on ch5-comparison: final T_l bins of every ALLIANCE cell, "
                  "pooled (Clopper-Pearson)",
                  AlliancePeak});
  rows.push_back({"fig5.11/vd-li-adapt", kCh5, "Sec. 5.8 (Figs. 5.10, 5.11)",
                  "VD and Li adapt: the most active robots (T_l <= 100 s) increase after the change",
                  RowKind::kQualitative, "increase", NAN, NAN, NAN,
                  "one-sided p < 0.05 for every VD and Li cell (cells with every robot most active "
                  "before the change have no room to rise and are not tested)",
                  "most-active share at 3600 s vs 7200 s (GetDivisionOfLabour on ch5-dynamic)",
                  [](const FidelityInputs& in) { return Adaptation(in, false); }});
  rows.push_back({"fig5.11/alliance-slow", kCh5, "Sec. 5.8 (Fig. 5.11)",
                  "ALLIANCE shows no adaptation within two hours: its most active robots "
                  "(200 < T_l <= 300 s) do not increase after the change",
                  RowKind::kQualitative, "no increase", NAN, NAN, NAN,
                  "no significant increase (one-sided p >= 0.05) in every ALLIANCE cell",
                  "most-active share at 3600 s vs 7200 s (GetDivisionOfLabour on ch5-dynamic)",
                  [](const FidelityInputs& in) { return Adaptation(in, true); }});

  // Fig. 6.9 (Sec. 6.9).
  rows.push_back({"fig6.9/max-at-1200", kCh6, "Sec. 6.9 (Fig. 6.9)",
                  "S reaches its maximum at 1200 s (above its value at 120 s)",
                  RowKind::kQualitative, "S(1200) > S(120)", NAN, NAN, NAN,
                  "one-sided p < 0.05 for every robot count",
                  "single-linkage S of every ch6-sanet run at 120 and 1200 s",
                  [](const FidelityInputs& in) {
                    return EntropyRow(in, 120, 1200, stats::Alternative::kGreater, true);
                  }});
  rows.push_back({"fig6.9/kept-to-2400", kCh6, "Sec. 6.9 (Fig. 6.9)",
                  "S keeps its maximum till about 2400 s", RowKind::kQualitative,
                  "S(2400) = S(1200)", NAN, NAN, NAN,
                  "no significant fall of more than 5 % (one-sided p >= 0.05 for S(2400) < "
                  "0.95 S(1200)) for every robot count",
                  "single-linkage S of every ch6-sanet run at 1200 and 2400 s. 'Keeps' is read as "
                  "within 5 %: over 120 paired runs a 2 % fall is significant, and Fig. 6.9's "
                  "plateau is not flat to that",
                  [](const FidelityInputs& in) {
                    return EntropyRow(in, 1200, 2400, stats::Alternative::kLess, false, 0.95);
                  }});
  rows.push_back({"fig6.9/falls-after", kCh6, "Sec. 6.9 (Fig. 6.9)",
                  "S slowly decreases after 2400 s", RowKind::kQualitative, "S(3600) < S(2400)",
                  NAN, NAN, NAN, "one-sided p < 0.05 for every robot count",
                  "single-linkage S of every ch6-sanet run at 2400 and 3600 s",
                  [](const FidelityInputs& in) {
                    return EntropyRow(in, 2400, 3600, stats::Alternative::kLess, true);
                  }});
  rows.push_back({"fig6.10-12/multimodal", kCh6, "Sec. 6.9 (Figs. 6.10-6.12)",
                  "every final task-probability distribution is multimodal, T4 included",
                  RowKind::kQualitative, "all multimodal", NAN, NAN, NAN,
                  "two peaks each above the valley between them by 1.96 sqrt(peak + valley), in "
                  "every histogram",
                  "GetTaskDistribution per robot count x help density x task, final snapshot, ten "
                  "bins of 0.1",
                  MultimodalRow});
  return rows;
}

google::protobuf::Value Number(double v) {
  google::protobuf::Value out;
  if (std::isfinite(v)) {
    out.set_number_value(v);
  } else {
    out.set_null_value(google::protobuf::NULL_VALUE);
  }
  return out;
}
google::protobuf::Value Text(const std::string& s) {
  google::protobuf::Value out;
  out.set_string_value(s);
  return out;
}
google::protobuf::Value Bool(bool b) {
  google::protobuf::Value out;
  out.set_bool_value(b);
  return out;
}

std::string Cell(const std::string& s) {  // a markdown table cell: pipes escaped, one line
  std::string out;
  for (char c : s) {
    if (c == '|') out += '\\';
    out += c == '\n' ? ' ' : c;
  }
  return out;
}

}  // namespace

AnalysisPlan PlanFor(const std::string& experiment, const dolsim::v1::ExperimentSpec& spec) {
  AnalysisPlan plan;
  if (spec.has_sanet()) {
    plan.sanet = true;
    return plan;
  }
  dolsim::v1::GetDivisionOfLabourRequest dol;  // default: change times and the end
  if (experiment == "ch4-efficiency") {
    plan.fit = true;
  } else if (experiment == "ch5-comparison") {
    plan.fit = true;
    const std::vector<std::string> policies = PolicyNames(spec.foraging());
    plan.comparisons = ThesisComparisons(KindOf(spec.foraging(), policies), policies);
    // Labels must be unique for the rows: the second test of a footnote gets "#2".
    std::set<std::string> seen;
    for (auto& c : plan.comparisons) {
      if (!seen.insert(c.label()).second) c.set_label(c.label() + "#2");
    }
  } else if (experiment == "ch4-mindsbots") {
    dol.add_times_s(2400);
    dol.set_forager_above(0.025);  // Fig. 4.11, Sec. 4.9.3
  }
  plan.division_of_labour = dol;
  return plan;
}

const std::vector<FidelityRow>& FidelityRows() {
  static const std::vector<FidelityRow> kRows = BuildRows();
  return kRows;
}

std::vector<EvaluatedRow> EvaluateRows(const FidelityInputs& inputs) {
  std::vector<EvaluatedRow> out;
  for (const FidelityRow& r : FidelityRows()) out.push_back({&r, r.evaluate(inputs)});
  return out;
}

SheetSummary Summarise(const std::vector<EvaluatedRow>& rows) {
  SheetSummary s;
  for (const auto& r : rows) {
    ++s.rows;
    if (!r.outcome.evaluated) continue;
    ++s.evaluated;
    if (r.outcome.holds) ++s.held;
    if (r.row->kind == RowKind::kNumeric) {
      ++s.numeric;
      if (r.outcome.holds) ++s.numeric_within;
    } else {
      ++s.qualitative;
      if (r.outcome.holds) ++s.qualitative_held;
    }
  }
  return s;
}

std::string SummaryLine(const SheetSummary& s) {
  return absl::StrFormat(
      "fidelity: %d/%d rows hold (%d of %d evaluated); numeric %d/%d within tolerance (%.0f %%); "
      "qualitative %d/%d hold",
      s.held, s.evaluated, s.evaluated, s.rows, s.numeric_within, s.numeric,
      s.numeric > 0 ? 100.0 * s.numeric_within / s.numeric : 0.0, s.qualitative_held,
      s.qualitative);
}

std::string SheetMarkdown(const std::vector<EvaluatedRow>& rows, const SheetContext& ctx) {
  std::string out = "# Fidelity to the thesis: `dolsim reproduce`\n\n";
  out += absl::StrFormat("Scale %g (instances per cell = round(thesis count x scale), at least 2); "
                         "%s; wall time %.0f s.\n\n",
                         ctx.scale, ctx.server, ctx.wall_seconds);
  out += "**" + SummaryLine(Summarise(rows)) + "**\n\n";
  out += "Tolerances: alpha and beta within 0.10; gamma judged through the model's nu at the "
         "design's centre (D = 0.01, G = 4), within 25 % of the thesis model's nu there; counts and "
         "proportions within 20 % (or 0.8 robots); each qualitative claim tested at the thesis's "
         "95 %. Intervals are 95 %.\n\n";
  out += "| experiment | id | instances | runs | state |\n|---|---|---|---|---|\n";
  for (const auto& e : ctx.experiments) {
    out += absl::StrFormat("| %s | %d | %d | %d | %s |\n", e.name, e.id, e.instances, e.runs, e.state);
  }
  out += "\nFigures: " + ctx.figures_note + "\n\n";
  out += "| row | thesis source | claim | thesis | ours | tolerance | holds |\n"
         "|---|---|---|---|---|---|---|\n";
  for (const auto& r : rows) {
    const char* holds = !r.outcome.evaluated ? "not run" : r.outcome.holds ? "yes" : "**no**";
    std::string ours = r.outcome.evaluated ? r.outcome.ours : "-";
    if (!r.outcome.note.empty()) ours += " (" + r.outcome.note + ")";
    out += absl::StrFormat("| %s | %s | %s | %s | %s | %s | %s |\n", Cell(r.row->id),
                           Cell(r.row->source), Cell(r.row->claim), Cell(r.row->thesis), Cell(ours),
                           Cell(r.row->tolerance), holds);
  }
  out += "\n## How each row is computed\n\n";
  for (const auto& r : rows) out += "- `" + r.row->id + "`: " + r.row->method + ".\n";
  return out;
}

std::string SheetJson(const std::vector<EvaluatedRow>& rows, const SheetContext& ctx) {
  google::protobuf::Struct root;
  auto& f = *root.mutable_fields();
  f["scale"] = Number(ctx.scale);
  f["wall_seconds"] = Number(ctx.wall_seconds);
  f["server"] = Text(ctx.server);
  f["figures"] = Text(ctx.figures_note);
  const SheetSummary s = Summarise(rows);
  google::protobuf::Value summary;
  auto& sf = *summary.mutable_struct_value()->mutable_fields();
  sf["rows"] = Number(s.rows);
  sf["evaluated"] = Number(s.evaluated);
  sf["held"] = Number(s.held);
  sf["numeric"] = Number(s.numeric);
  sf["numeric_within"] = Number(s.numeric_within);
  sf["qualitative"] = Number(s.qualitative);
  sf["qualitative_held"] = Number(s.qualitative_held);
  sf["line"] = Text(SummaryLine(s));
  f["summary"] = summary;
  google::protobuf::Value experiments;
  for (const auto& e : ctx.experiments) {
    google::protobuf::Value v;
    auto& ef = *v.mutable_struct_value()->mutable_fields();
    ef["name"] = Text(e.name);
    ef["id"] = Number(static_cast<double>(e.id));
    ef["instances"] = Number(e.instances);
    ef["runs"] = Number(e.runs);
    ef["state"] = Text(e.state);
    *experiments.mutable_list_value()->add_values() = v;
  }
  f["experiments"] = experiments;
  google::protobuf::Value list;
  for (const auto& r : rows) {
    google::protobuf::Value v;
    auto& rf = *v.mutable_struct_value()->mutable_fields();
    rf["id"] = Text(r.row->id);
    rf["chapter"] = Text(r.row->chapter);
    rf["source"] = Text(r.row->source);
    rf["claim"] = Text(r.row->claim);
    rf["kind"] = Text(r.row->kind == RowKind::kNumeric ? "numeric" : "qualitative");
    rf["thesis"] = Text(r.row->thesis);
    rf["thesis_value"] = Number(r.row->thesis_value);
    rf["thesis_lower"] = Number(r.row->thesis_lower);
    rf["thesis_upper"] = Number(r.row->thesis_upper);
    rf["tolerance"] = Text(r.row->tolerance);
    rf["method"] = Text(r.row->method);
    rf["evaluated"] = Bool(r.outcome.evaluated);
    rf["holds"] = Bool(r.outcome.evaluated && r.outcome.holds);
    rf["ours"] = Text(r.outcome.ours);
    rf["ours_value"] = Number(r.outcome.value);
    rf["ours_lower"] = Number(r.outcome.lower);
    rf["ours_upper"] = Number(r.outcome.upper);
    rf["note"] = Text(r.outcome.note);
    *list.mutable_list_value()->add_values() = v;
  }
  f["rows"] = list;
  std::string out;
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  (void)google::protobuf::util::MessageToJsonString(root, &out, options);
  return out;
}

absl::StatusOr<int> MergePreviousSheet(std::string_view previous_json,
                                       const std::vector<std::string>& chapters_run,
                                       std::vector<EvaluatedRow>* rows, SheetContext* ctx) {
  if (chapters_run.empty()) return 0;  // every chapter was run: nothing to keep
  google::protobuf::Struct old;
  if (!google::protobuf::util::JsonStringToMessage(previous_json, &old).ok()) {
    return absl::InvalidArgumentError("the earlier fidelity.json is not valid JSON");
  }
  const auto& f = old.fields();
  const auto scale = f.find("scale");
  const auto list = f.find("rows");
  if (scale == f.end() || !scale->second.has_number_value() || list == f.end() ||
      !list->second.has_list_value()) {
    return absl::InvalidArgumentError("the earlier fidelity.json is not a fidelity sheet");
  }
  if (scale->second.number_value() != ctx->scale) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "the earlier sheet is at scale %g, this one at %g", scale->second.number_value(), ctx->scale));
  }
  const auto run = [&](const std::string& chapter) {
    return std::find(chapters_run.begin(), chapters_run.end(), chapter) != chapters_run.end();
  };
  const auto text = [](const google::protobuf::Struct& s, const char* key) {
    const auto it = s.fields().find(key);
    return it != s.fields().end() && it->second.has_string_value() ? it->second.string_value()
                                                                   : std::string();
  };
  const auto number = [](const google::protobuf::Struct& s, const char* key) {
    const auto it = s.fields().find(key);
    return it != s.fields().end() && it->second.has_number_value() ? it->second.number_value()
                                                                   : NAN;
  };
  const auto flag = [](const google::protobuf::Struct& s, const char* key) {
    const auto it = s.fields().find(key);
    return it != s.fields().end() && it->second.has_bool_value() && it->second.bool_value();
  };
  std::map<std::string, const google::protobuf::Struct*> by_id;
  for (const auto& v : list->second.list_value().values()) {
    if (v.has_struct_value()) by_id[text(v.struct_value(), "id")] = &v.struct_value();
  }
  int merged = 0;
  for (EvaluatedRow& r : *rows) {
    if (run(r.row->chapter)) continue;
    const auto it = by_id.find(r.row->id);
    if (it == by_id.end() || !flag(*it->second, "evaluated")) continue;
    const google::protobuf::Struct& o = *it->second;
    r.outcome.evaluated = true;
    r.outcome.holds = flag(o, "holds");
    r.outcome.ours = text(o, "ours");
    r.outcome.value = number(o, "ours_value");
    r.outcome.lower = number(o, "ours_lower");
    r.outcome.upper = number(o, "ours_upper");
    r.outcome.note = text(o, "note");
    ++merged;
  }
  if (const auto e = f.find("experiments"); e != f.end() && e->second.has_list_value()) {
    std::vector<SheetContext::Experiment> kept;
    for (const auto& v : e->second.list_value().values()) {
      if (!v.has_struct_value()) continue;
      const auto& s = v.struct_value();
      SheetContext::Experiment x;
      x.name = text(s, "name");
      if (run(x.name.substr(0, x.name.find('-')))) continue;  // "ch4-efficiency" is of ch4
      x.id = static_cast<int64_t>(number(s, "id"));
      x.instances = static_cast<int>(number(s, "instances"));
      x.runs = static_cast<int>(number(s, "runs"));
      x.state = text(s, "state") + " (earlier sheet)";
      kept.push_back(std::move(x));
    }
    ctx->experiments.insert(ctx->experiments.begin(), kept.begin(), kept.end());
  }
  return merged;
}

std::pair<double, double> ClopperPearson(int k, int n, double confidence) {
  if (n <= 0) return {NAN, NAN};
  const double a = (1 - confidence) / 2;
  const double lo = k == 0 ? 0.0 : boost::math::ibeta_inv(k, n - k + 1, a);
  const double hi = k == n ? 1.0 : boost::math::ibeta_inv(k + 1, n - k, 1 - a);
  return {lo, hi};
}

double TwoProportionGreaterP(int k1, int n1, int k2, int n2) {
  if (n1 <= 0 || n2 <= 0) return 1;
  const double p1 = double(k1) / n1, p2 = double(k2) / n2, p = double(k1 + k2) / (n1 + n2);
  const double se = std::sqrt(p * (1 - p) * (1.0 / n1 + 1.0 / n2));
  if (se == 0) return p1 > p2 ? 0.0 : 1.0;
  return NormalUpperTail((p1 - p2) / se);
}

double PageTrendP(const std::vector<std::vector<std::pair<int, double>>>& blocks) {
  // Per block of k treatments: L_b = sum_j c_j R_j with c_j the within-block order (1..k) of the
  // treatment and R_j its rank by value (average ranks for ties); E = k (k+1)^2 / 4,
  // Var = k^2 (k+1) (k^2 - 1) / 144 (Page 1963).
  double l = 0, mean = 0, var = 0;
  for (const auto& b : blocks) {
    const int k = static_cast<int>(b.size());
    if (k < 2) continue;
    std::vector<std::pair<int, double>> sorted = b;
    std::sort(sorted.begin(), sorted.end());  // by treatment order
    std::vector<int> idx(k);
    std::iota(idx.begin(), idx.end(), 0);
    std::sort(idx.begin(), idx.end(), [&](int a, int c) { return sorted[a].second < sorted[c].second; });
    std::vector<double> rank(k);
    for (int i = 0; i < k;) {
      int j = i;
      while (j + 1 < k && sorted[idx[j + 1]].second == sorted[idx[i]].second) ++j;
      for (int m = i; m <= j; ++m) rank[idx[m]] = (i + j) / 2.0 + 1;
      i = j + 1;
    }
    for (int j = 0; j < k; ++j) l += (j + 1) * rank[j];
    mean += k * (k + 1.0) * (k + 1.0) / 4;
    var += k * k * (k + 1.0) * (k * k - 1.0) / 144;
  }
  if (var <= 0) return 1;
  return NormalUpperTail((l - mean) / std::sqrt(var));
}

bool IsMultimodal(const std::vector<int>& counts) {
  // Local maxima (plateaus count once), then any pair with a significant valley between.
  std::vector<int> peaks;
  const int n = static_cast<int>(counts.size());
  for (int i = 0; i < n; ++i) {
    if (counts[i] == 0) continue;
    int j = i;
    while (j + 1 < n && counts[j + 1] == counts[i]) ++j;
    const bool left = i == 0 || counts[i - 1] < counts[i];
    const bool right = j == n - 1 || counts[j + 1] < counts[i];
    if (left && right) peaks.push_back(i);
    i = j;
  }
  for (size_t a = 0; a < peaks.size(); ++a) {
    for (size_t b = a + 1; b < peaks.size(); ++b) {
      const int valley = *std::min_element(counts.begin() + peaks[a], counts.begin() + peaks[b] + 1);
      auto clear = [valley](int peak) {
        return peak - valley > 1.96 * std::sqrt(static_cast<double>(peak + valley));
      };
      if (clear(counts[peaks[a]]) && clear(counts[peaks[b]])) return true;
    }
  }
  return false;
}

}  // namespace dolsim::cli

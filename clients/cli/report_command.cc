// dolsim report ID [--json] [--server ADDR]: what a reader of the thesis looks for in a finished
// prey-retrieval experiment, from the service:
//   - the per-cell medians (GetExperimentSummary);
//   - <alpha, beta, gamma> of Eq. 4.5 with intervals beside Table 4.4 (VD vs always-out, Ch. 4) or
//     Table 5.5 (VD, ALLIANCE, Li, Ch. 5), and the crossover of Eq. 4.6 (FitEfficiencyModel);
//   - the comparisons the thesis reports for that kind of experiment (CompareGroups): Sec. 4.8.3
//     fn. 7-10 (learning vs control), Sec. 5.6.3 fn. 9-14 (the three rules), Sec. 4.10 fn. 12-13
//     (heterogeneous groups);
//   - the division of labour (GetDivisionOfLabour): class proportions at the density changes and
//     the end (Figs. 4.15, 4.16), final T_l bins (Fig. 5.8), the most-active share over time
//     (Fig. 5.11, dynamic experiments), and Table 4.6.
#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_format.h"
#include "analysis_format.h"
#include "commands.h"
#include "dolsim/spec/factors.h"
#include "dolsim/summary/experiment_summary.h"
#include "dolsim/v1/analysis_service.grpc.pb.h"
#include "dolsim/v1/service.grpc.pb.h"
#include "rpc.h"
#include "summary_table.h"
#include "thesis_comparisons.h"
#include "thesis_values.h"

namespace dolsim::cli {
namespace {

// Analyses read every run: more time than a single-row call.
constexpr std::chrono::seconds kReportCallTimeout{120};

struct ReportOptions {
  int64_t id = 0;
  std::string server;
  bool json = false;
};

std::string Interval(const ThesisValue& v) {
  return absl::StrFormat("%.2f [%.2f, %.2f]", v.value, v.lower, v.upper);
}
std::string Interval(const dolsim::v1::ParameterEstimate& p) {
  return absl::StrFormat("%.3f [%.3f, %.3f]", p.value(), p.lower(), p.upper());
}

void PrintFitBesideThesis(const dolsim::v1::EfficiencyModel& m, const ExperimentKind& k) {
  PrintEfficiencyModel(m);
  const bool ch5 = k.three_rules;
  std::printf("\nbeside the thesis's Table %s (%s):\n", ch5 ? "5.5" : "4.4",
              ch5 ? "simulated MindS-bots, Sec. 5.6" : "simulated s-bots, Sec. 4.8.4");
  std::printf("%-15s %-6s %-24s %-20s %s\n", "policy", "param", "fitted", "thesis",
              "thesis value in our interval");
  for (const auto& f : m.fits()) {
    const ThesisFit* t = ch5 ? FindThesisFit(kTable55, f.policy()) : FindThesisFit(kTable44, f.policy());
    const struct {
      const char* name;
      const dolsim::v1::ParameterEstimate& ours;
      const ThesisValue* theirs;
    } params[] = {{"alpha", f.alpha(), t ? &t->alpha : nullptr},
                  {"beta", f.beta(), t ? &t->beta : nullptr},
                  {"gamma", f.gamma(), t ? &t->gamma : nullptr}};
    for (const auto& p : params) {
      std::printf("%-15s %-6s %-24s %-20s %s\n", f.policy().c_str(), p.name,
                  Interval(p.ours).c_str(), p.theirs ? Interval(*p.theirs).c_str() : "-",
                  !p.theirs                                          ? "-"
                  : p.theirs->value >= p.ours.lower() && p.theirs->value <= p.ours.upper() ? "yes"
                                                                                           : "no");
    }
    // A sweep has a fit per policy and factor cell: name the cell, as PrintEfficiencyModel does.
    if (f.factor_levels_size() > 0) {
      std::printf("    at %s\n", FactorLevelsText(f.factor_levels()).c_str());
    }
  }
  if (!ch5) {
    // Table 4.4 gives c = (0.33 / 0.85)^(1 / (0.97 - 0.65)) = 0.052; the thesis prints 0.52.
    std::printf("thesis Eq. 4.6: VD is more efficient than the control where D < 0.052 G^0.53 "
                "(printed as 0.52 G^0.53; Table 4.4 gives 0.052)\n");
  }
}

void PrintDivisionOfLabour(const dolsim::v1::DivisionOfLabour& d, const ExperimentKind& k) {
  std::printf("\nclass proportions (Figs. 4.15, 4.16): by P_l (forager P_l > %.3g, loafer P_l < "
              "%.3g); by T_l for ALLIANCE and LI (forager T_l <= %g s, loafer T_l > %g s)\n",
              d.forager_above(), d.loafer_below(), d.forager_tl_s(), d.loafer_tl_s());
  std::printf("%-15s %4s %8s %5s %3s %8s %6s %8s %9s %7s\n", "policy", "G", "D", "runs", "by",
              "t_s", "robots", "forager", "undecided", "loafer");
  for (const auto& c : d.cells()) {
    const std::string by = c.classified_by() == "T_L" ? "T_l" : "P_l";
    for (const auto& p : c.proportions()) {
      std::printf("%-15s %4d %8.4g %5d %3s %8.0f %6d %8.3f %9.3f %7.3f\n", c.policy().c_str(),
                  c.group_size(), c.density(), c.runs(), by.c_str(), p.t_s(), p.n(),
                  p.forager_fraction(), p.undecided_fraction(), p.loafer_fraction());
    }
    if (c.factor_levels_size() > 0) {
      std::printf("    at %s\n", FactorLevelsText(c.factor_levels()).c_str());
    }
  }
  if (k.three_rules || k.dynamic) {
    std::printf("\nfinal T_l (1 / P_l for VD) in %g s bins, fraction of robots (Fig. 5.8)\n",
                d.cells_size() > 0 ? d.cells(0).tl_bin_s() : 100.0);
    for (const auto& c : d.cells()) {
      std::string bins;
      for (int i = 0; i < c.tl_fractions_size(); ++i) {
        bins += absl::StrFormat(" %s%g,%g]:%.2f", i == 0 ? "[" : "(", i * c.tl_bin_s(),
                                (i + 1) * c.tl_bin_s(), c.tl_fractions(i));
      }
      std::printf("%-15s G=%-3d D=%-7.4g%s%s\n", c.policy().c_str(), c.group_size(), c.density(),
                  bins.c_str(),
                  c.factor_levels_size() > 0
                      ? ("  at " + FactorLevelsText(c.factor_levels())).c_str()
                      : "");
    }
  }
  if (k.dynamic) {
    std::printf("\nmost active robots over time, %% (Fig. 5.11)\n");
    for (const auto& c : d.cells()) {
      const std::string range =
          c.policy() == "ALLIANCE"
              ? absl::StrFormat("(%g, %g] s", c.most_active_min_s(), c.most_active_max_s())
              : absl::StrFormat("[%g, %g] s", c.most_active_min_s(), c.most_active_max_s());
      std::string series;
      const int n = c.most_active_size();
      const int stride = std::max(1, n / 12);
      for (int i = 0; i < n; i += stride) {
        series += absl::StrFormat(" %g:%.0f", c.most_active(i).t_s(), 100 * c.most_active(i).fraction());
      }
      const std::string at = c.factor_levels_size() > 0
                                 ? "  at " + FactorLevelsText(c.factor_levels())
                                 : std::string();
      std::printf("%-15s G=%-3d D=%-7.4g T_l %-12s%s%s\n", c.policy().c_str(), c.group_size(),
                  c.density(), range.c_str(), series.c_str(), at.c_str());
    }
  }
  for (const auto& t : d.forager_tables()) {
    const std::string at = t.factor_levels_size() > 0
                               ? " at " + FactorLevelsText(t.factor_levels())
                               : std::string();
    std::printf("\nTable 4.6 (%s%s): times each robot was a forager (P_l > %.3g); columns: speed "
                "factor\n",
                t.policy().c_str(), at.c_str(), t.forager_above());
    std::printf("%-24s", "group");
    for (double r : t.robots()) std::printf(" %6.2f", r);
    std::printf("\n");
    for (int g = 0; g < t.rows_size(); ++g) {
      std::printf("%-24s", t.groups(g).c_str());
      for (int f : t.rows(g).foragers()) {
        if (f < 0) {
          std::printf(" %6s", "-");
        } else {
          std::printf(" %6d", f);
        }
      }
      std::printf("\n");
    }
    if (t.has_chi_squared()) {
      std::printf("chi-squared (fn. 12, H0 4.8b): %s, p = %.3g\n",
                  FormatStatistic(t.chi_squared()).c_str(), t.chi_squared().p_value());
    }
    for (const auto& a : t.anova()) {
      std::printf("two-way ANOVA (fn. 13) %s: %s, p = %.3g\n", a.term().c_str(),
                  FormatStatistic(a).c_str(), a.p_value());
    }
    if (!t.error().empty()) std::printf("(%s)\n", t.error().c_str());
  }
}

int RunReport(const ReportOptions& o) {
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto experiments = dolsim::v1::ExperimentService::NewStub(channel);
  auto traces = dolsim::v1::TraceService::NewStub(channel);
  auto analysis = dolsim::v1::AnalysisService::NewStub(channel);

  dolsim::v1::Experiment e;
  {
    dolsim::v1::GetExperimentRequest req;
    req.set_id(o.id);
    const auto ctx = NewContext();
    const grpc::Status s = experiments->GetExperiment(ctx.get(), req, &e);
    if (!s.ok()) return ReportRpcError("report", o.server, s, *channel);
  }
  if (!e.spec().has_foraging()) {
    std::fprintf(stderr, "dolsim report: experiment %lld is not a prey-retrieval experiment\n",
                 static_cast<long long>(o.id));
    return kExitFailure;
  }
  if (e.runs_succeeded() == 0) {
    std::fprintf(stderr, "dolsim report: experiment %lld has no SUCCEEDED runs yet (%s)\n",
                 static_cast<long long>(o.id), dolsim::v1::JobState_Name(e.state()).c_str());
    return kExitFailure;
  }
  const dolsim::v1::ForagingSpec& f = e.spec().foraging();
  const std::vector<std::string> policies = PolicyNames(f);
  const ExperimentKind kind = KindOf(f, policies);

  dolsim::v1::ExperimentSummary summary;
  {
    dolsim::v1::GetExperimentSummaryRequest req;
    req.set_experiment_id(o.id);
    const auto ctx = NewContext(kReportCallTimeout);
    const grpc::Status s = traces->GetExperimentSummary(ctx.get(), req, &summary);
    if (!s.ok()) return ReportRpcError("report", o.server, s, *channel);
  }

  // Each analysis may be impossible for this design (FAILED_PRECONDITION): report why and go on.
  dolsim::v1::EfficiencyModel model;
  std::string model_note;
  if (!kind.fittable) {
    model_note = "not fitted: Eq. 4.5 needs at least 2 densities and 2 group sizes";
  } else {
    dolsim::v1::FitEfficiencyModelRequest req;
    req.set_experiment_id(o.id);
    const auto ctx = NewContext(kReportCallTimeout);
    const grpc::Status s = analysis->FitEfficiencyModel(ctx.get(), req, &model);
    if (s.error_code() == grpc::StatusCode::FAILED_PRECONDITION) {
      model_note = "not fitted: " + s.error_message();
    } else if (!s.ok()) {
      return ReportRpcError("report", o.server, s, *channel);
    }
  }

  dolsim::v1::GroupComparisons comparisons;
  std::vector<std::string> comparison_notes;
  const std::vector<dolsim::v1::Comparison> wanted = ThesisComparisons(kind, policies);
  // A sweep (ExperimentSpec.factors): the comparisons once per factor cell, every group at the
  // cell's levels and each cell a family of its own for the correction, as if each cell were the
  // thesis's experiment; one request over every level would pool the levels in each test.
  std::vector<std::vector<std::string>> cells = {{}};
  if (e.spec().factors_size() > 0) {
    cells.clear();
    for (const std::vector<int>& combo : spec::FactorCombinations(e.spec())) {
      std::vector<std::string> texts;
      for (const dolsim::v1::FactorLevel& l : spec::FactorLevelsAt(e.spec(), combo)) {
        texts.push_back(l.path() + "=" + l.value());
      }
      cells.push_back(std::move(texts));
    }
  }
  for (size_t i = 0; i < cells.size() && !wanted.empty(); ++i) {
    dolsim::v1::CompareGroupsRequest req;
    req.set_experiment_id(o.id);
    for (dolsim::v1::Comparison c : wanted) {
      for (dolsim::v1::GroupSelector& g : *c.mutable_groups()) {
        for (const std::string& level : cells[i]) g.add_factor_levels(level);
      }
      *req.add_comparisons() = std::move(c);
    }
    dolsim::v1::GroupComparisons part;
    const auto ctx = NewContext(kReportCallTimeout);
    grpc::Status s = analysis->CompareGroups(ctx.get(), req, &part);
    if (s.error_code() == grpc::StatusCode::FAILED_PRECONDITION) {
      comparison_notes.push_back(s.error_message());
      comparisons.Clear();
      break;
    } else if (!s.ok()) {
      return ReportRpcError("report", o.server, s, *channel);
    }
    comparisons.set_experiment_id(part.experiment_id());
    for (dolsim::v1::TestOutcome& t : *part.mutable_results()) *comparisons.add_results() = std::move(t);
    comparisons.set_correction(cells.size() > 1 ? part.correction() + " within each factor cell"
                                                : part.correction());
  }

  dolsim::v1::DivisionOfLabour dol;
  std::string dol_note;
  {
    dolsim::v1::GetDivisionOfLabourRequest req;
    req.set_experiment_id(o.id);
    const auto ctx = NewContext(kReportCallTimeout);
    const grpc::Status s = analysis->GetDivisionOfLabour(ctx.get(), req, &dol);
    if (s.error_code() == grpc::StatusCode::FAILED_PRECONDITION) {
      dol_note = s.error_message();
    } else if (!s.ok()) {
      return ReportRpcError("report", o.server, s, *channel);
    }
  }

  if (o.json) {
    std::string out = "{\"experiment\":" + AnalysisJson(e) +
                      ",\"summary\":" + summary::SummaryToJson(summary);
    out += model_note.empty() ? ",\"efficiency_model\":" + AnalysisJson(model)
                              : ",\"efficiency_model\":null";
    out += ",\"comparisons\":" + (comparison_notes.empty() && !wanted.empty()
                                      ? AnalysisJson(comparisons)
                                      : std::string("null"));
    out += ",\"division_of_labour\":" + (dol_note.empty() ? AnalysisJson(dol) : std::string("null"));
    std::string notes;
    for (const std::string* n : {&model_note, &dol_note}) {
      if (n->empty()) continue;
      dolsim::v1::GroupValues quoted;  // any message with a string: JSON-escapes the note
      quoted.set_label(*n);
      notes += (notes.empty() ? "" : ",") + AnalysisJson(quoted);
    }
    for (const std::string& n : comparison_notes) {
      dolsim::v1::GroupValues quoted;
      quoted.set_label(n);
      notes += (notes.empty() ? "" : ",") + AnalysisJson(quoted);
    }
    out += ",\"notes\":[" + notes + "]}";
    std::printf("%s\n", out.c_str());
    return kExitOk;
  }

  std::printf("experiment %lld \"%s\": %s, %d of %d runs succeeded\n",
              static_cast<long long>(e.id()), e.name().c_str(),
              dolsim::v1::JobState_Name(e.state()).c_str(), e.runs_succeeded(), e.runs_total());
  std::printf("\nper-cell medians over runs (Eq. 4.4: nu = retrieved / group duty time)\n");
  PrintSummaryTable(summary);

  std::printf("\nefficiency model (Sec. 4.8.4)\n");
  if (!model_note.empty()) {
    std::printf("%s\n", model_note.c_str());
  } else {
    PrintFitBesideThesis(model, kind);
  }

  if (!wanted.empty()) {
    std::printf("\ncomparisons the thesis reports for this experiment (label: thesis section and footnote)\n");
    if (!comparison_notes.empty()) {
      for (const std::string& n : comparison_notes) std::printf("not computed: %s\n", n.c_str());
    } else {
      PrintComparisons(comparisons);
    }
  }

  if (!dol_note.empty()) {
    std::printf("\ndivision of labour: %s\n", dol_note.c_str());
  } else {
    PrintDivisionOfLabour(dol, kind);
  }
  return kExitOk;
}

}  // namespace

Command AddReportCommand(CLI::App& app) {
  auto o = std::make_shared<ReportOptions>();
  CLI::App* sub = app.add_subcommand(
      "report", "Print the thesis's tables for a finished experiment (fit, tests, division of labour)");
  AddIdArgument(sub, "id", "experiment id", &o->id);
  AddServerOption(sub, &o->server);
  sub->add_flag("--json", o->json, "print everything as one JSON object");
  return {sub, [o] { return RunReport(*o); }};
}

}  // namespace dolsim::cli

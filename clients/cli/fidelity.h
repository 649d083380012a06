// The fidelity sheet of `dolsim reproduce`: every numeric or qualitative claim of the thesis that
// the reproduced experiments can check, as ONE table of rows (FidelityRows). Each row has the
// thesis's value (with its interval where the thesis gives one, and the section, table or
// footnote it comes from), the tolerance, how ours is computed, and a function that computes ours
// from the analyses the service returned (FidelityInputs). The rows are evaluated on plain inputs,
// so each can be tested on synthetic data.
//
// Tolerances (issue 9): alpha and beta within 0.10; gamma judged through the model's nu at the
// design's centre (D = 0.01, G = 4), within 25 % of the thesis model's nu there; counts and
// proportions within 20 % (or 0.8 robots, whichever is wider); each qualitative claim tested at
// the thesis's 95 % (alpha = 0.05).
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "dolsim/v1/analysis_service.pb.h"
#include "dolsim/v1/service.pb.h"
#include "dolsim/v1/spec.pb.h"
#include "dolsim/v1/summary.pb.h"

namespace dolsim::cli {

// ---- What each experiment needs from the service ----

// The analyses `dolsim reproduce` asks for, per experiment (by spec name, e.g. "ch4-efficiency").
struct AnalysisPlan {
  bool fit = false;  // FitEfficiencyModel (default crossover)
  std::vector<dolsim::v1::Comparison> comparisons;  // CompareGroups, correction NONE
  std::optional<dolsim::v1::GetDivisionOfLabourRequest> division_of_labour;  // experiment_id unset
  bool sanet = false;  // entropy traces of every run and the final task distributions
};
AnalysisPlan PlanFor(const std::string& experiment, const dolsim::v1::ExperimentSpec& spec);

// Task distributions: bins of this width (s) so that the last bin holds the final snapshot only.
inline constexpr double kTaskTimeBinS = 30;
inline constexpr int kTaskValueBins = 10;  // Figs. 6.10-6.12: ten bins of 0.1
// Entropy sample times of Fig. 6.9 (s).
inline constexpr int kEntropyTimesS[] = {0, 120, 1200, 2400, 3600};

// ---- Inputs: what the service returned ----

struct ForagingData {
  int64_t experiment_id = 0;
  dolsim::v1::ExperimentSpec spec;
  std::optional<dolsim::v1::EfficiencyModel> model;  // absent: not fitted
  std::string model_note;                            // why not
  dolsim::v1::GroupComparisons comparisons;          // in plan order
  std::optional<dolsim::v1::DivisionOfLabour> division_of_labour;
};

struct SanetRunEntropy {
  int robots = 0;
  double help_density = 0;
  // Single-linkage S at each of kEntropyTimesS: the sample at T or the last one before T (the
  // summary's rule).
  std::map<int, double> s;
};
struct SanetTaskHistogram {
  int robots = 0;
  double help_density = 0;
  std::string task;         // T1_TEMPERATURE .. T4_HELP
  std::vector<int> counts;  // final snapshot of every agent of every run, kTaskValueBins bins
};
struct SanetData {
  int64_t experiment_id = 0;
  std::vector<SanetRunEntropy> runs;
  std::vector<SanetTaskHistogram> final_tasks;
};

struct FidelityInputs {
  std::map<std::string, ForagingData> foraging;  // by experiment name
  std::optional<SanetData> sanet;                // ch6-sanet
};

// ---- The rows ----

enum class RowKind { kNumeric, kQualitative };

struct RowOutcome {
  bool evaluated = false;  // false: the experiment was not run or the data is missing (see note)
  bool holds = false;
  std::string ours;        // our value as printed, with our interval where we have one
  double value = NAN, lower = NAN, upper = NAN;
  std::string note;        // test statistics, p-values, or why not evaluated
};

struct FidelityRow {
  std::string id;          // stable key, e.g. "table4.4/vd/alpha"
  std::string chapter;     // ch4, ch5, ch6: the experiments it needs
  std::string source;      // where in the thesis, e.g. "Table 4.4 (Sec. 4.8.4)"
  std::string claim;
  RowKind kind;
  std::string thesis;      // the thesis's value as it prints it, with its interval
  double thesis_value = NAN, thesis_lower = NAN, thesis_upper = NAN;
  std::string tolerance;
  std::string method;      // how ours is computed
  std::function<RowOutcome(const FidelityInputs&)> evaluate;
};

// The sheet's rows, in thesis order.
const std::vector<FidelityRow>& FidelityRows();

struct EvaluatedRow {
  const FidelityRow* row;
  RowOutcome outcome;
};
std::vector<EvaluatedRow> EvaluateRows(const FidelityInputs& inputs);

struct SheetSummary {
  int rows = 0, evaluated = 0, held = 0;
  int numeric = 0, numeric_within = 0;  // evaluated numeric rows
  int qualitative = 0, qualitative_held = 0;
};
SheetSummary Summarise(const std::vector<EvaluatedRow>& rows);
// "fidelity: 30/41 rows hold (41 evaluated); numeric 15/21 within tolerance (71 %); ..."
std::string SummaryLine(const SheetSummary& s);

struct SheetContext {
  double scale = 1;
  double wall_seconds = 0;
  std::string server;  // "private dolsimd (DIR/reproduce.db)" or the address given
  std::string figures_note;
  struct Experiment {
    std::string name;
    int64_t id = 0;
    int runs = 0;
    int instances = 0;
    std::string state;
  };
  std::vector<Experiment> experiments;
};
std::string SheetMarkdown(const std::vector<EvaluatedRow>& rows, const SheetContext& context);
std::string SheetJson(const std::vector<EvaluatedRow>& rows, const SheetContext& context);

// `dolsim reproduce --only X --out DIR` on a DIR that holds an earlier sheet: takes over from
// that sheet's JSON (SheetJson's text) the outcomes of the rows of the chapters not run now
// (a chapter is run when it is in `chapters_run`; empty means all were) and the experiments of
// those chapters, so the new sheet has X's rows new and the others as they were. Only a sheet of
// the same scale is merged (rows of two scales are not one sheet); rows the earlier sheet did not
// evaluate stay unevaluated. Returns how many rows were taken over; an error if the JSON is not a
// sheet or its scale differs (nothing is changed then).
absl::StatusOr<int> MergePreviousSheet(std::string_view previous_json,
                                       const std::vector<std::string>& chapters_run,
                                       std::vector<EvaluatedRow>* rows, SheetContext* context);

// ---- Statistics used by the rows (exposed for tests) ----

// Exact (Clopper-Pearson) two-sided interval of a binomial proportion k / n.
std::pair<double, double> ClopperPearson(int k, int n, double confidence = 0.95);
// One-sided p that proportion 1 exceeds proportion 2 (pooled two-proportion z test).
double TwoProportionGreaterP(int k1, int n1, int k2, int n2);
// Page's L test for an increasing trend across ordered treatments in blocks, each block a
// vector of (treatment order, value) pairs (incomplete blocks allowed, k >= 2 per block): ranks
// within blocks, normal approximation. One-sided p (values increase with the order).
double PageTrendP(const std::vector<std::vector<std::pair<int, double>>>& blocks);
// True if the histogram has two local maxima, each above the lowest bin between them by more than
// 1.96 sqrt(peak + valley) (Poisson counts, 95 %).
bool IsMultimodal(const std::vector<int>& counts);

}  // namespace dolsim::cli

// Text and JSON output of the analysis commands (fit, compare, report).
#pragma once

#include <string>

#include "dolsim/v1/analysis_service.pb.h"

namespace dolsim::cli {

// "policyOverrides.variableDelta.delta=0.005, ..." of a cell's factor levels ("" without).
std::string FactorLevelsText(
    const google::protobuf::RepeatedPtrField<dolsim::v1::FactorLevel>& levels);

// One JSON object in protobuf's JSON mapping with the proto field names (snake_case), as
// `dolsim summary --json` prints its rows.
std::string AnalysisJson(const google::protobuf::Message& message);

// Eq. 4.5 per policy (and factor cell, the levels on a line under the row): alpha, beta, gamma
// with their intervals, counts, R^2; the outlier rule and the outliers; the crossovers (Eq. 4.6).
void PrintEfficiencyModel(const dolsim::v1::EfficiencyModel& model);

// One line per test: label or test, metric, groups (medians), n, statistic, p (adjusted and raw),
// alternative, effect size; then the correction.
void PrintComparisons(const dolsim::v1::GroupComparisons& comparisons);

// "S = 9", "W = 12.5", "F = 3.2 (df 14, 735)".
std::string FormatStatistic(const dolsim::v1::TestOutcome& t);

}  // namespace dolsim::cli

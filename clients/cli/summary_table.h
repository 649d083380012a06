// The per-cell summary as a table on stdout: what `dolsim sim` and `dolsim summary` print
// without --json (with --json both print dolsim::summary::SummaryToJson).
#pragma once

#include "dolsim/v1/summary.pb.h"

namespace dolsim::cli {

void PrintSummaryTable(const dolsim::v1::ExperimentSummary& summary);

}  // namespace dolsim::cli

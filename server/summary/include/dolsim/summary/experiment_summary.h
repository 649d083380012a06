// The text of an experiment's per-cell summary, as `dolsim sim --json` and `dolsim summary --json`
// print it and the exports write it. The summary itself is the experiment's kind's
// (tasks::SummarizeExperiment, server/tasks/<kind>/<kind>_summary.cc), computed from what
// storage holds, so that the local runner and the service report the same rows.
#pragma once

#include <string>

#include "dolsim/v1/summary.pb.h"

namespace dolsim::summary {

// The summary as one JSON object with the proto field names (snake_case), as `dolsim sim --json`
// prints it; map keys in order (deterministic text).
std::string SummaryToJson(const dolsim::v1::ExperimentSummary& summary);

}  // namespace dolsim::summary

// Human-readable experiments for the server commands (status, list, cancel, watch).
#pragma once

#include <cstdint>
#include <string>

#include "dolsim/v1/service.pb.h"

namespace dolsim::cli {

// SUCCEEDED, FAILED or CANCELLED: the experiment will not change any more.
bool IsTerminal(dolsim::v1::JobState state);

// Runs that finished, whatever the outcome.
int RunsDone(const dolsim::v1::Experiment& e);

// The progress to show: for a CANCELLED experiment the share of its runs that ran to an end
// (succeeded or failed), not the server's 1.0 of an experiment that will not change (issue 13,
// item 5); else the server's progress (1.0 once SUCCEEDED or FAILED).
double ShownProgress(const dolsim::v1::Experiment& e);

// "120/120 runs", or for a CANCELLED experiment "cancelled after 12 of 40 runs".
std::string RunsText(const dolsim::v1::Experiment& e);

// A QUEUED experiment's queue_position: "next in the queue", "12 runs ahead in the queue"; ""
// when the server sent none (not QUEUED).
std::string QueueText(const dolsim::v1::Experiment& e);

// "2024-05-01 12:00:03Z" (UTC) for Unix milliseconds; "-" for 0.
std::string FormatTimestamp(int64_t unix_ms);

// Where a run executes (issue 12): "thread HOST:PID", "worker HOST:PID", plus
// " slurm ARRAYJOB_TASK" (or " slurm JOB") under Slurm; "" when it never started.
std::string PlacementText(const dolsim::v1::Placement& p);

// The multi-line block `dolsim status` prints.
void PrintExperimentStatus(const dolsim::v1::Experiment& e);

// One line: `experiment 42 "name": SUCCEEDED, 120/120 runs (120 succeeded, 0 failed, 0 cancelled)`,
// `experiment 43 "x": CANCELLED, cancelled after 12 of 40 runs (12 succeeded, 0 failed, 28
// cancelled)`.
std::string ExperimentLine(const dolsim::v1::Experiment& e);

}  // namespace dolsim::cli

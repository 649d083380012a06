// Runs an experiment's runs on worker threads (one ODE world per run) and stores them through one
// writer: the calling thread owns the only read-write connection; workers hand it finished runs.
// Results do not depend on the number of threads: every run draws from its own seeded streams.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "dolsim/runner/isolated_run.h"
#include "dolsim/storage/database.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::runner {

struct Progress {
  int64_t runs_done = 0;
  int64_t runs_total = 0;
  double simulated_s = 0;        // finished runs plus the runs in flight
  double simulated_total_s = 0;  // all runs
  double wall_s = 0;
};

struct LocalRunOptions {
  int threads = 1;                        // worker threads, >= 1
  std::optional<int> instances;           // replaces spec.instances (quick looks)
  std::function<void(const Progress&)> on_progress;  // called from the calling thread
  double progress_interval_s = 0.25;
  const std::atomic<bool>* cancel = nullptr;         // stops the runs (within 20 ms: isolated_run.h)
  RunIsolation isolation = RunIsolation::kProcess;   // each run in a child process (isolated_run.h)
  RunLimits limits;                                  // that process's memory and CPU limits
};

struct LocalRunReport {
  int64_t experiment_id = 0;
  int64_t runs = 0;
  double wall_seconds = 0;
  double simulated_seconds = 0;
  bool cancelled = false;
  int64_t failed = 0;        // runs that failed (an engine fault in their process); FAILED stored
  std::string first_error;   // the first failed run's error
};

// REQUIRES: spec passed ValidateSpec. Stores the experiment and its expansion (one transaction),
// runs every run, stores each run's outputs (one transaction per run) and marks the experiment
// SUCCEEDED (or CANCELLED, or FAILED when a run failed: that run is FAILED with its error and the
// others still run). db must be a migrated read-write connection.
absl::StatusOr<LocalRunReport> RunExperimentLocally(const dolsim::v1::ExperimentSpec& spec,
                                                    storage::Database& db,
                                                    const LocalRunOptions& options);

}  // namespace dolsim::runner

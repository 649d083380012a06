// dolsimd's --executor flags (issue 12; docs/cluster.md): thread (the default: the worker threads
// of --workers) or slurm (server/executors/slurm: sbatch --array jobs of `dolsim worker`).
#pragma once

#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "absl/status/statusor.h"
#include "dolsim/executors/slurm_executor.h"
#include "dolsim/storage/reader_pool.h"

namespace dolsim::dolsimd {

struct ExecutorFlags {
  std::string executor = "thread";
  std::string advertise;
  std::string slurm_partition;
  int slurm_max_array = 64;
  int slurm_runs_per_task = 8;
  int slurm_idle_exit_s = 60;
  std::string slurm_extra;
  std::string slurm_worker_command;
  std::string slurm_worker_token_file;
  std::string slurm_worker_extra;
  std::string slurm_job_name;
  std::string slurm_output = "/dev/null";
  double slurm_poll_s = 5;
};

void AddExecutorFlags(CLI::App& app, ExecutorFlags& flags);

// With --executor slurm: --workers defaults to 0 (no run on dolsimd's own threads) unless given.
bool WorkersDefaultToZero(const CLI::App& app, const ExecutorFlags& flags);

// nullptr for --executor thread; otherwise the started executor. `bound_grpc` is the address
// dolsimd listens on (the default of --advertise). InvalidArgument for bad flags (exit code 2),
// FailedPrecondition when Slurm cannot be used (exit code 1).
absl::StatusOr<std::unique_ptr<executors::SlurmExecutor>> StartExecutor(
    const ExecutorFlags& flags, const std::string& db_path, const std::string& bound_grpc,
    storage::ReaderPool& readers);

}  // namespace dolsim::dolsimd

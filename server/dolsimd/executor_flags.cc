#include "executor_flags.h"

#include <limits.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/executors/shell_words.h"

namespace dolsim::dolsimd {
namespace {

// `dolsim` beside dolsimd (an install's bin/), or in the build tree (server/dolsimd/ ->
// clients/cli/), else whatever PATH finds on the nodes.
std::string DefaultWorkerCommand() {
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    for (const std::filesystem::path& p :
         {self.parent_path() / "dolsim", self.parent_path() / "../../clients/cli/dolsim"}) {
      if (std::filesystem::exists(p, ec)) return std::filesystem::weakly_canonical(p, ec).string();
    }
  }
  return "dolsim";
}

}  // namespace

void AddExecutorFlags(CLI::App& app, ExecutorFlags& flags) {
  app.add_option("--executor", flags.executor,
                 "where queued runs execute: thread (dolsimd's --workers threads) or slurm "
                 "(sbatch --array jobs of `dolsim worker`; docs/cluster.md)")
      ->capture_default_str()
      ->check(CLI::IsMember({"thread", "slurm"}));
  app.add_option("--advertise", flags.advertise,
                 "HOST:PORT that workers dial (default: the bound --grpc-listen address)");
  app.add_option("--slurm-partition", flags.slurm_partition,
                 "sbatch --partition (default: the cluster's default partition)");
  app.add_option("--slurm-max-array", flags.slurm_max_array,
                 "most array tasks this dolsimd keeps queued or running, and per sbatch")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--slurm-runs-per-task", flags.slurm_runs_per_task,
                 "runs each array task executes before it exits (dolsim worker --max-runs)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  app.add_option("--slurm-idle-exit", flags.slurm_idle_exit_s,
                 "an array task exits after this many seconds without a run (dolsim worker "
                 "--idle-exit); also how long tasks outlive a dolsimd that is gone")
      ->capture_default_str()
      ->check(CLI::Range(1, 86400));
  app.add_option("--slurm-extra", flags.slurm_extra,
                 "more sbatch options, e.g. \"--time=02:00:00 --account=lab\" (split into words "
                 "like a shell would, never run by one; after dolsimd's own, so they override "
                 "them)");
  app.add_option("--slurm-worker-command", flags.slurm_worker_command,
                 "the dolsim binary as the compute nodes see it (default: dolsim beside "
                 "dolsimd, else on PATH)");
  app.add_option("--slurm-worker-token-file", flags.slurm_worker_token_file,
                 "the worker token file as the nodes see it (dolsim worker --token-file)");
  app.add_option("--slurm-worker-extra", flags.slurm_worker_extra,
                 "more dolsim worker arguments, e.g. \"--tls-ca /shared/ca.pem\" (split like "
                 "--slurm-extra)");
  app.add_option("--slurm-job-name", flags.slurm_job_name,
                 "the name of this dolsimd's Slurm jobs, how it finds them again after a "
                 "restart (default: dolsim-<hash of host and --db>)");
  app.add_option("--slurm-output", flags.slurm_output,
                 "sbatch --output of the tasks (a pattern such as /shared/logs/%A_%a.out)")
      ->capture_default_str();
  app.add_option("--slurm-poll-s", flags.slurm_poll_s, "how often squeue is asked")
      ->capture_default_str()
      ->check(CLI::Range(0.1, 3600.0));
}

bool WorkersDefaultToZero(const CLI::App& app, const ExecutorFlags& flags) {
  return flags.executor == "slurm" && app.count("--workers") == 0;
}

absl::StatusOr<std::unique_ptr<executors::SlurmExecutor>> StartExecutor(
    const ExecutorFlags& flags, const std::string& db_path, const std::string& bound_grpc,
    storage::ReaderPool& readers) {
  if (flags.executor != "slurm") return nullptr;
  executors::SlurmExecutorOptions o;
  o.advertise = flags.advertise.empty() ? bound_grpc : flags.advertise;
  o.worker_command =
      flags.slurm_worker_command.empty() ? DefaultWorkerCommand() : flags.slurm_worker_command;
  o.worker_token_file = flags.slurm_worker_token_file;
  o.partition = flags.slurm_partition;
  o.max_array = flags.slurm_max_array;
  o.runs_per_task = flags.slurm_runs_per_task;
  o.idle_exit_s = flags.slurm_idle_exit_s;
  o.output = flags.slurm_output;
  o.poll = std::chrono::milliseconds(std::llround(flags.slurm_poll_s * 1000));
  absl::StatusOr<std::vector<std::string>> extra = executors::SplitShellWords(flags.slurm_extra);
  if (!extra.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("--slurm-extra: ", extra.status().message()));
  }
  o.sbatch_extra = *std::move(extra);
  absl::StatusOr<std::vector<std::string>> worker_extra =
      executors::SplitShellWords(flags.slurm_worker_extra);
  if (!worker_extra.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--slurm-worker-extra: ", worker_extra.status().message()));
  }
  o.worker_extra = *std::move(worker_extra);
  std::error_code ec;
  const std::string abs_db = std::filesystem::absolute(db_path, ec).string();
  char host[HOST_NAME_MAX + 1] = {};
  gethostname(host, sizeof host - 1);
  o.job_name = flags.slurm_job_name.empty() ? executors::DefaultSlurmJobName(host, abs_db)
                                            : flags.slurm_job_name;
  o.script_path = abs_db + "-worker.sbatch";
  // The demand: QUEUED and RUNNING runs of the unfinished experiments, from a read-only
  // connection (never the writer's).
  executors::DemandFn demand = [&readers]() -> absl::StatusOr<executors::QueueDemand> {
    ASSIGN_OR_RETURN(storage::ReaderPool::Lease db, readers.Acquire());
    ASSIGN_OR_RETURN(std::vector<storage::ExperimentRow> open, db->ListUnfinishedExperiments());
    executors::QueueDemand d;
    for (const storage::ExperimentRow& e : open) {
      ASSIGN_OR_RETURN(storage::RunCounts c, db->CountRuns(e.id));
      d.queued += c.queued;
      d.running += c.running;
    }
    return d;
  };
  return executors::SlurmExecutor::Start(std::move(o), std::move(demand));
}

}  // namespace dolsim::dolsimd

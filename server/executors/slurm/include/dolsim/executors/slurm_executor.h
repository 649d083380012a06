// The Slurm executor of dolsimd (issue 12; docs/cluster.md): while runs wait in dolsimd's queue it
// keeps `sbatch --array` jobs whose tasks each run `dolsim worker --server ADVERTISE --max-runs K
// --idle-exit S`; the workers lease runs over gRPC (WorkerService), so Slurm only starts them.
//
// Each poll (every `poll`):
//   demand  = the queue's QUEUED and RUNNING runs (a callback: the executor knows no SQLite);
//   live    = this coordinator's array tasks that squeue lists PENDING, RUNNING, CONFIGURING,
//             SUSPENDED or REQUEUED (jobs named `job_name`, of this user);
//   wanted  = min(max_array, running + ceil(queued / runs_per_task));
//   wanted > live: one `sbatch --array=0-(wanted-live-1)` (tasks that died, scancelled or killed
//             with their node, are replaced this way once their runs are back in the queue);
//   demand 0: `scancel` every job of ours (the queue drained, or its experiments were cancelled);
//   wanted < live: `scancel` the surplus PENDING tasks (running ones leave by --idle-exit).
// Jobs are found again by their name after a restart of dolsimd (no state of its own to lose);
// Shutdown leaves them running: their workers reconnect to the next dolsimd, or leave after
// --idle-exit. A task that ends without taking runs makes the next submissions back off
// (doubling up to 5 min), so a broken worker command cannot flood the scheduler.
//
// Every command runs from an argv vector (command.h): no shell ever sees user input. sbatch gets a
// fixed two-line batch script (`exec "$@"`) and the worker's argv as the script's arguments.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace dolsim::executors {

struct SlurmExecutorOptions {
  std::string advertise;           // HOST:PORT the workers dial (dolsim worker --server)
  std::string worker_command;      // the dolsim binary as the nodes see it
  std::string worker_token_file;   // dolsim worker --token-file (empty: none)
  std::vector<std::string> worker_extra;  // more dolsim worker arguments (e.g. --tls-ca F)
  std::string partition;           // sbatch --partition (empty: the cluster's default)
  int max_array = 64;              // most live tasks, and most tasks of one sbatch
  int runs_per_task = 8;           // dolsim worker --max-runs
  int idle_exit_s = 60;            // dolsim worker --idle-exit
  std::vector<std::string> sbatch_extra;  // after our options, so they may override them
  std::string job_name;            // how our jobs are recognised (also after a restart)
  std::string script_path;         // where the fixed batch script is written
  std::string output = "/dev/null";  // sbatch --output (a pattern such as DIR/%A_%a.out)
  std::chrono::milliseconds poll{5000};
  std::chrono::milliseconds command_timeout{30000};
  // The Slurm commands (looked up on PATH when they have no '/'); tests put fakes first on PATH.
  std::string sbatch = "sbatch";
  std::string squeue = "squeue";
  std::string scancel = "scancel";
};

// What the queue holds now.
struct QueueDemand {
  int64_t queued = 0;
  int64_t running = 0;
};
using DemandFn = std::function<absl::StatusOr<QueueDemand>()>;

// One array task as squeue lists it.
struct SlurmTask {
  std::string id;          // "12_3" (array task), "12" (a job without array)
  std::string array_job;   // "12"
  std::string state;       // PENDING, RUNNING, ...
};

// Parses `squeue --noheader --array --format=%i|%F|%T` lines. Lines that do not parse are skipped.
std::vector<SlurmTask> ParseSqueue(const std::string& text);
// sbatch --parsable: "12" or "12;cluster". InvalidArgument otherwise.
absl::StatusOr<std::string> ParseSbatchJobId(const std::string& text);
// The default job name: "dolsim-" and 8 hex digits of FNV-1a over "host:db_path".
std::string DefaultSlurmJobName(const std::string& host, const std::string& db_path);

class SlurmExecutor {
 public:
  // Writes the batch script, checks that sbatch runs (`sbatch --version`), and starts the poll
  // thread. InvalidArgument for bad options, FailedPrecondition when Slurm's commands are missing.
  static absl::StatusOr<std::unique_ptr<SlurmExecutor>> Start(SlurmExecutorOptions options,
                                                              DemandFn demand);
  ~SlurmExecutor();
  SlurmExecutor(const SlurmExecutor&) = delete;
  SlurmExecutor& operator=(const SlurmExecutor&) = delete;

  // Polls now instead of at the next period (e.g. after a submission or a cancel).
  void Poke();
  // Stops the poll thread. Jobs are left to Slurm (see above).
  void Shutdown();

  struct Stats {
    int64_t polls = 0;
    int64_t submissions = 0;      // sbatch calls that succeeded
    int64_t tasks_submitted = 0;
    int64_t cancels = 0;          // scancel calls that succeeded
    int live_tasks = 0;           // at the last poll
    std::string last_error;       // of the last poll that failed ("" when it worked)
  };
  Stats stats() const;

  // The sbatch argv for `tasks` array tasks (for tests and docs/cluster.md).
  std::vector<std::string> SbatchArgv(int tasks) const;

 private:
  SlurmExecutor(SlurmExecutorOptions options, DemandFn demand);
  void Loop();
  absl::Status PollOnce();
  absl::StatusOr<std::vector<SlurmTask>> ListTasks();
  absl::Status Cancel(const std::vector<std::string>& ids);

  const SlurmExecutorOptions options_;
  const DemandFn demand_;

  mutable std::mutex mu_;
  std::condition_variable wake_;
  bool stop_ = false;
  bool poked_ = false;
  // Set by Shutdown() before it waits: the command running then is killed (RunCommand's stop).
  std::atomic<bool> stopping_{false};
  Stats stats_;
  // Backoff against tasks that end without taking runs.
  int unproductive_submissions_ = 0;
  std::chrono::steady_clock::time_point next_submit_allowed_{};
  int64_t last_running_seen_ = 0;
  std::thread thread_;
};

}  // namespace dolsim::executors

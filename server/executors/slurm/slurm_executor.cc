#include "dolsim/executors/slurm_executor.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <set>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/executors/command.h"

namespace dolsim::executors {
namespace {

// The batch script: it runs its arguments, the worker's argv that sbatch passes to it.
constexpr char kBatchScript[] =
    "#!/bin/sh\n"
    "# A dolsim worker task, submitted by dolsimd --executor slurm (docs/cluster.md): it runs its\n"
    "# arguments, `dolsim worker --server ... --max-runs ... --idle-exit ...`.\n"
    "exec \"$@\"\n";

bool IsLive(const std::string& state) {
  return state == "PENDING" || state == "RUNNING" || state == "CONFIGURING" ||
         state == "SUSPENDED" || state == "REQUEUED" || state == "REQUEUE_HOLD" ||
         state == "REQUEUE_FED" || state == "RESIZING" || state == "SIGNALING" ||
         state == "STAGE_OUT";
}

std::string CurrentUser() {
  // squeue --user takes a name or a uid.
  return std::to_string(getuid());
}

}  // namespace

std::vector<SlurmTask> ParseSqueue(const std::string& text) {
  std::vector<SlurmTask> tasks;
  for (absl::string_view line : absl::StrSplit(text, '\n', absl::SkipWhitespace())) {
    std::vector<std::string> f = absl::StrSplit(absl::StripAsciiWhitespace(line), '|');
    if (f.size() < 3 || f[0].empty() || f[2].empty()) continue;
    SlurmTask t{f[0], f[1], f[2]};
    // squeue prints the array job id for jobs without array as the job id itself.
    if (t.array_job.empty() || t.array_job == "0") t.array_job = t.id.substr(0, t.id.find('_'));
    tasks.push_back(std::move(t));
  }
  return tasks;
}

absl::StatusOr<std::string> ParseSbatchJobId(const std::string& text) {
  const std::string first(absl::StripAsciiWhitespace(text.substr(0, text.find_first_of(";\n"))));
  int64_t id = 0;
  if (first.empty() || !absl::SimpleAtoi(first, &id) || id <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("sbatch --parsable printed '", absl::StripAsciiWhitespace(text),
                     "', not a job id"));
  }
  return std::to_string(id);
}

std::string DefaultSlurmJobName(const std::string& host, const std::string& db_path) {
  uint32_t h = 2166136261u;
  for (char c : host + ":" + db_path) {
    h ^= static_cast<unsigned char>(c);
    h *= 16777619u;
  }
  char hex[9];
  std::snprintf(hex, sizeof hex, "%08x", h);
  return std::string("dolsim-") + hex;
}

SlurmExecutor::SlurmExecutor(SlurmExecutorOptions options, DemandFn demand)
    : options_(std::move(options)), demand_(std::move(demand)) {}

absl::StatusOr<std::unique_ptr<SlurmExecutor>> SlurmExecutor::Start(SlurmExecutorOptions options,
                                                                    DemandFn demand) {
  if (options.advertise.empty()) {
    return absl::InvalidArgumentError("--advertise: empty; workers need HOST:PORT to dial");
  }
  if (options.advertise.rfind(':') == std::string::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat("--advertise: '", options.advertise, "' is not HOST:PORT"));
  }
  if (options.worker_command.empty()) {
    return absl::InvalidArgumentError("--slurm-worker-command: empty");
  }
  if (options.max_array < 1 || options.runs_per_task < 1 || options.idle_exit_s < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--slurm-max-array ", options.max_array, ", --slurm-runs-per-task ",
        options.runs_per_task, ", --slurm-idle-exit ", options.idle_exit_s,
        ": each must be at least 1"));
  }
  if (options.job_name.empty() || options.job_name.find_first_of(" \t\n,") != std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--slurm-job-name: '", options.job_name, "'; a non-empty name without blanks or commas"));
  }
  {
    std::ofstream script(options.script_path, std::ios::trunc);
    script << kBatchScript;
    script.close();
    if (!script) {
      return absl::FailedPreconditionError(
          absl::StrCat("cannot write the batch script '", options.script_path, "'"));
    }
  }
  absl::StatusOr<CommandResult> version =
      RunCommand({options.sbatch, "--version"}, options.command_timeout);
  if (!version.ok() || version->exit_code != 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "--executor slurm: '", options.sbatch, " --version' did not run (",
        version.ok() ? absl::StrCat("exit code ", version->exit_code, ": ",
                                    absl::StripAsciiWhitespace(version->err))
                     : std::string(version.status().message()),
        "); is Slurm installed and SLURM_CONF set?"));
  }
  std::unique_ptr<SlurmExecutor> e(new SlurmExecutor(std::move(options), std::move(demand)));
  spdlog::info("event=slurm_executor_started {} job_name={} advertise={} max_array={} "
               "runs_per_task={} idle_exit_s={}",
               std::string(absl::StripAsciiWhitespace(version->out)), e->options_.job_name,
               e->options_.advertise, e->options_.max_array, e->options_.runs_per_task,
               e->options_.idle_exit_s);
  e->thread_ = std::thread([p = e.get()] { p->Loop(); });
  return e;
}

SlurmExecutor::~SlurmExecutor() { Shutdown(); }

void SlurmExecutor::Poke() {
  std::lock_guard<std::mutex> lock(mu_);
  poked_ = true;
  wake_.notify_all();
}

void SlurmExecutor::Shutdown() {
  stopping_.store(true);  // a hung sbatch, squeue or scancel is killed within 100 ms
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
    wake_.notify_all();
  }
  if (thread_.joinable()) thread_.join();
}

SlurmExecutor::Stats SlurmExecutor::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stats_;
}

std::vector<std::string> SlurmExecutor::SbatchArgv(int tasks) const {
  std::vector<std::string> argv = {options_.sbatch,
                                   "--parsable",
                                   "--job-name=" + options_.job_name,
                                   absl::StrCat("--array=0-", tasks - 1),
                                   "--ntasks=1",
                                   "--cpus-per-task=1",
                                   "--output=" + options_.output,
                                   "--open-mode=append"};
  if (!options_.partition.empty()) argv.push_back("--partition=" + options_.partition);
  argv.insert(argv.end(), options_.sbatch_extra.begin(), options_.sbatch_extra.end());
  argv.push_back(options_.script_path);
  // The worker's argv: the batch script's arguments.
  argv.insert(argv.end(), {options_.worker_command, "worker", "--server", options_.advertise,
                           "--max-runs", std::to_string(options_.runs_per_task), "--idle-exit",
                           std::to_string(options_.idle_exit_s)});
  if (!options_.worker_token_file.empty()) {
    argv.insert(argv.end(), {"--token-file", options_.worker_token_file});
  }
  argv.insert(argv.end(), options_.worker_extra.begin(), options_.worker_extra.end());
  return argv;
}

void SlurmExecutor::Loop() {
  for (;;) {
    const absl::Status s = PollOnce();
    {
      std::unique_lock<std::mutex> lock(mu_);
      ++stats_.polls;
      if (!s.ok()) {
        if (stats_.last_error != s.message()) {
          spdlog::warn("event=slurm_poll_failed error=\"{}\"", std::string(s.message()));
        }
        stats_.last_error = std::string(s.message());
      } else {
        stats_.last_error.clear();
      }
      wake_.wait_for(lock, options_.poll, [this] { return stop_ || poked_; });
      if (stop_) return;
      poked_ = false;
    }
  }
}

absl::StatusOr<std::vector<SlurmTask>> SlurmExecutor::ListTasks() {
  ASSIGN_OR_RETURN(CommandResult r,
                   RunCommand({options_.squeue, "--noheader", "--array", "--user=" + CurrentUser(),
                               "--name=" + options_.job_name, "--format=%i|%F|%T"},
                              options_.command_timeout, &stopping_));
  if (r.exit_code != 0) {
    return absl::UnavailableError(absl::StrCat("squeue: exit code ", r.exit_code, ": ",
                                               absl::StripAsciiWhitespace(r.err)));
  }
  return ParseSqueue(r.out);
}

absl::Status SlurmExecutor::Cancel(const std::vector<std::string>& ids) {
  if (ids.empty()) return absl::OkStatus();
  std::vector<std::string> argv = {options_.scancel};
  argv.insert(argv.end(), ids.begin(), ids.end());
  ASSIGN_OR_RETURN(CommandResult r, RunCommand(argv, options_.command_timeout, &stopping_));
  // scancel of a job that ended meanwhile says so and exits 1; the next poll sees the truth.
  if (r.exit_code != 0) {
    spdlog::warn("event=slurm_scancel exit_code={} error=\"{}\"", r.exit_code,
                 std::string(absl::StripAsciiWhitespace(r.err)));
  }
  std::lock_guard<std::mutex> lock(mu_);
  ++stats_.cancels;
  return absl::OkStatus();
}

absl::Status SlurmExecutor::PollOnce() {
  ASSIGN_OR_RETURN(const QueueDemand demand, demand_());
  // never submit blind: it could double the jobs
  ASSIGN_OR_RETURN(const std::vector<SlurmTask> tasks, ListTasks());
  std::vector<const SlurmTask*> live;
  for (const SlurmTask& t : tasks) {
    if (IsLive(t.state)) live.push_back(&t);
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    stats_.live_tasks = static_cast<int>(live.size());
  }
  if (demand.running > 0 && demand.running != last_running_seen_) unproductive_submissions_ = 0;
  last_running_seen_ = demand.running;

  if (demand.queued == 0 && demand.running == 0) {
    std::set<std::string> jobs;
    for (const SlurmTask* t : live) jobs.insert(t->array_job);
    if (jobs.empty()) return absl::OkStatus();
    spdlog::info("event=slurm_cancel reason=queue_empty jobs={} tasks={}",
                 absl::StrJoin(jobs, ","), live.size());
    return Cancel({jobs.begin(), jobs.end()});
  }
  const int64_t per_task = options_.runs_per_task;
  const int64_t wanted = std::min<int64_t>(
      options_.max_array, demand.running + (demand.queued + per_task - 1) / per_task);
  const int64_t have = static_cast<int64_t>(live.size());
  if (wanted < have) {
    std::vector<std::string> pending;
    for (auto it = live.rbegin(); it != live.rend() && have - static_cast<int64_t>(pending.size()) > wanted; ++it) {
      if ((*it)->state == "PENDING") pending.push_back((*it)->id);
    }
    if (pending.empty()) return absl::OkStatus();
    spdlog::info("event=slurm_cancel reason=surplus tasks={} queued={} running={}",
                 absl::StrJoin(pending, ","), demand.queued, demand.running);
    return Cancel(pending);
  }
  if (wanted == have || demand.queued == 0) return absl::OkStatus();
  const auto now = std::chrono::steady_clock::now();
  if (now < next_submit_allowed_) return absl::OkStatus();
  const int tasks_to_submit = static_cast<int>(std::min<int64_t>(wanted - have, options_.max_array));
  const std::vector<std::string> argv = SbatchArgv(tasks_to_submit);
  ASSIGN_OR_RETURN(CommandResult r, RunCommand(argv, options_.command_timeout, &stopping_));
  if (r.exit_code != 0) {
    return absl::UnavailableError(absl::StrCat("sbatch: exit code ", r.exit_code, ": ",
                                               absl::StripAsciiWhitespace(r.err)));
  }
  ASSIGN_OR_RETURN(const std::string job, ParseSbatchJobId(r.out));
  ++unproductive_submissions_;
  if (unproductive_submissions_ >= 3) {
    const int doublings = std::min(unproductive_submissions_ - 2, 10);
    const auto wait = std::min<std::chrono::milliseconds>(std::chrono::minutes(5),
                                                          options_.poll * (1 << doublings));
    next_submit_allowed_ = now + wait;
    spdlog::warn("event=slurm_backoff submissions_without_progress={} next_in_ms={} "
                 "note=\"array tasks end without running any run: check --slurm-worker-command, "
                 "--advertise and the tasks' output (--slurm-extra --output=...)\"",
                 unproductive_submissions_, wait.count());
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++stats_.submissions;
    stats_.tasks_submitted += tasks_to_submit;
  }
  spdlog::info("event=slurm_submit job={} tasks={} queued={} running={} live_before={} argv=\"{}\"",
               job, tasks_to_submit, demand.queued, demand.running, have, FormatArgv(argv));
  return absl::OkStatus();
}

}  // namespace dolsim::executors

// dolsim sim SPEC.json --db FILE [--threads N] [--instances K] [--json]
#include <cstdio>
#include <string>
#include <thread>

#include "commands.h"
#include "dolsim/runner/isolated_run.h"
#include "dolsim/runner/local_runner.h"
#include "dolsim/spec/cost.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"
#include "dolsim/storage/database.h"
#include "dolsim/storage/file_lock.h"
#include "dolsim/summary/experiment_summary.h"
#include "dolsim/tasks/task.h"
#include "progress.h"
#include "read_file.h"
#include "summary_table.h"

namespace dolsim::cli {
namespace {

struct SimOptions {
  std::string spec_path;
  std::string db_path = "dolsim.db";
  int threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  int instances = 0;  // 0: the spec's
  bool json = false;
  spec::CostLimits limits;             // the same defaults as dolsimd's
  std::string isolation = "process";  // runner::RunIsolation
  int64_t memory_limit_mb = runner::RunLimits{}.max_memory_bytes >> 20;
  int64_t cpu_limit_s = runner::RunLimits{}.max_cpu_seconds;
};

int RunSim(const SimOptions& o) {
  std::string text;
  if (!ReadFile(o.spec_path, &text)) {
    std::fprintf(stderr, "dolsim sim: cannot read spec file '%s'\n", o.spec_path.c_str());
    return kExitBadInput;
  }
  absl::StatusOr<dolsim::v1::ExperimentSpec> spec = spec::ParseSpecJson(text);
  absl::Status valid = spec.ok() ? spec::ValidateSpec(*spec) : spec.status();
  if (valid.ok() && o.instances > 0) spec->set_instances(o.instances);
  if (valid.ok()) valid = spec::CheckCost(*spec, o.limits);
  if (!valid.ok()) {
    std::fprintf(stderr, "dolsim sim: invalid spec '%s': %s\n", o.spec_path.c_str(),
                 std::string(valid.message()).c_str());
    return kExitBadInput;
  }
  // Only now touch the database: a bad spec leaves it as it was. A database that a dolsimd (or
  // another `dolsim sim`) holds is refused before it is opened: one writer per file.
  absl::StatusOr<std::unique_ptr<storage::DatabaseLock>> lock =
      storage::DatabaseLock::Acquire(o.db_path, "dolsim sim");
  if (!lock.ok()) {
    std::fprintf(stderr, "dolsim sim: %s\n", std::string(lock.status().message()).c_str());
    return kExitFailure;
  }
  absl::StatusOr<std::unique_ptr<storage::Database>> db = storage::Database::Open(o.db_path);
  absl::Status migrated = db.ok() ? (*db)->Migrate() : db.status();
  if (!migrated.ok()) {
    std::fprintf(stderr, "dolsim sim: database '%s': %s\n", o.db_path.c_str(),
                 migrated.ToString().c_str());
    return kExitFailure;
  }
  ProgressReporter progress;
  runner::LocalRunOptions options;
  options.threads = o.threads;
  if (!runner::ParseRunIsolation(o.isolation, &options.isolation)) return kExitBadInput;
  options.limits.max_memory_bytes = o.memory_limit_mb << 20;
  options.limits.max_cpu_seconds = o.cpu_limit_s;
  options.on_progress = [&](const runner::Progress& p) {
    char label[64];
    std::snprintf(label, sizeof label, "%lld/%lld runs", static_cast<long long>(p.runs_done),
                  static_cast<long long>(p.runs_total));
    progress.Update(p.simulated_total_s > 0 ? p.simulated_s / p.simulated_total_s : 1.0, p.wall_s,
                    label);
  };
  absl::StatusOr<runner::LocalRunReport> report =
      runner::RunExperimentLocally(*spec, **db, options);
  progress.Finish();
  if (!report.ok()) {
    std::fprintf(stderr, "dolsim sim: %s\n", report.status().ToString().c_str());
    return kExitFailure;
  }
  absl::StatusOr<dolsim::v1::ExperimentSummary> summary =
      tasks::SummarizeExperiment(**db, report->experiment_id);
  if (!summary.ok()) {
    std::fprintf(stderr, "dolsim sim: %s\n", summary.status().ToString().c_str());
    return kExitFailure;
  }
  summary->set_wall_seconds(report->wall_seconds);
  if (report->failed > 0) {
    std::fprintf(stderr, "dolsim sim: %lld of %lld runs failed; the first: %s\n",
                 static_cast<long long>(report->failed), static_cast<long long>(report->runs),
                 report->first_error.c_str());
  }
  if (o.json) {
    std::printf("%s\n", summary::SummaryToJson(*summary).c_str());
  } else {
    std::printf("experiment %lld: %lld runs, %.0f simulated s in %.1f wall s (%.0fx real time)\n",
                static_cast<long long>(report->experiment_id),
                static_cast<long long>(report->runs), report->simulated_seconds,
                report->wall_seconds, report->simulated_seconds / std::max(1e-9, report->wall_seconds));
    PrintSummaryTable(*summary);
  }
  return report->failed > 0 ? kExitFailure : kExitOk;
}

}  // namespace

Command AddSimCommand(CLI::App& app) {
  auto o = std::make_shared<SimOptions>();
  CLI::App* sub = app.add_subcommand("sim", "Run an experiment spec locally into a SQLite file");
  sub->add_option("spec", o->spec_path, "experiment spec (JSON, protobuf JSON mapping)")
      ->required();
  sub->add_option("--db", o->db_path, "SQLite database file (created if missing)")
      ->capture_default_str();
  sub->add_option("--threads", o->threads, "worker threads (one ODE world per run)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  sub->add_option("--instances", o->instances,
                  "override the spec's instance count (quick looks)")
      ->check(CLI::Range(1, spec::kMaxInstances));
  sub->add_flag("--json", o->json, "print the summary as one JSON object on stdout");
  sub->add_option("--max-physics-steps-per-run", o->limits.max_physics_steps_per_run,
                  "refuse a spec whose runs need more ODE steps each (cost ceiling)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--max-events-per-run", o->limits.max_events_per_run,
                  "refuse a SANET spec whose runs need more events each (estimate)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--max-runs-per-experiment", o->limits.max_runs_per_experiment,
                  "refuse a spec that expands into more runs")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  sub->add_option("--run-isolation", o->isolation,
                  "process: each run in a supervised child process (an engine fault fails that "
                  "run alone); thread: in the worker thread")
      ->check(CLI::IsMember({"process", "thread"}))
      ->capture_default_str();
  sub->add_option("--run-memory-limit-mb", o->memory_limit_mb,
                  "memory each run's process may add to this one's (RLIMIT_AS); 0: no limit")
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 30))
      ->capture_default_str();
  sub->add_option("--run-cpu-limit-s", o->cpu_limit_s,
                  "CPU seconds each run's process may use (RLIMIT_CPU); 0: no limit")
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 40))
      ->capture_default_str();
  return {sub, [o] { return RunSim(*o); }};
}

}  // namespace dolsim::cli

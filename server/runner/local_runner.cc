#include "dolsim/runner/local_runner.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>
#include <vector>

#include "dolsim/common/status_macros.h"
#include "dolsim/foraging/foraging_run.h"
#include "dolsim/ode/ode_thread.h"
#include "dolsim/runner/execute_run.h"
#include "dolsim/runner/isolated_run.h"
#include "absl/strings/str_cat.h"
#include "dolsim/spec/run_plan.h"

namespace dolsim::runner {
namespace {

using Clock = std::chrono::steady_clock;

struct Finished {
  size_t plan = 0;
  absl::StatusOr<ExecutedRun> run;  // an error: the run failed (isolated_run.h)
};

}  // namespace

absl::StatusOr<LocalRunReport> RunExperimentLocally(const dolsim::v1::ExperimentSpec& input,
                                                    storage::Database& db,
                                                    const LocalRunOptions& options) {
  dolsim::v1::ExperimentSpec spec = input;
  if (options.instances) spec.set_instances(*options.instances);
  const std::vector<spec::RunPlan> plans = spec::ExpandRuns(spec);

  const storage::NewExperiment experiment = MakeNewExperiment(spec);
  std::vector<storage::RunRow> rows = ToRunRows(plans);
  ASSIGN_OR_RETURN(int64_t experiment_id, db.CreateExperiment(experiment, rows));
  RETURN_IF_ERROR(db.SetExperimentState(experiment_id, storage::RunState::kRunning));

  // Longest runs first (their robots; the duration is the spec's, the same for all): with the
  // expansion's order the largest groups come last and the sweep ends on one of them alone while
  // the other threads idle. Largest first keeps every thread busy to the end (LPT scheduling).
  // The order changes only when a run executes, not what it stores.
  std::vector<size_t> order(plans.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  const auto robots = [&](size_t i) {
    return plans[i].kind() == spec::RunKind::kSanet ? plans[i].sanet().robots
                                                    : plans[i].foraging().group_size;
  };
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return robots(a) > robots(b); });

  const auto start = Clock::now();
  const int threads = std::max(1, options.threads);
  std::atomic<size_t> next{0};
  std::mutex mu;
  std::condition_variable ready;
  std::deque<Finished> done;  // guarded by mu
  std::vector<std::atomic<double>> in_flight(static_cast<size_t>(threads));
  for (auto& f : in_flight) f.store(0);

  ode::GlobalInit();
  std::vector<std::thread> workers;
  for (int w = 0; w < threads; ++w) {
    workers.emplace_back([&, w] {
      ode::ThreadInit();
      for (size_t k = next.fetch_add(1); k < plans.size(); k = next.fetch_add(1)) {
        const size_t i = order[k];
        Finished f;
        f.plan = i;
        foraging::RunControl control{options.cancel, &in_flight[static_cast<size_t>(w)]};
        f.run = ExecuteRunIsolated(spec, plans[i], control, options.isolation, options.limits);
        in_flight[static_cast<size_t>(w)].store(0);
        {
          std::lock_guard<std::mutex> lock(mu);
          done.push_back(std::move(f));
        }
        ready.notify_one();
      }
      ode::ThreadCleanup();
    });
  }

  // The writer: this thread stores finished runs and reports progress.
  LocalRunReport report;
  report.experiment_id = experiment_id;
  const double total_sim = spec::RunDurationS(spec) * static_cast<double>(plans.size());
  double finished_sim = 0;
  absl::Status status;
  size_t stored = 0;
  auto last_progress = Clock::now() - std::chrono::hours(1);
  while (stored < plans.size()) {
    std::deque<Finished> batch;
    {
      std::unique_lock<std::mutex> lock(mu);
      ready.wait_for(lock, std::chrono::duration<double>(options.progress_interval_s),
                     [&] { return !done.empty(); });
      batch.swap(done);
    }
    for (Finished& f : batch) {
      ++stored;
      const int64_t run_id = rows[f.plan].id;
      if (!f.run.ok()) {
        // The run failed alone (an engine fault in its process); the others go on.
        ++report.failed;
        if (report.first_error.empty()) {
          report.first_error = absl::StrCat("run ", run_id, " (run_index ", plans[f.plan].run_index,
                                            "): ", f.run.status().message());
        }
        if (status.ok()) {
          status = db.SetRunState(run_id, storage::RunState::kFailed,
                                  std::string(f.run.status().message()));
        }
        continue;
      }
      if (f.run->cancelled) {
        // The partial output is dropped; the simulated time reached is kept.
        report.cancelled = true;
        if (status.ok()) status = db.SetRunState(run_id, storage::RunState::kCancelled);
        if (status.ok()) status = db.SetRunSimulatedS(run_id, f.run->simulated_s());
        continue;
      }
      finished_sim += f.run->simulated_s();
      if (status.ok()) status = StoreExecutedRun(db, run_id, *f.run);
    }
    if (options.on_progress) {
      const auto now = Clock::now();
      if (stored == plans.size() ||
          std::chrono::duration<double>(now - last_progress).count() >= options.progress_interval_s) {
        last_progress = now;
        Progress p;
        p.runs_done = static_cast<int64_t>(stored);
        p.runs_total = static_cast<int64_t>(plans.size());
        p.simulated_s = finished_sim;
        for (auto& f : in_flight) p.simulated_s += f.load(std::memory_order_relaxed);
        p.simulated_total_s = total_sim;
        p.wall_s = std::chrono::duration<double>(now - start).count();
        options.on_progress(p);
      }
    }
  }
  for (std::thread& t : workers) t.join();
  if (!status.ok()) return status;
  report.runs = static_cast<int64_t>(plans.size());
  report.wall_seconds = std::chrono::duration<double>(Clock::now() - start).count();
  report.simulated_seconds = finished_sim;
  RETURN_IF_ERROR(db.SetExperimentState(
      experiment_id, report.failed > 0  ? storage::RunState::kFailed
                     : report.cancelled ? storage::RunState::kCancelled
                                        : storage::RunState::kSucceeded));
  return report;
}

}  // namespace dolsim::runner

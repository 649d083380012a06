#include "dolsim/service/job_manager.h"

#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <pthread.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <random>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <exception>
#include <future>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <variant>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/foraging/foraging_run.h"
#include "dolsim/ode/ode_thread.h"
#include "dolsim/runner/execute_run.h"
#include "dolsim/runner/isolated_run.h"
#include "dolsim/spec/cost.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/tasks/task.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"
#include "dolsim/storage/database.h"
#include "dolsim/storage/file_lock.h"
#include "server/service/work_eta.h"

namespace dolsim::service {
namespace {

using Clock = std::chrono::steady_clock;
using storage::RunState;

constexpr size_t kMaxRequestIdBytes = 256;

std::string_view Name(RunState s) { return storage::ToString(s); }

// Storage faults: errors of the storage rather than of the run or the request (disk full, I/O
// error, lock timeout: Unavailable; corruption: DataLoss; and the unexpected). The write is kept
// and retried; it never turns a run FAILED. The other codes (InvalidArgument, AlreadyExists,
// NotFound, FailedPrecondition) are answers about the data itself.
bool IsStorageFault(const absl::Status& s) {
  switch (s.code()) {
    case absl::StatusCode::kUnavailable:
    case absl::StatusCode::kDataLoss:
    case absl::StatusCode::kResourceExhausted:
    case absl::StatusCode::kInternal:
    case absl::StatusCode::kUnknown:
    case absl::StatusCode::kAborted:
      return true;
    default:
      return false;
  }
}

// Job state changes, one structured line each (ids are enough to find everything else).
void LogRunState(int64_t experiment_id, int64_t run_id, RunState from, RunState to,
                 std::string_view note = {}) {
  if (note.empty()) {
    spdlog::info("event=run_state experiment={} run={} from={} to={}", experiment_id, run_id,
                 Name(from), Name(to));
  } else {
    spdlog::info("event=run_state experiment={} run={} from={} to={} note=\"{}\"", experiment_id,
                 run_id, Name(from), Name(to), note);
  }
}

void LogExperimentState(int64_t experiment_id, std::string_view from, RunState to,
                        std::string_view note = {}) {
  if (note.empty()) {
    spdlog::info("event=experiment_state experiment={} from={} to={}", experiment_id, from,
                 Name(to));
  } else {
    spdlog::info("event=experiment_state experiment={} from={} to={} note=\"{}\"", experiment_id,
                 from, Name(to), note);
  }
}

// A run handed to a worker. The atomics are shared with the worker and with readers of progress;
// the rest is constant after creation, except cancelled_by_user (writer thread only).
struct Job {
  storage::RunRow run;
  std::shared_ptr<const dolsim::v1::ExperimentSpec> spec;
  spec::RunPlan plan;
  double duration_s = 0;
  double weight = 1;  // the ETA's work per simulated second (work_eta.h)
  std::atomic<bool> cancel{false};
  std::atomic<double> progress_s{0};
  bool cancelled_by_user = false;
  // A remote worker's lease (issue 12): constant after creation, except `expires` (flight_mu).
  bool remote = false;
  bool stored = false;  // its Complete was applied in a batch not yet committed (writer only)
  std::string lease_id;
  Clock::time_point expires;
};

struct SubmitCmd {
  storage::NewExperiment experiment;
  std::vector<storage::RunRow> rows;
  std::promise<absl::StatusOr<SubmitResult>> reply;
};
struct CancelCmd {
  int64_t experiment_id = 0;
  std::promise<absl::Status> reply;
};
struct RunDone {
  std::shared_ptr<Job> job;
  runner::ExecutedRun executed;
  std::string error;  // non-empty: the run failed (an exception from the engine)
};
// Remote workers (issue 12).
// Their replies are callbacks (JobManager::LeaseAsync and the others), called once.
struct LeaseCmd {
  storage::Placement worker;
  int max_runs = 1;
  LeaseCallback reply;
};
struct CompleteCmd {
  std::string lease_id;
  runner::ExecutedRun executed;
  CompleteCallback reply;
};
struct FailCmd {
  std::string lease_id;
  std::string reason;
  bool requeue = false;
  FailCallback reply;
};
using Message = std::variant<SubmitCmd, CancelCmd, RunDone, LeaseCmd, CompleteCmd, FailCmd>;

// The run id a lease id starts with ("<run id>-<nonce>"); 0 when it has none.
int64_t RunIdOfLease(std::string_view lease_id) {
  const size_t dash = lease_id.find('-');
  if (dash == std::string_view::npos || dash == 0 || dash > 19) return 0;
  int64_t id = 0;
  for (char c : lease_id.substr(0, dash)) {
    if (c < '0' || c > '9') return 0;
    id = id * 10 + (c - '0');
  }
  return id;
}

int64_t ToUnixMs(Clock::time_point t) {
  const auto left = t - Clock::now();
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             (std::chrono::system_clock::now() + left).time_since_epoch())
      .count();
}

std::string HostName() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0) return "localhost";
  return buf;
}

// Runs waiting for a worker. Pop blocks; it returns null once closed and empty.
class WorkQueue {
 public:
  void Push(std::shared_ptr<Job> job) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      jobs_.push_back(std::move(job));
    }
    cv_.notify_one();
  }
  std::shared_ptr<Job> Pop() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return closed_ || !jobs_.empty(); });
    if (jobs_.empty()) return nullptr;
    std::shared_ptr<Job> job = std::move(jobs_.front());
    jobs_.pop_front();
    return job;
  }
  void Close() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      closed_ = true;
    }
    cv_.notify_all();
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::shared_ptr<Job>> jobs_ ABSL_GUARDED_BY(mu_);
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace

struct JobManager::State {
  explicit State(const JobManagerOptions& o) : options(o) {}

  const JobManagerOptions& options;

  // --- Owned by the writer thread (and by Start() before the threads exist) ---
  std::unique_ptr<storage::DatabaseLock> db_lock;  // held from Start() to Shutdown()
  std::unique_ptr<storage::Database> db;  // the only read-write connection
  std::map<int64_t, std::shared_ptr<const dolsim::v1::ExperimentSpec>> specs;  // active ones
  std::map<int64_t, std::string> spec_jsons;  // their stored canonical JSON (for leases)
  int idle_workers = 0;
  storage::Placement thread_placement;  // THREAD, this host, this pid
  std::mt19937_64 lease_rng{std::random_device{}()};
  // While a batch of Lease and Complete messages shares one transaction: their replies and
  // their changes to the flight table wait for its commit (true) or rollback (false).
  bool batching = false;
  std::vector<std::function<void(bool committed)>> after_commit;
  Clock::time_point next_lease_check;
  bool stop_applied = false;
  bool retry_dispatch = false;  // a claim failed: try again after a pause

  // Storage faults: writes kept for a retry, and the backoff.
  std::deque<RunDone> pending_done;  // finished runs whose storing failed on a fault
  std::set<int64_t> pending_finish;  // experiments whose end could not be checked or stored
  bool storage_failing = false;
  int storage_failures = 0;  // consecutive failed attempts (the backoff's exponent)
  Clock::time_point next_storage_retry;
  std::atomic<bool> storage_ok{true};
  std::mutex health_mu;
  std::function<void(bool)> health_listener ABSL_GUARDED_BY(health_mu);

  std::atomic<int64_t> queued{0};  // QUEUED runs; written by the writer, read by Submit

  // --- The writer's inbox ---
  std::mutex inbox_mu;
  std::condition_variable inbox_cv;
  std::deque<Message> inbox ABSL_GUARDED_BY(inbox_mu);
  bool stop_requested ABSL_GUARDED_BY(inbox_mu) = false;

  // --- Runs in flight, read by Progress() ---
  mutable std::mutex flight_mu;
  std::map<int64_t, std::shared_ptr<Job>> in_flight ABSL_GUARDED_BY(flight_mu);  // by run id
  int64_t remote_in_flight ABSL_GUARDED_BY(flight_mu) = 0;  // of which leased to remote workers
  // ETA anchors (work_eta.h): from when an experiment's first run started in this process, its
  // work in robot-seconds: all of it, what had ended before, and what ended since (the writer
  // adds each run that ends).
  struct Anchor {
    Clock::time_point t0;
    double total = 0;
    double done0 = 0;
    double ended_since = 0;
  };
  std::map<int64_t, Anchor> anchors ABSL_GUARDED_BY(flight_mu);

  // --- Listeners ---
  std::mutex listeners_mu;
  std::map<int, std::function<void(int64_t)>> listeners ABSL_GUARDED_BY(listeners_mu);
  int next_listener = 1 ABSL_GUARDED_BY(listeners_mu);

  WorkQueue work;
  std::thread writer;
  std::vector<std::thread> workers;
  std::mutex shutdown_mu;
  bool shut_down ABSL_GUARDED_BY(shutdown_mu) = false;

  // Posts a message to the writer. Commands are refused after a stop request; RunDone never is.
  bool Post(Message m) { return TryPost(m); }
  // The same; `m` is moved from only when it is accepted (a refused command keeps its reply).
  bool TryPost(Message& m) {
    {
      std::lock_guard<std::mutex> lock(inbox_mu);
      if (stop_requested && !std::holds_alternative<RunDone>(m)) return false;
      inbox.push_back(std::move(m));
    }
    inbox_cv.notify_one();
    return true;
  }

  void Notify(int64_t experiment_id) {
    std::lock_guard<std::mutex> lock(listeners_mu);
    for (auto& [handle, listener] : listeners) listener(experiment_id);
  }

  // --- Writer thread ---

  void WriterLoop() {
    Dispatch();  // what the queue already holds (after a restart)
    for (;;) {
      std::deque<Message> batch;
      bool stopping = false;
      {
        std::unique_lock<std::mutex> lock(inbox_mu);
        const auto ready = [&] { return !inbox.empty() || (stop_requested && !stop_applied); };
        bool leases = false;
        {
          std::lock_guard<std::mutex> flight(flight_mu);
          leases = remote_in_flight > 0;
        }
        if (storage_failing) {
          inbox_cv.wait_until(lock, next_storage_retry, ready);
        } else if (leases) {
          inbox_cv.wait_until(lock, next_lease_check, ready);
        } else if (retry_dispatch) {
          inbox_cv.wait_for(lock, std::chrono::seconds(1), ready);
        } else {
          inbox_cv.wait(lock, ready);
        }
        batch.swap(inbox);
        stopping = stop_requested;
      }
      if (stopping && !stop_applied) {
        stop_applied = true;
        std::lock_guard<std::mutex> lock(flight_mu);
        // Local runs stop and go back to the queue; remote leases stay held (RUNNING under
        // their lease in the file): the next start restores them.
        for (auto& [run_id, job] : in_flight) {
          if (!job->remote) job->cancel.store(true);
        }
        spdlog::info("event=shutdown runs_in_flight={} leases_held={}",
                     static_cast<int64_t>(in_flight.size()) - remote_in_flight, remote_in_flight);
      }
      for (size_t i = 0; i < batch.size();) {
        // Runs of Lease and Complete messages (many workers at once) share one transaction.
        size_t j = i;
        while (j < batch.size() && (std::holds_alternative<LeaseCmd>(batch[j]) ||
                                    std::holds_alternative<CompleteCmd>(batch[j]))) {
          ++j;
        }
        if (j - i >= 2 && !storage_failing && db->BeginBatch().ok()) {
          batching = true;
          for (; i < j; ++i) std::visit([&](auto& msg) { Handle(msg); }, batch[i]);
          batching = false;
          absl::Status committed = db->CommitBatch();
          if (!committed.ok()) {
            db->RollbackBatch();
            StorageFault(committed, "commit a batch of leases and results");
          }
          std::vector<std::function<void(bool)>> actions;
          actions.swap(after_commit);
          for (auto& a : actions) a(committed.ok());
          continue;
        }
        std::visit([&](auto& msg) { Handle(msg); }, batch[i]);
        ++i;
      }
      if (storage_failing && Clock::now() >= next_storage_retry) RetryStorage();
      if (!stopping && !storage_failing && Clock::now() >= next_lease_check) {
        next_lease_check =
            Clock::now() + std::chrono::milliseconds(std::max(1, options.lease_check_interval_ms));
        CheckLeases();
      }
      if (!stopping && !storage_failing) {
        retry_dispatch = false;
        Dispatch();
      }
      if (stopping) {
        bool idle = false;
        {
          std::lock_guard<std::mutex> lock(flight_mu);
          idle = static_cast<int64_t>(in_flight.size()) == remote_in_flight;
        }
        std::lock_guard<std::mutex> lock(inbox_mu);
        if (idle && inbox.empty()) break;
      }
    }
    if (!pending_done.empty()) {
      // One last attempt; what still fails stays RUNNING in the file, and the next start
      // requeues and reruns it (deterministic: the same result). Nothing accepted is lost.
      RetryStorage();
      for (const RunDone& d : pending_done) {
        spdlog::error("event=result_not_stored experiment={} run={} note=\"left RUNNING; the "
                      "next start requeues it\"",
                      d.job->run.experiment_id, d.job->run.id);
      }
    }
  }

  // --- Storage faults ---

  void SetHealth(bool healthy) {
    storage_ok.store(healthy);
    std::lock_guard<std::mutex> lock(health_mu);
    if (health_listener) health_listener(healthy);
  }

  // A write failed on a storage fault: not serving, and the next attempt after the backoff.
  void StorageFault(const absl::Status& s, std::string_view what) {
    ++storage_failures;
    const int shift = std::min(storage_failures - 1, 16);
    const int64_t delay_ms =
        std::min<int64_t>(static_cast<int64_t>(options.storage_retry_initial_ms) << shift,
                          options.storage_retry_max_ms);
    next_storage_retry = Clock::now() + std::chrono::milliseconds(std::max<int64_t>(1, delay_ms));
    if (!storage_failing) {
      storage_failing = true;
      spdlog::error("event=storage_failing during=\"{}\" error=\"{}\"", what, s.ToString());
      SetHealth(false);
    } else {
      spdlog::warn("event=storage_retry_failed during=\"{}\" attempt={} next_in_ms={} "
                   "error=\"{}\"",
                   what, storage_failures, delay_ms, s.ToString());
    }
  }

  // Retries the pending writes in order, then probes; recovers when everything succeeded.
  void RetryStorage() {
    while (!pending_done.empty()) {
      if (!Apply(pending_done.front())) return;  // StorageFault() set the next attempt
      pending_done.pop_front();
    }
    for (auto it = pending_finish.begin(); it != pending_finish.end();) {
      if (!MaybeFinishExperiment(*it)) return;
      it = pending_finish.erase(it);
    }
    if (absl::Status s = db->ProbeWrite(); !s.ok()) {
      StorageFault(s, "probe write");
      return;
    }
    absl::StatusOr<int64_t> n = db->CountQueuedRuns();
    if (!n.ok()) {
      StorageFault(n.status(), "count queued runs");
      return;
    }
    queued.store(*n);
    spdlog::info("event=storage_recovered attempts={} queued_runs={}", storage_failures, *n);
    storage_failing = false;
    storage_failures = 0;
    SetHealth(true);
  }

  void Handle(SubmitCmd& cmd) {
    const storage::NewExperiment& e = cmd.experiment;
    if (e.request_id.has_value()) {
      absl::StatusOr<storage::ExperimentRow> existing =
          db->FindExperimentByRequestId(*e.request_id);
      if (existing.ok()) {
        if (existing->owner != e.owner) {
          // Request ids are per owner in effect: another principal's id is not answered with
          // its experiment (so that it cannot be taken over, e.g. to cancel it).
          cmd.reply.set_value(absl::AlreadyExistsError(
              absl::StrCat("request_id: '", *e.request_id,
                           "' was already used by another owner; choose another request_id")));
        } else if (existing->spec_json == e.spec_json && existing->kind == e.kind) {
          cmd.reply.set_value(SubmitResult{existing->id, false});
        } else {
          cmd.reply.set_value(absl::AlreadyExistsError(
              absl::StrCat("request_id: '", *e.request_id, "' was already used for experiment ",
                           existing->id, " with a different spec")));
        }
        return;
      }
      if (existing.status().code() != absl::StatusCode::kNotFound) {
        if (IsStorageFault(existing.status())) StorageFault(existing.status(), "submit");
        cmd.reply.set_value(existing.status());
        return;
      }
    }
    const int64_t n = static_cast<int64_t>(cmd.rows.size());
    const int64_t queued_now = queued.load();
    if (queued_now + n > options.max_queued_runs) {
      cmd.reply.set_value(absl::ResourceExhaustedError(
          absl::StrCat("the queue is full: ", queued_now, " runs queued, this experiment adds ", n,
                       ", at most ", options.max_queued_runs, " (--max-queued-runs)")));
      return;
    }
    if (options.max_queued_runs_per_client > 0) {
      absl::StatusOr<int64_t> mine = db->CountQueuedRunsOfClient(e.client);
      if (!mine.ok()) {
        cmd.reply.set_value(mine.status());
        return;
      }
      if (*mine + n > options.max_queued_runs_per_client) {
        cmd.reply.set_value(absl::ResourceExhaustedError(absl::StrCat(
            "client '", e.client, "' has ", *mine, " runs queued, this experiment adds ", n,
            ", at most ", options.max_queued_runs_per_client,
            " per client (--max-queued-runs-per-client); wait for some to finish")));
        return;
      }
    }
    absl::StatusOr<int64_t> id = db->CreateExperiment(e, cmd.rows);
    if (!id.ok()) {
      if (IsStorageFault(id.status())) StorageFault(id.status(), "submit");
      cmd.reply.set_value(id.status());
      return;
    }
    queued.fetch_add(n);
    spdlog::info("event=experiment_state experiment={} from=NONE to=QUEUED runs={}{}", *id, n,
                 e.request_id.has_value() ? absl::StrCat(" request_id=\"", *e.request_id, "\"")
                                          : std::string());
    cmd.reply.set_value(SubmitResult{*id, true});
    Notify(*id);
  }

  void Handle(CancelCmd& cmd) {
    const int64_t id = cmd.experiment_id;
    absl::StatusOr<storage::ExperimentRow> before = db->GetExperiment(id);
    if (!before.ok()) {
      if (IsStorageFault(before.status())) StorageFault(before.status(), "cancel");
      cmd.reply.set_value(before.status());
      return;
    }
    if (storage::IsTerminal(before->state)) {
      cmd.reply.set_value(absl::OkStatus());
      return;
    }
    absl::StatusOr<storage::RunCounts> counts = db->CancelExperiment(id);
    if (!counts.ok()) {
      if (IsStorageFault(counts.status())) StorageFault(counts.status(), "cancel");
      cmd.reply.set_value(counts.status());
      return;
    }
    queued.fetch_sub(counts->queued);
    // Runs finished but not yet stored (a storage fault) are CANCELLED now: drop their output.
    for (RunDone& d : pending_done) {
      if (d.job->run.experiment_id == id) d.job->cancelled_by_user = true;
    }
    {
      std::lock_guard<std::mutex> lock(flight_mu);
      for (auto& [run_id, job] : in_flight) {
        if (job->run.experiment_id != id) continue;
        job->cancelled_by_user = true;
        job->cancel.store(true);
        // The run is CANCELLED from now on, so it keeps the simulated time reached now (not what
        // it reaches before its worker notices the flag): readers see it at once and it never
        // changes afterwards.
        const double reached = job->progress_s.load(std::memory_order_relaxed);
        if (absl::Status s = db->SetRunSimulatedS(run_id, reached); !s.ok()) {
          spdlog::error("event=store_failed experiment={} run={} error=\"{}\"", id, run_id,
                        s.ToString());
        }
        LogRunState(id, run_id, RunState::kRunning, RunState::kCancelled);
      }
      anchors.erase(id);
    }
    if (counts->queued > 0) {
      spdlog::info("event=runs_cancelled experiment={} from=QUEUED to=CANCELLED runs={}", id,
                   counts->queued);
    }
    LogExperimentState(id, Name(before->state), RunState::kCancelled, "cancelled by request");
    specs.erase(id);
    spec_jsons.erase(id);
    cmd.reply.set_value(absl::OkStatus());
    Notify(id);
  }

  void Handle(RunDone& done) {
    ++idle_workers;
    {
      std::lock_guard<std::mutex> lock(flight_mu);
      in_flight.erase(done.job->run.id);
    }
    // Behind earlier pending results (order kept), or kept for a retry on a storage fault.
    if (!pending_done.empty() || !Apply(done)) pending_done.push_back(std::move(done));
  }

  // Stores what a worker handed back. False on a storage fault (nothing changed; retry later).
  bool Apply(RunDone& done) {
    Job& job = *done.job;
    const int64_t run_id = job.run.id;
    const int64_t experiment_id = job.run.experiment_id;
    if (job.cancelled_by_user) {
      // Already CANCELLED in the database, with the simulated time it had reached when it was
      // cancelled (Handle(CancelCmd)); the partial output is dropped.
      Notify(experiment_id);
      return true;
    }
    if (!done.error.empty()) {
      if (absl::Status s = FailRun(job.run, done.error); !s.ok()) {
        StorageFault(s, "fail run");
        return false;
      }
    } else if (done.executed.cancelled) {
      // Only Shutdown() cancels a run that the user did not: back to the queue, nothing stored.
      if (absl::Status s = db->SetRunState(run_id, RunState::kQueued); !s.ok()) {
        if (IsStorageFault(s)) {
          StorageFault(s, "requeue run");
          return false;
        }
        spdlog::error("event=store_failed experiment={} run={} error=\"{}\"", experiment_id,
                      run_id, s.ToString());
      } else {
        queued.fetch_add(1);
        LogRunState(experiment_id, run_id, RunState::kRunning, RunState::kQueued, "shutdown");
      }
    } else if (absl::Status s = runner::StoreExecutedRun(*db, run_id, done.executed); !s.ok()) {
      if (IsStorageFault(s)) {
        StorageFault(s, "store run output");
        return false;
      }
      // The output itself is refused (a value the schema forbids): the run failed.
      if (absl::Status f = FailRun(job.run, absl::StrCat("storing the output failed: ",
                                                         s.ToString()));
          !f.ok()) {
        StorageFault(f, "fail run");
        return false;
      }
    } else {
      LogRunState(experiment_id, run_id, RunState::kRunning, RunState::kSucceeded);
    }
    if (done.error.empty() && done.executed.cancelled) {
      // requeued: no work ended
    } else {
      std::lock_guard<std::mutex> lock(flight_mu);
      if (auto it = anchors.find(experiment_id); it != anchors.end()) {
        it->second.ended_since += job.weight * job.duration_s;
      }
    }
    if (!MaybeFinishExperiment(experiment_id)) pending_finish.insert(experiment_id);
    Notify(experiment_id);
    return true;
  }

  // Marks a run FAILED. A storage fault is returned (the caller retries); any other error only
  // logged.
  absl::Status FailRun(const storage::RunRow& run, const std::string& error) {
    if (absl::Status s = db->SetRunState(run.id, RunState::kFailed, error); !s.ok()) {
      if (IsStorageFault(s)) return s;
      spdlog::error("event=store_failed experiment={} run={} error=\"{}\"", run.experiment_id,
                    run.id, s.ToString());
      return absl::OkStatus();
    }
    LogRunState(run.experiment_id, run.id, run.state, RunState::kFailed, error);
    return absl::OkStatus();
  }

  // Ends the experiment when none of its runs is QUEUED or RUNNING any more. False on a storage
  // fault (StorageFault() called; the caller keeps the experiment for a retry).
  bool MaybeFinishExperiment(int64_t experiment_id) {
    absl::StatusOr<bool> unfinished = db->HasUnfinishedRuns(experiment_id);
    if (!unfinished.ok()) return Fault(unfinished.status(), "finish experiment");
    if (*unfinished) return true;  // the common case: two index seeks instead of a count
    absl::StatusOr<storage::RunCounts> counts = db->CountRuns(experiment_id);
    if (!counts.ok()) return Fault(counts.status(), "finish experiment");
    if (counts->queued + counts->running > 0) return true;
    absl::StatusOr<storage::ExperimentRow> e = db->GetExperiment(experiment_id);
    if (!e.ok()) return Fault(e.status(), "finish experiment");
    if (storage::IsTerminal(e->state)) return true;
    const RunState state = counts->failed > 0      ? RunState::kFailed
                           : counts->cancelled > 0 ? RunState::kCancelled
                                                   : RunState::kSucceeded;
    if (absl::Status s = db->SetExperimentState(experiment_id, state); !s.ok()) {
      return Fault(s, "finish experiment");
    }
    LogExperimentState(experiment_id, Name(e->state), state);
    specs.erase(experiment_id);
    spec_jsons.erase(experiment_id);
    std::lock_guard<std::mutex> lock(flight_mu);
    anchors.erase(experiment_id);
    return true;
  }

  // A failed storage call: a storage fault is reported (false: retry); another error is logged
  // and given up (true).
  bool Fault(const absl::Status& s, std::string_view what) {
    if (IsStorageFault(s)) {
      StorageFault(s, what);
      return false;
    }
    spdlog::error("event=store_failed during=\"{}\" error=\"{}\"", what, s.ToString());
    return true;
  }

  absl::StatusOr<std::shared_ptr<const dolsim::v1::ExperimentSpec>> SpecOf(int64_t experiment_id) {
    if (auto it = specs.find(experiment_id); it != specs.end()) return it->second;
    ASSIGN_OR_RETURN(storage::ExperimentRow e, db->GetExperiment(experiment_id));
    RETURN_IF_ERROR(tasks::TaskNamed(e.kind).status());
    ASSIGN_OR_RETURN(dolsim::v1::ExperimentSpec spec, spec::ParseSpecJson(e.spec_json));
    RETURN_IF_ERROR(spec::ValidateSpec(spec));
    auto shared = std::make_shared<const dolsim::v1::ExperimentSpec>(std::move(spec));
    specs.emplace(experiment_id, shared);
    spec_jsons[experiment_id] = e.spec_json;
    return shared;
  }

  // Hands queued runs to idle workers, claiming them in the database first.
  void Dispatch() {
    while (idle_workers > 0 && queued.load() > 0 && !storage_failing) {
      absl::StatusOr<storage::ClaimedRuns> claimed =
          db->ClaimQueuedRuns(idle_workers, storage::ClaimAs{.placement = thread_placement});
      if (!claimed.ok()) {
        if (IsStorageFault(claimed.status())) {
          StorageFault(claimed.status(), "claim runs");
        } else {
          spdlog::error("event=claim_failed error=\"{}\"", claimed.status().ToString());
          retry_dispatch = true;
        }
        return;
      }
      if (claimed->runs.empty()) {  // the count drifted: recount
        absl::StatusOr<int64_t> n = db->CountQueuedRuns();
        queued.store(n.ok() ? *n : 0);
        if (!n.ok() || *n > 0) retry_dispatch = true;
        return;
      }
      queued.fetch_sub(static_cast<int64_t>(claimed->runs.size()));
      for (int64_t id : claimed->started_experiments) {
        LogExperimentState(id, "QUEUED", RunState::kRunning);
      }
      std::vector<int64_t> touched;
      for (storage::RunRow& run : claimed->runs) {
        std::shared_ptr<Job> job = JobOfClaimed(run, touched);
        if (job == nullptr) continue;
        LogRunState(run.experiment_id, run.id, RunState::kQueued, RunState::kRunning);
        {
          std::lock_guard<std::mutex> lock(flight_mu);
          in_flight.emplace(run.id, job);
        }
        --idle_workers;
        work.Push(std::move(job));
      }
      for (int64_t id : touched) Notify(id);
    }
  }

  // The job of a run just claimed (for a worker thread or a lease): its spec, plan and duration.
  // Anchors the ETA of each experiment met first in `touched` (claims come in experiment order).
  // nullptr when the run cannot run (its stored spec or row is refused): it is FAILED, through
  // Apply so that a storage fault keeps it for a retry like a finished run.
  std::shared_ptr<Job> JobOfClaimed(const storage::RunRow& run, std::vector<int64_t>& touched) {
    if (touched.empty() || touched.back() != run.experiment_id) {
      touched.push_back(run.experiment_id);
      AnchorEta(run.experiment_id);
    }
    absl::StatusOr<std::shared_ptr<const dolsim::v1::ExperimentSpec>> spec =
        SpecOf(run.experiment_id);
    absl::StatusOr<spec::RunPlan> plan = spec.ok()
                                             ? runner::RunPlanFromRow(run, **spec)
                                             : absl::StatusOr<spec::RunPlan>(spec.status());
    if (!plan.ok()) {
      RunDone failed;
      failed.job = std::make_shared<Job>();
      failed.job->run = run;
      failed.error = plan.status().ToString();
      if (!pending_done.empty() || !Apply(failed)) pending_done.push_back(std::move(failed));
      return nullptr;
    }
    auto job = std::make_shared<Job>();
    job->run = run;
    job->spec = *spec;
    job->plan = *std::move(plan);
    job->duration_s = spec::RunDurationS(**spec);
    job->weight = RunWeightsOf(**spec).Of(run.group_size);
    return job;
  }

  void AnchorEta(int64_t experiment_id) {
    {
      std::lock_guard<std::mutex> lock(flight_mu);
      if (anchors.contains(experiment_id)) return;
    }
    absl::StatusOr<storage::RunRobotSums> sums = db->SumRunRobots(experiment_id);
    absl::StatusOr<std::shared_ptr<const dolsim::v1::ExperimentSpec>> spec = SpecOf(experiment_id);
    if (!sums.ok() || !spec.ok()) return;  // no ETA for it
    const RunWeights w = RunWeightsOf(**spec);
    const double duration = spec::RunDurationS(**spec);
    Anchor a;
    a.t0 = Clock::now();
    a.total = duration * (w.per_run * static_cast<double>(sums->runs) +
                          w.per_robot * static_cast<double>(sums->robots));
    a.done0 = duration * (w.per_run * static_cast<double>(sums->ended_runs) +
                          w.per_robot * static_cast<double>(sums->ended_robots));
    std::lock_guard<std::mutex> lock(flight_mu);
    anchors.emplace(experiment_id, a);
  }

  // --- Remote workers (issue 12) ---

  static auto ReplyOf(LeaseCmd&) {
    return [](auto v) { return absl::StatusOr<std::vector<LeaseGrant>>(std::move(v)); };
  }
  static auto ReplyOf(CompleteCmd&) {
    return [](auto v) { return absl::StatusOr<CompleteAnswer>(std::move(v)); };
  }
  // Answers a Lease or Complete now, or after the batch's commit (UNAVAILABLE if it fails).
  template <typename T>
  void Reply(std::function<void(T)>& done, T value) {
    if (!batching) {
      done(std::move(value));
      return;
    }
    after_commit.push_back([done = std::move(done), value = std::move(value)](
                               bool committed) mutable {
      if (committed) {
        done(std::move(value));
      } else {
        done(T(absl::UnavailableError(
            "storage is failing (see the server log); nothing was stored: retry")));
      }
    });
  }

  std::string NewLeaseId(int64_t run_id) {
    static constexpr char kHex[] = "0123456789abcdef";
    uint64_t r = lease_rng();
    std::string nonce(16, '0');
    for (char& c : nonce) {
      c = kHex[r & 15];
      r >>= 4;
    }
    return absl::StrCat(run_id, "-", nonce);
  }

  // A leased job entering the flight table (writer thread).
  void AddLease(std::shared_ptr<Job> job) {
    std::lock_guard<std::mutex> lock(flight_mu);
    ++remote_in_flight;
    in_flight[job->run.id] = std::move(job);
  }
  void DropLease(int64_t run_id) {
    std::lock_guard<std::mutex> lock(flight_mu);
    auto it = in_flight.find(run_id);
    if (it == in_flight.end() || !it->second->remote) return;
    in_flight.erase(it);
    --remote_in_flight;
  }
  // The job holding `lease_id`, or null.
  std::shared_ptr<Job> FindLease(const std::string& lease_id) {
    const int64_t run_id = RunIdOfLease(lease_id);
    std::lock_guard<std::mutex> lock(flight_mu);
    auto it = in_flight.find(run_id);
    if (it == in_flight.end() || !it->second->remote || it->second->lease_id != lease_id) {
      return nullptr;
    }
    return it->second;
  }

  // Why a lease that is not held is refused, from the stored run: OK when the lease already
  // ended the run with `done_state` (a repeat), else FailedPrecondition or NotFound.
  absl::Status NotHeld(const std::string& lease_id, RunState done_state, const char* call) {
    const int64_t run_id = RunIdOfLease(lease_id);
    if (run_id <= 0) {
      return absl::NotFoundError(absl::StrCat(call, ": unknown lease '", lease_id, "'"));
    }
    absl::StatusOr<storage::RunRow> run = db->GetRun(run_id);
    if (!run.ok()) {
      if (run.status().code() == absl::StatusCode::kNotFound) {
        return absl::NotFoundError(absl::StrCat(call, ": unknown lease '", lease_id, "'"));
      }
      if (IsStorageFault(run.status())) return absl::UnavailableError(run.status().message());
      return run.status();
    }
    if (run->lease_id == lease_id && run->state == done_state) return absl::OkStatus();
    if (run->state == RunState::kCancelled) {
      return absl::FailedPreconditionError(absl::StrCat(
          call, ": run ", run_id, " of lease '", lease_id, "' was cancelled; nothing stored"));
    }
    return absl::FailedPreconditionError(
        absl::StrCat(call, ": lease '", lease_id, "' of run ", run_id,
                     " is not held any more (it expired or was handed back, and the run went "
                     "back to the queue); nothing stored"));
  }

  void Handle(LeaseCmd& cmd) {
    std::vector<LeaseGrant> grants;
    if (storage_failing) {
      Reply(cmd.reply, ReplyOf(cmd)(
          absl::UnavailableError("storage is failing (see the server log); retry later")));
      return;
    }
    if (queued.load() <= 0) {
      Reply(cmd.reply, ReplyOf(cmd)(std::move(grants)));
      return;
    }
    storage::ClaimAs as;
    as.placement = cmd.worker;
    as.placement.kind = "WORKER";
    as.lease_id = [this](int64_t run_id) { return NewLeaseId(run_id); };
    absl::StatusOr<storage::ClaimedRuns> claimed = db->ClaimQueuedRuns(cmd.max_runs, as);
    if (!claimed.ok()) {
      if (IsStorageFault(claimed.status())) {
        StorageFault(claimed.status(), "lease runs");
        Reply(cmd.reply, ReplyOf(cmd)(absl::UnavailableError(claimed.status().message())));
      } else {
        Reply(cmd.reply, ReplyOf(cmd)(claimed.status()));
      }
      return;
    }
    if (claimed->runs.empty()) {  // the count drifted
      absl::StatusOr<int64_t> n = db->CountQueuedRuns();
      queued.store(n.ok() ? *n : 0);
    }
    queued.fetch_sub(static_cast<int64_t>(claimed->runs.size()));
    for (int64_t id : claimed->started_experiments) {
      LogExperimentState(id, "QUEUED", RunState::kRunning);
    }
    std::vector<int64_t> touched;
    const auto expires = Clock::now() + LeaseDuration();
    for (storage::RunRow& run : claimed->runs) {
      std::shared_ptr<Job> job = JobOfClaimed(run, touched);
      if (job == nullptr) continue;
      job->remote = true;
      job->lease_id = run.lease_id;
      job->expires = expires;
      spdlog::info("event=run_state experiment={} run={} from=QUEUED to=RUNNING lease={} "
                   "worker=\"{}:{}\" slurm_job={} slurm_array_task={}",
                   run.experiment_id, run.id, run.lease_id, cmd.worker.host, cmd.worker.pid,
                   cmd.worker.slurm_job_id, cmd.worker.slurm_array_task_id);
      LeaseGrant grant;
      grant.lease_id = run.lease_id;
      grant.run = run;
      grant.spec_json = spec_jsons[run.experiment_id];
      grant.expires_at_ms = ToUnixMs(expires);
      grants.push_back(std::move(grant));
      if (batching) {
        const int64_t run_id = job->run.id;
        after_commit.push_back([this, run_id](bool committed) {
          if (committed) return;
          DropLease(run_id);  // never stored: the run is still QUEUED in the file
          queued.fetch_add(1);
        });
      }
      AddLease(std::move(job));
    }
    Reply(cmd.reply, ReplyOf(cmd)(std::move(grants)));
    for (int64_t id : touched) Notify(id);
  }

  std::chrono::milliseconds LeaseDuration() const {
    return std::chrono::milliseconds(
        std::max<int64_t>(1, std::llround(options.lease_seconds * 1000)));
  }

  void Handle(CompleteCmd& cmd) {
    std::shared_ptr<Job> job = FindLease(cmd.lease_id);
    if (job == nullptr) {
      absl::Status s = NotHeld(cmd.lease_id, RunState::kSucceeded, "Complete");
      if (s.ok()) {
        spdlog::info("event=complete_duplicate lease={}", cmd.lease_id);
        Reply(cmd.reply, ReplyOf(cmd)(CompleteAnswer{RunIdOfLease(cmd.lease_id), true}));
      } else {
        spdlog::warn("event=complete_refused lease={} error=\"{}\"", cmd.lease_id, std::string(s.message()));
        Reply(cmd.reply, ReplyOf(cmd)(s));
      }
      return;
    }
    if (job->stored) {  // a repeat within the same batch
      Reply(cmd.reply, ReplyOf(cmd)(CompleteAnswer{job->run.id, true}));
      return;
    }
    if (job->cancel.load()) {
      DropLease(job->run.id);
      Reply(cmd.reply, ReplyOf(cmd)(absl::FailedPreconditionError(
          absl::StrCat("Complete: run ", job->run.id, " of lease '", cmd.lease_id,
                       "' was cancelled; nothing stored"))));
      return;
    }
    if (storage_failing || !pending_done.empty()) {
      Reply(cmd.reply, ReplyOf(cmd)(absl::UnavailableError(
          "storage is failing (see the server log); the lease is still held: retry")));
      return;
    }
    RunDone done;
    done.job = job;
    done.executed = std::move(cmd.executed);
    if (!Apply(done)) {  // a storage fault: nothing stored, the lease stays held
      Reply(cmd.reply, ReplyOf(cmd)(absl::UnavailableError(
          "storage is failing (see the server log); the lease is still held: retry")));
      return;
    }
    if (batching) {
      job->stored = true;
      after_commit.push_back([this, job](bool committed) {
        job->stored = false;
        if (committed) DropLease(job->run.id);  // else the lease stays held: the worker retries
      });
    } else {
      DropLease(job->run.id);
    }
    Reply(cmd.reply, ReplyOf(cmd)(CompleteAnswer{job->run.id, false}));
  }

  void Handle(FailCmd& cmd) {
    std::shared_ptr<Job> job = FindLease(cmd.lease_id);
    if (job == nullptr) {
      absl::Status s = NotHeld(cmd.lease_id, cmd.requeue ? RunState::kQueued : RunState::kFailed,
                               "Fail");
      cmd.reply(s);
      return;
    }
    if (job->cancel.load()) {  // CANCELLED already: nothing to record
      DropLease(job->run.id);
      cmd.reply(absl::OkStatus());
      return;
    }
    if (storage_failing || !pending_done.empty()) {
      cmd.reply(absl::UnavailableError(
          "storage is failing (see the server log); the lease is still held: retry"));
      return;
    }
    if (cmd.requeue) {
      absl::StatusOr<bool> released = db->ReleaseLease(job->run.id, cmd.lease_id);
      if (!released.ok()) {
        if (IsStorageFault(released.status())) {
          StorageFault(released.status(), "hand back lease");
          cmd.reply(absl::UnavailableError(released.status().message()));
        } else {
          cmd.reply(released.status());
        }
        return;
      }
      DropLease(job->run.id);
      if (*released) {
        queued.fetch_add(1);
        LogRunState(job->run.experiment_id, job->run.id, RunState::kRunning, RunState::kQueued,
                    absl::StrCat("lease handed back: ", cmd.reason));
      }
      cmd.reply(absl::OkStatus());
      Notify(job->run.experiment_id);
      return;
    }
    RunDone done;
    done.job = job;
    done.error = absl::StrCat("on worker ", job->run.placement.host, " (pid ",
                              job->run.placement.pid, "): ", cmd.reason.substr(0, 4096));
    if (!Apply(done)) {
      cmd.reply(absl::UnavailableError(
          "storage is failing (see the server log); the lease is still held: retry"));
      return;
    }
    DropLease(job->run.id);
    cmd.reply(absl::OkStatus());
  }

  // Requeues the runs of expired leases; drops cancelled ones (writer thread).
  void CheckLeases() {
    std::vector<std::shared_ptr<Job>> expired;
    const auto now = Clock::now();
    {
      std::lock_guard<std::mutex> lock(flight_mu);
      if (remote_in_flight == 0) return;
      for (auto& [run_id, job] : in_flight) {
        if (job->remote && job->expires <= now) expired.push_back(job);
      }
    }
    for (const std::shared_ptr<Job>& job : expired) {
      if (job->cancel.load()) {  // CANCELLED in the file already
        DropLease(job->run.id);
        continue;
      }
      absl::StatusOr<bool> released = db->ReleaseLease(job->run.id, job->lease_id);
      if (!released.ok()) {
        if (!Fault(released.status(), "requeue expired lease")) return;  // retried later
      } else if (*released) {
        queued.fetch_add(1);
        spdlog::warn("event=lease_expired experiment={} run={} lease={} worker=\"{}:{}\"",
                     job->run.experiment_id, job->run.id, job->lease_id,
                     job->run.placement.host, job->run.placement.pid);
        LogRunState(job->run.experiment_id, job->run.id, RunState::kRunning, RunState::kQueued,
                    "lease expired");
      }
      DropLease(job->run.id);
      Notify(job->run.experiment_id);
    }
  }

  // At start-up: the runs a previous process leased, still RUNNING under their lease, get a
  // fresh expiry. A live worker extends them; a dead one's expire and are requeued.
  void RestoreLeases(const std::vector<storage::RunRow>& leased) {
    const auto expires = Clock::now() + LeaseDuration();
    for (const storage::RunRow& run : leased) {
      absl::StatusOr<std::shared_ptr<const dolsim::v1::ExperimentSpec>> spec =
          SpecOf(run.experiment_id);
      auto job = std::make_shared<Job>();
      job->run = run;
      if (spec.ok()) {
        job->spec = *spec;
        job->duration_s = spec::RunDurationS(**spec);
        job->weight = RunWeightsOf(**spec).Of(run.group_size);
      }
      job->remote = true;
      job->lease_id = run.lease_id;
      job->expires = expires;
      spdlog::info("event=lease_restored experiment={} run={} lease={} worker=\"{}:{}\"",
                   run.experiment_id, run.id, run.lease_id, run.placement.host,
                   run.placement.pid);
      AddLease(std::move(job));
    }
  }

  HeartbeatAnswer Heartbeat(const std::vector<std::pair<std::string, double>>& leases) {
    HeartbeatAnswer answer;
    const auto expires = Clock::now() + LeaseDuration();
    answer.expires_at_ms = ToUnixMs(expires);
    std::lock_guard<std::mutex> lock(flight_mu);
    for (const auto& [lease_id, simulated_s] : leases) {
      auto it = in_flight.find(RunIdOfLease(lease_id));
      if (it == in_flight.end() || !it->second->remote || it->second->lease_id != lease_id) {
        answer.cancel.emplace_back(lease_id, LeaseCancelReason::kLeaseLost);
        continue;
      }
      Job& job = *it->second;
      if (job.cancel.load()) {
        answer.cancel.emplace_back(lease_id, LeaseCancelReason::kExperimentCancelled);
        continue;
      }
      job.expires = expires;
      if (std::isfinite(simulated_s) && simulated_s >= 0) {
        job.progress_s.store(simulated_s, std::memory_order_relaxed);
      }
    }
    return answer;
  }

  // --- Worker threads ---

  void WorkerLoop() {
    if (options.worker_nice != 0) {
      // On Linux a thread id names one thread for setpriority. Failure only costs latency.
      const id_t tid = static_cast<id_t>(syscall(SYS_gettid));
      const int current = getpriority(PRIO_PROCESS, tid);
      if (setpriority(PRIO_PROCESS, tid, current + options.worker_nice) != 0) {
        spdlog::warn("event=worker_nice_failed nice={}", options.worker_nice);
      }
    }
    ode::ThreadInit();
    while (std::shared_ptr<Job> job = work.Pop()) {
      RunDone done;
      done.job = job;
      const foraging::RunControl control{&job->cancel, &job->progress_s};
      absl::StatusOr<runner::ExecutedRun> executed =
          runner::ExecuteRunIsolated(*job->spec, job->plan, control, options.isolation,
                                     options.run_limits);
      if (executed.ok()) {
        done.executed = *std::move(executed);
      } else {
        done.error = std::string(executed.status().message());
      }
      Post(std::move(done));
    }
    ode::ThreadCleanup();
  }
};

JobManager::JobManager(const JobManagerOptions& options)
    : options_(options),
      readers_(std::make_unique<storage::ReaderPool>(options.db_path, options.busy_timeout_ms,
                                            options.max_idle_readers)),
      state_(std::make_unique<State>(options_)) {}

absl::StatusOr<std::unique_ptr<JobManager>> JobManager::Start(const JobManagerOptions& options) {
  if (options.workers < 0) return absl::InvalidArgumentError("workers: must be >= 0");
  if (!(options.lease_seconds > 0)) {
    return absl::InvalidArgumentError("lease_seconds: must be > 0");
  }
  if (options.max_queued_runs < 0) {
    return absl::InvalidArgumentError("max_queued_runs: must be >= 0");
  }
  std::unique_ptr<JobManager> jm(new JobManager(options));
  State& st = *jm->state_;
  // One writer per file: a second dolsimd's recovery would requeue this one's runs in flight.
  ASSIGN_OR_RETURN(std::unique_ptr<storage::DatabaseLock> lock,
      storage::DatabaseLock::Acquire(options.db_path, options.lock_holder));
  st.db_lock = std::move(lock);
  ASSIGN_OR_RETURN(std::unique_ptr<storage::Database> db,
      storage::Database::Open(options.db_path, {.busy_timeout_ms = options.busy_timeout_ms}));
  st.db = std::move(db);
  if (options.check_integrity) {
    const auto t0 = Clock::now();
    if (absl::Status s = st.db->QuickCheck(); !s.ok()) {
      return absl::Status(
          s.code(), absl::StrCat(s.message(), "; refusing to start on '", options.db_path,
                                 "': restore a backup (dolsim admin backup), or start with "
                                 "--skip-integrity-check to serve it anyway"));
    }
    spdlog::info("event=integrity_check db=\"{}\" result=ok duration_ms={}", options.db_path,
                 std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - t0).count());
  }
  RETURN_IF_ERROR(st.db->Migrate());

  // Recovery: runs a crash left RUNNING never stored their output; queue them again, unless this
  // is the quarantine_after_crashes-th time: then the run itself may be what kills the server.
  ASSIGN_OR_RETURN(storage::Database::RecoveredRuns recovered,
      st.db->RecoverRunningRuns(options.quarantine_after_crashes));
  const std::vector<storage::RunRow>* requeued = &recovered.requeued;
  for (const storage::RunRow& r : *requeued) {
    LogRunState(r.experiment_id, r.id, RunState::kRunning, RunState::kQueued, "recovered");
  }
  for (const storage::RunRow& r : recovered.quarantined) {
    spdlog::warn("event=run_quarantined experiment={} run={} error=\"{}\"", r.experiment_id, r.id,
                 r.error);
    LogRunState(r.experiment_id, r.id, RunState::kRunning, RunState::kFailed, "quarantined");
  }
  st.thread_placement.kind = "THREAD";
  st.thread_placement.host = HostName();
  st.thread_placement.pid = getpid();
  st.RestoreLeases(recovered.leased);
  ASSIGN_OR_RETURN(std::vector<storage::ExperimentRow> unfinished,
                   st.db->ListUnfinishedExperiments());
  for (const storage::ExperimentRow& e : unfinished) {
    if (!st.MaybeFinishExperiment(e.id)) st.pending_finish.insert(e.id);
  }
  ASSIGN_OR_RETURN(int64_t queued, st.db->CountQueuedRuns());
  st.queued.store(queued);
  spdlog::info("event=jobs_start db=\"{}\" workers={} queued_runs={} recovered_runs={} "
               "leases_restored={} lease_seconds={}",
               options.db_path, options.workers, queued, requeued->size(),
               recovered.leased.size(), options.lease_seconds);

  ode::GlobalInit();
  st.idle_workers = options.workers;
  for (int i = 0; i < options.workers; ++i) st.workers.emplace_back([&st] { st.WorkerLoop(); });
  st.writer = std::thread([&st] {
    // Named for top, perf and the coordinator benchmark (bench/workers/run.sh reads its CPU).
    pthread_setname_np(pthread_self(), "dolsim-writer");
    st.WriterLoop();
  });
  return jm;
}

JobManager::~JobManager() { Shutdown(); }

void JobManager::Shutdown() {
  State& st = *state_;
  std::lock_guard<std::mutex> once(st.shutdown_mu);
  if (st.shut_down) return;
  st.shut_down = true;
  {
    std::lock_guard<std::mutex> lock(st.inbox_mu);
    st.stop_requested = true;
  }
  st.inbox_cv.notify_one();
  const bool started = st.writer.joinable();
  if (started) st.writer.join();
  st.work.Close();
  for (std::thread& t : st.workers) t.join();
  st.workers.clear();
  st.db.reset();
  st.db_lock.reset();  // after the connection is closed
  if (started) spdlog::info("event=jobs_stopped queued_runs={}", st.queued.load());
}

absl::StatusOr<SubmitResult> JobManager::Submit(const dolsim::v1::ExperimentSpec& spec,
                                                const std::string& request_id,
                                                const std::string& client,
                                                const std::string& owner) {
  RETURN_IF_ERROR(spec::ValidateSpec(spec));
  RETURN_IF_ERROR(spec::CheckCost(spec, options_.cost_limits));
  if (request_id.size() > kMaxRequestIdBytes) {
    return absl::InvalidArgumentError(absl::StrCat("request_id: ", request_id.size(),
                                                   " bytes is too long; allowed at most ",
                                                   kMaxRequestIdBytes));
  }
  // Refuse a submission that cannot fit before expanding it (a resubmission with a request_id
  // may still be answered with its experiment, so the writer decides those).
  if (request_id.empty()) {
    const int64_t runs = spec::EstimateCost(spec).runs;
    const int64_t queued = state_->queued.load();
    if (queued + runs > options_.max_queued_runs) {
      return absl::ResourceExhaustedError(
          absl::StrCat("the queue is full: ", queued, " runs queued, this experiment adds ", runs,
                       ", at most ", options_.max_queued_runs, " (--max-queued-runs)"));
    }
  }
  SubmitCmd cmd;
  cmd.experiment = runner::MakeNewExperiment(spec);
  if (!request_id.empty()) cmd.experiment.request_id = request_id;
  cmd.experiment.client = client;
  cmd.experiment.owner = owner;
  cmd.rows = runner::ToRunRows(spec::ExpandRuns(spec));
  std::future<absl::StatusOr<SubmitResult>> reply = cmd.reply.get_future();
  if (!state_->Post(std::move(cmd))) return absl::UnavailableError("the server is shutting down");
  return reply.get();
}

absl::Status JobManager::Cancel(int64_t experiment_id) {
  CancelCmd cmd;
  cmd.experiment_id = experiment_id;
  std::future<absl::Status> reply = cmd.reply.get_future();
  if (!state_->Post(std::move(cmd))) return absl::UnavailableError("the server is shutting down");
  return reply.get();
}

InFlightProgress JobManager::Progress(int64_t experiment_id) const {
  InFlightProgress p;
  std::lock_guard<std::mutex> lock(state_->flight_mu);
  for (const auto& [run_id, job] : state_->in_flight) {
    if (job->run.experiment_id != experiment_id) continue;
    ++p.runs;
    const double reached = job->progress_s.load(std::memory_order_relaxed);
    if (job->duration_s > 0) p.runs_fraction += std::clamp(reached / job->duration_s, 0.0, 1.0);
    p.simulated_s.emplace_back(run_id, reached);
  }
  return p;
}

double JobManager::EtaSeconds(int64_t experiment_id) const {
  std::lock_guard<std::mutex> lock(state_->flight_mu);
  auto it = state_->anchors.find(experiment_id);
  if (it == state_->anchors.end()) return 0;
  const State::Anchor& a = it->second;
  double done = a.done0 + a.ended_since;
  for (const auto& [run_id, job] : state_->in_flight) {
    if (job->run.experiment_id != experiment_id) continue;
    const double reached = job->progress_s.load(std::memory_order_relaxed);
    done += job->weight * std::clamp(reached, 0.0, job->duration_s);
  }
  const WorkEta eta(0, a.total, a.done0);
  return eta.EtaSeconds(std::chrono::duration<double>(Clock::now() - a.t0).count(), done);
}

int JobManager::AddListener(std::function<void(int64_t)> listener) {
  std::lock_guard<std::mutex> lock(state_->listeners_mu);
  const int handle = state_->next_listener++;
  state_->listeners.emplace(handle, std::move(listener));
  return handle;
}

void JobManager::RemoveListener(int handle) {
  std::lock_guard<std::mutex> lock(state_->listeners_mu);
  state_->listeners.erase(handle);
}

int64_t JobManager::queued_runs() const { return state_->queued.load(); }

namespace {
// A synchronous call over its asynchronous form: waits for the callback.
template <typename T, typename Start>
T Await(Start start) {
  std::promise<T> promise;
  std::future<T> reply = promise.get_future();
  start([&promise](T value) { promise.set_value(std::move(value)); });
  return reply.get();
}
}  // namespace

void JobManager::LeaseAsync(const storage::Placement& worker, int max_runs, LeaseCallback done) {
  if (max_runs < 1 || max_runs > 64) {
    done(absl::InvalidArgumentError(
        absl::StrCat("max_runs: ", max_runs, " is out of range; allowed [1, 64]")));
    return;
  }
  LeaseCmd cmd;
  cmd.worker = worker;
  cmd.max_runs = max_runs;
  cmd.reply = std::move(done);
  Message m(std::move(cmd));
  if (!state_->TryPost(m)) {
    std::get<LeaseCmd>(m).reply(absl::UnavailableError("the server is shutting down"));
  }
}

absl::StatusOr<std::vector<LeaseGrant>> JobManager::Lease(const storage::Placement& worker,
                                                          int max_runs) {
  return Await<absl::StatusOr<std::vector<LeaseGrant>>>(
      [&](LeaseCallback done) { LeaseAsync(worker, max_runs, std::move(done)); });
}

HeartbeatAnswer JobManager::Heartbeat(
    const std::vector<std::pair<std::string, double>>& leases) {
  return state_->Heartbeat(leases);
}

void JobManager::CompleteAsync(const std::string& lease_id, runner::ExecutedRun run,
                               CompleteCallback done) {
  if (run.cancelled) {
    done(absl::InvalidArgumentError("Complete: a cancelled run's partial output is not stored"));
    return;
  }
  CompleteCmd cmd;
  cmd.lease_id = lease_id;
  cmd.executed = std::move(run);
  cmd.reply = std::move(done);
  Message m(std::move(cmd));
  if (!state_->TryPost(m)) {
    std::get<CompleteCmd>(m).reply(absl::UnavailableError("the server is shutting down"));
  }
}

absl::StatusOr<CompleteAnswer> JobManager::Complete(const std::string& lease_id,
                                                    runner::ExecutedRun run) {
  return Await<absl::StatusOr<CompleteAnswer>>([&](CompleteCallback done) {
    CompleteAsync(lease_id, std::move(run), std::move(done));
  });
}

void JobManager::FailAsync(const std::string& lease_id, const std::string& reason, bool requeue,
                           FailCallback done) {
  FailCmd cmd;
  cmd.lease_id = lease_id;
  cmd.reason = reason;
  cmd.requeue = requeue;
  cmd.reply = std::move(done);
  Message m(std::move(cmd));
  if (!state_->TryPost(m)) {
    std::get<FailCmd>(m).reply(absl::UnavailableError("the server is shutting down"));
  }
}

absl::Status JobManager::Fail(const std::string& lease_id, const std::string& reason,
                              bool requeue) {
  return Await<absl::Status>([&](FailCallback done) {
    FailAsync(lease_id, reason, requeue, std::move(done));
  });
}

int64_t JobManager::leases_held() const {
  std::lock_guard<std::mutex> lock(state_->flight_mu);
  return state_->remote_in_flight;
}

bool JobManager::storage_healthy() const { return state_->storage_ok.load(); }

void JobManager::SetStorageHealthListener(std::function<void(bool)> listener) {
  std::lock_guard<std::mutex> lock(state_->health_mu);
  state_->health_listener = std::move(listener);
  if (state_->health_listener) state_->health_listener(state_->storage_ok.load());
}

}  // namespace dolsim::service

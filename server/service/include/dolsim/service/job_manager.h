// dolsimd's jobs: a durable queue in SQLite, one writer thread, a pool of worker threads.
//
// The queue is the runs in state QUEUED, served in (experiment id, run_index) order. One writer
// thread owns the only read-write connection and applies every write: creating experiments,
// claiming runs (QUEUED -> RUNNING), storing a finished run's output (one transaction), state
// changes. Worker threads execute runs of either kind, foraging or SANET (runner::ExecuteRunIsolated, which dispatches through the Task registry) and hand the outputs to the
// writer; they never touch SQLite. Readers (RPC handlers) lease read-only connections from
// readers(), so queries never wait for a long write (WAL).
//
// Crash safety: a run's output is stored in the same transaction that marks it SUCCEEDED, so after
// a kill -9 the runs found RUNNING never stored anything; Start() deletes whatever rows they may
// have and queues them again. The engine is deterministic, so the finished experiment is the same
// as if the process had never died.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "dolsim/runner/isolated_run.h"
#include "dolsim/storage/reader_pool.h"
#include "dolsim/spec/cost.h"
#include "dolsim/v1/spec.pb.h"

namespace dolsim::service {

struct JobManagerOptions {
  // The SQLite file; created and migrated if needed. Default: ./dolsim.db.
  std::string db_path = "dolsim.db";
  // Worker threads executing runs. 0: runs are queued but none starts (tests, maintenance).
  // Default: 1.
  int workers = 1;
  // At most this many QUEUED runs over all experiments: a submission that would go above it is
  // ResourceExhausted and stores nothing. Default: 1 000 000.
  int64_t max_queued_runs = 1'000'000;
  // Niceness added to each worker thread (Linux: per-thread setpriority), so that RPC handlers
  // and the writer preempt simulations on a busy machine; 0 = same priority. Default: 10.
  int worker_nice = 10;
  // SQLite busy timeout of every connection (ms). Default: 5000.
  int busy_timeout_ms = 5000;
  // The ceiling of readers()' read-only connections (all kept open once opened; a call waits
  // for one when all are leased). Default: 16.
  size_t max_idle_readers = 16;
  // Cost ceilings: a spec estimated above one is InvalidArgument naming the estimate and the
  // ceiling, before anything is expanded or stored (spec/cost.h).
  spec::CostLimits cost_limits{};
  // At most this many QUEUED runs per client (SubmitExperiment's `client`): ResourceExhausted
  // beyond, so one client cannot fill the queue for everyone. 0: no per-client quota. Default:
  // 200 000.
  int64_t max_queued_runs_per_client = 200'000;
  // How runs execute: each in a supervised child process (an engine fault fails that run alone)
  // or in the worker thread (runner/isolated_run.h). Default: process.
  runner::RunIsolation isolation = runner::RunIsolation::kProcess;
  // The memory and CPU limits of each run's process (runner::RunLimits; dolsimd's
  // --run-memory-limit-mb and --run-cpu-limit-s). Default: 4 GiB, 6 h.
  runner::RunLimits run_limits;
  // A run found RUNNING at this many start-ups (the process died while it ran, each time) is
  // FAILED as quarantined instead of queued again; <= 0: always requeued. Default: 2.
  int quarantine_after_crashes = 2;

  // --- Storage faults (issue 10) ---
  // PRAGMA quick_check before anything else is read or written; a corrupt file refuses to
  // start (DataLoss). dolsimd --skip-integrity-check sets false. Default: true.
  bool check_integrity = true;
  // Names this process in the database lock file (the refusal of a second writer quotes it).
  std::string lock_holder = "dolsimd";
  // Backoff between retries of writes that failed on a storage fault (disk full, I/O error,
  // lock timeout): the first retry after storage_retry_initial_ms, doubling up to
  // storage_retry_max_ms. Defaults: 100 ms, 2000 ms.
  int storage_retry_initial_ms = 100;
  int storage_retry_max_ms = 2000;

  // --- Remote workers (issue 12; docs/workers.md) ---
  // How long a remote lease lasts without a heartbeat: then its run goes back to the queue.
  // dolsimd --lease-seconds. Default: 30.
  double lease_seconds = 30;
  // How often the writer looks for expired leases (ms). Default: 100.
  int lease_check_interval_ms = 100;
};

// A run leased to a remote worker (JobManager::Lease): what the worker needs to execute it.
struct LeaseGrant {
  std::string lease_id;
  storage::RunRow run;      // the stored row: factors, seeds, run_index (RunPlanFromRow)
  std::string spec_json;    // the experiment's canonical spec
  int64_t expires_at_ms = 0;
};

// Why a heartbeat tells a worker to stop a run.
enum class LeaseCancelReason { kExperimentCancelled, kLeaseLost };

struct HeartbeatAnswer {
  std::vector<std::pair<std::string, LeaseCancelReason>> cancel;  // lease ids to stop
  int64_t expires_at_ms = 0;  // the new expiry of every other lease given
};

struct CompleteAnswer {
  int64_t run_id = 0;
  bool duplicate = false;  // already stored by this lease: nothing stored now
};

// The replies of JobManager's asynchronous calls (LeaseAsync, CompleteAsync, FailAsync).
using LeaseCallback = std::function<void(absl::StatusOr<std::vector<LeaseGrant>>)>;
using CompleteCallback = std::function<void(absl::StatusOr<CompleteAnswer>)>;
using FailCallback = std::function<void(absl::Status)>;

struct SubmitResult {
  int64_t experiment_id = 0;
  bool created = false;  // false: an earlier submission with the same request_id and spec
};

// The runs of one experiment that are executing now (their progress is not in the database).
struct InFlightProgress {
  int32_t runs = 0;
  double runs_fraction = 0;  // sum over those runs of simulated time reached / duration
  std::vector<std::pair<int64_t, double>> simulated_s;  // (run id, simulated seconds reached)
};

class JobManager {
 public:
  // Takes the database's exclusive lock (storage::DatabaseLock: FailedPrecondition naming the
  // pid of a process that holds it), checks its integrity (DataLoss for a corrupt file, unless
  // check_integrity is false), opens (creates, migrates) it, puts runs left RUNNING by a crash
  // back to QUEUED (deleting any partial output), finishes experiments whose runs have all ended,
  // calls ode::GlobalInit(), and starts the writer and the workers.
  //
  // Storage faults after the start (Unavailable or DataLoss from storage: disk full, I/O error,
  // lock timeout) never fail a run: a finished run's output stays in memory and is stored again
  // with backoff, claims pause, and storage_healthy() is false until the pending writes and a
  // probe write succeed. Submit and Cancel answer the storage error (Unavailable: HTTP 503).
  static absl::StatusOr<std::unique_ptr<JobManager>> Start(const JobManagerOptions& options);
  ~JobManager();  // Shutdown()
  JobManager(const JobManager&) = delete;
  JobManager& operator=(const JobManager&) = delete;

  // Validates the spec (InvalidArgument naming the field), expands it and stores the experiment
  // with all its runs QUEUED in one transaction. With a non-empty request_id: when an experiment
  // with that id exists, returns it if its canonical spec is the same, else AlreadyExists.
  // ResourceExhausted (nothing stored) when the queue would exceed max_queued_runs. Unavailable
  // after Shutdown(). Blocks until the writer has committed. Thread-safe.
  //
  // `client` keys the per-client queue quota and is stored with the experiment: the principal
  // once authentication exists, until then the gRPC peer's host ("peer:127.0.0.1"; see
  // server/service/README.md). InvalidArgument when the spec's cost estimate is above a ceiling;
  // ResourceExhausted when the client's quota would be exceeded. The client is also the owner of
  // fair queueing: claims take turns across clients, then across each client's experiments.
  // `owner`: the authenticated principal, stored as the experiment's owner ("" in open mode). A
  // request_id already used by an experiment of another owner is AlreadyExists.
  absl::StatusOr<SubmitResult> Submit(const dolsim::v1::ExperimentSpec& spec,
                                      const std::string& request_id,
                                      const std::string& client = "",
                                      const std::string& owner = "");

  // Cancels an experiment: its QUEUED and RUNNING runs become CANCELLED and the experiment
  // CANCELLED, in one transaction; running runs are stopped through their cancel flag (their
  // process is killed within 20 ms; in thread isolation the engine polls it every ~1000 physics
  // steps or events). A terminal experiment is left as it is. NotFound
  // for an unknown id. Blocks until committed. Thread-safe.
  absl::Status Cancel(int64_t experiment_id);

  // Clean stop: no run starts any more, running runs are cancelled and go back to QUEUED (not
  // CANCELLED), the writer applies everything pending, threads are joined, the database closed.
  // Idempotent; Submit and Cancel answer Unavailable afterwards.
  void Shutdown();

  // Read-only connections for queries. Thread-safe.
  storage::ReaderPool& readers() { return *readers_; }

  // The runs of an experiment executing now. Thread-safe.
  InFlightProgress Progress(int64_t experiment_id) const;

  // Estimated seconds until the experiment ends, from its throughput in robot-seconds (each
  // run's robots, SANET: motes and robots, times its simulated seconds; work_eta.h) since its
  // first run started in this process; 0 when unknown.
  double EtaSeconds(int64_t experiment_id) const;

  // listener(experiment_id) is called on the writer thread after every committed change of an
  // experiment or of one of its runs. It must be quick and must not call Submit, Cancel or
  // Shutdown. Returns a handle for RemoveListener. Thread-safe.
  int AddListener(std::function<void(int64_t experiment_id)> listener);
  void RemoveListener(int handle);

  // QUEUED runs over all experiments, as the writer last counted them. Thread-safe.
  int64_t queued_runs() const;

  // False while storage is failing: a write failed on a storage fault and the writes pending
  // since (finished runs' outputs, state changes) or a probe write have not yet succeeded.
  // Thread-safe.
  bool storage_healthy() const;
  // listener(healthy) is called at once with the current state, then on the writer thread at
  // every change (dolsimd sets gRPC health and /healthz from it). One listener; a new one
  // replaces the old. Thread-safe; it must be quick.
  void SetStorageHealthListener(std::function<void(bool healthy)> listener);

  const JobManagerOptions& options() const { return options_; }

  // --- Remote workers (issue 12; docs/workers.md). All thread-safe. ---
  //
  // Remote workers take runs from the same queue as the worker threads, in the same fair order
  // (ClaimQueuedRuns): a lease claims a run (RUNNING, with the worker's placement and a lease id,
  // one transaction). A lease lasts lease_seconds from its grant or its last heartbeat; the
  // writer requeues the run of an expired lease (ReleaseLease: QUEUED, nothing stored). Cancel
  // marks leased runs CANCELLED like local ones and the next heartbeat tells the worker. A clean
  // Shutdown leaves leased runs RUNNING under their lease; Start restores those leases with a
  // fresh expiry (they count no crash), so a live worker's Complete after a restart is accepted.

  // Up to max_runs (1..64) queued runs for `worker` (its placement: kind "WORKER", host, pid,
  // Slurm ids). Empty when nothing is queued. Unavailable while storage fails or after Shutdown.
  absl::StatusOr<std::vector<LeaseGrant>> Lease(const storage::Placement& worker, int max_runs);

  // Extends the given leases (lease id, simulated seconds reached) and records their progress.
  // Leases of cancelled experiments and leases not held (expired, unknown) are in `cancel`.
  HeartbeatAnswer Heartbeat(const std::vector<std::pair<std::string, double>>& leases);

  // Stores the output of a leased run (one transaction with its SUCCEEDED state). OK with
  // duplicate when this lease already stored it; FailedPrecondition when the lease expired or
  // its experiment was cancelled, NotFound for an unknown lease (nothing stored either way);
  // Unavailable while storage fails (the lease stays held: retry). Blocks until committed.
  absl::StatusOr<CompleteAnswer> Complete(const std::string& lease_id, runner::ExecutedRun run);

  // A leased run failed: FAILED with `reason`, or with requeue back to QUEUED (the worker is
  // going away; nothing stored). Same refusals as Complete; a repeat is OK.
  absl::Status Fail(const std::string& lease_id, const std::string& reason, bool requeue);

  // The same three without blocking (gRPC's callback API: no thread waits for the writer).
  // `done` is called exactly once: on the writer thread once the answer is committed, or on
  // the calling thread before the call returns when the request is refused at once (a bad
  // max_runs, a shutdown). It must be quick and must not call JobManager's blocking calls.
  void LeaseAsync(const storage::Placement& worker, int max_runs, LeaseCallback done);
  void CompleteAsync(const std::string& lease_id, runner::ExecutedRun run, CompleteCallback done);
  void FailAsync(const std::string& lease_id, const std::string& reason, bool requeue,
                 FailCallback done);

  // Leases held now (tests, logs).
  int64_t leases_held() const;

 private:
  struct State;
  explicit JobManager(const JobManagerOptions& options);

  const JobManagerOptions options_;
  std::unique_ptr<storage::ReaderPool> readers_;
  std::unique_ptr<State> state_;
};

}  // namespace dolsim::service

// The experiment store: one SQLite connection with its prepared statements.
//
// Intended use: one writer thread owns one read-write Database (it calls Migrate() once, then
// receives finished runs from the worker threads and stores them); every reader thread opens its
// own Database, usually read-only. The database runs in WAL mode, so readers see the last
// committed state and never wait for the writer, and the writer never waits for readers.
//
// Every call returns absl::Status; nothing throws. Error codes: NotFound for unknown ids,
// InvalidArgument for rows the schema refuses (CHECK / NOT NULL) or bad query arguments,
// AlreadyExists for a UNIQUE key already taken (request_id, run_index), Unavailable when the
// database stayed locked past busy_timeout_ms, FailedPrecondition for a schema version this
// binary does not know or a write on a read-only connection, Internal / DataLoss for the rest.
#pragma once

#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "dolsim/storage/rows.h"

namespace dolsim::storage {

struct OpenOptions {
  // Open with SQLITE_OPEN_READONLY: every write fails. Default: read-write, creating the file.
  bool read_only = false;
  // How long a statement waits for a lock held by another connection before Unavailable.
  // Default: 5000 ms.
  int busy_timeout_ms = 5000;
};

// The schema version this binary writes (PRAGMA user_version after Migrate()).
int LatestSchemaVersion();

// One connection. Not thread-safe: use one Database per thread. Statements are prepared on first
// use and reused (bind, step, reset) until the Database is destroyed.
class Database {
 public:
  // Opens (read-write: creates) the database at path. Sets busy timeout, foreign keys on and
  // synchronous=NORMAL for this connection. Does not migrate.
  static absl::StatusOr<std::unique_ptr<Database>> Open(const std::string& path,
                                                        const OpenOptions& options = {});
  ~Database();
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  // Switches the file to WAL and applies the pending numbered migrations, each in its own
  // transaction together with its PRAGMA user_version. Idempotent. FailedPrecondition if the file
  // is newer than LatestSchemaVersion(). REQUIRES: read-write connection.
  absl::Status Migrate();
  // PRAGMA user_version: 0 for a fresh file.
  absl::StatusOr<int> SchemaVersion();

  // --- Health and maintenance (issue 10) ---

  // PRAGMA quick_check (O(file size); the b-trees and their pages, not index contents against
  // tables). OK for a sound file; DataLoss "database file is corrupt: ..." with up to 5 of
  // SQLite's findings otherwise (also when the file is not a database at all).
  absl::Status QuickCheck();
  // Frees what this connection's page cache and lookaside hold but do not use now
  // (sqlite3_db_release_memory); the next reads fill it again from the OS's file cache.
  void ReleaseMemory();
  // Heap bytes this connection's page cache holds now (SQLITE_DBSTATUS_CACHE_USED).
  int64_t CacheUsedBytes();

  // An online backup into dest_path with SQLite's backup API: all pages copied in one step,
  // under one read transaction of this connection, so the copy is one committed state even while
  // another connection or process writes (WAL readers never block writers). Writes
  // dest_path + ".tmp" first, quick_checks it, fsyncs it and renames it over dest_path; on error
  // dest_path is untouched. Works on a read-only connection. InvalidArgument for an empty path or
  // the database's own file.
  absl::Status BackupTo(const std::string& dest_path);

  // Commits one small write (the storage_probe row): OK when storage accepts writes, else the
  // storage error (Unavailable "database disk is full: ...", "database I/O error: ...").
  // REQUIRES: read-write connection, schema version >= 5.
  absl::Status ProbeWrite();

  // --- Writes (each one transaction) ---

  // Stores the experiment (state QUEUED, created_at_ms now) and its whole run expansion, all or
  // nothing. Reads the factors and run_index of each run and stores the factors in the table of
  // experiment.kind (foraging_factors or sanet_factors; InvalidArgument for another kind); on
  // success fills id, experiment_id and state (QUEUED) of every element of runs and returns the
  // experiment id. On error runs is unchanged and nothing is stored.
  absl::StatusOr<int64_t> CreateExperiment(const NewExperiment& experiment,
                                           std::vector<RunRow>& runs);

  // Stores everything one finished run produced: result, robot results, P_l change points and
  // state transitions (seq = position in out's vectors), replacing whatever that run had stored
  // before; marks the run SUCCEEDED with wall_seconds and finished_at_ms, and clears its error.
  // NotFound if there is no such run.
  absl::Status StoreRunOutput(int64_t run_id, const RunOutput& out);

  // Stores everything one finished SANET run produced: result, packet counters, help records
  // (seq = position in out.help), entropy trace and task snapshots, replacing whatever that run
  // had stored before; marks the run SUCCEEDED with wall_seconds, simulated_s and
  // finished_at_ms, and clears its error. One transaction. NotFound if there is no such run;
  // AlreadyExists for a repeated entropy t_s, snapshot (t_s, agent) or packet type (nothing is
  // stored then).
  absl::Status StoreSanetRunOutput(int64_t run_id, const SanetRunOutput& out);

  // Records the simulated time a run reached (runs.simulated_s) without touching its state: for
  // a run cancelled while it ran, whose partial output is dropped. NotFound for unknown ids.
  absl::Status SetRunSimulatedS(int64_t run_id, double simulated_s);

  // Sets a run's state. RUNNING stamps started_at_ms; a terminal state stamps finished_at_ms, any
  // other state clears it. error is stored for any state (empty: NULL). NotFound for unknown ids.
  absl::Status SetRunState(int64_t run_id, RunState state, std::string_view error = {});
  // Sets an experiment's state; a terminal state stamps finished_at_ms. NotFound for unknown ids.
  absl::Status SetExperimentState(int64_t experiment_id, RunState state);

  // --- Reads (each sees one committed snapshot) ---

  absl::StatusOr<ExperimentRow> GetExperiment(int64_t id);
  // NotFound if no experiment has this request_id.
  absl::StatusOr<ExperimentRow> FindExperimentByRequestId(std::string_view request_id);
  // Experiments with id > after_id in id order, at most limit (< 0: all). Start with after_id = 0;
  // continue with the last id read.
  absl::StatusOr<std::vector<ExperimentRow>> ListExperiments(int64_t after_id, int limit);
  // Runs of an experiment with run_index > after_run_index in run_index order, at most limit
  // (< 0: all). NotFound for an unknown experiment.
  absl::StatusOr<std::vector<RunRow>> ListRuns(int64_t experiment_id, int64_t after_run_index = -1,
                                               int limit = -1);
  absl::StatusOr<RunRow> GetRun(int64_t run_id);
  absl::StatusOr<RunCounts> CountRuns(int64_t experiment_id);
  // Its runs and their robots, all and ended (one scan of the experiment's runs). NotFound for an
  // unknown experiment.
  absl::StatusOr<RunRobotSums> SumRunRobots(int64_t experiment_id);

  // The result of a finished run with its robot rows. NotFound for an unknown run or one without
  // a stored result.
  absl::StatusOr<RunResultRow> GetRunResult(int64_t run_id);

  // Change points of one run (one robot or all) with from_s <= t_s <= to_s and key > q.after, in
  // (robot, t_s, seq) order, at most q.limit rows. A page shorter than the limit is the last one;
  // otherwise continue with after = KeyOf(last row). NotFound for an unknown run.
  absl::StatusOr<std::vector<PlChangeRow>> GetPlChanges(const PlQuery& q);

  // P_l of each robot with change points (or of one robot) on the grid t = from_s + i * step_s
  // <= to_s (to_s included up to a rounding of 1e-9 step), computed in SQL: for each t, one seek
  // for the last change at or before it. Ordered by (robot, t). Grid points before a robot's
  // first change are omitted (the engine reports the initial value at t = 0). InvalidArgument
  // unless step_s > 0, from_s <= to_s, all finite and at most 10^7 grid points. NotFound for an
  // unknown run.
  absl::StatusOr<std::vector<PlSample>> ResamplePl(int64_t run_id, std::optional<int32_t> robot,
                                                   double from_s, double to_s, double step_s);

  // For every run of a factor cell and each of its robots, the P_l (and T_l) holding at t_s (last
  // change at or before t_s), ordered by (run_index, robot). One SQL statement: a range scan of
  // the cell's runs, then one seek per robot. Runs without change points at or before t_s
  // contribute nothing. NotFound for an unknown experiment.
  absl::StatusOr<std::vector<CellSample>> PlAtTime(int64_t experiment_id, const CellKey& cell,
                                                   double t_s);

  // State transitions of one run (one robot or all), ordered by (robot, seq). NotFound for an
  // unknown run.
  absl::StatusOr<std::vector<TransitionRow>> GetTransitions(int64_t run_id,
                                                            std::optional<int32_t> robot);

  // ResamplePl, one page at a time: the same grid and values (bit-identical t_s), the points
  // after q.after in (robot, index) order, at most q.limit. A page shorter than the limit is the
  // last one; otherwise continue with after = KeyOf(last point). Same errors as ResamplePl.
  absl::StatusOr<std::vector<PlSample>> ResamplePlPage(const ResampleQuery& q);

  // --- SANET reads ---

  // The result of a finished SANET run with its packet counters and help records. NotFound for
  // an unknown run or one without a stored SANET result.
  absl::StatusOr<SanetRunResultRow> GetSanetRunResult(int64_t run_id);

  // The entropy samples of one run with from_s <= t_s <= to_s, in time order (one range scan).
  // NotFound for an unknown run.
  absl::StatusOr<std::vector<EntropyRow>> GetEntropyTrace(
      int64_t run_id, double from_s = -std::numeric_limits<double>::infinity(),
      double to_s = std::numeric_limits<double>::infinity());

  // Task snapshots of one run (one agent or all) with from_s <= t_s <= to_s and (t_s, agent) >
  // q.after, in (t_s, agent) order, at most q.limit. A page shorter than the limit is the last.
  // NotFound for an unknown run.
  absl::StatusOr<std::vector<TaskSnapshotRow>> GetTaskSnapshots(const SnapshotQuery& q);

  // For each task, the histogram over (time bin, value bin) of the task probabilities in every
  // snapshot of every run of a SANET cell (its runs in sanet_factors with these robots and
  // help_density), counted in SQL (GROUP BY), so nothing but the counts leaves SQLite.
  // InvalidArgument for bad bins or ranges; NotFound for an unknown experiment.
  absl::StatusOr<TaskHistograms> GetTaskHistograms(const TaskHistogramQuery& q);

  // --- The job queue (dolsimd: a writer thread owns the read-write connection) ---
  //
  // The queue is the QUEUED runs (partial index runs_queued), served in ClaimQueuedRuns' fair order.

  // Takes up to `limit` runs off the queue in one transaction: each becomes RUNNING (stamping
  // started_at_ms), and each of their experiments that was QUEUED becomes RUNNING. Empty when the
  // queue is. REQUIRES: limit >= 0.
  //
  // Fair order (schema version 5; the owner is NewExperiment::client, '' for local runs), one
  // run at a time: the owner whose latest claim is oldest
  // (owners never served first, ties by their smallest experiment id), then that owner's
  // experiment whose latest claim is oldest (same ties), then that experiment's smallest queued
  // run_index. So owners are served round-robin, and each owner's experiments round-robin; the
  // order never changes a run's result (runs carry their seeds).
  absl::StatusOr<ClaimedRuns> ClaimQueuedRuns(int limit);
  // The same, also storing `as`'s placement and lease ids on the claimed runs (same transaction).
  absl::StatusOr<ClaimedRuns> ClaimQueuedRuns(int limit, const ClaimAs& as);

  // Queue positions (issue 13). For each of `experiment_ids` that has a QUEUED run: how many
  // runs ClaimQueuedRuns' fair order takes before that experiment's next one, if nothing is
  // submitted, cancelled or requeued meanwhile (0: its run is the next claimed; for a QUEUED
  // experiment, the runs claimed before its first). The order is not simulated run by run:
  // owners take turns and so do an owner's experiments, so an experiment that is k-th among its
  // owner's waits k of its owner's turns, and each other owner claims at most one run a turn
  // (k + 1 turns for an owner served before its owner, k after), until its queue is empty. Other
  // ids (unknown, nothing queued) are left out. One read transaction; it counts each owner's
  // queued runs only up to the largest turn needed.
  absl::StatusOr<std::map<int64_t, int64_t>> RunsAheadInQueue(
      const std::vector<int64_t>& experiment_ids);

  // Remote leases (version 7). Puts a RUNNING run held by `lease_id` back to QUEUED (lease and
  // placement cleared, any output rows deleted), in one transaction. False (nothing changed)
  // when the run is not RUNNING under that lease. NotFound for an unknown run.
  absl::StatusOr<bool> ReleaseLease(int64_t run_id, std::string_view lease_id);
  // Batched commits (issue 12: the coordinator's many small writes). Between BeginBatch and
  // CommitBatch every call's transaction is a savepoint of one outer transaction (a failed call
  // still changes nothing); CommitBatch makes them all durable at once, RollbackBatch drops
  // them all. FailedPrecondition for a batch inside a batch.
  absl::Status BeginBatch();
  absl::Status CommitBatch();
  void RollbackBatch();

  // Whether some run of the experiment is QUEUED or RUNNING: one seek of runs_by_state, where
  // CountRuns reads every run (the writer asks after every finished run).
  absl::StatusOr<bool> HasUnfinishedRuns(int64_t experiment_id);
  // Where an experiment's RUNNING runs execute, counted per placement (index runs_by_state).
  absl::StatusOr<std::vector<PlacementCount>> ListRunningPlacements(int64_t experiment_id);

  // Crash recovery, in one transaction: every RUNNING run goes back to QUEUED, and every row of
  // output those runs may have (results, robot results, P_l changes, transitions) is deleted.
  // Returns the runs requeued (state QUEUED). Experiments keep their state.
  absl::StatusOr<std::vector<RunRow>> RequeueRunningRuns();

  // Crash recovery with quarantine, in one transaction: each RUNNING run counts one more crash;
  // a run whose count reaches quarantine_after becomes FAILED with an error saying so, the others
  // are requeued as by RequeueRunningRuns. Both lose any partial output. quarantine_after <= 0:
  // never quarantine.
  // Runs leased to remote workers (lease_id set, version 7) are not the server's crashes: they
  // stay RUNNING under their lease, count no crash, and are returned in `leased` (the caller
  // restores the leases; a live worker may still complete them).
  struct RecoveredRuns {
    std::vector<RunRow> requeued;     // state QUEUED
    std::vector<RunRow> quarantined;  // state FAILED, error set
    std::vector<RunRow> leased;       // state RUNNING, lease_id set: left as they were
  };
  absl::StatusOr<RecoveredRuns> RecoverRunningRuns(int quarantine_after);

  // QUEUED runs of the experiments submitted by `client` (NewExperiment::client).
  absl::StatusOr<int64_t> CountQueuedRunsOfClient(const std::string& client);

  // Cancels an experiment in one transaction: its QUEUED and RUNNING runs become CANCELLED and,
  // unless it is terminal, the experiment becomes CANCELLED. Returns the counts by state before
  // the cancel. A terminal experiment is left as it is. NotFound for an unknown experiment.
  absl::StatusOr<RunCounts> CancelExperiment(int64_t experiment_id);

  // QUEUED runs over all experiments.
  absl::StatusOr<int64_t> CountQueuedRuns();

  // Experiments in state QUEUED or RUNNING, in id order.
  absl::StatusOr<std::vector<ExperimentRow>> ListUnfinishedExperiments();

 private:
  struct Impl;
  friend class DatabaseTestPeer;  // storage/database_test_peer.h
  explicit Database(std::unique_ptr<Impl> impl);

  std::unique_ptr<Impl> impl_;
};

}  // namespace dolsim::storage

#include "storage/migrations.h"

#include <sqlite3.h>

#include <string>

#include "storage/sqlite_statement.h"
#include "storage/status_util.h"

namespace dolsim::storage {
namespace {

// ---------------------------------------------------------------------------------------------
// Version 1: prey-retrieval experiments (Ch. 4-5).
// ---------------------------------------------------------------------------------------------
constexpr std::string_view kMigration1 = R"sql(
-- dolsim experiment store, schema version 1.
--
-- Conventions
--   * Tables are STRICT (SQLite >= 3.37): a value of the wrong type is refused, never coerced.
--   * Times named *_s are simulated seconds (REAL); *_at_ms are wall-clock Unix milliseconds UTC
--     (INTEGER). Seeds are uint64 stored as INTEGER through a two's-complement int64 cast.
--   * States are stored by name: QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED.
--   * Child rows reference their parent with ON DELETE CASCADE: deleting an experiment deletes
--     everything it produced.
--   * Tables are keyed the way they are read. Big per-run tables (pl_changes, state_transitions)
--     are WITHOUT ROWID, clustered on (run_id, robot, ...): one run's trace and one robot's trace
--     in a time window are each one range scan of the primary key.
--   * `kind` says which task an experiment is. A new kind (SANET, Ch. 6) adds its own tables in
--     a new numbered migration, keyed by runs.id, and reuses experiments and runs.

-- One submitted experiment: a spec and its expansion into runs.
CREATE TABLE experiments (
  id             INTEGER PRIMARY KEY,  -- rowid alias, assigned on insert
  name           TEXT    NOT NULL,     -- free text from the spec (may be empty)
  kind           TEXT    NOT NULL      -- the task: 'foraging' (later also 'sanet')
                 CHECK (kind <> ''),
  spec_json      TEXT    NOT NULL      -- canonical JSON of the spec: enough to re-expand the runs
                 CHECK (json_valid(spec_json)),
  seed           INTEGER NOT NULL,     -- master seed of the experiment (uint64 as int64)
  request_id     TEXT    UNIQUE,       -- client idempotency key; NULL = none (NULLs never clash)
  state          TEXT    NOT NULL DEFAULT 'QUEUED'
                 CHECK (state IN ('QUEUED', 'RUNNING', 'SUCCEEDED', 'FAILED', 'CANCELLED')),
  created_at_ms  INTEGER NOT NULL,     -- when it was stored
  finished_at_ms INTEGER               -- when it reached a terminal state; NULL before
) STRICT;

-- One simulation of an experiment: one factor cell times one instance. The factor columns are
-- those of the foraging task; they are NOT NULL so that a cell is an equality on an index prefix.
CREATE TABLE runs (
  id             INTEGER PRIMARY KEY,  -- rowid alias, assigned on insert
  experiment_id  INTEGER NOT NULL REFERENCES experiments (id) ON DELETE CASCADE,
  run_index      INTEGER NOT NULL      -- position in the experiment's expansion, 0..n-1
                 CHECK (run_index >= 0),
  state          TEXT    NOT NULL DEFAULT 'QUEUED'
                 CHECK (state IN ('QUEUED', 'RUNNING', 'SUCCEEDED', 'FAILED', 'CANCELLED')),
  policy         TEXT    NOT NULL,     -- factor: rest policy, e.g. 'VARIABLE_DELTA'
  robot_kind     TEXT    NOT NULL,     -- factor: robot model, e.g. 'SBOT', 'MINDSBOT'
  fidelity       TEXT    NOT NULL,     -- factor: physics, e.g. 'PLANAR', 'WHEELED'
  group_size     INTEGER NOT NULL      -- factor: robots in the group
                 CHECK (group_size >= 1),
  density        REAL    NOT NULL      -- factor: initial prey density D (prey per second)
                 CHECK (density >= 0),
  instance       INTEGER NOT NULL      -- prey-schedule instance k (paired across cells, Sec. 4.8)
                 CHECK (instance >= 0),
  speed_factors  TEXT    NOT NULL DEFAULT '[]'  -- factor: JSON array, one speed factor per robot;
                 CHECK (CASE WHEN json_valid(speed_factors)  -- [] = all 1 (Sec. 4.10)
                             THEN json_type(speed_factors) = 'array' ELSE 0 END),
  run_seed       INTEGER NOT NULL,     -- robots' decisions and noise (uint64 as int64)
  instance_seed  INTEGER NOT NULL,     -- the prey schedule (uint64 as int64)
  started_at_ms  INTEGER,              -- last time it became RUNNING; NULL before
  finished_at_ms INTEGER,              -- when it reached a terminal state; NULL otherwise
  wall_seconds   REAL,                 -- wall-clock duration of the simulation; NULL until stored
  error          TEXT,                 -- why it FAILED; NULL otherwise
  UNIQUE (experiment_id, run_index)    -- also the index for listing an experiment's runs
) STRICT;

-- "All runs of a factor cell" is a range scan: equality on the first five columns. fidelity and
-- instance follow so that narrower cells and instance order come from the same index.
CREATE INDEX runs_by_cell
  ON runs (experiment_id, policy, robot_kind, group_size, density, fidelity, instance);

-- The group outcome of a finished run (one row per SUCCEEDED run).
CREATE TABLE run_results (
  run_id            INTEGER PRIMARY KEY REFERENCES runs (id) ON DELETE CASCADE,
  prey_appeared     INTEGER NOT NULL CHECK (prey_appeared >= 0),   -- prey that appeared
  prey_retrieved    INTEGER NOT NULL CHECK (prey_retrieved >= 0),  -- prey brought to the nest
  group_duty_time_s REAL    NOT NULL,  -- sum over robots of time not resting (Sec. 4.8)
  efficiency        REAL    NOT NULL,  -- nu = retrieved / group duty time (Eq. 4.4); 0 if no duty
  simulated_s       REAL    NOT NULL   -- simulated time reached
) STRICT;

-- The outcome of each robot of a finished run.
CREATE TABLE robot_results (
  run_id            INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  robot             INTEGER NOT NULL CHECK (robot >= 0),  -- robot index, 0..group_size-1
  speed_factor      REAL    NOT NULL,  -- multiplier of the maximum speed (Sec. 4.10)
  retrieved         INTEGER NOT NULL,  -- successes (Deposit -> Rest)
  failures          INTEGER NOT NULL,  -- failures (Search -> GiveUp)
  duty_time_s       REAL    NOT NULL,  -- time not resting
  final_pl          REAL    NOT NULL,  -- P_l at the end (probability to leave per second)
  final_mean_rest_s REAL    NOT NULL,  -- 1 / P_l, or T_l for time-based rules (Sec. 5.7)
  final_class       TEXT    NOT NULL   -- by final P_l (Sec. 4.9.2)
                    CHECK (final_class IN ('FORAGER', 'UNDECIDED', 'LOAFER')),
  PRIMARY KEY (run_id, robot)
) STRICT, WITHOUT ROWID;

-- Every change of a robot's P_l, as change points (not resampled): the value holds from t_s until
-- the robot's next change; the initial value is reported at t_s = 0. Read as
--   one run's trace:               run_id = ?                         (range scan)
--   one robot's trace in a window: run_id = ? AND robot = ? AND t_s BETWEEN ? AND ?  (range scan)
--   value at time t:               run_id = ? AND robot = ? AND t_s <= ?
--                                  ORDER BY t_s DESC, seq DESC LIMIT 1  (one seek)
CREATE TABLE pl_changes (
  run_id INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  robot  INTEGER NOT NULL,  -- robot index
  t_s    REAL    NOT NULL,  -- simulated time of the change
  seq    INTEGER NOT NULL,  -- emission order within the run: the last of equal t_s is the latest
  pl     REAL    NOT NULL,  -- P_l after the change (1/s)
  tl_s   REAL,              -- T_l after the change for time-based rules (ALLIANCE, Li); NULL else
  PRIMARY KEY (run_id, robot, t_s, seq)
) STRICT, WITHOUT ROWID;

-- Every change of a robot's controller state, in emission order.
CREATE TABLE state_transitions (
  run_id     INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  robot      INTEGER NOT NULL,  -- robot index
  seq        INTEGER NOT NULL,  -- emission order within the run
  t_s        REAL    NOT NULL,  -- simulated time of the transition
  from_state INTEGER NOT NULL   -- 0 REST, 1 SEARCH, 2 RETRIEVE, 3 DEPOSIT, 4 GIVE_UP
             CHECK (from_state BETWEEN 0 AND 4),
  to_state   INTEGER NOT NULL   -- same codes
             CHECK (to_state BETWEEN 0 AND 4),
  PRIMARY KEY (run_id, robot, seq)
) STRICT, WITHOUT ROWID;
)sql";

// ---------------------------------------------------------------------------------------------
// Version 2: the service's durable job queue (issue 3).
// ---------------------------------------------------------------------------------------------
constexpr std::string_view kMigration2 = R"sql(
-- dolsim experiment store, schema version 2: indexes for dolsimd's job queue. No table changes.
--
-- The queue is the set of QUEUED runs, served in (experiment_id, run_index) order: older
-- experiments first, each in expansion order. The index is partial, so it holds only the queue:
-- claiming the next runs is a scan of its first rows, and counting the queue reads the queue only.
CREATE INDEX runs_queued ON runs (experiment_id, run_index) WHERE state = 'QUEUED';

-- Runs of an experiment by state: CountRuns (progress, GetExperiment) reads the index alone.
CREATE INDEX runs_by_state ON runs (experiment_id, state);

-- Runs left RUNNING, found at start-up after a crash (normally none or a few: one per worker).
CREATE INDEX runs_running ON runs (id) WHERE state = 'RUNNING';
)sql";

// ---------------------------------------------------------------------------------------------
// Version 3: the simulated time of every run; the SANET task (issue 4, Ch. 6).
// ---------------------------------------------------------------------------------------------
constexpr std::string_view kMigration3 = R"sql(
-- dolsim experiment store, schema version 3.
--
-- (a) runs.simulated_s: the simulated seconds a run reached. Written with a run's output, and for
--     a run cancelled while it ran (its partial output is dropped, the time it reached is kept).
--     NULL for runs that never ran and for rows written before version 3.
ALTER TABLE runs ADD COLUMN simulated_s REAL;

-- (b) SANET experiments (experiments.kind = 'sanet') reuse experiments and runs: a run's robots
--     are runs.group_size and its help density (help requests per mote per second) runs.density;
--     policy, robot_kind and fidelity are '' and speed_factors '[]'. So "the runs of a SANET cell"
--     is the same range scan of runs_by_cell (experiment_id, '', '', robots, help_density).
--     Everything a SANET run produced is keyed by runs.id and stored in one transaction with the
--     SUCCEEDED state, like run_results.

-- The outcome of a finished SANET run (one row per SUCCEEDED SANET run).
CREATE TABLE sanet_run_results (
  run_id                 INTEGER PRIMARY KEY REFERENCES runs (id) ON DELETE CASCADE,
  motes                  INTEGER NOT NULL CHECK (motes >= 0),
  robots                 INTEGER NOT NULL CHECK (robots >= 0),
  simulated_s            REAL    NOT NULL,  -- simulated time reached
  events                 INTEGER NOT NULL CHECK (events >= 0),  -- kernel events processed
  entropy_method         TEXT    NOT NULL   -- the method of the bounds and final_entropy
                         CHECK (entropy_method IN ('SINGLE_LINKAGE', 'BALCH_CU')),
  lower_bound            REAL    NOT NULL,  -- S at t = 0, uniform task probabilities (Sec. 6.9)
  upper_bound_estimate   REAL    NOT NULL,  -- median of the local maxima of the search (Sec. 6.9)
  final_entropy          REAL    NOT NULL,  -- S at the end of the run
  delivery_ratio         REAL    NOT NULL,  -- data packets (T1-T3) delivered to base / originated
  help_raised            INTEGER NOT NULL CHECK (help_raised >= 0),
  help_served            INTEGER NOT NULL CHECK (help_served >= 0),
  help_served_ratio      REAL    NOT NULL,  -- served / raised; 0 if none raised
  median_time_to_serve_s REAL               -- NULL if no request was served
) STRICT;

-- Counters per packet type (Tables 6.1, 6.2) of a finished SANET run.
CREATE TABLE sanet_packets (
  run_id            INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  packet_type       TEXT    NOT NULL,  -- BASE_HELLO, TEMPERATURE, SOUND, VIDEO, HELP_REQUEST, ...
  originated        INTEGER NOT NULL,  -- created by the application or network layer
  transmissions     INTEGER NOT NULL,  -- transmissions, relays included
  delivered_to_base INTEGER NOT NULL,  -- data packets that reached the base
  filtered          INTEGER NOT NULL,  -- dropped by the packet filter (Sec. 6.6.1)
  route_failures    INTEGER NOT NULL,  -- RouteFailure packets generated about this type
  mac_drops         INTEGER NOT NULL,  -- lost to a full MAC queue or exhausted retries
  collisions        INTEGER NOT NULL,  -- receptions lost to overlapping transmissions
  PRIMARY KEY (run_id, packet_type)
) STRICT, WITHOUT ROWID;

-- The help requests raised by motes (Sec. 6.6.2), in emission order.
CREATE TABLE sanet_help (
  run_id   INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  seq      INTEGER NOT NULL,  -- emission order within the run
  mote     INTEGER NOT NULL CHECK (mote >= 0),
  raised_s REAL    NOT NULL,  -- when the mote raised it
  served_s REAL,              -- when a robot arrived; NULL if none did
  robot    INTEGER NOT NULL,  -- agent id of the robot that served it; -1 if none
  PRIMARY KEY (run_id, seq)
) STRICT, WITHOUT ROWID;

-- The hierarchic social entropy trace (Sec. 6.8.1), by both clustering methods. Read as one
-- run's trace in a window: run_id = ? AND t_s BETWEEN ? AND ? (range scan); the summary's value
-- at T: run_id = ? AND t_s <= T ORDER BY t_s DESC LIMIT 1 (one seek).
CREATE TABLE sanet_entropy (
  run_id         INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  t_s            REAL    NOT NULL,  -- sample time
  single_linkage REAL    NOT NULL,  -- S (bits x distance), single-linkage clustering
  balch_cu       REAL    NOT NULL,  -- S, Balch's U-diametric clustering
  PRIMARY KEY (run_id, t_s)
) STRICT, WITHOUT ROWID;

-- Task-probability snapshots of every agent with its position (Figs. 6.10-6.15). Read as one
-- run's snapshots in (t_s, agent) order, paged (range scan), and as the histograms of a cell:
-- the cell's runs (runs_by_cell), then per run one range scan of its snapshots, grouped by
-- (time bin, value bin) in SQL.
CREATE TABLE sanet_task_snapshots (
  run_id INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  t_s    REAL    NOT NULL,  -- snapshot time
  agent  INTEGER NOT NULL CHECK (agent >= 0),  -- motes 0..motes-1, then robots
  kind   INTEGER NOT NULL CHECK (kind IN (0, 1)),  -- 0 mote, 1 robot
  x_m    REAL    NOT NULL,  -- position (m), origin at the bottom-left corner
  y_m    REAL    NOT NULL,
  p1     REAL    NOT NULL,  -- P(T1 temperature) (Eq. 6.1)
  p2     REAL    NOT NULL,  -- P(T2 sound)
  p3     REAL    NOT NULL,  -- P(T3 video)
  p4     REAL    NOT NULL,  -- P(T4 help)
  PRIMARY KEY (run_id, t_s, agent)
) STRICT, WITHOUT ROWID;
)sql";

// Version 4 (issue 10): crash quarantine and per-client queue quotas.
constexpr char kMigration4[] = R"sql(
-- How many start-ups found this run RUNNING, i.e. the process died while it ran. Recovery queues
-- it again the first time and fails it (quarantine) the second, so a run that kills its server
-- cannot do so on every restart.
ALTER TABLE runs ADD COLUMN crashes INTEGER NOT NULL DEFAULT 0 CHECK (crashes >= 0);
-- Who submitted the experiment: the key of the per-client queue quota (the gRPC peer's host until
-- authentication exists, then the principal). '' for local runs and rows older than version 4.
ALTER TABLE experiments ADD COLUMN client TEXT NOT NULL DEFAULT '';
CREATE INDEX experiments_active_by_client ON experiments (client)
  WHERE state IN ('QUEUED', 'RUNNING');
)sql";

// ---------------------------------------------------------------------------------------------
// Version 5: fair queueing and storage health (issue 10).
// ---------------------------------------------------------------------------------------------
constexpr char kMigration5[] = R"sql(
-- Fair queueing. The owner of an experiment is experiments.client (version 4: who submitted it;
-- '' for local runs). last_claim_seq: the position of the experiment's latest claim in the claim
-- order (a counter that grows by one per claimed run); NULL before its first claim.
-- ClaimQueuedRuns serves the owner whose latest claim is oldest, then that owner's experiment
-- whose latest claim is oldest, so that no experiment can keep the others waiting.
ALTER TABLE experiments ADD COLUMN last_claim_seq INTEGER;

-- The unfinished experiments, by owner, each owner's in claim order: the candidates of every
-- claim (a loose index scan finds the owners, then one seek per owner its next experiment; a
-- partial index, so finished experiments cost nothing).
CREATE INDEX experiments_active ON experiments (client, last_claim_seq, id)
  WHERE state IN ('QUEUED', 'RUNNING');
-- An owner's latest claim over all its experiments, finished ones too (one seek per owner).
CREATE INDEX experiments_by_owner ON experiments (client, last_claim_seq);
-- The latest claim of all (one seek): the next claim's position.
CREATE INDEX experiments_by_claim ON experiments (last_claim_seq);

-- One row, rewritten by the writer's health probe: a commit that must reach the file, to learn
-- whether storage accepts writes again after a failure (disk full, I/O error).
CREATE TABLE storage_probe (
  id    INTEGER PRIMARY KEY CHECK (id = 1),
  at_ms INTEGER NOT NULL  -- wall-clock time of the last successful probe
) STRICT;
)sql";

// ---------------------------------------------------------------------------------------------
// Version 6: owners (issue 10, "Authentication, authorization, TLS").
// ---------------------------------------------------------------------------------------------
constexpr char kMigration6[] = R"sql(
-- The authenticated principal that submitted the experiment (dolsimd --auth-tokens): only it or
-- an admin may cancel it. '' when it was submitted without authentication (dolsimd's open mode,
-- local runs) and for rows older than version 6; with authentication on, only admins may cancel
-- those. Apart from experiments.client, which keys the queue quota and fair queueing (the
-- principal with authentication on, else the peer's host).
ALTER TABLE experiments ADD COLUMN owner TEXT NOT NULL DEFAULT '';
)sql";

// ---------------------------------------------------------------------------------------------
// Version 7: remote workers and where runs execute (issue 12).
// ---------------------------------------------------------------------------------------------
constexpr char kMigration7[] = R"sql(
-- A run leased to a remote `dolsim worker` (WorkerService.Lease): the lease id, while it is
-- RUNNING under that lease and after the lease completed it (a repeated Complete with the same
-- id is then answered OK and stores nothing). NULL for runs executed by dolsimd's own threads and
-- for runs never leased; cleared when an expired or handed-back lease requeues the run. Recovery
-- at start-up leaves RUNNING runs with a lease as they are (not a crash of this server: the
-- worker may still complete them) instead of requeueing them.
ALTER TABLE runs ADD COLUMN lease_id TEXT;
-- Where the run executes (RUNNING) or executed: 'THREAD' (a worker thread of dolsimd) or
-- 'WORKER' (a remote worker); '' before it first started and for rows older than version 7.
ALTER TABLE runs ADD COLUMN placement_kind TEXT NOT NULL DEFAULT ''
  CHECK (placement_kind IN ('', 'THREAD', 'WORKER'));
ALTER TABLE runs ADD COLUMN placement_host TEXT NOT NULL DEFAULT '';  -- host name
ALTER TABLE runs ADD COLUMN placement_pid INTEGER NOT NULL DEFAULT 0;  -- process id there
-- The Slurm task a remote worker ran in (its SLURM_JOB_ID, SLURM_ARRAY_JOB_ID and
-- SLURM_ARRAY_TASK_ID); '' when it did not run under Slurm.
ALTER TABLE runs ADD COLUMN slurm_job_id TEXT NOT NULL DEFAULT '';
ALTER TABLE runs ADD COLUMN slurm_array_job_id TEXT NOT NULL DEFAULT '';
ALTER TABLE runs ADD COLUMN slurm_array_task_id TEXT NOT NULL DEFAULT '';
)sql";

// ---------------------------------------------------------------------------------------------
// Version 8: factors over any override field (issue 11 item 7).
// ---------------------------------------------------------------------------------------------
constexpr char kMigration8[] = R"sql(
-- The run's levels of its spec's factors (ExperimentSpec.factors): a JSON array of
-- {"path", "value", "number"} objects in the spec's factor order, written by the server
-- (server/spec/factors.h, FactorLevelsJson: equal levels give equal text, so the text is a cell
-- key). '[]' for runs without factors and for rows older than version 8, which had none.
ALTER TABLE runs ADD COLUMN factor_levels TEXT NOT NULL DEFAULT '[]'
  CHECK (CASE WHEN json_valid(factor_levels) THEN json_type(factor_levels) = 'array' ELSE 0 END);
)sql";

// ---------------------------------------------------------------------------------------------
// Version 9: one factor table per kind of task, keyed by run id (issue 11 item 1).
// ---------------------------------------------------------------------------------------------
constexpr char kMigration9[] = R"sql(
-- A run's built-in factors move out of runs into its kind's table (experiments.kind): until
-- version 8, SANET runs kept their robots in runs.group_size and their help density in
-- runs.density, with '' for policy, robot_kind and fidelity. Each run has exactly one row in the
-- table of its experiment's kind, written with the run (CreateExperiment). runs keeps what every
-- kind has (state, instance, seeds, factor_levels, execution). experiment_id is a copy of
-- runs.experiment_id: the prefix of each table's cell index, so that "the runs of a cell" stays
-- one range scan of an index.

-- Prey retrieval (Ch. 4-5): the columns and CHECKs are those of runs until version 8.
CREATE TABLE foraging_factors (
  run_id         INTEGER PRIMARY KEY REFERENCES runs (id) ON DELETE CASCADE,
  experiment_id  INTEGER NOT NULL,     -- = runs.experiment_id of run_id
  policy         TEXT    NOT NULL,     -- rest policy, e.g. 'VARIABLE_DELTA'
  robot_kind     TEXT    NOT NULL,     -- robot model, e.g. 'SBOT', 'MINDSBOT'
  fidelity       TEXT    NOT NULL,     -- physics, e.g. 'PLANAR', 'WHEELED'
  group_size     INTEGER NOT NULL      -- robots in the group
                 CHECK (group_size >= 1),
  density        REAL    NOT NULL      -- initial prey density D (prey per second)
                 CHECK (density >= 0),
  speed_factors  TEXT    NOT NULL DEFAULT '[]'  -- JSON array, one speed factor per robot;
                 CHECK (CASE WHEN json_valid(speed_factors)  -- [] = all 1 (Sec. 4.10)
                             THEN json_type(speed_factors) = 'array' ELSE 0 END)
) STRICT;
-- A cell (PlAtTime, GetPlDistribution): equality on the first five columns, fidelity narrows.
CREATE INDEX foraging_factors_by_cell
  ON foraging_factors (experiment_id, policy, robot_kind, group_size, density, fidelity);

-- SANETs (Ch. 6).
CREATE TABLE sanet_factors (
  run_id         INTEGER PRIMARY KEY REFERENCES runs (id) ON DELETE CASCADE,
  experiment_id  INTEGER NOT NULL,     -- = runs.experiment_id of run_id
  robots         INTEGER NOT NULL      -- robots in the network
                 CHECK (robots >= 1),
  help_density   REAL    NOT NULL      -- help requests per mote per second (1/s)
                 CHECK (help_density >= 0)
) STRICT;
-- A cell (GetTaskHistograms, GetTaskDistribution): equality on all three columns.
CREATE INDEX sanet_factors_by_cell ON sanet_factors (experiment_id, robots, help_density);

-- Move every run's factors.
INSERT INTO foraging_factors (run_id, experiment_id, policy, robot_kind, fidelity, group_size,
                              density, speed_factors)
  SELECT r.id, r.experiment_id, r.policy, r.robot_kind, r.fidelity, r.group_size, r.density,
         r.speed_factors
  FROM runs AS r JOIN experiments AS e ON e.id = r.experiment_id
  WHERE e.kind = 'foraging' ORDER BY r.id;
INSERT INTO sanet_factors (run_id, experiment_id, robots, help_density)
  SELECT r.id, r.experiment_id, r.group_size, r.density
  FROM runs AS r JOIN experiments AS e ON e.id = r.experiment_id
  WHERE e.kind = 'sanet' ORDER BY r.id;
-- A run of any other kind would lose its factors below: then the migration fails on this CHECK
-- and changes nothing (the file stays at version 8).
CREATE TEMP TABLE migration_9_check (
  runs_of_unknown_kind INTEGER NOT NULL CHECK (runs_of_unknown_kind = 0));
INSERT INTO migration_9_check
  SELECT count(*) FROM runs AS r
  WHERE NOT EXISTS (SELECT 1 FROM foraging_factors AS f WHERE f.run_id = r.id)
    AND NOT EXISTS (SELECT 1 FROM sanet_factors AS s WHERE s.run_id = r.id);
DROP TABLE migration_9_check;

-- The columns go (their CHECKs are column constraints, so DROP COLUMN may drop them once the
-- index that names them is gone).
DROP INDEX runs_by_cell;
ALTER TABLE runs DROP COLUMN policy;
ALTER TABLE runs DROP COLUMN robot_kind;
ALTER TABLE runs DROP COLUMN fidelity;
ALTER TABLE runs DROP COLUMN group_size;
ALTER TABLE runs DROP COLUMN density;
ALTER TABLE runs DROP COLUMN speed_factors;
)sql";

constexpr Migration kMigrations[] = {
    {1, kMigration1},
    {2, kMigration2},
    {3, kMigration3},
    {4, kMigration4},
    {5, kMigration5},
    {6, kMigration6},
    {7, kMigration7},
    {8, kMigration8},
    {9, kMigration9},
};

absl::StatusOr<int> UserVersion(sqlite3* db) {
  ASSIGN_OR_RETURN(Statement s, Statement::Prepare(db, "PRAGMA user_version"));
  ASSIGN_OR_RETURN(bool row, s.Step("read user_version"));
  if (!row) return absl::InternalError("PRAGMA user_version returned no row");
  return static_cast<int>(s.ColumnInt64(0));
}

}  // namespace

std::span<const Migration> SchemaMigrations() { return kMigrations; }

absl::Status ApplyMigrations(sqlite3* db, std::span<const Migration> migrations) {
  for (size_t i = 0; i < migrations.size(); ++i) {
    if (migrations[i].version != static_cast<int>(i) + 1) {
      return absl::InvalidArgumentError(
          Cat("migration at position ", i, " has version ", migrations[i].version));
    }
  }
  const int latest = static_cast<int>(migrations.size());
  for (;;) {
    // Read the version inside the write transaction: two processes migrating at once serialize
    // here and the second one sees the first one's work.
    ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(db, Transaction::Mode::kWrite));
    ASSIGN_OR_RETURN(const int current, UserVersion(db));
    if (current > latest) {
      return absl::FailedPreconditionError(
          Cat("database schema version ", current, " is newer than this binary's ", latest));
    }
    if (current == latest) return txn.Commit();
    const Migration& m = migrations[static_cast<size_t>(current)];
    absl::Status st = Exec(db, m.sql);
    if (!st.ok()) {
      return absl::Status(st.code(), Cat("migration ", m.version, ": ", st.message()));
    }
    RETURN_IF_ERROR(Exec(db, Cat("PRAGMA user_version = ", m.version)));
    RETURN_IF_ERROR(txn.Commit());
  }
}

}  // namespace dolsim::storage

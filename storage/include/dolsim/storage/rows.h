// Plain rows of the dolsim experiment store (schema: storage/migrations.cc, storage/README.md).
// Storage knows nothing of the engine, protobuf or gRPC: the server's adapter copies engine and
// spec values into these structs. Times named *_s are simulated seconds, *_at_ms wall-clock Unix
// milliseconds (UTC). 64-bit seeds are stored as INTEGER by a two's-complement int64 cast and read
// back bit-identical. Doubles read back bit-identical, except that -0.0 reads back as +0.0 (SQLite
// stores integral REALs as integers) and NaN, allowed only where a comment says so, is NULL.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace dolsim::storage {

// Lifecycle of an experiment and of each of its runs. Stored as the upper-case name.
enum class RunState : uint8_t { kQueued, kRunning, kSucceeded, kFailed, kCancelled };
std::string_view ToString(RunState state);  // "QUEUED", "RUNNING", ...
absl::StatusOr<RunState> ParseRunState(std::string_view text);
// SUCCEEDED, FAILED and CANCELLED: setting one stamps finished_at_ms.
bool IsTerminal(RunState state);

// Forager / undecided / loafer by final P_l (Sec. 4.9.2). Stored as "FORAGER", ...
enum class RobotClass : uint8_t { kForager, kUndecided, kLoafer };
std::string_view ToString(RobotClass c);
absl::StatusOr<RobotClass> ParseRobotClass(std::string_view text);

// An experiment to create. The caller owns the expansion into runs (see CreateExperiment).
struct NewExperiment {
  std::string name{};                       // free text, may be empty
  std::string kind = "foraging";            // the task: "foraging" or "sanet" (Ch. 6)
  std::string spec_json{};                  // canonical JSON of the spec; must be valid JSON
  uint64_t seed = 0;                        // master seed
  std::optional<std::string> request_id{};  // client idempotency key, unique when set
  std::string client{};                     // who submitted: the queue quota's key; may be empty
  std::string owner{};                      // the authenticated principal; '' without auth
};

struct ExperimentRow {
  int64_t id = 0;
  std::string name{};
  std::string kind{};
  std::string spec_json{};
  uint64_t seed = 0;
  std::optional<std::string> request_id{};
  RunState state = RunState::kQueued;
  int64_t created_at_ms = 0;
  std::optional<int64_t> finished_at_ms{};  // set when state became terminal
  std::string client{};                     // who submitted (version 4; '' before): the queue's owner
  std::string owner{};                      // the authenticated principal (version 6; '' before)
};

// Where a run executes or executed (schema version 7, issue 12): a worker thread of dolsimd
// ("THREAD") or a remote `dolsim worker` ("WORKER"), with its host, pid and, under Slurm, the
// task's job ids. kind "" = never started (or rows older than version 7).
struct Placement {
  std::string kind{};                 // "", "THREAD" or "WORKER"
  std::string host{};
  int64_t pid = 0;
  std::string slurm_job_id{};         // SLURM_JOB_ID of the worker's task; "" otherwise
  std::string slurm_array_job_id{};   // SLURM_ARRAY_JOB_ID
  std::string slurm_array_task_id{};  // SLURM_ARRAY_TASK_ID
  bool operator==(const Placement&) const = default;
};

// One run of an experiment: one point of the factorial design times one instance.
// CreateExperiment reads the factor fields and run_index and fills id, experiment_id and state.
// The factors are stored in the table of the experiment's kind (schema version 9:
// foraging_factors, sanet_factors). This row has one set of factor fields for both kinds: a
// SANET run (experiments.kind 'sanet') gives its robots in group_size and its help density
// (1/s per mote) in density, stored as sanet_factors.robots and help_density; it reads back with
// policy, robot_kind and fidelity '' and speed_factors empty.
struct RunRow {
  int64_t id = 0;
  int64_t experiment_id = 0;
  int32_t run_index = 0;                    // 0..n-1 within the experiment, unique
  RunState state = RunState::kQueued;
  // Factors.
  std::string policy{};                     // rest policy, e.g. "VARIABLE_DELTA"
  std::string robot_kind{};                 // robot model, e.g. "SBOT" (`robot` is an index)
  std::string fidelity{};                   // physics, e.g. "PLANAR"
  int32_t group_size = 0;                   // robots in the group, >= 1
  double density = 0;                       // initial prey density D (1/s), >= 0
  int32_t instance = 0;                     // prey-schedule instance k, >= 0
  std::vector<double> speed_factors{};      // one per robot, empty = all 1; stored as a JSON array
  uint64_t run_seed = 0;                    // robots' decisions and noise
  uint64_t instance_seed = 0;               // the prey schedule
  // Execution.
  std::optional<int64_t> started_at_ms{};   // last time the run became RUNNING
  std::optional<int64_t> finished_at_ms{};  // set when state became terminal
  std::optional<double> wall_seconds{};     // wall-clock time of the simulation (StoreRunOutput)
  std::string error{};                      // why the run FAILED; empty = none
  // Simulated seconds reached: set when the output is stored, and for a run cancelled while it
  // ran (SetRunSimulatedS); unset for runs that never ran or rows older than schema version 3.
  std::optional<double> simulated_s{};
  // Version 7: the remote lease that holds (RUNNING) or finished it; "" for in-process runs.
  std::string lease_id{};
  Placement placement{};
  // Version 8: the run's levels of its spec's factors, as the server wrote them (a JSON array;
  // "[]" without factors and for rows older than version 8). Compared as text.
  std::string factor_levels = "[]";
};

// Per-robot outcome of a finished run.
struct RobotResultRow {
  int32_t robot = 0;             // robot index in the group, 0..group_size-1
  double speed_factor = 1.0;     // multiplier of the maximum speed (Sec. 4.10)
  int32_t retrieved = 0;         // successes (Deposit -> Rest)
  int32_t failures = 0;          // Search -> GiveUp
  double duty_time_s = 0;        // time not resting
  double final_pl = 0;           // P_l at the end (1/s)
  double final_mean_rest_s = 0;  // 1 / P_l, or T_l for time-based rules (Sec. 5.7)
  RobotClass final_class = RobotClass::kUndecided;
};

// Group outcome of a finished run, with its robots ordered by robot.
struct RunResultRow {
  int64_t run_id = 0;            // filled on read; ignored by StoreRunOutput
  int32_t prey_appeared = 0;
  int32_t prey_retrieved = 0;
  double group_duty_time_s = 0;  // sum over robots of time not resting (Sec. 4.8)
  double efficiency = 0;         // nu = retrieved / group duty time (Eq. 4.4)
  double simulated_s = 0;        // simulated time reached
  std::vector<RobotResultRow> robots{};
};

// A change point of one robot's P_l: the value holds from t_s until the robot's next change.
struct PlChangeRow {
  int32_t robot = 0;
  double t_s = 0;
  int64_t seq = 0;  // position in RunOutput::pl_changes, set by StoreRunOutput; orders equal t_s
  double pl = 0;    // probability to leave the nest per second (1/s)
  double tl_s = 0;  // rest time T_l of time-based rules; NaN when not applicable (stored as NULL)
};

// A change of a robot's controller state. States are the engine's RobotState values:
// 0 REST, 1 SEARCH, 2 RETRIEVE, 3 DEPOSIT, 4 GIVE_UP.
struct TransitionRow {
  int32_t robot = 0;
  int64_t seq = 0;  // position in RunOutput::transitions, set by StoreRunOutput
  double t_s = 0;
  int32_t from_state = 0;
  int32_t to_state = 0;
};

// Everything one finished run produced.
struct RunOutput {
  RunResultRow result{};                     // with result.robots
  std::vector<PlChangeRow> pl_changes{};     // in emission order (that order becomes seq)
  std::vector<TransitionRow> transitions{};  // in emission order
  double wall_seconds = 0;                   // wall-clock duration of the simulation
};

// ---- SANET (Ch. 6) ----

// The outcome of a finished SANET run.
struct SanetResultRow {
  int64_t run_id = 0;             // filled on read; ignored by StoreSanetRunOutput
  int32_t motes = 0;
  int32_t robots = 0;
  double simulated_s = 0;         // simulated time reached
  int64_t events = 0;             // kernel events processed
  std::string entropy_method{};   // 'SINGLE_LINKAGE' or 'BALCH_CU': the method of the bounds
  double lower_bound = 0;         // S at t = 0 with uniform task probabilities (Sec. 6.9)
  double upper_bound_estimate = 0;
  double final_entropy = 0;
  double delivery_ratio = 0;      // data delivered to base / originated
  int32_t help_raised = 0;
  int32_t help_served = 0;
  double help_served_ratio = 0;   // served / raised; 0 if none raised
  double median_time_to_serve_s = 0;  // NaN if none served (stored as NULL)
};

// Counters of one packet type over a run (the engine's PacketCounters).
struct PacketCounterRow {
  std::string type{};  // e.g. 'TEMPERATURE'; unique within a run
  int64_t originated = 0;
  int64_t transmissions = 0;
  int64_t delivered_to_base = 0;
  int64_t filtered = 0;
  int64_t route_failures = 0;
  int64_t mac_drops = 0;
  int64_t collisions = 0;
};

// One help request raised by a mote.
struct HelpRow {
  int32_t mote = 0;
  double raised_s = 0;
  double served_s = 0;  // NaN if no robot arrived (stored as NULL)
  int32_t robot = -1;   // agent id of the robot that served it, -1 if none
};

// One sample of the hierarchic social entropy, by both clustering methods.
struct EntropyRow {
  double t_s = 0;
  double single_linkage = 0;
  double balch_cu = 0;
};

inline constexpr int kSanetTasks = 4;  // T1 temperature, T2 sound, T3 video, T4 help

// One agent's task probabilities and position at a snapshot time. kind: 0 mote, 1 robot.
struct TaskSnapshotRow {
  double t_s = 0;
  int32_t agent = 0;
  int32_t kind = 0;
  double x_m = 0;
  double y_m = 0;
  std::array<double, kSanetTasks> p{};
};

// Everything one finished SANET run produced.
struct SanetRunOutput {
  SanetResultRow result{};
  std::vector<PacketCounterRow> packets{};
  std::vector<HelpRow> help{};             // in emission order (that order becomes seq)
  std::vector<EntropyRow> entropy{};       // t_s unique
  std::vector<TaskSnapshotRow> snapshots{};  // (t_s, agent) unique
  double wall_seconds = 0;
};

// The stored result of a SANET run with its counters and help records.
struct SanetRunResultRow {
  SanetResultRow result{};
  std::vector<PacketCounterRow> packets{};  // in type order as stored (by insertion)
  std::vector<HelpRow> help{};              // in seq order
};

// A read of one run's snapshots, ordered by (t_s, agent), keyset-paged.
struct SnapshotKey {
  double t_s = 0;
  int32_t agent = 0;
};
inline SnapshotKey KeyOf(const TaskSnapshotRow& row) { return {row.t_s, row.agent}; }
struct SnapshotQuery {
  int64_t run_id = 0;
  std::optional<int32_t> agent{};
  double from_s = -std::numeric_limits<double>::infinity();
  double to_s = std::numeric_limits<double>::infinity();
  std::optional<SnapshotKey> after{};
  int limit = -1;
};

// Histograms of task probabilities over the snapshots of one SANET cell (GetTaskHistograms).
struct TaskHistogramQuery {
  int64_t experiment_id = 0;
  int32_t robots = 0;
  double help_density = 0;       // compared exactly: the stored value
  std::optional<int32_t> kind{};  // 0 motes, 1 robots; unset: every agent
  double time_bin_s = 0;         // > 0
  int32_t time_bins = 0;         // >= 1; t_s beyond the last bin counts in the last bin
  double value_min = 0;          // < value_max
  double value_max = 1;
  int32_t value_bins = 0;        // >= 1; values outside the range go to the first / last bin
  std::optional<std::string> factor_levels{};  // unset: any; else RunRow::factor_levels
};
struct TaskHistograms {
  // counts[task][time_bin * value_bins + value_bin]
  std::array<std::vector<int32_t>, kSanetTasks> counts{};
  int32_t runs = 0;  // runs of the cell with at least one snapshot
};

// Key of a change point, for keyset pagination of GetPlChanges.
struct PlKey {
  int32_t robot = 0;
  double t_s = 0;
  int64_t seq = 0;
};
inline PlKey KeyOf(const PlChangeRow& row) { return {row.robot, row.t_s, row.seq}; }

// A read of one run's change points, ordered by (robot, t_s, seq).
struct PlQuery {
  int64_t run_id = 0;
  std::optional<int32_t> robot{};           // unset: every robot
  double from_s = -std::numeric_limits<double>::infinity();  // window [from_s, to_s] on t_s
  double to_s = std::numeric_limits<double>::infinity();
  int limit = -1;                           // at most this many rows; < 0: no limit
  std::optional<PlKey> after{};             // only rows after this key (KeyOf the last row read)
};

// P_l of one robot at a grid time t_s: the last change at or before t_s.
struct PlSample {
  int32_t robot = 0;
  double t_s = 0;        // grid time, from_s + i * step_s
  double changed_s = 0;  // time of the change point that holds at t_s
  double pl = 0;
  double tl_s = 0;       // NaN when not applicable
  int64_t index = 0;     // i of the grid point: t_s = from_s + i * step_s
};

// Key of a grid point, for keyset pagination of ResamplePlPage.
struct PlGridKey {
  int32_t robot = 0;
  int64_t index = 0;  // PlSample::index
};
inline PlGridKey KeyOf(const PlSample& sample) { return {sample.robot, sample.index}; }

// A page of a resampled trace: the grid of ResamplePl (t_i = from_s + i * step_s <= to_s), the
// points after `after` in (robot, i) order, at most `limit` of them.
struct ResampleQuery {
  int64_t run_id = 0;
  std::optional<int32_t> robot{};  // unset: every robot
  double from_s = 0;
  double to_s = 0;
  double step_s = 0;               // > 0
  std::optional<PlGridKey> after{};  // only points after this key (KeyOf the last point read)
  int limit = -1;                  // < 0: no limit
};

// A factor cell of one experiment (the runs that differ only by instance).
struct CellKey {
  std::string policy{};
  std::string robot_kind{};
  int32_t group_size = 0;
  double density = 0;                                  // compared exactly: the stored value
  std::optional<std::string> fidelity{};               // unset: any
  std::optional<std::vector<double>> speed_factors{};  // unset: any (Sec. 4.10)
  std::optional<std::string> factor_levels{};          // unset: any; else RunRow::factor_levels
};

// P_l of one robot of one run of a cell at a time t.
struct CellSample {
  int64_t run_id = 0;
  int32_t run_index = 0;
  int32_t instance = 0;
  int32_t robot = 0;
  double changed_s = 0;  // time of the change point that holds at t
  double pl = 0;
  double tl_s = 0;       // NaN when not applicable
};

// What ClaimQueuedRuns took from the queue.
// How ClaimQueuedRuns marks what it claims (version 7): the placement, and for remote workers a
// lease id per run (lease_id(run_id); null function = no lease, an in-process claim).
struct ClaimAs {
  Placement placement{};
  std::function<std::string(int64_t run_id)> lease_id{};
};

// The RUNNING runs of one experiment on one placement (ListRunningPlacements).
struct PlacementCount {
  Placement placement{};
  int64_t runs = 0;
};

struct ClaimedRuns {
  std::vector<RunRow> runs{};                   // now RUNNING, in queue order
  std::vector<int64_t> started_experiments{};   // experiments that went QUEUED -> RUNNING
};

// Runs of an experiment by state.
struct RunCounts {
  int64_t queued = 0;
  int64_t running = 0;
  int64_t succeeded = 0;
  int64_t failed = 0;
  int64_t cancelled = 0;
  int64_t total() const { return queued + running + succeeded + failed + cancelled; }
};

// An experiment's runs and the sum of their group sizes (robots; a SANET run's robots), all of
// them and those that have ended (SUCCEEDED, FAILED, CANCELLED): the work of an ETA.
struct RunRobotSums {
  int64_t runs = 0;
  int64_t robots = 0;
  int64_t ended_runs = 0;
  int64_t ended_robots = 0;
};

}  // namespace dolsim::storage

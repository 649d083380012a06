#include "dolsim/storage/database.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <system_error>
#include <utility>

#include "storage/database_test_peer.h"
#include "storage/migrations.h"
#include "storage/sqlite_statement.h"
#include "storage/status_util.h"

namespace dolsim::storage {
namespace {

constexpr int64_t kMaxGridPoints = 10'000'000;

int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

int64_t SqlLimit(int limit) { return limit < 0 ? -1 : limit; }  // LIMIT -1: no limit

std::string_view Trim(std::string_view s) {
  const auto space = [](char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; };
  while (!s.empty() && space(s.front())) s.remove_prefix(1);
  while (!s.empty() && space(s.back())) s.remove_suffix(1);
  return s;
}

// Speed factors as a JSON array of shortest round-trip numbers: "[1,0.5,1.25]".
absl::StatusOr<std::string> FormatSpeedFactors(const std::vector<double>& factors) {
  std::string out = "[";
  char buf[32];
  for (size_t i = 0; i < factors.size(); ++i) {
    if (!std::isfinite(factors[i])) {
      return absl::InvalidArgumentError(Cat("speed factor ", i, " is not finite"));
    }
    const auto [end, ec] = std::to_chars(buf, buf + sizeof(buf), factors[i]);
    if (ec != std::errc()) return absl::InternalError("to_chars failed");
    if (i > 0) out += ',';
    out.append(buf, end);
  }
  out += ']';
  return out;
}

absl::StatusOr<std::vector<double>> ParseSpeedFactors(std::string_view json) {
  std::vector<double> out;
  std::string_view s = Trim(json);
  if (s.size() < 2 || s.front() != '[' || s.back() != ']') {
    return absl::DataLossError(Cat("speed_factors is not a JSON array: ", json));
  }
  s = Trim(s.substr(1, s.size() - 2));
  while (!s.empty()) {
    const size_t comma = s.find(',');
    const std::string_view item = Trim(s.substr(0, comma));
    double v = 0;
    const auto [end, ec] = std::from_chars(item.data(), item.data() + item.size(), v);
    if (ec != std::errc() || end != item.data() + item.size()) {
      return absl::DataLossError(Cat("speed_factors has a bad number: ", json));
    }
    out.push_back(v);
    if (comma == std::string_view::npos) break;
    s = s.substr(comma + 1);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// SQL. Column lists of the row readers below must match the SELECTs that use them.
// ---------------------------------------------------------------------------------------------

#define DOLSIM_EXPERIMENT_COLUMNS \
  "id, name, kind, spec_json, seed, request_id, state, created_at_ms, finished_at_ms, client, " \
  "owner"
// A run with its kind's factors (version 9: foraging_factors or sanet_factors, one row of one
// of them per run; two rowid lookups). RunRow keeps one set of factor fields for both kinds: a
// SANET run reads its robots as group_size and its help density as density, with '' for policy,
// robot_kind and fidelity and [] for speed_factors (storage/rows.h). The WHERE clauses that use
// it name runs' columns as r.*.
#define DOLSIM_RUN_COLUMNS                                                                    \
  "r.id, r.experiment_id, r.run_index, r.state, coalesce(f.policy, ''), "                    \
  "coalesce(f.robot_kind, ''), coalesce(f.fidelity, ''), coalesce(f.group_size, s.robots), "  \
  "coalesce(f.density, s.help_density), r.instance, coalesce(f.speed_factors, '[]'), "       \
  "r.run_seed, r.instance_seed, r.started_at_ms, r.finished_at_ms, r.wall_seconds, r.error, " \
  "r.simulated_s, r.lease_id, r.placement_kind, r.placement_host, r.placement_pid, "         \
  "r.slurm_job_id, r.slurm_array_job_id, r.slurm_array_task_id, r.factor_levels "            \
  "FROM runs AS r LEFT JOIN foraging_factors AS f ON f.run_id = r.id "                       \
  "LEFT JOIN sanet_factors AS s ON s.run_id = r.id"

constexpr char kInsertExperimentSql[] =
    "INSERT INTO experiments (name, kind, spec_json, seed, request_id, state, created_at_ms) "
    "VALUES (?1, ?2, ?3, ?4, ?5, 'QUEUED', ?6)";
// Separate from the insert (only when set): the columns' defaults are the values when unset.
constexpr char kSetExperimentClientSql[] = "UPDATE experiments SET client = ?2 WHERE id = ?1";
constexpr char kSetExperimentOwnerSql[] = "UPDATE experiments SET owner = ?2 WHERE id = ?1";
// Likewise for runs with factor levels (version 8).
constexpr char kSetRunFactorLevelsSql[] = "UPDATE runs SET factor_levels = ?2 WHERE id = ?1";
constexpr char kInsertRunSql[] =
    "INSERT INTO runs (experiment_id, run_index, state, instance, run_seed, instance_seed) "
    "VALUES (?1, ?2, 'QUEUED', ?3, ?4, ?5)";
// A run's factors, in the table of its experiment's kind (version 9), in the same transaction.
constexpr char kInsertForagingFactorsSql[] =
    "INSERT INTO foraging_factors (run_id, experiment_id, policy, robot_kind, fidelity, "
    "group_size, density, speed_factors) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)";
constexpr char kInsertSanetFactorsSql[] =
    "INSERT INTO sanet_factors (run_id, experiment_id, robots, help_density) "
    "VALUES (?1, ?2, ?3, ?4)";
constexpr char kRunExistsSql[] = "SELECT 1 FROM runs WHERE id = ?1";
constexpr char kExperimentExistsSql[] = "SELECT 1 FROM experiments WHERE id = ?1";
constexpr char kDeletePlSql[] = "DELETE FROM pl_changes WHERE run_id = ?1";
constexpr char kDeleteTransitionsSql[] = "DELETE FROM state_transitions WHERE run_id = ?1";
constexpr char kDeleteRobotResultsSql[] = "DELETE FROM robot_results WHERE run_id = ?1";
constexpr char kDeleteRunResultSql[] = "DELETE FROM run_results WHERE run_id = ?1";
constexpr char kInsertRunResultSql[] =
    "INSERT INTO run_results (run_id, prey_appeared, prey_retrieved, group_duty_time_s, "
    "efficiency, simulated_s) VALUES (?1, ?2, ?3, ?4, ?5, ?6)";
constexpr char kInsertRobotResultSql[] =
    "INSERT INTO robot_results (run_id, robot, speed_factor, retrieved, failures, duty_time_s, "
    "final_pl, final_mean_rest_s, final_class) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)";
constexpr char kInsertPlSql[] =
    "INSERT INTO pl_changes (run_id, robot, t_s, seq, pl, tl_s) VALUES (?1, ?2, ?3, ?4, ?5, ?6)";
constexpr char kInsertTransitionSql[] =
    "INSERT INTO state_transitions (run_id, robot, seq, t_s, from_state, to_state) "
    "VALUES (?1, ?2, ?3, ?4, ?5, ?6)";
constexpr char kMarkSucceededSql[] =
    "UPDATE runs SET state = 'SUCCEEDED', wall_seconds = ?2, finished_at_ms = ?3, error = NULL, "
    "simulated_s = ?4 WHERE id = ?1";
constexpr char kSetRunSimulatedSql[] = "UPDATE runs SET simulated_s = ?2 WHERE id = ?1";
// SANET output (schema version 3).
constexpr char kDeleteSanetResultSql[] = "DELETE FROM sanet_run_results WHERE run_id = ?1";
constexpr char kDeleteSanetPacketsSql[] = "DELETE FROM sanet_packets WHERE run_id = ?1";
constexpr char kDeleteSanetHelpSql[] = "DELETE FROM sanet_help WHERE run_id = ?1";
constexpr char kDeleteSanetEntropySql[] = "DELETE FROM sanet_entropy WHERE run_id = ?1";
constexpr char kDeleteSanetSnapshotsSql[] = "DELETE FROM sanet_task_snapshots WHERE run_id = ?1";
constexpr char kInsertSanetResultSql[] =
    "INSERT INTO sanet_run_results (run_id, motes, robots, simulated_s, events, entropy_method, "
    "lower_bound, upper_bound_estimate, final_entropy, delivery_ratio, help_raised, help_served, "
    "help_served_ratio, median_time_to_serve_s) "
    "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)";
constexpr char kInsertSanetPacketsSql[] =
    "INSERT INTO sanet_packets (run_id, packet_type, originated, transmissions, "
    "delivered_to_base, filtered, route_failures, mac_drops, collisions) "
    "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)";
constexpr char kInsertSanetHelpSql[] =
    "INSERT INTO sanet_help (run_id, seq, mote, raised_s, served_s, robot) "
    "VALUES (?1, ?2, ?3, ?4, ?5, ?6)";
constexpr char kInsertSanetEntropySql[] =
    "INSERT INTO sanet_entropy (run_id, t_s, single_linkage, balch_cu) VALUES (?1, ?2, ?3, ?4)";
constexpr char kInsertSanetSnapshotSql[] =
    "INSERT INTO sanet_task_snapshots (run_id, t_s, agent, kind, x_m, y_m, p1, p2, p3, p4) "
    "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)";
constexpr char kGetSanetResultSql[] =
    "SELECT motes, robots, simulated_s, events, entropy_method, lower_bound, "
    "upper_bound_estimate, final_entropy, delivery_ratio, help_raised, help_served, "
    "help_served_ratio, median_time_to_serve_s FROM sanet_run_results WHERE run_id = ?1";
constexpr char kGetSanetPacketsSql[] =
    "SELECT packet_type, originated, transmissions, delivered_to_base, filtered, route_failures, "
    "mac_drops, collisions FROM sanet_packets WHERE run_id = ?1 ORDER BY packet_type";
constexpr char kGetSanetHelpSql[] =
    "SELECT mote, raised_s, served_s, robot FROM sanet_help WHERE run_id = ?1 ORDER BY seq";
constexpr char kGetEntropySql[] =
    "SELECT t_s, single_linkage, balch_cu FROM sanet_entropy "
    "WHERE run_id = ?1 AND t_s >= ?2 AND t_s <= ?3 ORDER BY t_s";
// One run's snapshots after the key (?4, ?5) up to ?3, optionally one agent (?6): one range scan
// of the primary key in key order.
constexpr char kGetSnapshotsSql[] =
    "SELECT t_s, agent, kind, x_m, y_m, p1, p2, p3, p4 FROM sanet_task_snapshots "
    "WHERE run_id = ?1 AND t_s >= ?2 AND t_s <= ?3 AND (t_s, agent) > (?4, ?5) "
    "AND (?6 IS NULL OR agent = ?6) ORDER BY t_s, agent LIMIT ?7";
// The histograms of a SANET cell: its runs (sanet_factors_by_cell, then each run's row by rowid
// for its levels), a range scan of each run's snapshots, each snapshot once per task, counted per
// (task, time bin, value bin). ?4 time bin width, ?5 time bins, ?6 value min, ?7 value bin
// width, ?8 value bins, ?9 kind, ?10 factor levels (NULL: any).
// CAST truncates toward zero; values below the range give a bin <= 0, clamped to 0.
constexpr char kTaskHistogramSql[] =
    "WITH cell(run_id) AS ("
    "  SELECT s.run_id FROM sanet_factors AS s CROSS JOIN runs AS r "
    "  WHERE s.experiment_id = ?1 AND s.robots = ?2 AND s.help_density = ?3 AND r.id = s.run_id "
    "    AND (?10 IS NULL OR r.factor_levels = ?10)), "
    "tasks(task) AS (VALUES (0), (1), (2), (3)) "
    "SELECT tasks.task, "
    "  min(?5 - 1, CAST(s.t_s / ?4 AS INTEGER)) AS tb, "
    "  max(0, min(?8 - 1, CAST(((CASE tasks.task WHEN 0 THEN s.p1 WHEN 1 THEN s.p2 "
    "    WHEN 2 THEN s.p3 ELSE s.p4 END) - ?6) / ?7 AS INTEGER))) AS vb, "
    "  count(*) "
    "FROM cell CROSS JOIN sanet_task_snapshots AS s CROSS JOIN tasks "
    "WHERE s.run_id = cell.run_id AND (?9 IS NULL OR s.kind = ?9) "
    "GROUP BY tasks.task, tb, vb";
constexpr char kTaskHistogramRunsSql[] =
    "SELECT count(*) FROM sanet_factors AS c CROSS JOIN runs AS r "
    "WHERE c.experiment_id = ?1 AND c.robots = ?2 AND c.help_density = ?3 AND r.id = c.run_id "
    "AND (?5 IS NULL OR r.factor_levels = ?5) AND EXISTS ("
    "  SELECT 1 FROM sanet_task_snapshots AS s WHERE s.run_id = r.id "
    "  AND (?4 IS NULL OR s.kind = ?4))";
constexpr char kSetRunStateSql[] =
    "UPDATE runs SET state = ?2, "
    "started_at_ms = CASE WHEN ?2 = 'RUNNING' THEN ?3 ELSE started_at_ms END, "
    "finished_at_ms = CASE WHEN ?4 THEN ?3 ELSE NULL END, "
    "error = ?5 WHERE id = ?1";
constexpr char kSetExperimentStateSql[] =
    "UPDATE experiments SET state = ?2, finished_at_ms = CASE WHEN ?4 THEN ?3 ELSE NULL END "
    "WHERE id = ?1";
constexpr char kGetExperimentSql[] =
    "SELECT " DOLSIM_EXPERIMENT_COLUMNS " FROM experiments WHERE id = ?1";
constexpr char kFindByRequestIdSql[] =
    "SELECT " DOLSIM_EXPERIMENT_COLUMNS " FROM experiments WHERE request_id = ?1";
constexpr char kListExperimentsSql[] =
    "SELECT " DOLSIM_EXPERIMENT_COLUMNS " FROM experiments WHERE id > ?1 ORDER BY id LIMIT ?2";
constexpr char kListRunsSql[] =
    "SELECT " DOLSIM_RUN_COLUMNS " WHERE r.experiment_id = ?1 AND r.run_index > ?2 "
    "ORDER BY r.run_index LIMIT ?3";
constexpr char kGetRunSql[] = "SELECT " DOLSIM_RUN_COLUMNS " WHERE r.id = ?1";
constexpr char kCountRunsSql[] =
    "SELECT state, count(*) FROM runs WHERE experiment_id = ?1 GROUP BY state";
// A run's robots: its group size, or a SANET run's robots (version 9: its kind's table).
constexpr char kSumRunRobotsSql[] =
    "SELECT count(*), coalesce(sum(coalesce(f.group_size, s.robots)), 0), "
    "count(*) FILTER (WHERE r.state IN ('SUCCEEDED', 'FAILED', 'CANCELLED')), "
    "coalesce(sum(coalesce(f.group_size, s.robots)) "
    "  FILTER (WHERE r.state IN ('SUCCEEDED', 'FAILED', 'CANCELLED')), 0) "
    "FROM runs AS r LEFT JOIN foraging_factors AS f ON f.run_id = r.id "
    "LEFT JOIN sanet_factors AS s ON s.run_id = r.id WHERE r.experiment_id = ?1";
constexpr char kGetRunResultSql[] =
    "SELECT prey_appeared, prey_retrieved, group_duty_time_s, efficiency, simulated_s "
    "FROM run_results WHERE run_id = ?1";
constexpr char kGetRobotResultsSql[] =
    "SELECT robot, speed_factor, retrieved, failures, duty_time_s, final_pl, final_mean_rest_s, "
    "final_class FROM robot_results WHERE run_id = ?1 ORDER BY robot";
// The smallest robot index above ?2 with change points: one seek (loose index scan).
constexpr char kPlNextRobotSql[] =
    "SELECT min(robot) FROM pl_changes WHERE run_id = ?1 AND robot > ?2";
// One robot's change points after the key (?3, ?4) and up to ?5: one range scan in key order.
// The window's lower bound is folded into the row-value bound, so the scan starts at the cursor.
constexpr char kPlRangeSql[] =
    "SELECT t_s, seq, pl, tl_s FROM pl_changes "
    "WHERE run_id = ?1 AND robot = ?2 AND (t_s, seq) > (?3, ?4) AND t_s <= ?5 "
    "ORDER BY t_s, seq LIMIT ?6";
// One robot's value on the grid t_i = ?2 + i * ?3, i < ?4: for each t_i, one seek for the last
// change point at or before it, then a lookup of that row by its full key. The rows come out in
// grid order (CROSS JOIN fixes the loop order); ResamplePl checks that and sorts if not.
constexpr char kResampleSql[] =
    "WITH RECURSIVE grid(i, t) AS ("
    "  SELECT 0, ?2 UNION ALL SELECT i + 1, ?2 + (i + 1) * ?3 FROM grid WHERE i + 1 < ?4) "
    "SELECT g.t, c.t_s, c.pl, c.tl_s, g.i FROM grid AS g CROSS JOIN pl_changes AS c "
    "WHERE c.run_id = ?1 AND c.robot = ?5 AND (c.t_s, c.seq) = ("
    "  SELECT p.t_s, p.seq FROM pl_changes AS p "
    "  WHERE p.run_id = ?1 AND p.robot = ?5 AND p.t_s <= g.t "
    "  ORDER BY p.t_s DESC, p.seq DESC LIMIT 1)";
// A cell's runs (index foraging_factors_by_cell, then each run's row by rowid), the robots of
// each run (loose index scan of pl_changes), and for each robot the last change point at or
// before ?8 (one seek).
constexpr char kPlAtTimeSql[] =
    "WITH RECURSIVE "
    "cell(run_id, run_index, instance) AS ("
    "  SELECT r.id, r.run_index, r.instance FROM foraging_factors AS f CROSS JOIN runs AS r "
    "  WHERE f.experiment_id = ?1 AND f.policy = ?2 AND f.robot_kind = ?3 AND f.group_size = ?4 "
    "    AND f.density = ?5 AND (?6 IS NULL OR f.fidelity = ?6) "
    "    AND (?7 IS NULL OR f.speed_factors = ?7) AND r.id = f.run_id "
    "    AND (?9 IS NULL OR r.factor_levels = ?9)), "
    "rr(run_id, run_index, instance, robot) AS ("
    "  SELECT run_id, run_index, instance, "
    "    (SELECT min(p.robot) FROM pl_changes AS p WHERE p.run_id = cell.run_id) FROM cell "
    "  UNION ALL "
    "  SELECT run_id, run_index, instance, "
    "    (SELECT min(p.robot) FROM pl_changes AS p "
    "     WHERE p.run_id = rr.run_id AND p.robot > rr.robot) "
    "  FROM rr WHERE rr.robot IS NOT NULL) "
    "SELECT rr.run_id, rr.run_index, rr.instance, rr.robot, c.t_s, c.pl, c.tl_s "
    "FROM rr CROSS JOIN pl_changes AS c "
    "WHERE rr.robot IS NOT NULL AND c.run_id = rr.run_id AND c.robot = rr.robot "
    "  AND (c.t_s, c.seq) = ("
    "    SELECT p.t_s, p.seq FROM pl_changes AS p "
    "    WHERE p.run_id = rr.run_id AND p.robot = rr.robot AND p.t_s <= ?8 "
    "    ORDER BY p.t_s DESC, p.seq DESC LIMIT 1) "
    "ORDER BY rr.run_index, rr.robot";
constexpr char kTransitionsAllSql[] =
    "SELECT robot, seq, t_s, from_state, to_state FROM state_transitions WHERE run_id = ?1 "
    "ORDER BY robot, seq";
constexpr char kTransitionsOneSql[] =
    "SELECT robot, seq, t_s, from_state, to_state FROM state_transitions "
    "WHERE run_id = ?1 AND robot = ?2 ORDER BY seq";

// ResampleSql from grid index ?6 on, at most ?7 rows. Grid times are computed by the same
// expressions (?2 + i * ?3), so they are bit-identical to ResamplePl's.
constexpr char kResamplePageSql[] =
    "WITH RECURSIVE grid(i, t) AS ("
    "  SELECT ?6, ?2 + ?6 * ?3 WHERE ?6 < ?4 "
    "  UNION ALL SELECT i + 1, ?2 + (i + 1) * ?3 FROM grid WHERE i + 1 < ?4) "
    "SELECT g.i, g.t, c.t_s, c.pl, c.tl_s FROM grid AS g CROSS JOIN pl_changes AS c "
    "WHERE c.run_id = ?1 AND c.robot = ?5 AND (c.t_s, c.seq) = ("
    "  SELECT p.t_s, p.seq FROM pl_changes AS p "
    "  WHERE p.run_id = ?1 AND p.robot = ?5 AND p.t_s <= g.t "
    "  ORDER BY p.t_s DESC, p.seq DESC LIMIT 1) "
    "LIMIT ?7";
// The job queue, served fairly (schema version 5; an experiment's owner is its client, version
// 4). The experiment to claim from next:
//   owners: the owners of unfinished experiments, by a loose index scan of experiments_active;
//   cand:   per owner, its unfinished experiment with a queued run whose latest claim is oldest
//           (never claimed first, then the smallest id): a scan of experiments_active in order
//           that stops at the first with a queued run (one seek each; only experiments whose
//           runs are all in flight are skipped);
//   then the owner whose latest claim over all its experiments is oldest (experiments_by_owner,
//   one seek; never claimed first), ties by the candidate's id.
constexpr char kNextClaimSql[] =
    "WITH RECURSIVE owners(owner) AS ("
    "  SELECT min(client) FROM experiments INDEXED BY experiments_active "
    "  WHERE state IN ('QUEUED', 'RUNNING') "
    "  UNION ALL "
    "  SELECT (SELECT min(e.client) FROM experiments AS e INDEXED BY experiments_active "
    "          WHERE e.state IN ('QUEUED', 'RUNNING') AND e.client > owners.owner) "
    "  FROM owners WHERE owners.owner IS NOT NULL), "
    "cand(owner, id) AS ("
    "  SELECT o.owner, (SELECT e.id FROM experiments AS e INDEXED BY experiments_active "
    "    WHERE e.state IN ('QUEUED', 'RUNNING') AND e.client = o.owner AND EXISTS ("
    "      SELECT 1 FROM runs AS r WHERE r.experiment_id = e.id AND r.state = 'QUEUED') "
    "    ORDER BY e.last_claim_seq, e.id LIMIT 1) "
    "  FROM owners AS o WHERE o.owner IS NOT NULL) "
    "SELECT c.id FROM cand AS c WHERE c.id IS NOT NULL "
    "ORDER BY (SELECT coalesce(max(x.last_claim_seq), -1) FROM experiments AS x "
    "          INDEXED BY experiments_by_owner WHERE x.client = c.owner), c.id "
    "LIMIT 1";
// The latest claim of all (experiments_by_claim: one seek); new claims go after it.
constexpr char kLastClaimSeqSql[] =
    "SELECT coalesce(max(last_claim_seq), 0) FROM experiments";
// The head of one experiment's queue: one seek of the partial index runs_queued.
constexpr char kQueueHeadSql[] =
    "SELECT " DOLSIM_RUN_COLUMNS " WHERE r.experiment_id = ?1 AND r.state = 'QUEUED' "
    "ORDER BY r.run_index LIMIT 1";
// Queue positions (RunsAheadInQueue): the unfinished experiments with a queued run, each with
// its owner and latest claim; an owner's latest claim over all its experiments (the order of
// owners, as in kNextClaimSql); an experiment's queued runs, counted up to a limit.
constexpr char kQueuedExperimentsSql[] =
    "SELECT e.id, e.client, e.last_claim_seq FROM experiments AS e INDEXED BY experiments_active "
    "WHERE e.state IN ('QUEUED', 'RUNNING') AND EXISTS ("
    "  SELECT 1 FROM runs AS r WHERE r.experiment_id = e.id AND r.state = 'QUEUED')";
constexpr char kOwnerLastClaimSql[] =
    "SELECT max(last_claim_seq) FROM experiments INDEXED BY experiments_by_owner "
    "WHERE client = ?1";
constexpr char kQueuedRunsUpToSql[] =
    "SELECT count(*) FROM (SELECT 1 FROM runs WHERE experiment_id = ?1 AND state = 'QUEUED' "
    "LIMIT ?2)";
constexpr char kSetClaimSeqSql[] = "UPDATE experiments SET last_claim_seq = ?2 WHERE id = ?1";
constexpr char kProbeSql[] =
    "INSERT INTO storage_probe (id, at_ms) VALUES (1, ?1) "
    "ON CONFLICT (id) DO UPDATE SET at_ms = excluded.at_ms";
constexpr char kClaimRunSql[] =
    "UPDATE runs SET state = 'RUNNING', started_at_ms = ?2, finished_at_ms = NULL, error = NULL "
    "WHERE id = ?1 AND state = 'QUEUED'";
constexpr char kStartExperimentSql[] =
    "UPDATE experiments SET state = 'RUNNING' WHERE id = ?1 AND state = 'QUEUED'";
// Version 7: the placement (and for remote workers the lease) of a claimed run.
constexpr char kSetPlacementSql[] =
    "UPDATE runs SET lease_id = ?2, placement_kind = ?3, placement_host = ?4, placement_pid = ?5, "
    "slurm_job_id = ?6, slurm_array_job_id = ?7, slurm_array_task_id = ?8 WHERE id = ?1";
constexpr char kReleaseLeaseSql[] =
    "UPDATE runs SET state = 'QUEUED', finished_at_ms = NULL, simulated_s = NULL, lease_id = NULL, "
    "placement_kind = '', placement_host = '', placement_pid = 0, slurm_job_id = '', "
    "slurm_array_job_id = '', slurm_array_task_id = '' "
    "WHERE id = ?1 AND state = 'RUNNING' AND lease_id = ?2";
constexpr char kRunningPlacementsSql[] =
    "SELECT placement_kind, placement_host, placement_pid, slurm_job_id, slurm_array_job_id, "
    "slurm_array_task_id, count(*) FROM runs WHERE experiment_id = ?1 AND state = 'RUNNING' "
    "GROUP BY 1, 2, 3, 4, 5, 6 ORDER BY 1, 2, 3, 4, 5, 6";
constexpr char kHasUnfinishedSql[] =
    "SELECT EXISTS (SELECT 1 FROM runs WHERE experiment_id = ?1 AND state = 'QUEUED') OR "
    "EXISTS (SELECT 1 FROM runs WHERE experiment_id = ?1 AND state = 'RUNNING')";
constexpr char kRunningRunsSql[] =
    "SELECT " DOLSIM_RUN_COLUMNS " WHERE r.state = 'RUNNING' ORDER BY r.id";
constexpr char kRequeueRunSql[] =
    "UPDATE runs SET state = 'QUEUED', finished_at_ms = NULL, simulated_s = NULL, "
    "crashes = crashes + ?2 WHERE id = ?1";
constexpr char kRunCrashesSql[] = "SELECT crashes FROM runs WHERE id = ?1";
constexpr char kQuarantineRunSql[] =
    "UPDATE runs SET state = 'FAILED', finished_at_ms = ?2, simulated_s = NULL, error = ?3, "
    "crashes = crashes + 1 WHERE id = ?1";
constexpr char kCountQueuedOfClientSql[] =
    "SELECT COUNT(*) FROM runs WHERE state = 'QUEUED' AND experiment_id IN "
    "(SELECT id FROM experiments WHERE client = ?1 AND state IN ('QUEUED', 'RUNNING'))";
constexpr char kCancelRunsSql[] =
    "UPDATE runs SET state = 'CANCELLED', finished_at_ms = ?2 "
    "WHERE experiment_id = ?1 AND state IN ('QUEUED', 'RUNNING')";
constexpr char kCancelExperimentSql[] =
    "UPDATE experiments SET state = 'CANCELLED', finished_at_ms = ?2 "
    "WHERE id = ?1 AND state IN ('QUEUED', 'RUNNING')";
// INDEXED BY: without statistics the planner would scan runs_by_state (every run) instead.
constexpr char kCountQueuedSql[] =
    "SELECT count(*) FROM runs INDEXED BY runs_queued WHERE state = 'QUEUED'";
constexpr char kUnfinishedExperimentsSql[] =
    "SELECT " DOLSIM_EXPERIMENT_COLUMNS " FROM experiments "
    "WHERE state IN ('QUEUED', 'RUNNING') ORDER BY id";

#undef DOLSIM_EXPERIMENT_COLUMNS
#undef DOLSIM_RUN_COLUMNS

absl::StatusOr<ExperimentRow> ReadExperiment(const Statement& s) {
  ExperimentRow e;
  e.id = s.ColumnInt64(0);
  e.name = s.ColumnText(1);
  e.kind = s.ColumnText(2);
  e.spec_json = s.ColumnText(3);
  e.seed = s.ColumnUint64(4);
  e.request_id = s.ColumnOptionalText(5);
  ASSIGN_OR_RETURN(e.state, ParseRunState(s.ColumnTextView(6)));
  e.created_at_ms = s.ColumnInt64(7);
  e.finished_at_ms = s.ColumnOptionalInt64(8);
  e.client = s.ColumnText(9);
  e.owner = s.ColumnText(10);
  return e;
}

absl::StatusOr<RunRow> ReadRun(const Statement& s) {
  RunRow r;
  r.id = s.ColumnInt64(0);
  r.experiment_id = s.ColumnInt64(1);
  r.run_index = s.ColumnInt32(2);
  ASSIGN_OR_RETURN(r.state, ParseRunState(s.ColumnTextView(3)));
  r.policy = s.ColumnText(4);
  r.robot_kind = s.ColumnText(5);
  r.fidelity = s.ColumnText(6);
  r.group_size = s.ColumnInt32(7);
  r.density = s.ColumnDouble(8);
  r.instance = s.ColumnInt32(9);
  ASSIGN_OR_RETURN(r.speed_factors, ParseSpeedFactors(s.ColumnTextView(10)));
  r.run_seed = s.ColumnUint64(11);
  r.instance_seed = s.ColumnUint64(12);
  r.started_at_ms = s.ColumnOptionalInt64(13);
  r.finished_at_ms = s.ColumnOptionalInt64(14);
  r.wall_seconds = s.ColumnOptionalDouble(15);
  r.error = s.ColumnText(16);  // NULL reads as ""
  r.simulated_s = s.ColumnOptionalDouble(17);
  r.lease_id = s.ColumnText(18);  // NULL reads as ""
  r.placement.kind = s.ColumnText(19);
  r.placement.host = s.ColumnText(20);
  r.placement.pid = s.ColumnInt64(21);
  r.placement.slurm_job_id = s.ColumnText(22);
  r.placement.slurm_array_job_id = s.ColumnText(23);
  r.placement.slurm_array_task_id = s.ColumnText(24);
  r.factor_levels = s.ColumnText(25);
  return r;
}

}  // namespace

// A statement prepared on first use and kept for the connection's life.
struct CachedStatement {
  const char* sql;
  Statement stmt;
};

struct Database::Impl {
  sqlite3* db = nullptr;
  bool read_only = false;

  CachedStatement insert_experiment{kInsertExperimentSql, {}};
  CachedStatement insert_run{kInsertRunSql, {}};
  CachedStatement insert_foraging_factors{kInsertForagingFactorsSql, {}};
  CachedStatement insert_sanet_factors{kInsertSanetFactorsSql, {}};
  CachedStatement run_exists{kRunExistsSql, {}};
  CachedStatement experiment_exists{kExperimentExistsSql, {}};
  CachedStatement delete_pl{kDeletePlSql, {}};
  CachedStatement delete_transitions{kDeleteTransitionsSql, {}};
  CachedStatement delete_robot_results{kDeleteRobotResultsSql, {}};
  CachedStatement delete_run_result{kDeleteRunResultSql, {}};
  CachedStatement insert_run_result{kInsertRunResultSql, {}};
  CachedStatement insert_robot_result{kInsertRobotResultSql, {}};
  CachedStatement insert_pl{kInsertPlSql, {}};
  CachedStatement insert_transition{kInsertTransitionSql, {}};
  CachedStatement mark_succeeded{kMarkSucceededSql, {}};
  CachedStatement set_run_state{kSetRunStateSql, {}};
  CachedStatement set_experiment_state{kSetExperimentStateSql, {}};
  CachedStatement get_experiment{kGetExperimentSql, {}};
  CachedStatement find_by_request_id{kFindByRequestIdSql, {}};
  CachedStatement list_experiments{kListExperimentsSql, {}};
  CachedStatement list_runs{kListRunsSql, {}};
  CachedStatement get_run{kGetRunSql, {}};
  CachedStatement count_runs{kCountRunsSql, {}};
  CachedStatement sum_run_robots{kSumRunRobotsSql, {}};
  CachedStatement get_run_result{kGetRunResultSql, {}};
  CachedStatement get_robot_results{kGetRobotResultsSql, {}};
  CachedStatement pl_next_robot{kPlNextRobotSql, {}};
  CachedStatement pl_range{kPlRangeSql, {}};
  CachedStatement resample{kResampleSql, {}};
  CachedStatement pl_at_time{kPlAtTimeSql, {}};
  CachedStatement transitions_all{kTransitionsAllSql, {}};
  CachedStatement transitions_one{kTransitionsOneSql, {}};
  CachedStatement resample_page{kResamplePageSql, {}};
  CachedStatement next_claim{kNextClaimSql, {}};
  CachedStatement last_claim_seq{kLastClaimSeqSql, {}};
  CachedStatement queue_head{kQueueHeadSql, {}};
  CachedStatement set_claim_seq{kSetClaimSeqSql, {}};
  CachedStatement queued_experiments{kQueuedExperimentsSql, {}};
  CachedStatement owner_last_claim{kOwnerLastClaimSql, {}};
  CachedStatement queued_runs_up_to{kQueuedRunsUpToSql, {}};
  CachedStatement probe{kProbeSql, {}};
  CachedStatement claim_run{kClaimRunSql, {}};
  CachedStatement start_experiment{kStartExperimentSql, {}};
  CachedStatement running_runs{kRunningRunsSql, {}};
  CachedStatement set_placement{kSetPlacementSql, {}};
  CachedStatement has_unfinished{kHasUnfinishedSql, {}};
  CachedStatement release_lease{kReleaseLeaseSql, {}};
  CachedStatement running_placements{kRunningPlacementsSql, {}};
  CachedStatement requeue_run{kRequeueRunSql, {}};
  CachedStatement run_crashes{kRunCrashesSql, {}};
  CachedStatement quarantine_run{kQuarantineRunSql, {}};
  CachedStatement count_queued_of_client{kCountQueuedOfClientSql, {}};
  CachedStatement set_experiment_client{kSetExperimentClientSql, {}};
  CachedStatement set_experiment_owner{kSetExperimentOwnerSql, {}};
  CachedStatement set_run_factor_levels{kSetRunFactorLevelsSql, {}};
  CachedStatement cancel_runs{kCancelRunsSql, {}};
  CachedStatement cancel_experiment{kCancelExperimentSql, {}};
  CachedStatement count_queued{kCountQueuedSql, {}};
  CachedStatement unfinished_experiments{kUnfinishedExperimentsSql, {}};
  CachedStatement set_run_simulated{kSetRunSimulatedSql, {}};
  CachedStatement delete_sanet_result{kDeleteSanetResultSql, {}};
  CachedStatement delete_sanet_packets{kDeleteSanetPacketsSql, {}};
  CachedStatement delete_sanet_help{kDeleteSanetHelpSql, {}};
  CachedStatement delete_sanet_entropy{kDeleteSanetEntropySql, {}};
  CachedStatement delete_sanet_snapshots{kDeleteSanetSnapshotsSql, {}};
  CachedStatement insert_sanet_result{kInsertSanetResultSql, {}};
  CachedStatement insert_sanet_packets{kInsertSanetPacketsSql, {}};
  CachedStatement insert_sanet_help{kInsertSanetHelpSql, {}};
  CachedStatement insert_sanet_entropy{kInsertSanetEntropySql, {}};
  CachedStatement insert_sanet_snapshot{kInsertSanetSnapshotSql, {}};
  CachedStatement get_sanet_result{kGetSanetResultSql, {}};
  CachedStatement get_sanet_packets{kGetSanetPacketsSql, {}};
  CachedStatement get_sanet_help{kGetSanetHelpSql, {}};
  CachedStatement get_entropy{kGetEntropySql, {}};
  CachedStatement get_snapshots{kGetSnapshotsSql, {}};
  CachedStatement task_histogram{kTaskHistogramSql, {}};
  CachedStatement task_histogram_runs{kTaskHistogramRunsSql, {}};

  // close_v2: the connection closes once the member statements, destroyed after this body,
  // are finalized.
  ~Impl() { sqlite3_close_v2(db); }

  absl::StatusOr<Statement*> Prepared(CachedStatement& c) {
    if (!c.stmt.prepared()) {
      ASSIGN_OR_RETURN(c.stmt, Statement::Prepare(db, c.sql));
    }
    return &c.stmt;
  }

  absl::Status RequireWritable(std::string_view what) const {
    if (read_only) {
      return absl::FailedPreconditionError(Cat(what, ": connection is read-only"));
    }
    return absl::OkStatus();
  }

  // NotFound unless the row exists. exists_stmt is one of the *_exists statements.
  absl::Status RequireRow(CachedStatement& exists_stmt, int64_t id, std::string_view what) {
    ASSIGN_OR_RETURN(Statement * s, Prepared(exists_stmt));
    ScopedReset reset(*s);
    s->BindInt64(1, id);
    ASSIGN_OR_RETURN(bool found, s->Step(what));
    if (!found) return absl::NotFoundError(Cat(what, " ", id, " not found"));
    return absl::OkStatus();
  }

  // The runs of an experiment by state (index runs_by_state), in the caller's transaction.
  absl::StatusOr<RunCounts> CountRunsOf(int64_t experiment_id) {
    ASSIGN_OR_RETURN(Statement * s, Prepared(count_runs));
    ScopedReset reset(*s);
    s->BindInt64(1, experiment_id);
    RunCounts counts;
    for (;;) {
      ASSIGN_OR_RETURN(bool row, s->Step("CountRuns"));
      if (!row) break;
      ASSIGN_OR_RETURN(RunState state, ParseRunState(s->ColumnTextView(0)));
      const int64_t n = s->ColumnInt64(1);
      switch (state) {
        case RunState::kQueued: counts.queued = n; break;
        case RunState::kRunning: counts.running = n; break;
        case RunState::kSucceeded: counts.succeeded = n; break;
        case RunState::kFailed: counts.failed = n; break;
        case RunState::kCancelled: counts.cancelled = n; break;
      }
    }
    return counts;
  }

  // Deletes every output row of a run of either kind (children first), in the caller's
  // transaction.
  absl::Status DeleteRunOutput(int64_t run_id, std::string_view what) {
    for (CachedStatement* c :
         {&delete_pl, &delete_transitions, &delete_robot_results, &delete_run_result,
          &delete_sanet_snapshots, &delete_sanet_entropy, &delete_sanet_help,
          &delete_sanet_packets, &delete_sanet_result}) {
      ASSIGN_OR_RETURN(Statement * del, Prepared(*c));
      ScopedReset reset(*del);
      del->BindInt64(1, run_id);
      RETURN_IF_ERROR(del->Run(what));
    }
    return absl::OkStatus();
  }

  // Statements that change one row by id: NotFound when none changed.
  absl::Status RunUpdate(Statement& s, int64_t id, std::string_view what) {
    RETURN_IF_ERROR(s.Run(what));
    if (sqlite3_changes(db) == 0) return absl::NotFoundError(Cat(what, ": id ", id, " not found"));
    return absl::OkStatus();
  }
};

int LatestSchemaVersion() { return static_cast<int>(SchemaMigrations().size()); }

Database::Database(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Database::~Database() = default;

absl::StatusOr<std::unique_ptr<Database>> Database::Open(const std::string& path,
                                                         const OpenOptions& options) {
  // Before SQLite's first initialization in this process: no allocation statistics, so that
  // every malloc of every connection does not take SQLite's global memory mutex (nothing here
  // reads sqlite3_memory_used). Too late once initialized (SQLITE_MISUSE, ignored).
  static const int memstatus_off = sqlite3_config(SQLITE_CONFIG_MEMSTATUS, 0);
  (void)memstatus_off;
  auto impl = std::make_unique<Impl>();
  impl->read_only = options.read_only;
  // NOMUTEX: a connection is used by one thread at a time (see the class comment).
  const int flags = (options.read_only ? SQLITE_OPEN_READONLY
                                       : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) |
                    SQLITE_OPEN_NOMUTEX;
  const int rc = sqlite3_open_v2(path.c_str(), &impl->db, flags, nullptr);
  if (rc != SQLITE_OK) {
    // impl's destructor closes the handle, which SQLite allocates even on failure.
    return SqliteStatus(rc, impl->db, Cat("open ", path));
  }
  sqlite3_extended_result_codes(impl->db, 1);
  sqlite3_busy_timeout(impl->db, std::max(0, options.busy_timeout_ms));
  RETURN_IF_ERROR(Exec(impl->db, "PRAGMA foreign_keys = ON"));
  if (!options.read_only) RETURN_IF_ERROR(Exec(impl->db, "PRAGMA synchronous = NORMAL"));
  if (!options.read_only) RETURN_IF_ERROR(Exec(impl->db, "PRAGMA temp_store = MEMORY"));
  return std::unique_ptr<Database>(new Database(std::move(impl)));
}

absl::Status Database::Migrate() {
  RETURN_IF_ERROR(impl_->RequireWritable("Migrate"));
  {
    // journal_mode is persistent in the file; it cannot change inside a transaction.
    ASSIGN_OR_RETURN(Statement s, Statement::Prepare(impl_->db, "PRAGMA journal_mode = WAL"));
    ASSIGN_OR_RETURN(bool row, s.Step("Migrate: set WAL"));
    std::string mode = row ? s.ColumnText(0) : "";
    for (char& c : mode) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (mode != "wal" && mode != "memory") {  // in-memory databases cannot use WAL
      return absl::FailedPreconditionError(
          Cat("Migrate: journal_mode is '", mode, "', WAL refused"));
    }
  }
  return Annotate(ApplyMigrations(impl_->db, SchemaMigrations()), "Migrate");
}

void Database::ReleaseMemory() { sqlite3_db_release_memory(impl_->db); }

int64_t Database::CacheUsedBytes() {
  int current = 0, highwater = 0;
  if (sqlite3_db_status(impl_->db, SQLITE_DBSTATUS_CACHE_USED, &current, &highwater, 0) !=
      SQLITE_OK) {
    return -1;
  }
  return current;
}

absl::Status Database::QuickCheck() {
  ASSIGN_OR_RETURN(Statement s, Statement::Prepare(impl_->db, "PRAGMA quick_check(5)"));
  std::vector<std::string> findings;
  for (;;) {
    ASSIGN_OR_RETURN(bool row, s.Step("PRAGMA quick_check"));
    if (!row) break;
    findings.push_back(s.ColumnText(0));
  }
  if (findings.size() == 1 && findings[0] == "ok") return absl::OkStatus();
  std::string joined;
  for (const std::string& f : findings) joined += (joined.empty() ? "" : "; ") + f;
  return absl::DataLossError(Cat("database file is corrupt: PRAGMA quick_check: ",
                                 joined.empty() ? std::string("no answer") : joined));
}

absl::Status Database::BackupTo(const std::string& dest_path) {
  if (dest_path.empty()) return absl::InvalidArgumentError("backup: empty destination path");
  const char* own = sqlite3_db_filename(impl_->db, "main");
  if (own != nullptr && *own != '\0') {
    std::error_code ec;
    if (std::filesystem::equivalent(own, dest_path, ec)) {
      return absl::InvalidArgumentError(
          Cat("backup: destination '", dest_path, "' is the database itself"));
    }
  }
  const std::string tmp = dest_path + ".tmp";
  std::error_code ec;
  std::filesystem::remove(tmp, ec);
  sqlite3* dest = nullptr;
  int rc = sqlite3_open_v2(tmp.c_str(), &dest, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE,
                           nullptr);
  const auto fail = [&](absl::Status st) {
    sqlite3_close_v2(dest);
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    return st;
  };
  if (rc != SQLITE_OK) return fail(SqliteStatus(rc, dest, Cat("backup: open ", tmp)));
  sqlite3_backup* backup = sqlite3_backup_init(dest, "main", impl_->db, "main");
  if (backup == nullptr) return fail(SqliteStatus(sqlite3_errcode(dest), dest, "backup: init"));
  // -1: every page in one step, so the source's read transaction spans the whole copy.
  rc = sqlite3_backup_step(backup, -1);
  const int finish = sqlite3_backup_finish(backup);
  if (rc != SQLITE_DONE) {
    return fail(SqliteStatus(rc == SQLITE_OK ? SQLITE_INTERNAL : rc, dest, "backup: copy"));
  }
  if (finish != SQLITE_OK) return fail(SqliteStatus(finish, dest, "backup: finish"));
  {
    absl::StatusOr<Statement> check = Statement::Prepare(dest, "PRAGMA quick_check(5)");
    if (!check.ok()) return fail(check.status());
    absl::StatusOr<bool> row = check->Step("backup: quick_check of the copy");
    if (!row.ok()) {
      *check = Statement();
      return fail(row.status());
    }
    if (!*row || check->ColumnTextView(0) != "ok") {
      const std::string what = *row ? check->ColumnText(0) : std::string("no answer");
      *check = Statement();
      return fail(absl::DataLossError(Cat("backup: the copy fails quick_check: ", what)));
    }
  }
  rc = sqlite3_close_v2(dest);
  dest = nullptr;
  if (rc != SQLITE_OK) return fail(SqliteStatus(rc, nullptr, "backup: close the copy"));
  // Durable before it is visible under its name: fsync the copy, rename, fsync the directory.
  const int fd = ::open(tmp.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0 || ::fsync(fd) != 0) {
    const int err = errno;
    if (fd >= 0) ::close(fd);
    return fail(absl::UnavailableError(Cat("backup: fsync ", tmp, ": ", std::strerror(err))));
  }
  ::close(fd);
  if (std::rename(tmp.c_str(), dest_path.c_str()) != 0) {
    return fail(absl::UnavailableError(
        Cat("backup: rename ", tmp, " to ", dest_path, ": ", std::strerror(errno))));
  }
  const std::filesystem::path dir = std::filesystem::absolute(dest_path).parent_path();
  if (const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return absl::OkStatus();
}

absl::Status Database::ProbeWrite() {
  RETURN_IF_ERROR(impl_->RequireWritable("ProbeWrite"));
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->probe));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(impl_->db, Transaction::Mode::kWrite));
  {
    ScopedReset reset(*s);
    s->BindInt64(1, NowMs());
    RETURN_IF_ERROR(s->Run("ProbeWrite"));
  }
  return Annotate(txn.Commit(), "ProbeWrite");
}

absl::StatusOr<int> Database::SchemaVersion() {
  ASSIGN_OR_RETURN(Statement s, Statement::Prepare(impl_->db, "PRAGMA user_version"));
  ASSIGN_OR_RETURN(bool row, s.Step("SchemaVersion"));
  if (!row) return absl::InternalError("SchemaVersion: no row");
  return static_cast<int>(s.ColumnInt64(0));
}

absl::StatusOr<int64_t> Database::CreateExperiment(const NewExperiment& experiment,
                                                   std::vector<RunRow>& runs) {
  RETURN_IF_ERROR(impl_->RequireWritable("CreateExperiment"));
  // The table of the kind's factors (version 9).
  const bool sanet = experiment.kind == "sanet";
  if (!sanet && experiment.kind != "foraging") {
    return absl::InvalidArgumentError(Cat("CreateExperiment: kind '", experiment.kind,
                                          "' has no factor table; allowed foraging, sanet"));
  }
  std::vector<std::string> speed_factors(runs.size());
  for (size_t i = 0; i < runs.size(); ++i) {
    absl::StatusOr<std::string> json = FormatSpeedFactors(runs[i].speed_factors);
    if (!json.ok()) return Annotate(json.status(), Cat("CreateExperiment: run ", i));
    speed_factors[i] = *std::move(json);
  }
  ASSIGN_OR_RETURN(Statement * insert_experiment, impl_->Prepared(impl_->insert_experiment));
  ASSIGN_OR_RETURN(Statement * insert_run, impl_->Prepared(impl_->insert_run));
  ASSIGN_OR_RETURN(Statement * insert_factors,
                   impl_->Prepared(sanet ? impl_->insert_sanet_factors
                                         : impl_->insert_foraging_factors));

  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(impl_->db, Transaction::Mode::kWrite));
  {
    ScopedReset reset(*insert_experiment);
    insert_experiment->BindText(1, experiment.name);
    insert_experiment->BindText(2, experiment.kind);
    insert_experiment->BindText(3, experiment.spec_json);
    insert_experiment->BindUint64(4, experiment.seed);
    insert_experiment->BindOptionalText(5, experiment.request_id);
    insert_experiment->BindInt64(6, NowMs());
    RETURN_IF_ERROR(insert_experiment->Run("CreateExperiment: insert experiment"));
  }
  const int64_t experiment_id = sqlite3_last_insert_rowid(impl_->db);
  if (!experiment.client.empty()) {
    ASSIGN_OR_RETURN(Statement * set_client, impl_->Prepared(impl_->set_experiment_client));
    ScopedReset reset(*set_client);
    set_client->BindInt64(1, experiment_id);
    set_client->BindText(2, experiment.client);
    RETURN_IF_ERROR(set_client->Run("CreateExperiment: client"));
  }
  if (!experiment.owner.empty()) {
    ASSIGN_OR_RETURN(Statement * set_owner, impl_->Prepared(impl_->set_experiment_owner));
    ScopedReset reset(*set_owner);
    set_owner->BindInt64(1, experiment_id);
    set_owner->BindText(2, experiment.owner);
    RETURN_IF_ERROR(set_owner->Run("CreateExperiment: owner"));
  }
  std::vector<int64_t> run_ids(runs.size());
  for (size_t i = 0; i < runs.size(); ++i) {
    const RunRow& r = runs[i];
    ScopedReset reset(*insert_run);
    insert_run->BindInt64(1, experiment_id);
    insert_run->BindInt64(2, r.run_index);
    insert_run->BindInt64(3, r.instance);
    insert_run->BindUint64(4, r.run_seed);
    insert_run->BindUint64(5, r.instance_seed);
    absl::Status st = insert_run->Run("insert run");
    if (!st.ok()) {
      return Annotate(st, Cat("CreateExperiment: run ", i, " (run_index ", r.run_index, ")"));
    }
    run_ids[i] = sqlite3_last_insert_rowid(impl_->db);
    {
      ScopedReset reset_factors(*insert_factors);
      insert_factors->BindInt64(1, run_ids[i]);
      insert_factors->BindInt64(2, experiment_id);
      if (sanet) {  // a SANET run's robots and help density (RunRow: group_size, density)
        insert_factors->BindInt64(3, r.group_size);
        insert_factors->BindDouble(4, r.density);
      } else {
        insert_factors->BindText(3, r.policy);
        insert_factors->BindText(4, r.robot_kind);
        insert_factors->BindText(5, r.fidelity);
        insert_factors->BindInt64(6, r.group_size);
        insert_factors->BindDouble(7, r.density);
        insert_factors->BindText(8, speed_factors[i]);
      }
      st = insert_factors->Run("insert run factors");
      if (!st.ok()) {
        return Annotate(st, Cat("CreateExperiment: run ", i, " (run_index ", r.run_index, ")"));
      }
    }
    if (!r.factor_levels.empty() && r.factor_levels != "[]") {
      ASSIGN_OR_RETURN(Statement * set_levels, impl_->Prepared(impl_->set_run_factor_levels));
      ScopedReset reset_levels(*set_levels);
      set_levels->BindInt64(1, run_ids[i]);
      set_levels->BindText(2, r.factor_levels);
      st = set_levels->Run("set run factor levels");
      if (!st.ok()) {
        return Annotate(st, Cat("CreateExperiment: run ", i, " (run_index ", r.run_index, ")"));
      }
    }
  }
  RETURN_IF_ERROR(Annotate(txn.Commit(), "CreateExperiment"));

  for (size_t i = 0; i < runs.size(); ++i) {
    RunRow& r = runs[i];
    r.id = run_ids[i];
    r.experiment_id = experiment_id;
    r.state = RunState::kQueued;
    r.started_at_ms.reset();
    r.finished_at_ms.reset();
    r.wall_seconds.reset();
    r.error.clear();
  }
  return experiment_id;
}

absl::Status Database::StoreRunOutput(int64_t run_id, const RunOutput& out) {
  RETURN_IF_ERROR(impl_->RequireWritable("StoreRunOutput"));
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * insert_run_result, m.Prepared(m.insert_run_result));
  ASSIGN_OR_RETURN(Statement * insert_robot, m.Prepared(m.insert_robot_result));
  ASSIGN_OR_RETURN(Statement * insert_pl, m.Prepared(m.insert_pl));
  ASSIGN_OR_RETURN(Statement * insert_transition, m.Prepared(m.insert_transition));
  ASSIGN_OR_RETURN(Statement * mark_succeeded, m.Prepared(m.mark_succeeded));

  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kWrite));
  RETURN_IF_ERROR(m.RequireRow(m.run_exists, run_id, "StoreRunOutput: run"));

  // Replace: whatever this run stored before goes, children first.
  RETURN_IF_ERROR(m.DeleteRunOutput(run_id, "StoreRunOutput: delete previous output"));
  {
    const RunResultRow& r = out.result;
    ScopedReset reset(*insert_run_result);
    insert_run_result->BindInt64(1, run_id);
    insert_run_result->BindInt64(2, r.prey_appeared);
    insert_run_result->BindInt64(3, r.prey_retrieved);
    insert_run_result->BindDouble(4, r.group_duty_time_s);
    insert_run_result->BindDouble(5, r.efficiency);
    insert_run_result->BindDouble(6, r.simulated_s);
    RETURN_IF_ERROR(insert_run_result->Run("StoreRunOutput: insert run result"));
  }
  for (const RobotResultRow& r : out.result.robots) {
    ScopedReset reset(*insert_robot);
    insert_robot->BindInt64(1, run_id);
    insert_robot->BindInt64(2, r.robot);
    insert_robot->BindDouble(3, r.speed_factor);
    insert_robot->BindInt64(4, r.retrieved);
    insert_robot->BindInt64(5, r.failures);
    insert_robot->BindDouble(6, r.duty_time_s);
    insert_robot->BindDouble(7, r.final_pl);
    insert_robot->BindDouble(8, r.final_mean_rest_s);
    insert_robot->BindText(9, ToString(r.final_class));
    absl::Status st = insert_robot->Run("insert robot result");
    if (!st.ok()) return Annotate(st, Cat("StoreRunOutput: robot ", r.robot));
  }
  // The hot loops: one prepared statement each, rebound per row, all in the one transaction.
  // (Measured: 64-row VALUES lists were twice as slow, and inserting in key order no faster.)
  // seq is the position in the output's vector.
  for (size_t i = 0; i < out.pl_changes.size(); ++i) {
    const PlChangeRow& c = out.pl_changes[i];
    insert_pl->BindInt64(1, run_id);
    insert_pl->BindInt64(2, c.robot);
    insert_pl->BindDouble(3, c.t_s);
    insert_pl->BindInt64(4, static_cast<int64_t>(i));
    insert_pl->BindDouble(5, c.pl);
    insert_pl->BindDouble(6, c.tl_s);  // NaN -> NULL
    absl::Status st = insert_pl->Run("insert P_l change");
    insert_pl->Reset();
    if (!st.ok()) return Annotate(st, Cat("StoreRunOutput: P_l change ", i));
  }
  for (size_t i = 0; i < out.transitions.size(); ++i) {
    const TransitionRow& t = out.transitions[i];
    insert_transition->BindInt64(1, run_id);
    insert_transition->BindInt64(2, t.robot);
    insert_transition->BindInt64(3, static_cast<int64_t>(i));
    insert_transition->BindDouble(4, t.t_s);
    insert_transition->BindInt64(5, t.from_state);
    insert_transition->BindInt64(6, t.to_state);
    absl::Status st = insert_transition->Run("insert state transition");
    insert_transition->Reset();
    if (!st.ok()) return Annotate(st, Cat("StoreRunOutput: transition ", i));
  }
  {
    ScopedReset reset(*mark_succeeded);
    mark_succeeded->BindInt64(1, run_id);
    mark_succeeded->BindDouble(2, out.wall_seconds);
    mark_succeeded->BindInt64(3, NowMs());
    mark_succeeded->BindDouble(4, out.result.simulated_s);
    RETURN_IF_ERROR(mark_succeeded->Run("StoreRunOutput: mark SUCCEEDED"));
  }
  return Annotate(txn.Commit(), "StoreRunOutput");
}

absl::Status Database::StoreSanetRunOutput(int64_t run_id, const SanetRunOutput& out) {
  RETURN_IF_ERROR(impl_->RequireWritable("StoreSanetRunOutput"));
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * insert_result, m.Prepared(m.insert_sanet_result));
  ASSIGN_OR_RETURN(Statement * insert_packets, m.Prepared(m.insert_sanet_packets));
  ASSIGN_OR_RETURN(Statement * insert_help, m.Prepared(m.insert_sanet_help));
  ASSIGN_OR_RETURN(Statement * insert_entropy, m.Prepared(m.insert_sanet_entropy));
  ASSIGN_OR_RETURN(Statement * insert_snapshot, m.Prepared(m.insert_sanet_snapshot));
  ASSIGN_OR_RETURN(Statement * mark_succeeded, m.Prepared(m.mark_succeeded));

  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kWrite));
  RETURN_IF_ERROR(m.RequireRow(m.run_exists, run_id, "StoreSanetRunOutput: run"));
  // Replace: whatever this run stored before goes (a re-queued run's partial rows included).
  RETURN_IF_ERROR(m.DeleteRunOutput(run_id, "StoreSanetRunOutput: delete previous output"));
  {
    const SanetResultRow& r = out.result;
    Statement& s = *insert_result;
    ScopedReset reset(s);
    s.BindInt64(1, run_id);
    s.BindInt64(2, r.motes);
    s.BindInt64(3, r.robots);
    s.BindDouble(4, r.simulated_s);
    s.BindInt64(5, r.events);
    s.BindText(6, r.entropy_method);
    s.BindDouble(7, r.lower_bound);
    s.BindDouble(8, r.upper_bound_estimate);
    s.BindDouble(9, r.final_entropy);
    s.BindDouble(10, r.delivery_ratio);
    s.BindInt64(11, r.help_raised);
    s.BindInt64(12, r.help_served);
    s.BindDouble(13, r.help_served_ratio);
    s.BindDouble(14, r.median_time_to_serve_s);  // NaN -> NULL
    RETURN_IF_ERROR(s.Run("StoreSanetRunOutput: insert result"));
  }
  for (const PacketCounterRow& p : out.packets) {
    Statement& s = *insert_packets;
    s.BindInt64(1, run_id);
    s.BindText(2, p.type);
    s.BindInt64(3, p.originated);
    s.BindInt64(4, p.transmissions);
    s.BindInt64(5, p.delivered_to_base);
    s.BindInt64(6, p.filtered);
    s.BindInt64(7, p.route_failures);
    s.BindInt64(8, p.mac_drops);
    s.BindInt64(9, p.collisions);
    absl::Status st = s.Run("insert packet counters");
    s.Reset();
    if (!st.ok()) return Annotate(st, Cat("StoreSanetRunOutput: packet type ", p.type));
  }
  for (size_t i = 0; i < out.help.size(); ++i) {
    const HelpRow& h = out.help[i];
    Statement& s = *insert_help;
    s.BindInt64(1, run_id);
    s.BindInt64(2, static_cast<int64_t>(i));
    s.BindInt64(3, h.mote);
    s.BindDouble(4, h.raised_s);
    s.BindDouble(5, h.served_s);  // NaN -> NULL
    s.BindInt64(6, h.robot);
    absl::Status st = s.Run("insert help record");
    s.Reset();
    if (!st.ok()) return Annotate(st, Cat("StoreSanetRunOutput: help record ", i));
  }
  for (size_t i = 0; i < out.entropy.size(); ++i) {
    const EntropyRow& e = out.entropy[i];
    Statement& s = *insert_entropy;
    s.BindInt64(1, run_id);
    s.BindDouble(2, e.t_s);
    s.BindDouble(3, e.single_linkage);
    s.BindDouble(4, e.balch_cu);
    absl::Status st = s.Run("insert entropy sample");
    s.Reset();
    if (!st.ok()) return Annotate(st, Cat("StoreSanetRunOutput: entropy sample ", i));
  }
  // The hot loop (agents x snapshot times): one prepared statement rebound per row.
  for (size_t i = 0; i < out.snapshots.size(); ++i) {
    const TaskSnapshotRow& t = out.snapshots[i];
    Statement& s = *insert_snapshot;
    s.BindInt64(1, run_id);
    s.BindDouble(2, t.t_s);
    s.BindInt64(3, t.agent);
    s.BindInt64(4, t.kind);
    s.BindDouble(5, t.x_m);
    s.BindDouble(6, t.y_m);
    for (int k = 0; k < kSanetTasks; ++k) s.BindDouble(7 + k, t.p[static_cast<size_t>(k)]);
    absl::Status st = s.Run("insert task snapshot");
    s.Reset();
    if (!st.ok()) return Annotate(st, Cat("StoreSanetRunOutput: task snapshot ", i));
  }
  {
    ScopedReset reset(*mark_succeeded);
    mark_succeeded->BindInt64(1, run_id);
    mark_succeeded->BindDouble(2, out.wall_seconds);
    mark_succeeded->BindInt64(3, NowMs());
    mark_succeeded->BindDouble(4, out.result.simulated_s);
    RETURN_IF_ERROR(mark_succeeded->Run("StoreSanetRunOutput: mark SUCCEEDED"));
  }
  return Annotate(txn.Commit(), "StoreSanetRunOutput");
}

absl::Status Database::SetRunSimulatedS(int64_t run_id, double simulated_s) {
  RETURN_IF_ERROR(impl_->RequireWritable("SetRunSimulatedS"));
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->set_run_simulated));
  ScopedReset reset(*s);
  s->BindInt64(1, run_id);
  s->BindDouble(2, simulated_s);
  return impl_->RunUpdate(*s, run_id, "SetRunSimulatedS: run");
}

absl::StatusOr<SanetRunResultRow> Database::GetSanetRunResult(int64_t run_id) {
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * result, m.Prepared(m.get_sanet_result));
  ASSIGN_OR_RETURN(Statement * packets, m.Prepared(m.get_sanet_packets));
  ASSIGN_OR_RETURN(Statement * help, m.Prepared(m.get_sanet_help));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.run_exists, run_id, "GetSanetRunResult: run"));
  SanetRunResultRow out;
  {
    ScopedReset reset(*result);
    result->BindInt64(1, run_id);
    ASSIGN_OR_RETURN(bool row, result->Step("GetSanetRunResult"));
    if (!row) return absl::NotFoundError(Cat("run ", run_id, " has no stored SANET result"));
    SanetResultRow& r = out.result;
    const Statement& s = *result;
    r.run_id = run_id;
    r.motes = s.ColumnInt32(0);
    r.robots = s.ColumnInt32(1);
    r.simulated_s = s.ColumnDouble(2);
    r.events = s.ColumnInt64(3);
    r.entropy_method = s.ColumnText(4);
    r.lower_bound = s.ColumnDouble(5);
    r.upper_bound_estimate = s.ColumnDouble(6);
    r.final_entropy = s.ColumnDouble(7);
    r.delivery_ratio = s.ColumnDouble(8);
    r.help_raised = s.ColumnInt32(9);
    r.help_served = s.ColumnInt32(10);
    r.help_served_ratio = s.ColumnDouble(11);
    r.median_time_to_serve_s = s.ColumnDouble(12);  // NULL -> NaN
  }
  {
    ScopedReset reset(*packets);
    packets->BindInt64(1, run_id);
    for (;;) {
      ASSIGN_OR_RETURN(bool row, packets->Step("GetSanetRunResult: packets"));
      if (!row) break;
      const Statement& s = *packets;
      out.packets.push_back(PacketCounterRow{s.ColumnText(0), s.ColumnInt64(1), s.ColumnInt64(2),
                                             s.ColumnInt64(3), s.ColumnInt64(4), s.ColumnInt64(5),
                                             s.ColumnInt64(6), s.ColumnInt64(7)});
    }
  }
  {
    ScopedReset reset(*help);
    help->BindInt64(1, run_id);
    for (;;) {
      ASSIGN_OR_RETURN(bool row, help->Step("GetSanetRunResult: help"));
      if (!row) break;
      const Statement& s = *help;
      out.help.push_back(
          HelpRow{s.ColumnInt32(0), s.ColumnDouble(1), s.ColumnDouble(2), s.ColumnInt32(3)});
    }
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

absl::StatusOr<std::vector<EntropyRow>> Database::GetEntropyTrace(int64_t run_id, double from_s,
                                                                  double to_s) {
  if (std::isnan(from_s) || std::isnan(to_s)) {
    return absl::InvalidArgumentError("GetEntropyTrace: NaN window");
  }
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * s, m.Prepared(m.get_entropy));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.run_exists, run_id, "GetEntropyTrace: run"));
  std::vector<EntropyRow> out;
  {
    ScopedReset reset(*s);
    s->BindInt64(1, run_id);
    s->BindDouble(2, std::max(from_s, -std::numeric_limits<double>::max()));
    s->BindDouble(3, std::min(to_s, std::numeric_limits<double>::max()));
    for (;;) {
      ASSIGN_OR_RETURN(bool row, s->Step("GetEntropyTrace"));
      if (!row) break;
      out.push_back(EntropyRow{s->ColumnDouble(0), s->ColumnDouble(1), s->ColumnDouble(2)});
    }
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

absl::StatusOr<std::vector<TaskSnapshotRow>> Database::GetTaskSnapshots(const SnapshotQuery& q) {
  if (std::isnan(q.from_s) || std::isnan(q.to_s)) {
    return absl::InvalidArgumentError("GetTaskSnapshots: NaN window");
  }
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * s, m.Prepared(m.get_snapshots));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.run_exists, q.run_id, "GetTaskSnapshots: run"));
  std::vector<TaskSnapshotRow> out;
  {
    ScopedReset reset(*s);
    s->BindInt64(1, q.run_id);
    s->BindDouble(2, std::max(q.from_s, -std::numeric_limits<double>::max()));
    s->BindDouble(3, std::min(q.to_s, std::numeric_limits<double>::max()));
    if (q.after.has_value()) {
      s->BindDouble(4, q.after->t_s);
      s->BindInt64(5, q.after->agent);
    } else {
      s->BindDouble(4, -std::numeric_limits<double>::max());
      s->BindInt64(5, std::numeric_limits<int64_t>::min());
    }
    if (q.agent.has_value()) {
      s->BindInt64(6, *q.agent);
    } else {
      s->BindNull(6);
    }
    s->BindInt64(7, SqlLimit(q.limit));
    for (;;) {
      ASSIGN_OR_RETURN(bool row, s->Step("GetTaskSnapshots"));
      if (!row) break;
      TaskSnapshotRow t;
      t.t_s = s->ColumnDouble(0);
      t.agent = s->ColumnInt32(1);
      t.kind = s->ColumnInt32(2);
      t.x_m = s->ColumnDouble(3);
      t.y_m = s->ColumnDouble(4);
      for (int k = 0; k < kSanetTasks; ++k) t.p[static_cast<size_t>(k)] = s->ColumnDouble(5 + k);
      out.push_back(t);
    }
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

absl::StatusOr<TaskHistograms> Database::GetTaskHistograms(const TaskHistogramQuery& q) {
  if (!(q.time_bin_s > 0) || !std::isfinite(q.time_bin_s) || q.time_bins < 1 ||
      q.value_bins < 1 || !std::isfinite(q.value_min) || !std::isfinite(q.value_max) ||
      !(q.value_min < q.value_max) ||
      static_cast<int64_t>(q.time_bins) * q.value_bins > kMaxGridPoints) {
    return absl::InvalidArgumentError(
        Cat("GetTaskHistograms: bad bins: time bin ", q.time_bin_s, " s x ", q.time_bins,
            ", values [", q.value_min, ", ", q.value_max, "] in ", q.value_bins, " bins"));
  }
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * s, m.Prepared(m.task_histogram));
  ASSIGN_OR_RETURN(Statement * runs, m.Prepared(m.task_histogram_runs));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.experiment_exists, q.experiment_id, "GetTaskHistograms: experiment"));
  TaskHistograms out;
  const size_t cells = static_cast<size_t>(q.time_bins) * static_cast<size_t>(q.value_bins);
  for (auto& c : out.counts) c.assign(cells, 0);
  {
    ScopedReset reset(*s);
    s->BindInt64(1, q.experiment_id);
    s->BindInt64(2, q.robots);
    s->BindDouble(3, q.help_density);
    s->BindDouble(4, q.time_bin_s);
    s->BindInt64(5, q.time_bins);
    s->BindDouble(6, q.value_min);
    s->BindDouble(7, (q.value_max - q.value_min) / q.value_bins);
    s->BindInt64(8, q.value_bins);
    if (q.kind.has_value()) {
      s->BindInt64(9, *q.kind);
    } else {
      s->BindNull(9);
    }
    s->BindOptionalText(10, q.factor_levels);
    for (;;) {
      ASSIGN_OR_RETURN(bool row, s->Step("GetTaskHistograms"));
      if (!row) break;
      const int64_t task = s->ColumnInt64(0);
      const int64_t tb = std::clamp<int64_t>(s->ColumnInt64(1), 0, q.time_bins - 1);
      const int64_t vb = std::clamp<int64_t>(s->ColumnInt64(2), 0, q.value_bins - 1);
      if (task < 0 || task >= kSanetTasks) return absl::InternalError("GetTaskHistograms: task");
      out.counts[static_cast<size_t>(task)][static_cast<size_t>(tb * q.value_bins + vb)] +=
          static_cast<int32_t>(s->ColumnInt64(3));
    }
  }
  {
    ScopedReset reset(*runs);
    runs->BindInt64(1, q.experiment_id);
    runs->BindInt64(2, q.robots);
    runs->BindDouble(3, q.help_density);
    if (q.kind.has_value()) {
      runs->BindInt64(4, *q.kind);
    } else {
      runs->BindNull(4);
    }
    runs->BindOptionalText(5, q.factor_levels);
    ASSIGN_OR_RETURN(bool row, runs->Step("GetTaskHistograms: runs"));
    if (row) out.runs = runs->ColumnInt32(0);
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

absl::Status Database::SetRunState(int64_t run_id, RunState state, std::string_view error) {
  RETURN_IF_ERROR(impl_->RequireWritable("SetRunState"));
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->set_run_state));
  ScopedReset reset(*s);
  s->BindInt64(1, run_id);
  s->BindText(2, ToString(state));
  s->BindInt64(3, NowMs());
  s->BindInt64(4, IsTerminal(state) ? 1 : 0);
  if (error.empty()) {
    s->BindNull(5);
  } else {
    s->BindText(5, error);
  }
  return impl_->RunUpdate(*s, run_id, "SetRunState: run");
}

absl::Status Database::SetExperimentState(int64_t experiment_id, RunState state) {
  RETURN_IF_ERROR(impl_->RequireWritable("SetExperimentState"));
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->set_experiment_state));
  ScopedReset reset(*s);
  s->BindInt64(1, experiment_id);
  s->BindText(2, ToString(state));
  s->BindInt64(3, NowMs());
  s->BindInt64(4, IsTerminal(state) ? 1 : 0);
  return impl_->RunUpdate(*s, experiment_id, "SetExperimentState: experiment");
}

absl::StatusOr<ExperimentRow> Database::GetExperiment(int64_t id) {
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->get_experiment));
  ScopedReset reset(*s);
  s->BindInt64(1, id);
  ASSIGN_OR_RETURN(bool row, s->Step("GetExperiment"));
  if (!row) return absl::NotFoundError(Cat("experiment ", id, " not found"));
  return ReadExperiment(*s);
}

absl::StatusOr<ExperimentRow> Database::FindExperimentByRequestId(std::string_view request_id) {
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->find_by_request_id));
  ScopedReset reset(*s);
  s->BindText(1, request_id);
  ASSIGN_OR_RETURN(bool row, s->Step("FindExperimentByRequestId"));
  if (!row) {
    return absl::NotFoundError(Cat("no experiment with request_id '", request_id, "'"));
  }
  return ReadExperiment(*s);
}

absl::StatusOr<std::vector<ExperimentRow>> Database::ListExperiments(int64_t after_id, int limit) {
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->list_experiments));
  ScopedReset reset(*s);
  s->BindInt64(1, after_id);
  s->BindInt64(2, SqlLimit(limit));
  std::vector<ExperimentRow> out;
  for (;;) {
    ASSIGN_OR_RETURN(bool row, s->Step("ListExperiments"));
    if (!row) break;
    ASSIGN_OR_RETURN(ExperimentRow e, ReadExperiment(*s));
    out.push_back(std::move(e));
  }
  return out;
}

absl::StatusOr<std::vector<RunRow>> Database::ListRuns(int64_t experiment_id,
                                                       int64_t after_run_index, int limit) {
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * s, m.Prepared(m.list_runs));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.experiment_exists, experiment_id, "ListRuns: experiment"));
  std::vector<RunRow> out;
  {
    ScopedReset reset(*s);
    s->BindInt64(1, experiment_id);
    s->BindInt64(2, after_run_index);
    s->BindInt64(3, SqlLimit(limit));
    for (;;) {
      ASSIGN_OR_RETURN(bool row, s->Step("ListRuns"));
      if (!row) break;
      ASSIGN_OR_RETURN(RunRow r, ReadRun(*s));
      out.push_back(std::move(r));
    }
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

absl::StatusOr<RunRow> Database::GetRun(int64_t run_id) {
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->get_run));
  ScopedReset reset(*s);
  s->BindInt64(1, run_id);
  ASSIGN_OR_RETURN(bool row, s->Step("GetRun"));
  if (!row) return absl::NotFoundError(Cat("run ", run_id, " not found"));
  return ReadRun(*s);
}

absl::StatusOr<RunRobotSums> Database::SumRunRobots(int64_t experiment_id) {
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * s, m.Prepared(m.sum_run_robots));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.experiment_exists, experiment_id, "SumRunRobots: experiment"));
  RunRobotSums out;
  {
    ScopedReset reset(*s);
    s->BindInt64(1, experiment_id);
    ASSIGN_OR_RETURN(bool row, s->Step("SumRunRobots"));
    if (row) {
      out.runs = s->ColumnInt64(0);
      out.robots = s->ColumnInt64(1);
      out.ended_runs = s->ColumnInt64(2);
      out.ended_robots = s->ColumnInt64(3);
    }
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

absl::StatusOr<RunCounts> Database::CountRuns(int64_t experiment_id) {
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.experiment_exists, experiment_id, "CountRuns: experiment"));
  ASSIGN_OR_RETURN(RunCounts counts, m.CountRunsOf(experiment_id));
  RETURN_IF_ERROR(txn.Commit());
  return counts;
}

absl::StatusOr<RunResultRow> Database::GetRunResult(int64_t run_id) {
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * result, m.Prepared(m.get_run_result));
  ASSIGN_OR_RETURN(Statement * robots, m.Prepared(m.get_robot_results));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.run_exists, run_id, "GetRunResult: run"));
  RunResultRow out;
  out.run_id = run_id;
  {
    ScopedReset reset(*result);
    result->BindInt64(1, run_id);
    ASSIGN_OR_RETURN(bool row, result->Step("GetRunResult"));
    if (!row) return absl::NotFoundError(Cat("run ", run_id, " has no stored result"));
    out.prey_appeared = result->ColumnInt32(0);
    out.prey_retrieved = result->ColumnInt32(1);
    out.group_duty_time_s = result->ColumnDouble(2);
    out.efficiency = result->ColumnDouble(3);
    out.simulated_s = result->ColumnDouble(4);
  }
  {
    ScopedReset reset(*robots);
    robots->BindInt64(1, run_id);
    for (;;) {
      ASSIGN_OR_RETURN(bool row, robots->Step("GetRunResult: robots"));
      if (!row) break;
      RobotResultRow r;
      r.robot = robots->ColumnInt32(0);
      r.speed_factor = robots->ColumnDouble(1);
      r.retrieved = robots->ColumnInt32(2);
      r.failures = robots->ColumnInt32(3);
      r.duty_time_s = robots->ColumnDouble(4);
      r.final_pl = robots->ColumnDouble(5);
      r.final_mean_rest_s = robots->ColumnDouble(6);
      ASSIGN_OR_RETURN(r.final_class, ParseRobotClass(robots->ColumnTextView(7)));
      out.robots.push_back(r);
    }
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

absl::StatusOr<std::vector<PlChangeRow>> Database::GetPlChanges(const PlQuery& q) {
  if (std::isnan(q.from_s) || std::isnan(q.to_s)) {
    return absl::InvalidArgumentError("GetPlChanges: NaN window bound");
  }
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * next_robot, m.Prepared(m.pl_next_robot));
  ASSIGN_OR_RETURN(Statement * range, m.Prepared(m.pl_range));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.run_exists, q.run_id, "GetPlChanges: run"));

  std::vector<PlChangeRow> out;
  const int64_t limit = q.limit < 0 ? std::numeric_limits<int64_t>::max() : q.limit;
  // The robot after `after` with change points (one seek), or none.
  const auto next = [&](int64_t after) -> absl::StatusOr<std::optional<int32_t>> {
    ScopedReset reset(*next_robot);
    next_robot->BindInt64(1, q.run_id);
    next_robot->BindInt64(2, after);
    ASSIGN_OR_RETURN(bool row, next_robot->Step("GetPlChanges: next robot"));
    if (!row || next_robot->IsNull(0)) return std::optional<int32_t>();
    return std::optional<int32_t>(next_robot->ColumnInt32(0));
  };
  // Robots in key order from the cursor's robot on; with q.robot, only that one.
  std::optional<int32_t> robot;
  if (q.robot.has_value()) {
    if (!q.after.has_value() || q.after->robot <= *q.robot) robot = q.robot;
  } else if (q.after.has_value()) {
    robot = q.after->robot;  // may have no rows left: the range read is then empty
  } else {
    ASSIGN_OR_RETURN(robot, next(static_cast<int64_t>(std::numeric_limits<int32_t>::min()) - 1));
  }
  while (robot.has_value() && static_cast<int64_t>(out.size()) < limit) {
    {
      // Lower bound: the later of the window start and the cursor (same robot only).
      double lo_t = q.from_s;
      int64_t lo_seq = std::numeric_limits<int64_t>::min();  // seq >= 0: (t, seq) > (from, min)
      if (q.after.has_value() && q.after->robot == *robot &&
          (q.after->t_s > lo_t || (q.after->t_s == lo_t && q.after->seq > lo_seq))) {
        lo_t = q.after->t_s;
        lo_seq = q.after->seq;
      }
      ScopedReset reset(*range);
      range->BindInt64(1, q.run_id);
      range->BindInt64(2, *robot);
      range->BindDouble(3, lo_t);
      range->BindInt64(4, lo_seq);
      range->BindDouble(5, q.to_s);
      range->BindInt64(6, limit - static_cast<int64_t>(out.size()));
      for (;;) {
        ASSIGN_OR_RETURN(bool row, range->Step("GetPlChanges"));
        if (!row) break;
        PlChangeRow c;
        c.robot = *robot;
        c.t_s = range->ColumnDouble(0);
        c.seq = range->ColumnInt64(1);
        c.pl = range->ColumnDouble(2);
        c.tl_s = range->ColumnDouble(3);  // NULL -> NaN
        out.push_back(c);
      }
    }
    if (q.robot.has_value()) break;
    ASSIGN_OR_RETURN(robot, next(*robot));
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

namespace {

// The number of grid points t_i = from + i * step with t_i <= to + 1e-9 step, so that a `to` meant
// to be on the grid (to = from + k step up to rounding) is included; the same arithmetic as the
// SQL of ResamplePl. InvalidArgument (prefixed by `what`) for a bad or too large grid.
absl::StatusOr<int64_t> GridPoints(std::string_view what, double from_s, double to_s,
                                   double step_s) {
  if (!std::isfinite(from_s) || !std::isfinite(to_s) || !std::isfinite(step_s) || step_s <= 0 ||
      from_s > to_s) {
    return absl::InvalidArgumentError(
        Cat(what, ": bad grid from ", from_s, " to ", to_s, " step ", step_s));
  }
  const double span = (to_s - from_s) / step_s;
  if (span >= static_cast<double>(kMaxGridPoints)) {
    return absl::InvalidArgumentError(Cat(what, ": more than ", kMaxGridPoints, " grid points"));
  }
  const double limit_t = to_s + 1e-9 * step_s;
  int64_t points = static_cast<int64_t>(std::floor(span)) + 1;
  while (from_s + static_cast<double>(points) * step_s <= limit_t) ++points;
  while (points > 1 && from_s + static_cast<double>(points - 1) * step_s > limit_t) --points;
  return points;
}

}  // namespace

absl::StatusOr<std::vector<PlSample>> Database::ResamplePl(int64_t run_id,
                                                          std::optional<int32_t> robot,
                                                          double from_s, double to_s,
                                                          double step_s) {
  absl::StatusOr<int64_t> grid = GridPoints("ResamplePl", from_s, to_s, step_s);
  if (!grid.ok()) return grid.status();
  const int64_t points = *grid;

  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * next_robot, m.Prepared(m.pl_next_robot));
  ASSIGN_OR_RETURN(Statement * resample, m.Prepared(m.resample));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.run_exists, run_id, "ResamplePl: run"));

  std::vector<PlSample> out;
  std::optional<int32_t> r = robot;
  int64_t after = static_cast<int64_t>(std::numeric_limits<int32_t>::min()) - 1;
  for (;;) {
    if (!robot.has_value()) {
      ScopedReset reset(*next_robot);
      next_robot->BindInt64(1, run_id);
      next_robot->BindInt64(2, after);
      ASSIGN_OR_RETURN(bool row, next_robot->Step("ResamplePl: next robot"));
      if (!row || next_robot->IsNull(0)) break;
      r = next_robot->ColumnInt32(0);
      after = *r;
    }
    const size_t first = out.size();
    {
      ScopedReset reset(*resample);
      resample->BindInt64(1, run_id);
      resample->BindDouble(2, from_s);
      resample->BindDouble(3, step_s);
      resample->BindInt64(4, points);
      resample->BindInt64(5, *r);
      for (;;) {
        ASSIGN_OR_RETURN(bool row, resample->Step("ResamplePl"));
        if (!row) break;
        PlSample p;
        p.robot = *r;
        p.t_s = resample->ColumnDouble(0);
        p.changed_s = resample->ColumnDouble(1);
        p.pl = resample->ColumnDouble(2);
        p.tl_s = resample->ColumnDouble(3);
        p.index = resample->ColumnInt64(4);
        out.push_back(p);
      }
    }
    // The join yields grid order in SQLite's nested loop; SQL does not promise it, so check.
    const auto by_t = [](const PlSample& a, const PlSample& b) { return a.t_s < b.t_s; };
    if (!std::is_sorted(out.begin() + static_cast<ptrdiff_t>(first), out.end(), by_t)) {
      std::stable_sort(out.begin() + static_cast<ptrdiff_t>(first), out.end(), by_t);
    }
    if (robot.has_value()) break;
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

absl::StatusOr<std::vector<CellSample>> Database::PlAtTime(int64_t experiment_id,
                                                           const CellKey& cell, double t_s) {
  if (std::isnan(t_s)) return absl::InvalidArgumentError("PlAtTime: t_s is NaN");
  std::optional<std::string> speed_factors;
  if (cell.speed_factors.has_value()) {
    ASSIGN_OR_RETURN(speed_factors, FormatSpeedFactors(*cell.speed_factors));
  }
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * s, m.Prepared(m.pl_at_time));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.experiment_exists, experiment_id, "PlAtTime: experiment"));
  std::vector<CellSample> out;
  {
    ScopedReset reset(*s);
    s->BindInt64(1, experiment_id);
    s->BindText(2, cell.policy);
    s->BindText(3, cell.robot_kind);
    s->BindInt64(4, cell.group_size);
    s->BindDouble(5, cell.density);
    s->BindOptionalText(6, cell.fidelity);
    s->BindOptionalText(7, speed_factors);
    s->BindDouble(8, t_s);
    s->BindOptionalText(9, cell.factor_levels);
    for (;;) {
      ASSIGN_OR_RETURN(bool row, s->Step("PlAtTime"));
      if (!row) break;
      CellSample c;
      c.run_id = s->ColumnInt64(0);
      c.run_index = s->ColumnInt32(1);
      c.instance = s->ColumnInt32(2);
      c.robot = s->ColumnInt32(3);
      c.changed_s = s->ColumnDouble(4);
      c.pl = s->ColumnDouble(5);
      c.tl_s = s->ColumnDouble(6);
      out.push_back(c);
    }
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

absl::StatusOr<std::vector<TransitionRow>> Database::GetTransitions(int64_t run_id,
                                                                   std::optional<int32_t> robot) {
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * s,
                   m.Prepared(robot.has_value() ? m.transitions_one : m.transitions_all));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.run_exists, run_id, "GetTransitions: run"));
  std::vector<TransitionRow> out;
  {
    ScopedReset reset(*s);
    s->BindInt64(1, run_id);
    if (robot.has_value()) s->BindInt64(2, *robot);
    for (;;) {
      ASSIGN_OR_RETURN(bool row, s->Step("GetTransitions"));
      if (!row) break;
      TransitionRow t;
      t.robot = s->ColumnInt32(0);
      t.seq = s->ColumnInt64(1);
      t.t_s = s->ColumnDouble(2);
      t.from_state = s->ColumnInt32(3);
      t.to_state = s->ColumnInt32(4);
      out.push_back(t);
    }
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

absl::StatusOr<std::vector<PlSample>> Database::ResamplePlPage(const ResampleQuery& q) {
  const double from_s = q.from_s, to_s = q.to_s, step_s = q.step_s;
  absl::StatusOr<int64_t> grid = GridPoints("ResamplePlPage", from_s, to_s, step_s);
  if (!grid.ok()) return grid.status();
  const int64_t points = *grid;
  const int64_t limit = q.limit < 0 ? std::numeric_limits<int64_t>::max() : q.limit;

  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * next_robot, m.Prepared(m.pl_next_robot));
  ASSIGN_OR_RETURN(Statement * page, m.Prepared(m.resample_page));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  RETURN_IF_ERROR(m.RequireRow(m.run_exists, q.run_id, "ResamplePlPage: run"));

  // The robot after `after` with change points (one seek), or none.
  const auto next = [&](int64_t after) -> absl::StatusOr<std::optional<int32_t>> {
    ScopedReset reset(*next_robot);
    next_robot->BindInt64(1, q.run_id);
    next_robot->BindInt64(2, after);
    ASSIGN_OR_RETURN(bool row, next_robot->Step("ResamplePlPage: next robot"));
    if (!row || next_robot->IsNull(0)) return std::optional<int32_t>();
    return std::optional<int32_t>(next_robot->ColumnInt32(0));
  };
  std::optional<int32_t> robot;
  if (q.robot.has_value()) {
    if (!q.after.has_value() || q.after->robot <= *q.robot) robot = q.robot;
  } else if (q.after.has_value()) {
    robot = q.after->robot;
  } else {
    ASSIGN_OR_RETURN(robot, next(static_cast<int64_t>(std::numeric_limits<int32_t>::min()) - 1));
  }
  std::vector<PlSample> out;
  while (robot.has_value() && static_cast<int64_t>(out.size()) < limit) {
    int64_t first = 0;
    if (q.after.has_value() && q.after->robot == *robot) first = std::max<int64_t>(0, q.after->index + 1);
    if (first < points) {
      ScopedReset reset(*page);
      page->BindInt64(1, q.run_id);
      page->BindDouble(2, from_s);
      page->BindDouble(3, step_s);
      page->BindInt64(4, points);
      page->BindInt64(5, *robot);
      page->BindInt64(6, first);
      page->BindInt64(7, limit - static_cast<int64_t>(out.size()));
      int64_t last_index = first - 1;
      for (;;) {
        ASSIGN_OR_RETURN(bool row, page->Step("ResamplePlPage"));
        if (!row) break;
        PlSample p;
        p.robot = *robot;
        p.index = page->ColumnInt64(0);
        p.t_s = page->ColumnDouble(1);
        p.changed_s = page->ColumnDouble(2);
        p.pl = page->ColumnDouble(3);
        p.tl_s = page->ColumnDouble(4);
        // LIMIT relies on grid order (the CROSS JOIN's loop order in SQLite): check it.
        if (p.index <= last_index) {
          return absl::InternalError("ResamplePlPage: grid points out of order");
        }
        last_index = p.index;
        out.push_back(p);
      }
    }
    if (q.robot.has_value()) break;
    ASSIGN_OR_RETURN(robot, next(*robot));
  }
  RETURN_IF_ERROR(txn.Commit());
  return out;
}

absl::StatusOr<ClaimedRuns> Database::ClaimQueuedRuns(int limit) {
  return ClaimQueuedRuns(limit, ClaimAs{});
}

absl::StatusOr<ClaimedRuns> Database::ClaimQueuedRuns(int limit, const ClaimAs& as) {
  RETURN_IF_ERROR(impl_->RequireWritable("ClaimQueuedRuns"));
  const bool place = !as.placement.kind.empty() || as.lease_id;
  if (limit < 0) return absl::InvalidArgumentError("ClaimQueuedRuns: negative limit");
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * next, m.Prepared(m.next_claim));
  ASSIGN_OR_RETURN(Statement * last_seq, m.Prepared(m.last_claim_seq));
  ASSIGN_OR_RETURN(Statement * head, m.Prepared(m.queue_head));
  ASSIGN_OR_RETURN(Statement * claim, m.Prepared(m.claim_run));
  ASSIGN_OR_RETURN(Statement * start, m.Prepared(m.start_experiment));
  ASSIGN_OR_RETURN(Statement * set_seq, m.Prepared(m.set_claim_seq));
  ASSIGN_OR_RETURN(Statement * set_placement, m.Prepared(m.set_placement));
  ClaimedRuns out;
  if (limit == 0) return out;
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kWrite));
  int64_t seq = 0;
  {
    ScopedReset reset(*last_seq);
    ASSIGN_OR_RETURN(bool row, last_seq->Step("ClaimQueuedRuns: last claim"));
    if (row) seq = last_seq->ColumnInt64(0);
  }
  const int64_t now = NowMs();
  // One run at a time, so that a batch is served round-robin too.
  for (int i = 0; i < limit; ++i) {
    int64_t experiment_id = 0;
    {
      ScopedReset reset(*next);
      ASSIGN_OR_RETURN(bool row, next->Step("ClaimQueuedRuns: next experiment"));
      if (!row) break;  // the queue is empty
      experiment_id = next->ColumnInt64(0);
    }
    RunRow r;
    {
      ScopedReset reset(*head);
      head->BindInt64(1, experiment_id);
      ASSIGN_OR_RETURN(bool row, head->Step("ClaimQueuedRuns: queue head"));
      if (!row) return absl::InternalError("ClaimQueuedRuns: experiment without a queued run");
      ASSIGN_OR_RETURN(r, ReadRun(*head));
    }
    {
      ScopedReset reset(*claim);
      claim->BindInt64(1, r.id);
      claim->BindInt64(2, now);
      RETURN_IF_ERROR(m.RunUpdate(*claim, r.id, "ClaimQueuedRuns: run"));
    }
    {
      ScopedReset reset(*start);
      start->BindInt64(1, experiment_id);
      RETURN_IF_ERROR(start->Run("ClaimQueuedRuns: experiment"));
      if (sqlite3_changes(m.db) > 0) out.started_experiments.push_back(experiment_id);
    }
    {
      ScopedReset reset(*set_seq);
      set_seq->BindInt64(1, experiment_id);
      set_seq->BindInt64(2, ++seq);
      RETURN_IF_ERROR(m.RunUpdate(*set_seq, experiment_id, "ClaimQueuedRuns: claim order"));
    }
    if (place) {
      r.placement = as.placement;
      r.lease_id = as.lease_id ? as.lease_id(r.id) : std::string();
      ScopedReset reset(*set_placement);
      set_placement->BindInt64(1, r.id);
      if (r.lease_id.empty()) {
        set_placement->BindNull(2);
      } else {
        set_placement->BindText(2, r.lease_id);
      }
      set_placement->BindText(3, r.placement.kind);
      set_placement->BindText(4, r.placement.host);
      set_placement->BindInt64(5, r.placement.pid);
      set_placement->BindText(6, r.placement.slurm_job_id);
      set_placement->BindText(7, r.placement.slurm_array_job_id);
      set_placement->BindText(8, r.placement.slurm_array_task_id);
      RETURN_IF_ERROR(m.RunUpdate(*set_placement, r.id, "ClaimQueuedRuns: placement"));
    }
    r.state = RunState::kRunning;
    r.started_at_ms = now;
    r.finished_at_ms.reset();
    r.error.clear();
    out.runs.push_back(std::move(r));
  }
  RETURN_IF_ERROR(Annotate(txn.Commit(), "ClaimQueuedRuns"));
  return out;
}

absl::StatusOr<std::map<int64_t, int64_t>> Database::RunsAheadInQueue(
    const std::vector<int64_t>& experiment_ids) {
  Impl& m = *impl_;
  std::map<int64_t, int64_t> out;
  if (experiment_ids.empty()) return out;
  ASSIGN_OR_RETURN(Statement * list, m.Prepared(m.queued_experiments));
  ASSIGN_OR_RETURN(Statement * last, m.Prepared(m.owner_last_claim));
  ASSIGN_OR_RETURN(Statement * count, m.Prepared(m.queued_runs_up_to));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kRead));
  // The experiments with a queued run, by owner, each owner's in its claim order: never claimed
  // first (the SQL's NULLs first), then the oldest latest claim, ties by id.
  struct Entry {
    int64_t id = 0;
    std::optional<int64_t> seq;
  };
  struct Owner {
    std::vector<Entry> entries;
    int64_t key = -1;     // its latest claim over all its experiments; -1 never
    int64_t queued = 0;   // its queued runs, counted up to `cap`
    size_t turn = 0;      // its position in the order of owners
  };
  std::map<std::string, Owner> owners;
  {
    ScopedReset reset(*list);
    for (;;) {
      ASSIGN_OR_RETURN(bool row, list->Step("RunsAheadInQueue: queued experiments"));
      if (!row) break;
      owners[list->ColumnText(1)].entries.push_back(
          Entry{list->ColumnInt64(0), list->ColumnOptionalInt64(2)});
    }
  }
  const auto before = [](const Entry& a, const Entry& b) {
    if (a.seq.has_value() != b.seq.has_value()) return !a.seq.has_value();
    if (a.seq != b.seq) return *a.seq < *b.seq;
    return a.id < b.id;
  };
  // An owner's k-th experiment waits k of its owner's turns, so no owner is asked for more than
  // the largest owner's number of experiments in runs.
  int64_t cap = 0;
  for (auto& [name, o] : owners) {
    std::sort(o.entries.begin(), o.entries.end(), before);
    cap = std::max<int64_t>(cap, static_cast<int64_t>(o.entries.size()));
  }
  std::vector<std::pair<std::pair<int64_t, int64_t>, Owner*>> order;  // ((key, candidate), owner)
  for (auto& [name, o] : owners) {
    {
      ScopedReset reset(*last);
      last->BindText(1, name);
      ASSIGN_OR_RETURN(bool row, last->Step("RunsAheadInQueue: owner's latest claim"));
      if (row && !last->IsNull(0)) o.key = last->ColumnInt64(0);
    }
    for (const Entry& e : o.entries) {
      if (o.queued >= cap) break;
      ScopedReset reset(*count);
      count->BindInt64(1, e.id);
      count->BindInt64(2, cap - o.queued);
      ASSIGN_OR_RETURN(bool row, count->Step("RunsAheadInQueue: queued runs"));
      if (row) o.queued += count->ColumnInt64(0);
    }
    order.push_back({{o.key, o.entries.front().id}, &o});
  }
  RETURN_IF_ERROR(txn.Commit());
  std::sort(order.begin(), order.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  for (size_t i = 0; i < order.size(); ++i) order[i].second->turn = i;
  std::map<int64_t, std::pair<const Owner*, int64_t>> where;  // id -> (owner, k)
  for (const auto& [name, o] : owners) {
    for (size_t k = 0; k < o.entries.size(); ++k) {
      where[o.entries[k].id] = {&o, static_cast<int64_t>(k)};
    }
  }
  for (int64_t id : experiment_ids) {
    auto it = where.find(id);
    if (it == where.end()) continue;
    const auto [mine, k] = it->second;
    int64_t ahead = k;  // its owner's turns before its own: one run of each earlier experiment
    for (const auto& [key, other] : order) {
      if (other == mine) continue;
      ahead += std::min(other->queued, other->turn < mine->turn ? k + 1 : k);
    }
    out[id] = ahead;
  }
  return out;
}

absl::StatusOr<std::vector<RunRow>> Database::RequeueRunningRuns() {
  ASSIGN_OR_RETURN(RecoveredRuns recovered, RecoverRunningRuns(0));
  return std::move(recovered.requeued);
}

absl::StatusOr<Database::RecoveredRuns> Database::RecoverRunningRuns(int quarantine_after) {
  RETURN_IF_ERROR(impl_->RequireWritable("RecoverRunningRuns"));
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * running, m.Prepared(m.running_runs));
  ASSIGN_OR_RETURN(Statement * requeue, m.Prepared(m.requeue_run));
  ASSIGN_OR_RETURN(Statement * crashes, m.Prepared(m.run_crashes));
  ASSIGN_OR_RETURN(Statement * quarantine, m.Prepared(m.quarantine_run));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kWrite));
  std::vector<RunRow> found;
  {
    ScopedReset reset(*running);
    for (;;) {
      ASSIGN_OR_RETURN(bool row, running->Step("RecoverRunningRuns: running runs"));
      if (!row) break;
      ASSIGN_OR_RETURN(RunRow r, ReadRun(*running));
      found.push_back(std::move(r));
    }
  }
  RecoveredRuns out;
  const int64_t now = NowMs();
  for (RunRow& r : found) {
    if (!r.lease_id.empty()) {  // a remote worker's lease: not this server's crash
      out.leased.push_back(std::move(r));
      continue;
    }
    RETURN_IF_ERROR(m.DeleteRunOutput(r.id, "RecoverRunningRuns: delete partial output"));
    int64_t before = 0;
    {
      ScopedReset reset(*crashes);
      crashes->BindInt64(1, r.id);
      ASSIGN_OR_RETURN(bool row, crashes->Step("RecoverRunningRuns: crashes"));
      if (row) before = crashes->ColumnInt64(0);
    }
    r.finished_at_ms.reset();
    r.simulated_s.reset();
    if (quarantine_after > 0 && before + 1 >= quarantine_after) {
      r.state = RunState::kFailed;
      r.finished_at_ms = now;
      r.error = Cat("quarantined: the server stopped without finishing this run (a crash or a "
                    "kill) ", before + 1, " times while it was RUNNING; it is not retried "
                    "(see the server log)");
      ScopedReset reset(*quarantine);
      quarantine->BindInt64(1, r.id);
      quarantine->BindInt64(2, now);
      quarantine->BindText(3, r.error);
      RETURN_IF_ERROR(m.RunUpdate(*quarantine, r.id, "RecoverRunningRuns: quarantine"));
      out.quarantined.push_back(std::move(r));
      continue;
    }
    ScopedReset reset(*requeue);
    requeue->BindInt64(1, r.id);
    requeue->BindInt64(2, quarantine_after > 0 ? 1 : 0);
    RETURN_IF_ERROR(m.RunUpdate(*requeue, r.id, "RecoverRunningRuns: run"));
    r.state = RunState::kQueued;
    out.requeued.push_back(std::move(r));
  }
  RETURN_IF_ERROR(Annotate(txn.Commit(), "RecoverRunningRuns"));
  return out;
}

absl::StatusOr<bool> Database::ReleaseLease(int64_t run_id, std::string_view lease_id) {
  RETURN_IF_ERROR(impl_->RequireWritable("ReleaseLease"));
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * release, m.Prepared(m.release_lease));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kWrite));
  RETURN_IF_ERROR(m.RequireRow(m.run_exists, run_id, "ReleaseLease: run"));
  bool changed = false;
  {
    ScopedReset reset(*release);
    release->BindInt64(1, run_id);
    release->BindText(2, lease_id);
    RETURN_IF_ERROR(release->Run("ReleaseLease: run"));
    changed = sqlite3_changes(m.db) > 0;
  }
  if (changed) RETURN_IF_ERROR(m.DeleteRunOutput(run_id, "ReleaseLease: delete partial output"));
  RETURN_IF_ERROR(Annotate(txn.Commit(), "ReleaseLease"));
  return changed;
}

absl::Status Database::BeginBatch() {
  RETURN_IF_ERROR(impl_->RequireWritable("BeginBatch"));
  if (sqlite3_get_autocommit(impl_->db) == 0) {
    return absl::FailedPreconditionError("BeginBatch: a transaction is already open");
  }
  return Annotate(Exec(impl_->db, "BEGIN IMMEDIATE"), "BeginBatch");
}

absl::Status Database::CommitBatch() { return Annotate(Exec(impl_->db, "COMMIT"), "CommitBatch"); }

void Database::RollbackBatch() {
  if (sqlite3_get_autocommit(impl_->db) == 0) {
    sqlite3_exec(impl_->db, "ROLLBACK", nullptr, nullptr, nullptr);
  }
}

absl::StatusOr<bool> Database::HasUnfinishedRuns(int64_t experiment_id) {
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->has_unfinished));
  ScopedReset reset(*s);
  s->BindInt64(1, experiment_id);
  ASSIGN_OR_RETURN(bool row, s->Step("HasUnfinishedRuns"));
  return row && s->ColumnInt64(0) != 0;
}

absl::StatusOr<std::vector<PlacementCount>> Database::ListRunningPlacements(
    int64_t experiment_id) {
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->running_placements));
  ScopedReset reset(*s);
  s->BindInt64(1, experiment_id);
  std::vector<PlacementCount> out;
  for (;;) {
    ASSIGN_OR_RETURN(bool row, s->Step("ListRunningPlacements"));
    if (!row) break;
    PlacementCount c;
    c.placement.kind = s->ColumnText(0);
    c.placement.host = s->ColumnText(1);
    c.placement.pid = s->ColumnInt64(2);
    c.placement.slurm_job_id = s->ColumnText(3);
    c.placement.slurm_array_job_id = s->ColumnText(4);
    c.placement.slurm_array_task_id = s->ColumnText(5);
    c.runs = s->ColumnInt64(6);
    out.push_back(std::move(c));
  }
  return out;
}

absl::StatusOr<int64_t> Database::CountQueuedRunsOfClient(const std::string& client) {
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * count, m.Prepared(m.count_queued_of_client));
  ScopedReset reset(*count);
  count->BindText(1, client);
  ASSIGN_OR_RETURN(bool row, count->Step("CountQueuedRunsOfClient"));
  return row ? count->ColumnInt64(0) : 0;
}

absl::StatusOr<RunCounts> Database::CancelExperiment(int64_t experiment_id) {
  RETURN_IF_ERROR(impl_->RequireWritable("CancelExperiment"));
  Impl& m = *impl_;
  ASSIGN_OR_RETURN(Statement * runs, m.Prepared(m.cancel_runs));
  ASSIGN_OR_RETURN(Statement * experiment, m.Prepared(m.cancel_experiment));
  ASSIGN_OR_RETURN(Transaction txn, Transaction::Begin(m.db, Transaction::Mode::kWrite));
  RETURN_IF_ERROR(m.RequireRow(m.experiment_exists, experiment_id, "CancelExperiment: experiment"));
  const int64_t now = NowMs();
  {
    ScopedReset reset(*experiment);
    experiment->BindInt64(1, experiment_id);
    experiment->BindInt64(2, now);
    RETURN_IF_ERROR(experiment->Run("CancelExperiment: experiment"));
  }
  if (sqlite3_changes(m.db) == 0) return m.CountRunsOf(experiment_id);  // terminal: unchanged
  ASSIGN_OR_RETURN(RunCounts before, m.CountRunsOf(experiment_id));
  {
    ScopedReset reset(*runs);
    runs->BindInt64(1, experiment_id);
    runs->BindInt64(2, now);
    RETURN_IF_ERROR(runs->Run("CancelExperiment: runs"));
  }
  RETURN_IF_ERROR(Annotate(txn.Commit(), "CancelExperiment"));
  return before;
}

absl::StatusOr<int64_t> Database::CountQueuedRuns() {
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->count_queued));
  ScopedReset reset(*s);
  ASSIGN_OR_RETURN(bool row, s->Step("CountQueuedRuns"));
  if (!row) return absl::InternalError("CountQueuedRuns: no row");
  return s->ColumnInt64(0);
}

absl::StatusOr<std::vector<ExperimentRow>> Database::ListUnfinishedExperiments() {
  ASSIGN_OR_RETURN(Statement * s, impl_->Prepared(impl_->unfinished_experiments));
  ScopedReset reset(*s);
  std::vector<ExperimentRow> out;
  for (;;) {
    ASSIGN_OR_RETURN(bool row, s->Step("ListUnfinishedExperiments"));
    if (!row) break;
    ASSIGN_OR_RETURN(ExperimentRow e, ReadExperiment(*s));
    out.push_back(std::move(e));
  }
  return out;
}

// --- Test peer ---

absl::Status DatabaseTestPeer::ApplyMigrations(Database& db,
                                               std::span<const Migration> migrations) {
  return storage::ApplyMigrations(db.impl_->db, migrations);
}

absl::StatusOr<std::vector<std::vector<std::string>>> DatabaseTestPeer::Query(
    Database& db, std::string_view sql) {
  ASSIGN_OR_RETURN(Statement s, Statement::Prepare(db.impl_->db, sql));
  std::vector<std::vector<std::string>> rows;
  for (;;) {
    ASSIGN_OR_RETURN(bool row, s.Step("Query"));
    if (!row) break;
    std::vector<std::string>& out = rows.emplace_back();
    const int n = sqlite3_column_count(s.get());
    for (int i = 0; i < n; ++i) out.push_back(s.IsNull(i) ? "NULL" : s.ColumnText(i));
  }
  return rows;
}

absl::Status DatabaseTestPeer::Exec(Database& db, std::string_view sql) {
  return storage::Exec(db.impl_->db, sql);
}

std::string_view DatabaseTestPeer::Sql(HotStatement statement) {
  switch (statement) {
    case HotStatement::kGetRun: return kGetRunSql;
    case HotStatement::kListRuns: return kListRunsSql;
    case HotStatement::kQueueHead: return kQueueHeadSql;
    case HotStatement::kSumRunRobots: return kSumRunRobotsSql;
    case HotStatement::kPlAtTime: return kPlAtTimeSql;
    case HotStatement::kTaskHistogram: return kTaskHistogramSql;
    case HotStatement::kTaskHistogramRuns: return kTaskHistogramRunsSql;
  }
  return {};
}

}  // namespace dolsim::storage

// SANET storage (schema version 3): migration from a version 2 file with data, the exact round
// trip of a SANET run's output, replacement and requeue, the entropy window, snapshot pages, the
// task histograms against a brute-force count, and the simulated time of a cancelled run.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <vector>

#include "dolsim/storage/database.h"
#include "storage/database_test_peer.h"
#include "storage/migrations.h"
#include "tests/storage/storage_test_util.h"

namespace dolsim::storage {
namespace {

using testing::Bits;
using testing::MakeExperiment;
using testing::MakeOutput;
using testing::MakeRuns;
using testing::OpenMigrated;
using testing::TempDbPath;

// robots x help densities x instances, as the SANET run plan stores them.
std::vector<RunRow> SanetRuns(const std::vector<int>& robots, const std::vector<double>& help,
                              int instances) {
  std::vector<RunRow> runs;
  for (int r : robots) {
    for (double h : help) {
      for (int k = 0; k < instances; ++k) {
        RunRow row;
        row.run_index = static_cast<int32_t>(runs.size());
        row.group_size = r;
        row.density = h;
        row.instance = k;
        row.run_seed = 0x9E3779B97F4A7C15ull * (runs.size() + 1);
        row.instance_seed = 1000 + static_cast<uint64_t>(k);
        runs.push_back(row);
      }
    }
  }
  return runs;
}

NewExperiment SanetExperiment() {
  NewExperiment e = MakeExperiment("sanet");
  e.kind = "sanet";
  e.spec_json = R"({"instances":2,"sanet":{"robots":[4]}})";
  return e;
}

// A synthetic SANET output: `agents` agents (the last `robots` are robots) snapshotted every
// `period` s, entropy every `period` s, deterministic in seed.
SanetRunOutput MakeSanetOutput(uint64_t seed, int agents, int robots, double duration,
                               double period) {
  uint64_t state = seed * 0x9E3779B97F4A7C15ull + 7;
  const auto uniform = [&state] {
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return static_cast<double>(state >> 11) * 0x1.0p-53;
  };
  SanetRunOutput out;
  out.wall_seconds = 0.5 + uniform();
  SanetResultRow& r = out.result;
  r.motes = agents - robots;
  r.robots = robots;
  r.simulated_s = duration;
  r.events = 123456789;
  r.entropy_method = "SINGLE_LINKAGE";
  r.lower_bound = uniform();
  r.upper_bound_estimate = 2 + uniform();
  r.final_entropy = 1 + uniform();
  r.delivery_ratio = uniform();
  r.help_raised = 3;
  r.help_served = 2;
  r.help_served_ratio = 2.0 / 3;
  r.median_time_to_serve_s = 100 * uniform();
  for (const char* type : {"TEMPERATURE", "SOUND", "HELLO"}) {
    out.packets.push_back({type, 10, 20, 5, 1, 2, 3, 4});
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  out.help = {{3, 10.5, 70.25, agents - 1}, {7, 20, nan, -1}, {3, 30, 90, agents - 2}};
  for (double t = 0; t <= duration + 1e-9; t += period) {
    out.entropy.push_back({t, uniform(), 2 * uniform()});
    for (int a = 0; a < agents; ++a) {
      TaskSnapshotRow s;
      s.t_s = t;
      s.agent = a;
      s.kind = a >= agents - robots ? 1 : 0;
      s.x_m = 500 * uniform();
      s.y_m = 500 * uniform();
      double sum = 0;
      for (double& p : s.p) sum += (p = uniform());
      for (double& p : s.p) p /= sum;
      if (a == 0) s.p = {1, 0, 0, 0};  // on the upper edge of the value range
      out.snapshots.push_back(s);
    }
  }
  return out;
}

class DatabaseSanetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    db_ = OpenMigrated(path_.path());
    ASSERT_NE(db_, nullptr);
    runs_ = SanetRuns({4, 8}, {25e-6, 50e-6}, 2);
    ASSERT_TRUE(db_->CreateExperiment(SanetExperiment(), runs_).ok());
  }
  TempDbPath path_;
  std::unique_ptr<Database> db_;
  std::vector<RunRow> runs_;
};

TEST_F(DatabaseSanetTest, StoresAndReadsBackASanetRunExactly) {
  const SanetRunOutput out = MakeSanetOutput(1, 29, 4, 600, 60);
  ASSERT_TRUE(db_->StoreSanetRunOutput(runs_[0].id, out).ok());
  absl::StatusOr<RunRow> run = db_->GetRun(runs_[0].id);
  ASSERT_TRUE(run.ok());
  EXPECT_EQ(run->state, RunState::kSucceeded);
  EXPECT_EQ(run->simulated_s, 600.0);
  EXPECT_EQ(Bits(*run->wall_seconds), Bits(out.wall_seconds));

  absl::StatusOr<SanetRunResultRow> got = db_->GetSanetRunResult(runs_[0].id);
  ASSERT_TRUE(got.ok()) << got.status();
  const SanetResultRow& a = got->result;
  const SanetResultRow& b = out.result;
  EXPECT_EQ(a.motes, 25);
  EXPECT_EQ(a.robots, 4);
  EXPECT_EQ(a.events, b.events);
  EXPECT_EQ(a.entropy_method, "SINGLE_LINKAGE");
  EXPECT_EQ(Bits(a.lower_bound), Bits(b.lower_bound));
  EXPECT_EQ(Bits(a.upper_bound_estimate), Bits(b.upper_bound_estimate));
  EXPECT_EQ(Bits(a.final_entropy), Bits(b.final_entropy));
  EXPECT_EQ(Bits(a.delivery_ratio), Bits(b.delivery_ratio));
  EXPECT_EQ(Bits(a.median_time_to_serve_s), Bits(b.median_time_to_serve_s));
  EXPECT_EQ(a.help_raised, 3);
  EXPECT_EQ(a.help_served, 2);
  ASSERT_EQ(got->packets.size(), 3u);
  EXPECT_EQ(got->packets[0].type, "HELLO");  // by type name
  EXPECT_EQ(got->packets[2].type, "TEMPERATURE");
  EXPECT_EQ(got->packets[2].collisions, 4);
  ASSERT_EQ(got->help.size(), 3u);
  EXPECT_EQ(got->help[0].served_s, 70.25);
  EXPECT_TRUE(std::isnan(got->help[1].served_s));
  EXPECT_EQ(got->help[1].robot, -1);

  absl::StatusOr<std::vector<EntropyRow>> entropy = db_->GetEntropyTrace(runs_[0].id);
  ASSERT_TRUE(entropy.ok());
  ASSERT_EQ(entropy->size(), out.entropy.size());
  for (size_t i = 0; i < out.entropy.size(); ++i) {
    EXPECT_EQ(Bits((*entropy)[i].t_s), Bits(out.entropy[i].t_s));
    EXPECT_EQ(Bits((*entropy)[i].single_linkage), Bits(out.entropy[i].single_linkage));
    EXPECT_EQ(Bits((*entropy)[i].balch_cu), Bits(out.entropy[i].balch_cu));
  }
  absl::StatusOr<std::vector<EntropyRow>> window = db_->GetEntropyTrace(runs_[0].id, 60, 180);
  ASSERT_TRUE(window.ok());
  ASSERT_EQ(window->size(), 3u);
  EXPECT_EQ((*window)[0].t_s, 60.0);
  EXPECT_EQ((*window)[2].t_s, 180.0);

  SnapshotQuery q;
  q.run_id = runs_[0].id;
  absl::StatusOr<std::vector<TaskSnapshotRow>> all = db_->GetTaskSnapshots(q);
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), out.snapshots.size());
  for (size_t i = 0; i < all->size(); ++i) {
    const TaskSnapshotRow& x = (*all)[i];
    const TaskSnapshotRow& y = out.snapshots[i];  // emitted in (t_s, agent) order
    EXPECT_EQ(Bits(x.t_s), Bits(y.t_s));
    EXPECT_EQ(x.agent, y.agent);
    EXPECT_EQ(x.kind, y.kind);
    EXPECT_EQ(Bits(x.x_m), Bits(y.x_m));
    for (size_t k = 0; k < 4; ++k) EXPECT_EQ(Bits(x.p[k]), Bits(y.p[k]));
  }
  // Keyset pages give the same rows; one agent's rows.
  std::vector<TaskSnapshotRow> paged;
  q.limit = 50;
  for (;;) {
    absl::StatusOr<std::vector<TaskSnapshotRow>> page = db_->GetTaskSnapshots(q);
    ASSERT_TRUE(page.ok());
    paged.insert(paged.end(), page->begin(), page->end());
    if (page->size() < 50u) break;
    q.after = KeyOf(page->back());
  }
  ASSERT_EQ(paged.size(), all->size());
  for (size_t i = 0; i < paged.size(); ++i) EXPECT_EQ(paged[i].agent, (*all)[i].agent);
  SnapshotQuery one;
  one.run_id = runs_[0].id;
  one.agent = 27;
  one.from_s = 100;
  absl::StatusOr<std::vector<TaskSnapshotRow>> agent = db_->GetTaskSnapshots(one);
  ASSERT_TRUE(agent.ok());
  ASSERT_EQ(agent->size(), 9u);  // 120 .. 600
  for (const TaskSnapshotRow& s : *agent) {
    EXPECT_EQ(s.agent, 27);
    EXPECT_EQ(s.kind, 1);
  }
}

TEST_F(DatabaseSanetTest, ReplacingAndRequeueingDiscardPartialRows) {
  ASSERT_TRUE(db_->StoreSanetRunOutput(runs_[1].id, MakeSanetOutput(2, 29, 4, 600, 60)).ok());
  const SanetRunOutput smaller = MakeSanetOutput(3, 29, 4, 300, 100);
  ASSERT_TRUE(db_->StoreSanetRunOutput(runs_[1].id, smaller).ok());
  EXPECT_EQ(db_->GetEntropyTrace(runs_[1].id)->size(), smaller.entropy.size());
  SnapshotQuery q;
  q.run_id = runs_[1].id;
  EXPECT_EQ(db_->GetTaskSnapshots(q)->size(), smaller.snapshots.size());

  // A run a crash left RUNNING with rows (written by an older binary, say): requeue drops them.
  ASSERT_TRUE(db_->SetRunState(runs_[1].id, RunState::kRunning).ok());
  absl::StatusOr<std::vector<RunRow>> requeued = db_->RequeueRunningRuns();
  ASSERT_TRUE(requeued.ok());
  ASSERT_EQ(requeued->size(), 1u);
  EXPECT_FALSE((*requeued)[0].simulated_s.has_value());
  EXPECT_FALSE(db_->GetRun(runs_[1].id)->simulated_s.has_value());
  EXPECT_TRUE(db_->GetEntropyTrace(runs_[1].id)->empty());
  EXPECT_TRUE(db_->GetTaskSnapshots(q)->empty());
  EXPECT_EQ(db_->GetSanetRunResult(runs_[1].id).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(DatabaseSanetTest, RefusesRepeatedSamplesAndUnknownRunsAtomically) {
  SanetRunOutput out = MakeSanetOutput(4, 5, 4, 120, 60);
  out.entropy.push_back(out.entropy.front());  // t_s repeated
  EXPECT_EQ(db_->StoreSanetRunOutput(runs_[2].id, out).code(),
            absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(db_->GetRun(runs_[2].id)->state, RunState::kQueued);
  EXPECT_EQ(db_->GetSanetRunResult(runs_[2].id).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(db_->StoreSanetRunOutput(9999, MakeSanetOutput(4, 5, 4, 120, 60)).code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(db_->GetEntropyTrace(9999).status().code(), absl::StatusCode::kNotFound);
  SnapshotQuery q;
  q.run_id = 9999;
  EXPECT_EQ(db_->GetTaskSnapshots(q).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(DatabaseSanetTest, TaskHistogramsMatchABruteForceCount) {
  // Cell (4 robots, 25e-6): runs 0 and 1; the other cells get outputs that must not count.
  std::vector<SanetRunOutput> outs;
  for (size_t i = 0; i < runs_.size(); ++i) {
    outs.push_back(MakeSanetOutput(10 + i, 29, 4, 600, 60));
    ASSERT_TRUE(db_->StoreSanetRunOutput(runs_[i].id, outs.back()).ok());
  }
  for (const std::optional<int32_t> kind : {std::optional<int32_t>(), std::optional<int32_t>(1)}) {
    TaskHistogramQuery q;
    q.experiment_id = runs_[0].experiment_id;
    q.robots = 4;
    q.help_density = 25e-6;
    q.kind = kind;
    q.time_bin_s = 250;
    q.time_bins = 3;  // [0, 250), [250, 500), [500, 600]
    q.value_min = 0;
    q.value_max = 1;
    q.value_bins = 7;
    absl::StatusOr<TaskHistograms> h = db_->GetTaskHistograms(q);
    ASSERT_TRUE(h.ok()) << h.status();
    EXPECT_EQ(h->runs, 2);
    std::array<std::vector<int32_t>, 4> want;
    for (auto& w : want) w.assign(21, 0);
    for (size_t i : {0u, 1u}) {
      for (const TaskSnapshotRow& s : outs[i].snapshots) {
        if (kind.has_value() && s.kind != *kind) continue;
        const int tb = std::min(2, static_cast<int>(s.t_s / 250));
        for (size_t k = 0; k < 4; ++k) {
          const int vb = std::clamp(static_cast<int>(s.p[k] / (1.0 / 7)), 0, 6);
          ++want[k][static_cast<size_t>(tb * 7 + vb)];
        }
      }
    }
    for (size_t k = 0; k < 4; ++k) EXPECT_EQ(h->counts[k], want[k]) << "task " << k;
  }
  TaskHistogramQuery bad;
  bad.experiment_id = runs_[0].experiment_id;
  bad.time_bin_s = 0;
  bad.time_bins = 1;
  bad.value_bins = 1;
  EXPECT_EQ(db_->GetTaskHistograms(bad).status().code(), absl::StatusCode::kInvalidArgument);
  bad.time_bin_s = 10;
  bad.experiment_id = 999;
  EXPECT_EQ(db_->GetTaskHistograms(bad).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(DatabaseSanetTest, ACancelledRunKeepsTheSimulatedTimeItReached) {
  ASSERT_TRUE(db_->SetRunState(runs_[3].id, RunState::kRunning).ok());
  ASSERT_TRUE(db_->CancelExperiment(runs_[3].experiment_id).ok());
  ASSERT_TRUE(db_->SetRunSimulatedS(runs_[3].id, 123.5).ok());
  absl::StatusOr<RunRow> run = db_->GetRun(runs_[3].id);
  ASSERT_TRUE(run.ok());
  EXPECT_EQ(run->state, RunState::kCancelled);
  EXPECT_EQ(run->simulated_s, 123.5);
  EXPECT_FALSE(db_->GetRun(runs_[0].id)->simulated_s.has_value());  // never ran
  EXPECT_EQ(db_->SetRunSimulatedS(9999, 1).code(), absl::StatusCode::kNotFound);
}

TEST(DatabaseSanetMigrationTest, VersionTwoFilesMigrateWithTheirData) {
  TempDbPath path;
  int64_t foraging_run = 0;
  {
    auto db = Database::Open(path.path());
    ASSERT_TRUE(db.ok());
    const auto migrations = SchemaMigrations();
    ASSERT_TRUE(DatabaseTestPeer::ApplyMigrations(**db, migrations.first(2)).ok());
    ASSERT_TRUE(DatabaseTestPeer::Exec(**db, "PRAGMA journal_mode = WAL").ok());
    const std::vector<int64_t> run_ids =
        testing::InsertLegacyExperiment<DatabaseTestPeer>(**db, 2);
    ASSERT_EQ(run_ids.size(), 2u);
    foraging_run = run_ids[0];
    // A finished run, written the way version 2 wrote it (no simulated_s column yet).
    ASSERT_TRUE(DatabaseTestPeer::Exec(
                    **db, "INSERT INTO run_results VALUES (" + std::to_string(foraging_run) +
                              ", 3, 2, 100.0, 0.02, 2400.0); UPDATE runs SET state = 'SUCCEEDED' "
                              "WHERE id = " + std::to_string(foraging_run))
                    .ok());
    ASSERT_EQ(*(*db)->SchemaVersion(), 2);
  }
  auto db = OpenMigrated(path.path());
  ASSERT_NE(db, nullptr);
  EXPECT_EQ(*db->SchemaVersion(), LatestSchemaVersion());
  EXPECT_GE(LatestSchemaVersion(), 3);
  absl::StatusOr<RunRow> run = db->GetRun(foraging_run);
  ASSERT_TRUE(run.ok()) << run.status();
  EXPECT_EQ(run->state, RunState::kSucceeded);
  EXPECT_FALSE(run->simulated_s.has_value());  // NULL for rows from before version 3
  EXPECT_EQ(db->GetRunResult(foraging_run)->prey_retrieved, 2);
  EXPECT_EQ(*db->CountQueuedRuns(), 1);
  // The new tables work on the migrated file, and STRICT refuses a wrong type.
  std::vector<RunRow> sanet = SanetRuns({4}, {50e-6}, 1);
  ASSERT_TRUE(db->CreateExperiment(SanetExperiment(), sanet).ok());
  ASSERT_TRUE(db->StoreSanetRunOutput(sanet[0].id, MakeSanetOutput(5, 29, 4, 120, 60)).ok());
  EXPECT_EQ(db->GetEntropyTrace(sanet[0].id)->size(), 3u);
  EXPECT_FALSE(DatabaseTestPeer::Exec(*db, "INSERT INTO sanet_entropy VALUES (" +
                                               std::to_string(sanet[0].id) + ", 'x', 1, 2)")
                   .ok());
  // A foraging output stored now records its simulated time.
  ASSERT_TRUE(db->StoreRunOutput(foraging_run, MakeOutput(1, 2, 10, 5, 2400)).ok());
  EXPECT_EQ(db->GetRun(foraging_run)->simulated_s, 2400.0);
}

}  // namespace
}  // namespace dolsim::storage

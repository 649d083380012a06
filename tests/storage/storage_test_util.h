// Helpers shared by the storage tests: temporary database files, a small experiment expansion
// and synthetic run outputs.
#pragma once

#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "dolsim/storage/database.h"
#include "storage/database_test_peer.h"

namespace dolsim::storage::testing {

inline uint64_t Bits(double v) { return std::bit_cast<uint64_t>(v); }

// A database file in the test temp dir, removed (with -wal and -shm) on destruction.
class TempDbPath {
 public:
  TempDbPath() {
    static std::atomic<int> counter{0};
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = (std::filesystem::path(::testing::TempDir()) /
             (std::string("dolsim_storage_") + info->test_suite_name() + "_" + info->name() + "_" +
              std::to_string(::getpid()) + "_" + std::to_string(counter++) + ".db"))
                .string();
    Remove();
  }
  ~TempDbPath() { Remove(); }
  const std::string& path() const { return path_; }

 private:
  void Remove() {
    std::error_code ec;
    for (const char* suffix : {"", "-wal", "-shm", "-journal"}) {
      std::filesystem::remove(path_ + suffix, ec);
    }
  }
  std::string path_;
};

inline std::unique_ptr<Database> OpenMigrated(const std::string& path) {
  auto db = Database::Open(path);
  EXPECT_TRUE(db.ok()) << db.status();
  if (!db.ok()) return nullptr;
  const absl::Status st = (*db)->Migrate();
  EXPECT_TRUE(st.ok()) << st;
  return *std::move(db);
}

// The text of SQLite's EXPLAIN QUERY PLAN for sql, one line a plan row (its detail column).
inline std::string QueryPlan(Database& db, std::string_view sql) {
  auto rows = DatabaseTestPeer::Query(db, std::string("EXPLAIN QUERY PLAN ") + std::string(sql));
  EXPECT_TRUE(rows.ok()) << rows.status();
  std::string text;
  if (rows.ok()) {
    for (const auto& row : *rows) text += row.back() + "\n";
  }
  return text;
}

// Overwrites 8 KiB in the middle of a closed database file with garbage, so that
// PRAGMA quick_check fails. The file must be larger than 64 KiB.
inline void CorruptMiddleOfFile(const std::string& path) {
  const auto size = std::filesystem::file_size(path);
  ASSERT_GT(size, 64u * 1024);
  const int fd = ::open(path.c_str(), O_WRONLY);
  ASSERT_GE(fd, 0);
  const std::string garbage(8192, '\x5a');
  const ssize_t written =
      ::pwrite(fd, garbage.data(), garbage.size(), static_cast<off_t>(size / 2));
  ::close(fd);
  ASSERT_EQ(written, static_cast<ssize_t>(garbage.size()));
}

inline NewExperiment MakeExperiment(std::string name = "test", uint64_t seed = 42) {
  NewExperiment e;
  e.name = std::move(name);
  e.spec_json = R"({"name":"test","seed":"42","instances":2,"foraging":{"robot":"SBOT"}})";
  e.seed = seed;
  return e;
}

// policies x group sizes x densities x instances, in that nesting order.
inline std::vector<RunRow> MakeRuns(const std::vector<std::string>& policies,
                                    const std::vector<int>& group_sizes,
                                    const std::vector<double>& densities, int instances) {
  std::vector<RunRow> runs;
  for (const std::string& policy : policies) {
    for (int g : group_sizes) {
      for (double d : densities) {
        for (int k = 0; k < instances; ++k) {
          RunRow r;
          r.run_index = static_cast<int32_t>(runs.size());
          r.policy = policy;
          r.robot_kind = "SBOT";
          r.fidelity = "PLANAR";
          r.group_size = g;
          r.density = d;
          r.instance = k;
          r.run_seed = 0x9E3779B97F4A7C15ull * (runs.size() + 1);  // high bit set for some
          r.instance_seed = 0xFFFFFFFFFFFFFFFFull - static_cast<uint64_t>(k);
          runs.push_back(r);
        }
      }
    }
  }
  return runs;
}

// A synthetic output: robots 0..group_size-1, change points spread over [0, duration_s], each
// robot reporting its initial value at t = 0. Deterministic in seed.
inline RunOutput MakeOutput(uint64_t seed, int group_size, int changes, int transitions,
                            double duration_s = 2400.0, bool time_based = false) {
  uint64_t state = seed * 0x9E3779B97F4A7C15ull + 1;
  const auto next = [&state] {
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return state;
  };
  const auto uniform = [&] { return static_cast<double>(next() >> 11) * 0x1.0p-53; };
  RunOutput out;
  out.wall_seconds = 1.0 + uniform();
  out.result.prey_appeared = 20 + static_cast<int>(next() % 10);
  out.result.prey_retrieved = 10 + static_cast<int>(next() % 10);
  out.result.group_duty_time_s = 1000.0 * uniform();
  out.result.efficiency = out.result.prey_retrieved / out.result.group_duty_time_s;
  out.result.simulated_s = duration_s;
  for (int r = 0; r < group_size; ++r) {
    RobotResultRow rr;
    rr.robot = r;
    rr.speed_factor = 0.5 + uniform();
    rr.retrieved = static_cast<int32_t>(next() % 7);
    rr.failures = static_cast<int32_t>(next() % 5);
    rr.duty_time_s = duration_s * uniform();
    rr.final_pl = 0.05 * uniform();
    rr.final_mean_rest_s = 1.0 / rr.final_pl;
    rr.final_class = static_cast<RobotClass>(next() % 3);
    out.result.robots.push_back(rr);
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int r = 0; r < group_size && r < changes; ++r) {
    out.pl_changes.push_back({r, 0.0, 0, 0.033, time_based ? 30.0 : nan});
  }
  // Times increase per robot; robots interleave as in an engine's batches.
  std::vector<double> t(static_cast<size_t>(group_size), 0.0);
  const double mean_gap = duration_s * group_size / std::max(1, changes);
  while (static_cast<int>(out.pl_changes.size()) < changes) {
    const int r = static_cast<int>(next() % static_cast<uint64_t>(group_size));
    t[static_cast<size_t>(r)] += mean_gap * uniform();
    const double pl = 0.0015 + 0.0485 * uniform();
    out.pl_changes.push_back({r, t[static_cast<size_t>(r)], 0, pl, time_based ? 1.0 / pl : nan});
  }
  double tt = 0;
  for (int i = 0; i < transitions; ++i) {
    tt += duration_s / std::max(1, transitions) * uniform();
    const int r = static_cast<int>(next() % static_cast<uint64_t>(group_size));
    out.transitions.push_back(
        {r, 0, tt, static_cast<int32_t>(next() % 5), static_cast<int32_t>(next() % 5)});
  }
  return out;
}

}  // namespace dolsim::storage::testing

namespace dolsim::storage::testing {

// An experiment with `runs` QUEUED runs written by raw SQL, as every schema version from 1 to 8
// can hold it (for migration tests: CreateExperiment writes the latest schema's tables; version 9
// moved the factor columns out of runs). Returns the
// run ids in run_index order, or an empty vector after a failure (reported).
template <typename Peer>
std::vector<int64_t> InsertLegacyExperiment(Database& db, int runs) {
  std::string sql =
      "INSERT INTO experiments (name, kind, spec_json, seed, state, created_at_ms) "
      "VALUES ('legacy', 'foraging', '{}', 42, 'QUEUED', 0);";
  for (int i = 0; i < runs; ++i) {
    sql += "INSERT INTO runs (experiment_id, run_index, state, policy, robot_kind, fidelity, "
           "group_size, density, instance, speed_factors, run_seed, instance_seed) VALUES "
           "((SELECT max(id) FROM experiments), " + std::to_string(i) +
           ", 'QUEUED', 'VARIABLE_DELTA', 'SBOT', 'PLANAR', 2, 0.01, " + std::to_string(i) +
           ", '[]', " + std::to_string(1000 + i) + ", " + std::to_string(2000 + i) + ");";
  }
  const absl::Status st = Peer::Exec(db, sql);
  EXPECT_TRUE(st.ok()) << st;
  if (!st.ok()) return {};
  auto rows = Peer::Query(db,
                          "SELECT id FROM runs WHERE experiment_id = (SELECT max(id) FROM "
                          "experiments) ORDER BY run_index");
  EXPECT_TRUE(rows.ok()) << rows.status();
  std::vector<int64_t> ids;
  if (rows.ok()) {
    for (const auto& row : *rows) ids.push_back(std::stoll(row[0]));
  }
  return ids;
}

}  // namespace dolsim::storage::testing

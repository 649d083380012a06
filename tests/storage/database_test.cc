// Tests storage/database.cc: writes, round trips, queries, pagination, errors, timing.
#include "dolsim/storage/database.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <limits>
#include <map>
#include <tuple>

#include "storage/database_test_peer.h"
#include "tests/storage/storage_test_util.h"

namespace dolsim::storage {
namespace {

using testing::Bits;
using testing::MakeExperiment;
using testing::MakeOutput;
using testing::MakeRuns;
using testing::OpenMigrated;
using testing::TempDbPath;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string QueryOne(Database& db, std::string_view sql) {
  auto rows = DatabaseTestPeer::Query(db, sql);
  EXPECT_TRUE(rows.ok()) << rows.status();
  if (!rows.ok() || rows->empty() || rows->front().empty()) return "<none>";
  return rows->front().front();
}

int64_t CountRows(Database& db, std::string_view table) {
  return std::stoll(QueryOne(db, std::string("SELECT count(*) FROM ") + std::string(table)));
}

// Doubles equal bit for bit, except that any NaN equals any NaN.
void ExpectSameDouble(double expected, double actual, std::string_view what) {
  if (std::isnan(expected)) {
    EXPECT_TRUE(std::isnan(actual)) << what << ": " << actual;
  } else {
    EXPECT_EQ(Bits(expected), Bits(actual)) << what << ": " << expected << " vs " << actual;
  }
}

class DatabaseTest : public ::testing::Test {
 protected:
  void SetUp() override {
    db_ = OpenMigrated(path_.path());
    ASSERT_NE(db_, nullptr);
  }
  // Creates an experiment with the given runs; returns its id.
  int64_t Create(std::vector<RunRow>& runs, NewExperiment e = MakeExperiment()) {
    auto id = db_->CreateExperiment(e, runs);
    EXPECT_TRUE(id.ok()) << id.status();
    return id.ok() ? *id : -1;
  }

  TempDbPath path_;
  std::unique_ptr<Database> db_;
};

// --- CreateExperiment ---

TEST_F(DatabaseTest, CreateExperimentStoresExperimentAndRuns) {
  auto runs = MakeRuns({"VARIABLE_DELTA", "ALLIANCE"}, {2, 4}, {0.01, 0.02}, 3);
  runs[5].speed_factors = {1.0, 0.1, 1.0 / 3.0, 1e-300};
  NewExperiment e = MakeExperiment("sweep", 0xFFFFFFFFFFFFFFFFull);
  e.request_id = "req-1";
  const int64_t id = Create(runs, e);
  ASSERT_GT(id, 0);

  auto got = db_->GetExperiment(id);
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->id, id);
  EXPECT_EQ(got->name, "sweep");
  EXPECT_EQ(got->kind, "foraging");
  EXPECT_EQ(got->spec_json, e.spec_json);
  EXPECT_EQ(got->seed, 0xFFFFFFFFFFFFFFFFull);
  EXPECT_EQ(got->request_id, "req-1");
  EXPECT_EQ(got->state, RunState::kQueued);
  EXPECT_GT(got->created_at_ms, 1'600'000'000'000);
  EXPECT_FALSE(got->finished_at_ms.has_value());
  auto by_request = db_->FindExperimentByRequestId("req-1");
  ASSERT_TRUE(by_request.ok());
  EXPECT_EQ(by_request->id, id);

  auto stored = db_->ListRuns(id);
  ASSERT_TRUE(stored.ok()) << stored.status();
  ASSERT_EQ(stored->size(), runs.size());
  for (size_t i = 0; i < runs.size(); ++i) {
    const RunRow& a = runs[i];
    const RunRow& b = (*stored)[i];
    EXPECT_GT(a.id, 0);
    EXPECT_EQ(a.id, b.id);
    EXPECT_EQ(b.experiment_id, id);
    EXPECT_EQ(b.run_index, static_cast<int32_t>(i));
    EXPECT_EQ(b.state, RunState::kQueued);
    EXPECT_EQ(b.policy, a.policy);
    EXPECT_EQ(b.robot_kind, "SBOT");
    EXPECT_EQ(b.fidelity, "PLANAR");
    EXPECT_EQ(b.group_size, a.group_size);
    EXPECT_EQ(Bits(b.density), Bits(a.density));
    EXPECT_EQ(b.instance, a.instance);
    ASSERT_EQ(b.speed_factors.size(), a.speed_factors.size());
    for (size_t k = 0; k < a.speed_factors.size(); ++k) {
      EXPECT_EQ(Bits(b.speed_factors[k]), Bits(a.speed_factors[k]));
    }
    EXPECT_EQ(b.run_seed, a.run_seed);
    EXPECT_EQ(b.instance_seed, a.instance_seed);
    EXPECT_FALSE(b.started_at_ms.has_value());
    EXPECT_FALSE(b.wall_seconds.has_value());
    EXPECT_TRUE(b.error.empty());
  }
  EXPECT_EQ(QueryOne(*db_, "SELECT f.speed_factors FROM runs AS r JOIN foraging_factors AS f "
                           "ON f.run_id = r.id WHERE r.run_index = 5"),
            "[1,0.1,0.3333333333333333,1e-300]");
  auto counts = db_->CountRuns(id);
  ASSERT_TRUE(counts.ok());
  EXPECT_EQ(counts->queued, 24);
  EXPECT_EQ(counts->total(), 24);
}

TEST_F(DatabaseTest, CreateExperimentIsAllOrNothing) {
  auto ok_runs = MakeRuns({"LI"}, {2}, {0.01}, 2);
  ASSERT_GT(Create(ok_runs), 0);
  const int64_t experiments_before = CountRows(*db_, "experiments");
  const int64_t runs_before = CountRows(*db_, "runs");

  // The last run row repeats a run_index: the UNIQUE key fails after 99 runs went in.
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {2, 4}, {0.01, 0.02, 0.03, 0.04, 0.05}, 10);
  runs.back().run_index = 3;
  const auto copy = runs;
  auto id = db_->CreateExperiment(MakeExperiment("dup"), runs);
  EXPECT_EQ(id.status().code(), absl::StatusCode::kAlreadyExists) << id.status();
  EXPECT_NE(id.status().message().find("run 99"), std::string_view::npos) << id.status();
  EXPECT_EQ(CountRows(*db_, "experiments"), experiments_before);
  EXPECT_EQ(CountRows(*db_, "runs"), runs_before);
  for (size_t i = 0; i < runs.size(); ++i) EXPECT_EQ(runs[i].id, copy[i].id);  // untouched

  // A CHECK violation in the last row.
  runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 5);
  runs.back().group_size = 0;
  id = db_->CreateExperiment(MakeExperiment("check"), runs);
  EXPECT_EQ(id.status().code(), absl::StatusCode::kInvalidArgument) << id.status();
  EXPECT_EQ(CountRows(*db_, "experiments"), experiments_before);
  EXPECT_EQ(CountRows(*db_, "runs"), runs_before);

  // A value refused before the transaction.
  runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 2);
  runs.back().speed_factors = {1.0, kNaN};
  EXPECT_EQ(db_->CreateExperiment(MakeExperiment(), runs).status().code(),
            absl::StatusCode::kInvalidArgument);
  // Invalid spec JSON.
  NewExperiment bad = MakeExperiment();
  bad.spec_json = "{not json";
  EXPECT_EQ(db_->CreateExperiment(bad, runs).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CountRows(*db_, "experiments"), experiments_before);
  EXPECT_EQ(CountRows(*db_, "runs"), runs_before);

  // The store is still usable.
  runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 2);
  EXPECT_GT(Create(runs), 0);
}

TEST_F(DatabaseTest, DuplicateRequestIdIsAlreadyExists) {
  NewExperiment e = MakeExperiment();
  e.request_id = "same";
  std::vector<RunRow> runs;
  ASSERT_GT(Create(runs, e), 0);
  auto again = db_->CreateExperiment(e, runs);
  EXPECT_EQ(again.status().code(), absl::StatusCode::kAlreadyExists) << again.status();
  e.request_id.reset();  // NULL request ids never clash
  EXPECT_GT(Create(runs, e), 0);
  EXPECT_GT(Create(runs, e), 0);
}

// --- StoreRunOutput ---

TEST_F(DatabaseTest, StoreRunOutputRoundTripIsExact) {
  auto runs = MakeRuns({"ALLIANCE"}, {3}, {0.01}, 1);
  ASSERT_GT(Create(runs), 0);
  const int64_t run_id = runs[0].id;

  RunOutput out = MakeOutput(7, 3, 500, 300, 2400.0, /*time_based=*/true);
  // Awkward doubles in every kind of column.
  out.result.group_duty_time_s = 0.1 + 0.2;
  out.result.efficiency = std::nextafter(1.0 / 3.0, 1.0);
  out.result.simulated_s = 4.9406564584124654e-324;  // smallest denormal
  out.result.robots[0].final_mean_rest_s = std::numeric_limits<double>::infinity();
  out.result.robots[1].duty_time_s = 1.7976931348623157e308;
  out.result.robots[2].speed_factor = 3.0;  // integral REAL: SQLite stores it as an integer
  out.result.robots[2].final_pl = -0.0;     // documented: reads back as +0.0
  out.pl_changes[3].tl_s = kNaN;
  out.pl_changes[4].tl_s = 1e-310;
  out.pl_changes[5].pl = 0.030000000000000002;
  ASSERT_TRUE(db_->StoreRunOutput(run_id, out).ok());

  auto run = db_->GetRun(run_id);
  ASSERT_TRUE(run.ok());
  EXPECT_EQ(run->state, RunState::kSucceeded);
  ASSERT_TRUE(run->wall_seconds.has_value());
  EXPECT_EQ(Bits(*run->wall_seconds), Bits(out.wall_seconds));
  EXPECT_TRUE(run->finished_at_ms.has_value());

  auto result = db_->GetRunResult(run_id);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->run_id, run_id);
  EXPECT_EQ(result->prey_appeared, out.result.prey_appeared);
  EXPECT_EQ(result->prey_retrieved, out.result.prey_retrieved);
  ExpectSameDouble(out.result.group_duty_time_s, result->group_duty_time_s, "duty");
  ExpectSameDouble(out.result.efficiency, result->efficiency, "efficiency");
  ExpectSameDouble(out.result.simulated_s, result->simulated_s, "simulated");
  ASSERT_EQ(result->robots.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    const RobotResultRow& a = out.result.robots[i];
    const RobotResultRow& b = result->robots[i];
    EXPECT_EQ(a.robot, b.robot);
    ExpectSameDouble(a.speed_factor, b.speed_factor, "speed_factor");
    EXPECT_EQ(a.retrieved, b.retrieved);
    EXPECT_EQ(a.failures, b.failures);
    ExpectSameDouble(a.duty_time_s, b.duty_time_s, "duty_time");
    if (i == 2) {
      EXPECT_EQ(Bits(b.final_pl), Bits(0.0));  // -0.0 -> +0.0, the one documented exception
    } else {
      ExpectSameDouble(a.final_pl, b.final_pl, "final_pl");
    }
    ExpectSameDouble(a.final_mean_rest_s, b.final_mean_rest_s, "mean_rest");
    EXPECT_EQ(a.final_class, b.final_class);
  }

  // Change points come back in key order (robot, t_s, seq) with seq = emission index.
  auto changes = db_->GetPlChanges({.run_id = run_id});
  ASSERT_TRUE(changes.ok()) << changes.status();
  ASSERT_EQ(changes->size(), out.pl_changes.size());
  std::vector<std::tuple<int32_t, double, int64_t>> order;
  for (size_t i = 0; i < out.pl_changes.size(); ++i) {
    order.emplace_back(out.pl_changes[i].robot, out.pl_changes[i].t_s, static_cast<int64_t>(i));
  }
  std::sort(order.begin(), order.end());
  for (size_t i = 0; i < order.size(); ++i) {
    const PlChangeRow& got = (*changes)[i];
    const auto [robot, t, seq] = order[i];
    const PlChangeRow& want = out.pl_changes[static_cast<size_t>(seq)];
    EXPECT_EQ(got.robot, robot);
    EXPECT_EQ(got.seq, seq);
    ExpectSameDouble(want.t_s, got.t_s, "t_s");
    ExpectSameDouble(want.pl, got.pl, "pl");
    ExpectSameDouble(want.tl_s, got.tl_s, "tl_s");
  }
  // NaN T_l is NULL in the file, and only that one.
  EXPECT_EQ(QueryOne(*db_, "SELECT count(*) FROM pl_changes WHERE tl_s IS NULL"), "1");
  EXPECT_EQ(QueryOne(*db_, "SELECT seq FROM pl_changes WHERE tl_s IS NULL"), "3");

  auto transitions = db_->GetTransitions(run_id, std::nullopt);
  ASSERT_TRUE(transitions.ok());
  ASSERT_EQ(transitions->size(), out.transitions.size());
  for (const TransitionRow& t : *transitions) {
    const TransitionRow& want = out.transitions[static_cast<size_t>(t.seq)];
    EXPECT_EQ(t.robot, want.robot);
    ExpectSameDouble(want.t_s, t.t_s, "transition t_s");
    EXPECT_EQ(t.from_state, want.from_state);
    EXPECT_EQ(t.to_state, want.to_state);
  }
  for (size_t i = 1; i < transitions->size(); ++i) {
    const auto& a = (*transitions)[i - 1];
    const auto& b = (*transitions)[i];
    EXPECT_TRUE(std::tie(a.robot, a.seq) < std::tie(b.robot, b.seq));
  }
  auto one = db_->GetTransitions(run_id, 1);
  ASSERT_TRUE(one.ok());
  for (const TransitionRow& t : *one) EXPECT_EQ(t.robot, 1);
}

TEST_F(DatabaseTest, NaNTlReadsBackAsNaNForProbabilityRules) {
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 1);
  ASSERT_GT(Create(runs), 0);
  const RunOutput out = MakeOutput(3, 2, 50, 10);
  ASSERT_TRUE(db_->StoreRunOutput(runs[0].id, out).ok());
  EXPECT_EQ(QueryOne(*db_, "SELECT count(*) FROM pl_changes WHERE tl_s IS NOT NULL"), "0");
  auto changes = db_->GetPlChanges({.run_id = runs[0].id});
  ASSERT_TRUE(changes.ok());
  ASSERT_EQ(changes->size(), 50u);
  for (const PlChangeRow& c : *changes) EXPECT_TRUE(std::isnan(c.tl_s));
}

TEST_F(DatabaseTest, StoreRunOutputReplacesPreviousData) {
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {4}, {0.01}, 2);
  ASSERT_GT(Create(runs), 0);
  const int64_t run_id = runs[0].id;
  const int64_t other_id = runs[1].id;
  ASSERT_TRUE(db_->StoreRunOutput(other_id, MakeOutput(99, 4, 100, 40)).ok());

  // A first, larger attempt (as if a run was stored and then re-run).
  ASSERT_TRUE(db_->StoreRunOutput(run_id, MakeOutput(1, 4, 2000, 500)).ok());
  // Partial leftovers of an interrupted writer: rows at keys the new output does not have.
  ASSERT_TRUE(DatabaseTestPeer::Exec(*db_, "INSERT INTO pl_changes VALUES (" +
                                               std::to_string(run_id) +
                                               ", 9, 5.0, 123456, 0.5, NULL)")
                  .ok());
  const RunOutput second = MakeOutput(2, 2, 30, 7);
  ASSERT_TRUE(db_->SetRunState(run_id, RunState::kRunning).ok());
  ASSERT_TRUE(db_->StoreRunOutput(run_id, second).ok());

  auto result = db_->GetRunResult(run_id);
  ASSERT_TRUE(result.ok());
  EXPECT_EQ(result->robots.size(), 2u);
  EXPECT_EQ(result->prey_appeared, second.result.prey_appeared);
  auto changes = db_->GetPlChanges({.run_id = run_id});
  ASSERT_TRUE(changes.ok());
  EXPECT_EQ(changes->size(), 30u);
  for (const PlChangeRow& c : *changes) EXPECT_LT(c.robot, 2);
  auto transitions = db_->GetTransitions(run_id, std::nullopt);
  ASSERT_TRUE(transitions.ok());
  EXPECT_EQ(transitions->size(), 7u);
  EXPECT_EQ(db_->GetRun(run_id)->state, RunState::kSucceeded);
  // The other run is untouched.
  EXPECT_EQ(db_->GetPlChanges({.run_id = other_id})->size(), 100u);
  EXPECT_EQ(db_->GetRunResult(other_id)->robots.size(), 4u);
}

TEST_F(DatabaseTest, StoreRunOutputIsAtomicOnError) {
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 1);
  ASSERT_GT(Create(runs), 0);
  const int64_t run_id = runs[0].id;
  const RunOutput good = MakeOutput(5, 2, 40, 10);
  ASSERT_TRUE(db_->StoreRunOutput(run_id, good).ok());

  RunOutput bad = MakeOutput(6, 2, 1000, 10);
  bad.transitions.back().to_state = 7;  // CHECK fails at the very end
  const absl::Status st = db_->StoreRunOutput(run_id, bad);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument) << st;
  EXPECT_EQ(db_->GetPlChanges({.run_id = run_id})->size(), 40u);  // the good output survives
  EXPECT_EQ(db_->GetRunResult(run_id)->prey_appeared, good.result.prey_appeared);

  bad = MakeOutput(6, 2, 10, 10);
  bad.result.efficiency = kNaN;  // NOT NULL column
  EXPECT_EQ(db_->StoreRunOutput(run_id, bad).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db_->GetPlChanges({.run_id = run_id})->size(), 40u);
}

TEST_F(DatabaseTest, RunAndExperimentStates) {
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 2);
  const int64_t id = Create(runs);
  ASSERT_TRUE(db_->SetRunState(runs[0].id, RunState::kRunning).ok());
  auto r = db_->GetRun(runs[0].id);
  EXPECT_EQ(r->state, RunState::kRunning);
  EXPECT_TRUE(r->started_at_ms.has_value());
  EXPECT_FALSE(r->finished_at_ms.has_value());
  ASSERT_TRUE(db_->SetRunState(runs[0].id, RunState::kFailed, "ODE exploded").ok());
  r = db_->GetRun(runs[0].id);
  EXPECT_EQ(r->state, RunState::kFailed);
  EXPECT_EQ(r->error, "ODE exploded");
  EXPECT_TRUE(r->finished_at_ms.has_value());
  ASSERT_TRUE(db_->SetRunState(runs[0].id, RunState::kQueued).ok());  // retried
  r = db_->GetRun(runs[0].id);
  EXPECT_FALSE(r->finished_at_ms.has_value());
  EXPECT_TRUE(r->error.empty());
  ASSERT_TRUE(db_->SetRunState(runs[1].id, RunState::kCancelled).ok());
  auto counts = db_->CountRuns(id);
  EXPECT_EQ(counts->queued, 1);
  EXPECT_EQ(counts->cancelled, 1);

  ASSERT_TRUE(db_->SetExperimentState(id, RunState::kRunning).ok());
  EXPECT_FALSE(db_->GetExperiment(id)->finished_at_ms.has_value());
  ASSERT_TRUE(db_->SetExperimentState(id, RunState::kSucceeded).ok());
  auto e = db_->GetExperiment(id);
  EXPECT_EQ(e->state, RunState::kSucceeded);
  EXPECT_TRUE(e->finished_at_ms.has_value());
}

// --- Reads ---

// Hand-made traces: robot 0 changes at 0, 10, 10 (equal times: the later emission wins), 25.5;
// robot 1 at 0 and 7, with T_l.
RunOutput HandTrace() {
  RunOutput out = MakeOutput(1, 2, 0, 0);
  out.pl_changes = {
      {0, 0.0, 0, 0.033, kNaN}, {1, 0.0, 0, 0.020, 50.0},  {0, 10.0, 0, 0.038, kNaN},
      {1, 7.0, 0, 0.025, 40.0}, {0, 10.0, 0, 0.043, kNaN}, {0, 25.5, 0, 0.028, kNaN},
  };
  return out;
}

TEST_F(DatabaseTest, WindowQueriesAndPagination) {
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {4}, {0.01}, 1);
  ASSERT_GT(Create(runs), 0);
  const int64_t run_id = runs[0].id;
  const RunOutput out = MakeOutput(11, 4, 3000, 0, 1000.0);
  ASSERT_TRUE(db_->StoreRunOutput(run_id, out).ok());

  // One robot in a window: exactly the rows with from <= t <= to, in (t_s, seq) order.
  auto window = db_->GetPlChanges({.run_id = run_id, .robot = 2, .from_s = 100, .to_s = 300});
  ASSERT_TRUE(window.ok()) << window.status();
  size_t expected = 0;
  for (const PlChangeRow& c : out.pl_changes)
    expected += c.robot == 2 && c.t_s >= 100 && c.t_s <= 300;
  EXPECT_GT(expected, 10u);
  ASSERT_EQ(window->size(), expected);
  for (size_t i = 0; i < window->size(); ++i) {
    const PlChangeRow& c = (*window)[i];
    EXPECT_EQ(c.robot, 2);
    EXPECT_GE(c.t_s, 100);
    EXPECT_LE(c.t_s, 300);
    if (i > 0) {
      EXPECT_LT(std::tie((*window)[i - 1].t_s, (*window)[i - 1].seq), std::tie(c.t_s, c.seq));
    }
  }

  // Every robot in a window, then paged in pages of 7: the pages concatenate to the full read.
  for (std::optional<int32_t> robot : {std::optional<int32_t>(), std::optional<int32_t>(1)}) {
    PlQuery q{.run_id = run_id, .robot = robot, .from_s = 250, .to_s = 600};
    auto all = db_->GetPlChanges(q);
    ASSERT_TRUE(all.ok());
    size_t n = 0;
    for (const PlChangeRow& c : out.pl_changes) {
      n += (!robot || c.robot == *robot) && c.t_s >= 250 && c.t_s <= 600;
    }
    ASSERT_EQ(all->size(), n);
    std::vector<PlChangeRow> paged;
    q.limit = 7;
    for (int pages = 0;; ++pages) {
      ASSERT_LT(pages, 1000);
      auto page = db_->GetPlChanges(q);
      ASSERT_TRUE(page.ok());
      paged.insert(paged.end(), page->begin(), page->end());
      if (static_cast<int>(page->size()) < q.limit) break;
      q.after = KeyOf(page->back());
    }
    ASSERT_EQ(paged.size(), all->size());
    for (size_t i = 0; i < paged.size(); ++i) {
      EXPECT_EQ(paged[i].robot, (*all)[i].robot);
      EXPECT_EQ(paged[i].seq, (*all)[i].seq);
    }
  }

  // Cursor semantics on the hand trace, across robots and equal times.
  auto hand_runs = MakeRuns({"LI"}, {2}, {0.01}, 1);
  ASSERT_GT(Create(hand_runs), 0);
  ASSERT_TRUE(db_->StoreRunOutput(hand_runs[0].id, HandTrace()).ok());
  auto p1 = db_->GetPlChanges({.run_id = hand_runs[0].id, .limit = 2});
  ASSERT_EQ(p1->size(), 2u);
  EXPECT_EQ((*p1)[1].seq, 2);  // robot 0 at t = 10, first of the two
  auto p2 = db_->GetPlChanges({.run_id = hand_runs[0].id, .limit = 3, .after = KeyOf((*p1)[1])});
  ASSERT_EQ(p2->size(), 3u);
  EXPECT_EQ((*p2)[0].seq, 4);  // robot 0 at t = 10, second
  EXPECT_EQ((*p2)[1].seq, 5);  // robot 0 at 25.5
  EXPECT_EQ((*p2)[2].robot, 1);
  EXPECT_EQ((*p2)[2].seq, 1);
  auto p3 = db_->GetPlChanges({.run_id = hand_runs[0].id, .limit = 3, .after = KeyOf((*p2)[2])});
  ASSERT_EQ(p3->size(), 1u);
  EXPECT_EQ((*p3)[0].seq, 3);
  EXPECT_EQ((*p3)[0].tl_s, 40.0);
  auto p4 = db_->GetPlChanges({.run_id = hand_runs[0].id, .limit = 3, .after = KeyOf((*p3)[0])});
  EXPECT_TRUE(p4->empty());
  // A robot without changes, a window outside every change, a zero limit.
  EXPECT_TRUE(db_->GetPlChanges({.run_id = hand_runs[0].id, .robot = 5})->empty());
  EXPECT_TRUE(db_->GetPlChanges({.run_id = hand_runs[0].id, .from_s = 30})->empty());
  EXPECT_TRUE(db_->GetPlChanges({.run_id = hand_runs[0].id, .limit = 0})->empty());
  EXPECT_EQ(db_->GetPlChanges({.run_id = hand_runs[0].id, .from_s = kNaN}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(DatabaseTest, ResampleMatchesHandComputedValues) {
  auto runs = MakeRuns({"LI"}, {2}, {0.01}, 1);
  ASSERT_GT(Create(runs), 0);
  const int64_t run_id = runs[0].id;
  ASSERT_TRUE(db_->StoreRunOutput(run_id, HandTrace()).ok());

  auto s = db_->ResamplePl(run_id, std::nullopt, 0, 30, 5);
  ASSERT_TRUE(s.ok()) << s.status();
  // (robot, t, changed at, pl, tl)
  const std::vector<std::tuple<int, double, double, double, double>> want = {
      {0, 0, 0, 0.033, kNaN},     {0, 5, 0, 0.033, kNaN},   {0, 10, 10, 0.043, kNaN},
      {0, 15, 10, 0.043, kNaN},   {0, 20, 10, 0.043, kNaN}, {0, 25, 10, 0.043, kNaN},
      {0, 30, 25.5, 0.028, kNaN}, {1, 0, 0, 0.020, 50.0},   {1, 5, 0, 0.020, 50.0},
      {1, 10, 7, 0.025, 40.0},    {1, 15, 7, 0.025, 40.0},  {1, 20, 7, 0.025, 40.0},
      {1, 25, 7, 0.025, 40.0},    {1, 30, 7, 0.025, 40.0},
  };
  ASSERT_EQ(s->size(), want.size());
  for (size_t i = 0; i < want.size(); ++i) {
    const auto& [robot, t, changed, pl, tl] = want[i];
    EXPECT_EQ((*s)[i].robot, robot) << i;
    EXPECT_EQ((*s)[i].t_s, t) << i;
    EXPECT_EQ((*s)[i].changed_s, changed) << i;
    EXPECT_EQ((*s)[i].pl, pl) << i;
    ExpectSameDouble(tl, (*s)[i].tl_s, "tl");
  }

  // One robot; the grid starts before the first change (those points are omitted); a `to` that
  // is on the grid only up to rounding (0.1 * 3 > 0.3) is still included.
  auto one = db_->ResamplePl(run_id, 1, -10, 8, 2);
  ASSERT_TRUE(one.ok());
  std::vector<std::pair<double, double>> got;
  for (const PlSample& p : *one) got.emplace_back(p.t_s, p.pl);
  EXPECT_EQ(got, (std::vector<std::pair<double, double>>{
                     {0, 0.020}, {2, 0.020}, {4, 0.020}, {6, 0.020}, {8, 0.025}}));
  auto fine = db_->ResamplePl(run_id, 0, 0, 0.3, 0.1);
  ASSERT_TRUE(fine.ok());
  ASSERT_EQ(fine->size(), 4u);
  EXPECT_EQ(fine->back().t_s, 0.0 + 3 * 0.1);
  // A robot without change points, bad grids, an unknown run.
  EXPECT_TRUE(db_->ResamplePl(run_id, 7, 0, 30, 5)->empty());
  EXPECT_EQ(db_->ResamplePl(run_id, 0, 0, 30, 0).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db_->ResamplePl(run_id, 0, 30, 0, 1).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db_->ResamplePl(run_id, 0, 0, 1e9, 1e-3).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(DatabaseTest, ResampleAgreesWithBruteForceOnARandomTrace) {
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {5}, {0.01}, 1);
  ASSERT_GT(Create(runs), 0);
  const RunOutput out = MakeOutput(21, 5, 4000, 0, 2400.0);
  ASSERT_TRUE(db_->StoreRunOutput(runs[0].id, out).ok());
  const double from = 3.7, to = 2400, step = 9.3;
  auto s = db_->ResamplePl(runs[0].id, std::nullopt, from, to, step);
  ASSERT_TRUE(s.ok());
  size_t k = 0;
  for (int robot = 0; robot < 5; ++robot) {
    for (int i = 0; from + i * step <= to; ++i) {
      const double t = from + i * step;
      // Brute force: the last change of this robot with t_s <= t, later emission winning ties.
      const PlChangeRow* best = nullptr;
      for (const PlChangeRow& c : out.pl_changes) {
        if (c.robot == robot && c.t_s <= t && (best == nullptr || c.t_s >= best->t_s)) best = &c;
      }
      ASSERT_NE(best, nullptr);
      ASSERT_LT(k, s->size());
      EXPECT_EQ((*s)[k].robot, robot);
      EXPECT_EQ(Bits((*s)[k].t_s), Bits(t));
      EXPECT_EQ(Bits((*s)[k].pl), Bits(best->pl));
      ++k;
    }
  }
  EXPECT_EQ(k, s->size());
}

TEST_F(DatabaseTest, PlAtTimeAcrossTheRunsOfACell) {
  // Cells: {VARIABLE_DELTA, ALLIANCE} x {2, 3} x {0.01, 0.02}, 3 instances each.
  auto runs = MakeRuns({"VARIABLE_DELTA", "ALLIANCE"}, {2, 3}, {0.01, 0.02}, 3);
  const int64_t id = Create(runs);
  ASSERT_GT(id, 0);
  std::map<int64_t, RunOutput> outputs;
  for (const RunRow& r : runs) {
    const bool in_cell = r.policy == "VARIABLE_DELTA" && r.group_size == 2 && r.density == 0.01;
    if (in_cell && r.instance == 2) continue;  // not finished yet: contributes nothing
    outputs[r.id] = MakeOutput(static_cast<uint64_t>(r.id), r.group_size, 300, 0, 1000.0);
    ASSERT_TRUE(db_->StoreRunOutput(r.id, outputs[r.id]).ok());
  }
  // Another experiment with the same factors must not leak in.
  auto other = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 1);
  ASSERT_GT(Create(other), 0);
  ASSERT_TRUE(db_->StoreRunOutput(other[0].id, MakeOutput(5, 2, 100, 0)).ok());

  const CellKey cell{
      .policy = "VARIABLE_DELTA", .robot_kind = "SBOT", .group_size = 2, .density = 0.01};
  for (double t : {0.0, 123.4, 500.0, 999.0}) {
    auto got = db_->PlAtTime(id, cell, t);
    ASSERT_TRUE(got.ok()) << got.status();
    ASSERT_EQ(got->size(), 4u) << t;  // instances 0 and 1, two robots each
    size_t k = 0;
    for (const RunRow& r : runs) {
      if (r.policy != "VARIABLE_DELTA" || r.group_size != 2 || r.density != 0.01 ||
          r.instance == 2) {
        continue;
      }
      for (int robot = 0; robot < 2; ++robot, ++k) {
        const PlChangeRow* best = nullptr;
        for (const PlChangeRow& c : outputs[r.id].pl_changes) {
          if (c.robot == robot && c.t_s <= t && (best == nullptr || c.t_s >= best->t_s)) best = &c;
        }
        ASSERT_NE(best, nullptr);
        const CellSample& c = (*got)[k];
        EXPECT_EQ(c.run_id, r.id);
        EXPECT_EQ(c.run_index, r.run_index);
        EXPECT_EQ(c.instance, r.instance);
        EXPECT_EQ(c.robot, robot);
        EXPECT_EQ(Bits(c.changed_s), Bits(best->t_s));
        EXPECT_EQ(Bits(c.pl), Bits(best->pl));
        EXPECT_TRUE(std::isnan(c.tl_s));
      }
    }
  }
  // Before every change: nothing. Narrowed by fidelity / speed factors.
  EXPECT_TRUE(db_->PlAtTime(id, cell, -1)->empty());
  CellKey narrowed = cell;
  narrowed.fidelity = "WHEELED";
  EXPECT_TRUE(db_->PlAtTime(id, narrowed, 10)->empty());
  narrowed.fidelity = "PLANAR";
  narrowed.speed_factors = std::vector<double>{};
  EXPECT_EQ(db_->PlAtTime(id, narrowed, 10)->size(), 4u);
  narrowed.speed_factors = std::vector<double>{1.0, 0.5};
  EXPECT_TRUE(db_->PlAtTime(id, narrowed, 10)->empty());
  EXPECT_EQ(
      db_->PlAtTime(
             id, {.policy = "ALLIANCE", .robot_kind = "SBOT", .group_size = 3, .density = 0.02}, 10)
          ->size(),
      9u);
}

TEST_F(DatabaseTest, QueriesUseTheKeys) {
  // The plans of the hot reads: seeks and range scans on the primary keys, no table scans.
  const auto plan = [&](std::string_view sql) { return testing::QueryPlan(*db_, sql); };
  const std::string range = plan(
      "SELECT t_s, seq, pl, tl_s FROM pl_changes WHERE run_id = 1 AND robot = 2 "
      "AND (t_s, seq) > (5.0, 3) AND t_s <= 10.0 ORDER BY t_s, seq LIMIT 10");
  EXPECT_NE(
      range.find("SEARCH pl_changes USING PRIMARY KEY (run_id=? AND robot=? AND (t_s,seq)>(?,?)"),
      std::string::npos)
      << range;
  EXPECT_EQ(range.find("TEMP B-TREE"), std::string::npos) << range;
  // A cell's runs (PlAtTime's cell): a range scan of the kind's factor index, then each run's
  // row by its rowid.
  const std::string cell = plan(
      "SELECT r.id, r.run_index, r.instance FROM foraging_factors AS f CROSS JOIN runs AS r "
      "WHERE f.experiment_id = 1 AND f.policy = 'A' AND f.robot_kind = 'B' AND f.group_size = 2 "
      "AND f.density = 0.01 AND r.id = f.run_id");
  EXPECT_NE(cell.find("INDEX foraging_factors_by_cell (experiment_id=? AND policy=? AND "
                      "robot_kind=? AND group_size=? AND density=?)"),
            std::string::npos)
      << cell;
  EXPECT_NE(cell.find("SEARCH r USING INTEGER PRIMARY KEY (rowid=?)"), std::string::npos) << cell;
  const std::string sanet_cell = plan(
      "SELECT s.run_id FROM sanet_factors AS s CROSS JOIN runs AS r WHERE s.experiment_id = 1 "
      "AND s.robots = 4 AND s.help_density = 0.001 AND r.id = s.run_id");
  EXPECT_NE(sanet_cell.find("INDEX sanet_factors_by_cell (experiment_id=? AND robots=? AND "
                            "help_density=?)"),
            std::string::npos)
      << sanet_cell;
  // A run with its factors (GetRun, ListRuns): its row, then one rowid lookup in each table.
  const std::string run = plan(
      "SELECT r.id, f.policy, s.robots FROM runs AS r "
      "LEFT JOIN foraging_factors AS f ON f.run_id = r.id "
      "LEFT JOIN sanet_factors AS s ON s.run_id = r.id WHERE r.experiment_id = 1 "
      "AND r.run_index > 3 ORDER BY r.run_index LIMIT 10");
  EXPECT_NE(run.find("SEARCH f USING INTEGER PRIMARY KEY (rowid=?)"), std::string::npos) << run;
  EXPECT_NE(run.find("SEARCH s USING INTEGER PRIMARY KEY (rowid=?)"), std::string::npos) << run;
  EXPECT_EQ(run.find("TEMP B-TREE"), std::string::npos) << run;
  EXPECT_EQ(run.find("SCAN"), std::string::npos) << run;
}

TEST_F(DatabaseTest, ListExperimentsPaginates) {
  std::vector<int64_t> ids;
  for (int i = 0; i < 23; ++i) {
    std::vector<RunRow> runs;
    std::string name = "experiment ";  // (not "e" + to_string: GCC 12 -O3 -Wrestrict false positive)
    name += std::to_string(i);
    ids.push_back(Create(runs, MakeExperiment(name)));
  }
  std::vector<int64_t> seen;
  int64_t after = 0;
  for (;;) {
    auto page = db_->ListExperiments(after, 5);
    ASSERT_TRUE(page.ok());
    for (const ExperimentRow& e : *page) seen.push_back(e.id);
    if (page->size() < 5) break;
    after = page->back().id;
  }
  EXPECT_EQ(seen, ids);
  EXPECT_EQ(db_->ListExperiments(0, -1)->size(), 23u);
  EXPECT_TRUE(db_->ListExperiments(ids.back(), 5)->empty());
}

TEST_F(DatabaseTest, ListRunsPaginates) {
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {2, 4}, {0.01, 0.02}, 5);  // 20 runs
  const int64_t id = Create(runs);
  std::vector<int32_t> seen;
  int64_t after = -1;
  for (;;) {
    auto page = db_->ListRuns(id, after, 6);
    ASSERT_TRUE(page.ok());
    for (const RunRow& r : *page) seen.push_back(r.run_index);
    if (page->size() < 6) break;
    after = page->back().run_index;
  }
  ASSERT_EQ(seen.size(), 20u);
  for (int i = 0; i < 20; ++i) EXPECT_EQ(seen[static_cast<size_t>(i)], i);
}

TEST_F(DatabaseTest, UnknownIdsAreNotFound) {
  constexpr auto kNotFound = absl::StatusCode::kNotFound;
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 1);
  const int64_t id = Create(runs);
  EXPECT_EQ(db_->GetExperiment(999).status().code(), kNotFound);
  EXPECT_EQ(db_->FindExperimentByRequestId("nope").status().code(), kNotFound);
  EXPECT_EQ(db_->ListRuns(999).status().code(), kNotFound);
  EXPECT_EQ(db_->CountRuns(999).status().code(), kNotFound);
  EXPECT_EQ(db_->GetRun(999).status().code(), kNotFound);
  EXPECT_EQ(db_->GetRunResult(999).status().code(), kNotFound);
  EXPECT_EQ(db_->GetRunResult(runs[0].id).status().code(), kNotFound);  // known, not finished
  EXPECT_EQ(db_->GetPlChanges({.run_id = 999}).status().code(), kNotFound);
  EXPECT_EQ(db_->ResamplePl(999, std::nullopt, 0, 10, 1).status().code(), kNotFound);
  EXPECT_EQ(db_->PlAtTime(999, {}, 0).status().code(), kNotFound);
  EXPECT_EQ(db_->GetTransitions(999, std::nullopt).status().code(), kNotFound);
  EXPECT_EQ(db_->SetRunState(999, RunState::kRunning).code(), kNotFound);
  EXPECT_EQ(db_->SetExperimentState(999, RunState::kRunning).code(), kNotFound);
  EXPECT_EQ(db_->StoreRunOutput(999, MakeOutput(1, 2, 10, 10)).code(), kNotFound);
  // Known ids with nothing stored are empty, not errors.
  EXPECT_TRUE(db_->GetPlChanges({.run_id = runs[0].id})->empty());
  EXPECT_TRUE(db_->GetTransitions(runs[0].id, std::nullopt)->empty());
  EXPECT_TRUE(db_->ListRuns(id, 0)->empty());
}

TEST_F(DatabaseTest, DeletingAnExperimentCascades) {
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {2}, {0.01}, 2);
  const int64_t id = Create(runs);
  ASSERT_TRUE(db_->StoreRunOutput(runs[0].id, MakeOutput(1, 2, 100, 50)).ok());
  ASSERT_TRUE(
      DatabaseTestPeer::Exec(*db_, "DELETE FROM experiments WHERE id = " + std::to_string(id))
          .ok());
  for (const char* table :
       {"runs", "foraging_factors", "run_results", "robot_results", "pl_changes",
        "state_transitions"}) {
    EXPECT_EQ(CountRows(*db_, table), 0) << table;
  }
}

// Not an assertion: how long storing one run of 20 000 change points takes.
TEST_F(DatabaseTest, TimingStoreRunOutputOf20000ChangePoints) {
  auto runs = MakeRuns({"VARIABLE_DELTA"}, {20}, {0.01}, 3);
  ASSERT_GT(Create(runs), 0);
  const RunOutput out = MakeOutput(77, 20, 20000, 10000);
  using Clock = std::chrono::steady_clock;
  const auto cpu_ms = [] {  // CPU time of this thread: robust to a loaded machine
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
  };
  for (int i = 0; i < 3; ++i) {
    const auto t0 = Clock::now();
    const double c0 = cpu_ms();
    ASSERT_TRUE(db_->StoreRunOutput(runs[static_cast<size_t>(i)].id, out).ok());
    const auto t1 = Clock::now();
    const double c1 = cpu_ms();
    ASSERT_TRUE(db_->StoreRunOutput(runs[static_cast<size_t>(i)].id, out).ok());  // replace
    const auto t2 = Clock::now();
    const double c2 = cpu_ms();
    std::printf(
        "[ timing   ] StoreRunOutput 20000 P_l changes + 10000 transitions: new %.1f ms "
        "(CPU %.1f ms), replacing %.1f ms (CPU %.1f ms)\n",
        std::chrono::duration<double, std::milli>(t1 - t0).count(), c1 - c0,
        std::chrono::duration<double, std::milli>(t2 - t1).count(), c2 - c1);
  }
  const auto t0 = Clock::now();
  auto all = db_->GetPlChanges({.run_id = runs[0].id});
  const auto t1 = Clock::now();
  auto samples = db_->ResamplePl(runs[0].id, std::nullopt, 0, 2400, 1.0);
  const auto t2 = Clock::now();
  auto at = db_->PlAtTime(
      runs[0].experiment_id,
      {.policy = "VARIABLE_DELTA", .robot_kind = "SBOT", .group_size = 20, .density = 0.01}, 1200);
  const auto t3 = Clock::now();
  ASSERT_TRUE(all.ok() && samples.ok() && at.ok());
  EXPECT_EQ(all->size(), 20000u);
  EXPECT_EQ(samples->size(), 20u * 2401u);
  EXPECT_EQ(at->size(), 60u);
  std::printf(
      "[ timing   ] read 20000 changes %.1f ms; resample 20 robots x 2401 points %.1f ms; "
      "PlAtTime 3 runs x 20 robots %.2f ms\n",
      std::chrono::duration<double, std::milli>(t1 - t0).count(),
      std::chrono::duration<double, std::milli>(t2 - t1).count(),
      std::chrono::duration<double, std::milli>(t3 - t2).count());
}

}  // namespace
}  // namespace dolsim::storage

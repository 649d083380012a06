// Tests server/service/traces.cc and experiments.cc (the RPCs as plain functions) on one finished
// experiment: trace pages and chunks against storage, resampling, tokens, CSV export, the run
// result, the summary, the P_l distribution, list pagination, and argument errors.
#include "dolsim/service/traces.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <sstream>

#include "dolsim/service/experiments.h"
#include "tests/service/service_test_util.h"

namespace dolsim::service {
namespace {

using storage::RunState;
using testing::SmallSpec;
using testing::TempDbPath;
using testing::WaitForEnd;

class TracesTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto suite = testing::SuiteJobManager::Start("traces");
    ASSERT_TRUE(suite.ok()) << suite.status();
    suite_ = suite->release();
    jobs_ = &suite_->jobs();
    // 3 instances of groups of 1 and 2 under VD and always-out, 1200 s.
    auto submitted = jobs_->Submit(SmallSpec(3, 1200), "");
    ASSERT_TRUE(submitted.ok()) << submitted.status();
    experiment_id_ = submitted->experiment_id;
    ASSERT_EQ(WaitForEnd(*jobs_, experiment_id_), RunState::kSucceeded);
    auto reader = jobs_->readers().Acquire();
    runs_ = new std::vector<storage::RunRow>(*(*reader)->ListRuns(experiment_id_));
  }
  static void TearDownTestSuite() {
    delete suite_;
    delete runs_;
  }

  // A run of 2 robots under VD.
  static const storage::RunRow& VdPairRun() {
    for (const storage::RunRow& r : *runs_) {
      if (r.group_size == 2 && r.policy == "VARIABLE_DELTA") return r;
    }
    return runs_->front();
  }

  // Every chunk of every page of a GetPlTrace request.
  static std::vector<dolsim::v1::PlPoint> ReadAll(dolsim::v1::GetPlTraceRequest request,
                                                  int* pages = nullptr, int* chunks = nullptr) {
    std::vector<dolsim::v1::PlPoint> points;
    for (int page = 0;; ++page) {
      auto cursor = PlTraceCursor::Open(*jobs_, request);
      EXPECT_TRUE(cursor.ok()) << cursor.status();
      if (!cursor.ok()) return points;
      std::string token;
      dolsim::v1::PlTraceChunk chunk;
      for (;;) {
        auto more = (*cursor)->Next(&chunk);
        EXPECT_TRUE(more.ok()) << more.status();
        if (!more.ok() || !*more) break;
        if (chunks != nullptr) ++*chunks;
        EXPECT_LE(chunk.points_size(), kMaxPlTraceChunk);
        for (const auto& p : chunk.points()) points.push_back(p);
        if (!chunk.next_page_token().empty()) token = chunk.next_page_token();
      }
      if (token.empty()) {
        if (pages != nullptr) *pages = page + 1;
        return points;
      }
      request.set_page_token(token);
    }
  }

  static testing::SuiteJobManager* suite_;
  static JobManager* jobs_;
  static int64_t experiment_id_;
  static std::vector<storage::RunRow>* runs_;
};

testing::SuiteJobManager* TracesTest::suite_ = nullptr;
JobManager* TracesTest::jobs_ = nullptr;
int64_t TracesTest::experiment_id_ = 0;
std::vector<storage::RunRow>* TracesTest::runs_ = nullptr;

TEST_F(TracesTest, PlTraceIsTheStoredChangePointsWholeWindowedAndPaged) {
  const storage::RunRow& run = VdPairRun();
  auto reader = jobs_->readers().Acquire();
  const auto stored = *(*reader)->GetPlChanges({.run_id = run.id});
  ASSERT_GT(stored.size(), 10u);

  dolsim::v1::GetPlTraceRequest request;
  request.set_run_id(run.id);
  int pages = 0;
  auto whole = ReadAll(request, &pages);
  EXPECT_EQ(pages, 1);
  ASSERT_EQ(whole.size(), stored.size());
  for (size_t i = 0; i < stored.size(); ++i) {
    EXPECT_EQ(whole[i].robot(), stored[i].robot);
    EXPECT_EQ(whole[i].t_s(), stored[i].t_s);
    EXPECT_EQ(whole[i].pl(), stored[i].pl);
    EXPECT_FALSE(whole[i].has_tl_s());  // VD has no T_l
  }
  // Pages of 3 points give the same sequence.
  request.set_page_size(3);
  auto paged = ReadAll(request, &pages);
  EXPECT_EQ(pages, static_cast<int>((stored.size() + 2) / 3));
  ASSERT_EQ(paged.size(), stored.size());
  for (size_t i = 0; i < stored.size(); ++i) EXPECT_EQ(paged[i].t_s(), whole[i].t_s());

  // One robot in a window.
  request.Clear();
  request.set_run_id(run.id);
  request.set_robot(1);
  request.set_from_s(100);
  request.set_to_s(700);
  auto window = ReadAll(request);
  size_t expected = 0;
  for (const auto& c : stored) expected += c.robot == 1 && c.t_s >= 100 && c.t_s <= 700;
  EXPECT_EQ(window.size(), expected);
  for (const auto& p : window) {
    EXPECT_EQ(p.robot(), 1);
    EXPECT_GE(p.t_s(), 100);
    EXPECT_LE(p.t_s(), 700);
  }
}

TEST_F(TracesTest, ResampledTraceMatchesStorageAndPagesAreSeamless) {
  const storage::RunRow& run = VdPairRun();
  auto reader = jobs_->readers().Acquire();
  const auto stored = *(*reader)->ResamplePl(run.id, std::nullopt, 0, 1200, 7);
  ASSERT_EQ(stored.size(), 2u * (1200 / 7 + 1));

  dolsim::v1::GetPlTraceRequest request;
  request.set_run_id(run.id);
  request.set_step_s(7);  // from 0 to the duration by default
  auto whole = ReadAll(request);
  ASSERT_EQ(whole.size(), stored.size());
  request.set_page_size(50);
  int pages = 0;
  auto paged = ReadAll(request, &pages);
  EXPECT_EQ(pages, static_cast<int>((stored.size() + 49) / 50));
  ASSERT_EQ(paged.size(), stored.size());
  for (size_t i = 0; i < stored.size(); ++i) {
    EXPECT_EQ(whole[i].robot(), stored[i].robot);
    EXPECT_EQ(whole[i].t_s(), stored[i].t_s);  // bit-identical grid
    EXPECT_EQ(whole[i].pl(), stored[i].pl);
    EXPECT_EQ(paged[i].t_s(), stored[i].t_s);
    EXPECT_EQ(paged[i].pl(), stored[i].pl);
  }
}

TEST_F(TracesTest, LongAnswersComeInChunksAndStopAtThePageCap) {
  // A fine grid: 2 robots x 12 001 points, more than one chunk and (with a page of 15 000) more
  // than one page.
  dolsim::v1::GetPlTraceRequest request;
  request.set_run_id(VdPairRun().id);
  request.set_step_s(0.1);
  int chunks = 0, pages = 0;
  auto points = ReadAll(request, &pages, &chunks);
  EXPECT_EQ(points.size(), 24002u);
  EXPECT_EQ(pages, 1);
  EXPECT_EQ(chunks, 3);
  request.set_page_size(15000);
  chunks = 0;
  points = ReadAll(request, &pages, &chunks);
  EXPECT_EQ(points.size(), 24002u);
  EXPECT_EQ(pages, 2);
  EXPECT_EQ(chunks, 3);  // 10000 + 5000 (with the token) | 9002
}

TEST_F(TracesTest, PlTraceArgumentErrorsNameTheField) {
  const storage::RunRow& run = VdPairRun();
  const auto code_and_message = [&](const dolsim::v1::GetPlTraceRequest& r) {
    auto c = PlTraceCursor::Open(*jobs_, r);
    return std::make_pair(c.status().code(), std::string(c.status().message()));
  };
  dolsim::v1::GetPlTraceRequest r;
  r.set_run_id(999999);
  EXPECT_EQ(code_and_message(r).first, absl::StatusCode::kNotFound);
  r.set_run_id(0);
  EXPECT_EQ(code_and_message(r).first, absl::StatusCode::kInvalidArgument);
  r.set_run_id(run.id);
  r.set_robot(2);  // group of 2: robots 0 and 1
  auto [code, message] = code_and_message(r);
  EXPECT_EQ(code, absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(message.rfind("robot:", 0), 0u) << message;
  r.clear_robot();
  r.set_step_s(-1);
  EXPECT_EQ(code_and_message(r).second.rfind("step_s:", 0), 0u);
  r.set_step_s(0);
  r.set_from_s(10);
  r.set_to_s(5);
  EXPECT_EQ(code_and_message(r).second.rfind("from_s:", 0), 0u);
  r.clear_from_s();
  r.clear_to_s();
  r.set_page_size(-1);
  EXPECT_EQ(code_and_message(r).second.rfind("page_size:", 0), 0u);
  r.set_page_size(0);
  r.set_page_token("garbage!");
  EXPECT_EQ(code_and_message(r).second.rfind("page_token:", 0), 0u);
  r.set_step_s(1e-5);
  r.clear_page_token();
  EXPECT_EQ(code_and_message(r).second.rfind("step_s:", 0), 0u);  // > 10^7 grid points

  // A token is bound to its request.
  dolsim::v1::GetPlTraceRequest first;
  first.set_run_id(run.id);
  first.set_page_size(2);
  auto cursor = PlTraceCursor::Open(*jobs_, first);
  ASSERT_TRUE(cursor.ok());
  dolsim::v1::PlTraceChunk chunk;
  ASSERT_TRUE(*(*cursor)->Next(&chunk));
  ASSERT_FALSE(chunk.next_page_token().empty());
  dolsim::v1::GetPlTraceRequest other = first;
  other.set_page_token(chunk.next_page_token());
  other.set_robot(0);
  EXPECT_EQ(code_and_message(other).second.rfind("page_token:", 0), 0u);
}

TEST_F(TracesTest, ExportTraceIsCsvOfEveryRow) {
  const storage::RunRow& run = VdPairRun();
  auto reader = jobs_->readers().Acquire();
  for (auto kind :
       {dolsim::v1::ExportTraceRequest::PL, dolsim::v1::ExportTraceRequest::TRANSITIONS}) {
    dolsim::v1::ExportTraceRequest request;
    request.set_run_id(run.id);
    request.set_kind(kind);
    auto cursor = TraceCsvCursor::Open(*jobs_, request);
    ASSERT_TRUE(cursor.ok()) << cursor.status();
    std::string csv, chunk;
    while (*(*cursor)->Next(&chunk)) csv += chunk;
    std::istringstream lines(csv);
    std::string line;
    std::getline(lines, line);
    size_t rows = 0;
    while (std::getline(lines, line)) ++rows;
    if (kind == dolsim::v1::ExportTraceRequest::PL) {
      EXPECT_EQ(csv.rfind("robot,t_s,pl,tl_s\n0,0,0.033,\n", 0), 0u) << csv.substr(0, 80);
      EXPECT_EQ(rows, (*reader)->GetPlChanges({.run_id = run.id})->size());
    } else {
      EXPECT_EQ(csv.rfind("robot,seq,t_s,from_state,to_state\n", 0), 0u);
      EXPECT_NE(csv.find(",REST,SEARCH\n"), std::string::npos);
      EXPECT_EQ(rows, (*reader)->GetTransitions(run.id, std::nullopt)->size());
    }
  }
  dolsim::v1::ExportTraceRequest bad;
  bad.set_run_id(run.id);
  bad.set_kind(static_cast<dolsim::v1::ExportTraceRequest::Kind>(9));
  EXPECT_EQ(TraceCsvCursor::Open(*jobs_, bad).status().code(), absl::StatusCode::kInvalidArgument);
  bad.set_kind(dolsim::v1::ExportTraceRequest::PL);
  bad.set_run_id(424242);
  EXPECT_EQ(TraceCsvCursor::Open(*jobs_, bad).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(TracesTest, RunResultAndSummary) {
  const storage::RunRow& run = VdPairRun();
  dolsim::v1::GetRunResultRequest request;
  request.set_run_id(run.id);
  auto result = GetRunResult(*jobs_, request);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->run_id(), run.id);
  EXPECT_EQ(result->simulated_s(), 1200);
  ASSERT_EQ(result->robots_size(), 2);
  EXPECT_FALSE(result->robots(0).final_class().empty());
  request.set_run_id(777777);
  EXPECT_EQ(GetRunResult(*jobs_, request).status().code(), absl::StatusCode::kNotFound);

  dolsim::v1::GetExperimentSummaryRequest s;
  s.set_experiment_id(experiment_id_);
  auto summary = GetExperimentSummary(*jobs_, s);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->runs(), 12);
  EXPECT_EQ(summary->groups_size(), 4);
  s.set_experiment_id(31337);
  EXPECT_EQ(GetExperimentSummary(*jobs_, s).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(TracesTest, RunResultOfAnUnfinishedRunIsFailedPrecondition) {
  TempDbPath path;
  JobManagerOptions o;
  o.db_path = path.path();
  o.workers = 0;
  auto jobs = JobManager::Start(o);
  ASSERT_TRUE(jobs.ok());
  auto submitted = (*jobs)->Submit(SmallSpec(1), "");
  ASSERT_TRUE(submitted.ok());
  auto reader = (*jobs)->readers().Acquire();
  dolsim::v1::GetRunResultRequest request;
  request.set_run_id((*reader)->ListRuns(submitted->experiment_id)->front().id);
  auto result = GetRunResult(**jobs, request);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kFailedPrecondition) << result.status();
}

TEST_F(TracesTest, PlDistributionCountsEveryRobotOfTheCellAtEachBinStart) {
  dolsim::v1::GetPlDistributionRequest request;
  request.set_experiment_id(experiment_id_);
  request.set_policy("VARIABLE_DELTA");
  request.set_group_size(2);
  request.set_density(0.02);
  request.set_time_bin_s(100);
  request.set_value_bins(10);
  auto d = GetPlDistribution(*jobs_, request);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->runs(), 3);
  ASSERT_EQ(d->time_edges_s_size(), 13);
  EXPECT_EQ(d->time_edges_s(12), 1200);
  ASSERT_EQ(d->value_edges_size(), 11);
  EXPECT_EQ(d->value_edges(0), 0.0015);  // P_min .. P_max by default
  EXPECT_EQ(d->value_edges(10), 0.05);
  ASSERT_EQ(d->counts_size(), 12);
  // Every robot of every run of the cell in every time bin; at t = 0 all at P_init = 0.033.
  for (const auto& row : d->counts()) {
    int total = 0;
    for (int c : row.counts()) total += c;
    EXPECT_EQ(total, 3 * 2);
  }
  const int init_bin = static_cast<int>((0.033 - 0.0015) / ((0.05 - 0.0015) / 10));
  EXPECT_EQ(d->counts(0).counts(init_bin), 6);
  // Against storage's PlAtTime at one bin start.
  {
    auto reader = jobs_->readers().Acquire();
    storage::CellKey cell{
        .policy = "VARIABLE_DELTA", .robot_kind = "SBOT", .group_size = 2, .density = 0.02};
    auto samples = (*reader)->PlAtTime(experiment_id_, cell, 700);
    ASSERT_TRUE(samples.ok());
    std::vector<int> expected(10);
    for (const auto& s : *samples) {
      const double w = (0.05 - 0.0015) / 10;
      ++expected[static_cast<size_t>(std::clamp(static_cast<int>((s.pl - 0.0015) / w), 0, 9))];
    }
    for (int v = 0; v < 10; ++v)
      EXPECT_EQ(d->counts(7).counts(v), expected[static_cast<size_t>(v)]);
  }
  // Mean rest time: 1 / P_l for VD, in 0 .. 700 s by default.
  request.set_value(dolsim::v1::GetPlDistributionRequest::MEAN_REST_S);
  auto rest = GetPlDistribution(*jobs_, request);
  ASSERT_TRUE(rest.ok()) << rest.status();
  EXPECT_EQ(rest->value_edges(10), 700);
  const int rest_bin = static_cast<int>((1 / 0.033) / 70);
  EXPECT_EQ(rest->counts(0).counts(rest_bin), 6);

  // Bad cells and bins name the field.
  const auto field_of = [&](const dolsim::v1::GetPlDistributionRequest& r) {
    auto bad = GetPlDistribution(*jobs_, r);
    EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument) << bad.status();
    const std::string m(bad.status().message());
    return m.substr(0, m.find(':'));
  };
  auto r = request;
  r.set_policy("LI");
  EXPECT_EQ(field_of(r), "policy");
  r = request;
  r.set_group_size(3);
  EXPECT_EQ(field_of(r), "group_size");
  r = request;
  r.set_density(0.5);
  EXPECT_EQ(field_of(r), "density");
  r = request;
  r.set_time_bin_s(-1);
  EXPECT_EQ(field_of(r), "time_bin_s");
  r = request;
  r.set_value_bins(-3);
  EXPECT_EQ(field_of(r), "value_bins");
  r = request;
  r.set_value_min(5);
  r.set_value_max(1);
  EXPECT_EQ(field_of(r), "value_min");
  r = request;
  r.set_experiment_id(5555);
  EXPECT_EQ(GetPlDistribution(*jobs_, r).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(TracesTest, ListsPaginateWithOpaqueTokens) {
  // Runs: 12, in pages of 5.
  dolsim::v1::ListRunsRequest runs;
  runs.set_experiment_id(experiment_id_);
  runs.set_page_size(5);
  std::vector<int> indices;
  std::string first_token;
  for (int page = 0; page < 10; ++page) {
    auto response = ListRuns(*jobs_, runs);
    ASSERT_TRUE(response.ok()) << response.status();
    if (page == 0) first_token = response->next_page_token();
    for (const auto& r : response->runs()) {
      indices.push_back(r.run_index());
      EXPECT_EQ(r.state(), dolsim::v1::SUCCEEDED);
      EXPECT_EQ(r.simulated_s(), 1200);
      EXPECT_GT(r.wall_seconds(), 0);
    }
    if (response->next_page_token().empty()) break;
    runs.set_page_token(response->next_page_token());
  }
  ASSERT_EQ(indices.size(), 12u);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(indices[static_cast<size_t>(i)], i);
  // A runs token from another experiment is refused.
  runs.set_experiment_id(experiment_id_ + 1000);
  runs.set_page_token(first_token);
  EXPECT_EQ(ListRuns(*jobs_, runs).status().code(), absl::StatusCode::kInvalidArgument);

  // Experiments: add 4 (queued, never run: workers are busy or idle, it does not matter).
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(jobs_->Submit(SmallSpec(1, 10), "").ok());
  dolsim::v1::ListExperimentsRequest list;
  list.set_page_size(2);
  std::vector<int64_t> ids;
  int pages = 0;
  for (;; ++pages) {
    auto response = ListExperiments(*jobs_, list);
    ASSERT_TRUE(response.ok()) << response.status();
    for (const auto& e : response->experiments()) ids.push_back(e.id());
    if (response->next_page_token().empty()) break;
    list.set_page_token(response->next_page_token());
  }
  EXPECT_EQ(pages, 2);  // 5 experiments: 2 + 2 + 1
  ASSERT_EQ(ids.size(), 5u);
  EXPECT_TRUE(std::is_sorted(ids.begin(), ids.end()));
  list.set_page_size(-2);
  EXPECT_EQ(ListExperiments(*jobs_, list).status().code(), absl::StatusCode::kInvalidArgument);
  for (int64_t id : ids) {
    if (id != experiment_id_) WaitForEnd(*jobs_, id);
  }
}

TEST_F(TracesTest, ExperimentMessageCarriesCountsProgressAndSpec) {
  dolsim::v1::GetExperimentRequest request;
  request.set_id(experiment_id_);
  auto e = GetExperiment(*jobs_, request);
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_EQ(e->state(), dolsim::v1::SUCCEEDED);
  EXPECT_EQ(e->runs_total(), 12);
  EXPECT_EQ(e->runs_succeeded(), 12);
  EXPECT_EQ(e->progress(), 1.0);
  EXPECT_EQ(e->spec().foraging().duration_s(), 1200);
  EXPECT_GT(e->finished_at_ms(), 0);
  request.set_id(123456);
  EXPECT_EQ(GetExperiment(*jobs_, request).status().code(), absl::StatusCode::kNotFound);
  request.set_id(-1);
  EXPECT_EQ(GetExperiment(*jobs_, request).status().code(), absl::StatusCode::kInvalidArgument);
  dolsim::v1::SubmitExperimentRequest empty;
  EXPECT_EQ(SubmitExperiment(*jobs_, empty).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace dolsim::service

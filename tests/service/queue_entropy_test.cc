// Issue 13 at the service level: a QUEUED experiment's queue_position (GetExperiment,
// ListExperiments and the Watch event) from the fair order over several clients, and
// ListEntropySamples against each run's GetEntropyTrace.
#include <gtest/gtest.h>

#include <map>
#include <string>
#include <vector>

#include "dolsim/service/experiments.h"
#include "dolsim/service/traces.h"
#include "server/service/page_token.h"
#include "tests/service/service_test_util.h"

namespace dolsim::service {
namespace {

using storage::RunState;
using testing::SmallSpec;
using testing::TempDbPath;
using testing::WaitForEnd;

std::map<int64_t, dolsim::v1::Experiment> Listed(JobManager& jobs) {
  dolsim::v1::ListExperimentsRequest request;
  auto page = ListExperiments(jobs, request);
  EXPECT_TRUE(page.ok()) << page.status();
  std::map<int64_t, dolsim::v1::Experiment> out;
  if (page.ok()) {
    for (const auto& e : page->experiments()) out[e.id()] = e;
  }
  return out;
}

TEST(QueuePositionTest, QueuedExperimentsGetTheRunsClaimedBeforeTheirFirst) {
  TempDbPath path;
  JobManagerOptions o;
  o.db_path = path.path();
  o.workers = 0;  // nothing leaves the queue
  auto jobs = JobManager::Start(o);
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  JobManager& jm = **jobs;
  // Client a submits two experiments, then b one (8 runs each). Neither client was ever served,
  // so a goes first (its first experiment has the smaller id), then they take turns: a1, b, a2.
  const int64_t a1 = jm.Submit(SmallSpec(2), "", "peer:a")->experiment_id;
  const int64_t a2 = jm.Submit(SmallSpec(2), "", "peer:a")->experiment_id;
  const int64_t b = jm.Submit(SmallSpec(2), "", "peer:b")->experiment_id;
  const std::map<int64_t, int64_t> want = {{a1, 0}, {b, 1}, {a2, 2}};
  std::map<int64_t, dolsim::v1::Experiment> listed = Listed(jm);
  for (const auto& [id, ahead] : want) {
    dolsim::v1::GetExperimentRequest get;
    get.set_id(id);
    auto e = GetExperiment(jm, get);
    ASSERT_TRUE(e.ok()) << e.status();
    EXPECT_EQ(e->state(), dolsim::v1::QUEUED);
    ASSERT_TRUE(e->has_queue_position()) << id;
    EXPECT_EQ(e->queue_position(), ahead) << id;
    ASSERT_TRUE(listed[id].has_queue_position()) << id;
    EXPECT_EQ(listed[id].queue_position(), ahead) << id;
    auto event = ExperimentEventNow(jm, id);  // what a Watch stream sends
    ASSERT_TRUE(event.ok()) << event.status();
    EXPECT_EQ(event->experiment().queue_position(), ahead) << id;
  }
  // Cancelled: no position; the others move up (a2 is now a's next, still before b's by id).
  dolsim::v1::CancelExperimentRequest cancel;
  cancel.set_id(a1);
  auto cancelled = CancelExperiment(jm, cancel, nullptr);
  ASSERT_TRUE(cancelled.ok()) << cancelled.status();
  EXPECT_FALSE(cancelled->has_queue_position());
  listed = Listed(jm);
  EXPECT_FALSE(listed[a1].has_queue_position());
  EXPECT_EQ(listed[a2].queue_position(), 0);
  EXPECT_EQ(listed[b].queue_position(), 1);
}

TEST(ListEntropySamplesTest, EachRunsSampleInEffectAtEachTimeInPages) {
  TempDbPath path;
  JobManagerOptions o;
  o.db_path = path.path();
  o.workers = 2;
  auto jobs = JobManager::Start(o);
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  JobManager& jm = **jobs;
  auto spec = spec::ParseSpecJson(R"({"name": "sanet-samples", "seed": 5, "instances": 2,
      "sanet": {"robots": [4, 8], "helpDensities": [50e-6], "durationS": 300,
                "measurement": {"entropyPeriodS": 60, "snapshotPeriodS": 150,
                                "upperBoundStarts": 2}}})");
  ASSERT_TRUE(spec.ok()) << spec.status();
  const int64_t id = jm.Submit(*spec, "")->experiment_id;
  ASSERT_EQ(WaitForEnd(jm, id), RunState::kSucceeded);

  const std::vector<double> times = {300, 0, 59.5, 60, 130};
  dolsim::v1::ListEntropySamplesRequest request;
  request.set_experiment_id(id);
  for (double t : times) request.add_times_s(t);
  request.set_page_size(3);
  std::vector<dolsim::v1::RunEntropySamples> runs;
  int pages = 0;
  std::string first_token;
  do {
    auto page = ListEntropySamples(jm, request);
    ASSERT_TRUE(page.ok()) << page.status();
    if (++pages == 1) first_token = page->next_page_token();
    runs.insert(runs.end(), page->runs().begin(), page->runs().end());
    request.set_page_token(page->next_page_token());
  } while (!request.page_token().empty());
  EXPECT_EQ(pages, 2);
  ASSERT_EQ(runs.size(), 4u);
  auto reader = jm.readers().Acquire();
  const std::vector<storage::RunRow> rows = *(*reader)->ListRuns(id);
  for (size_t i = 0; i < runs.size(); ++i) {
    EXPECT_EQ(runs[i].run_id(), rows[i].id);
    EXPECT_EQ(runs[i].robots(), rows[i].group_size);
    EXPECT_EQ(runs[i].help_density(), 50e-6);
    dolsim::v1::GetEntropyTraceRequest one;
    one.set_run_id(rows[i].id);
    auto trace = GetEntropyTrace(jm, one);
    ASSERT_TRUE(trace.ok()) << trace.status();
    ASSERT_EQ(runs[i].points_size(), static_cast<int>(times.size()));
    for (size_t k = 0; k < times.size(); ++k) {
      const dolsim::v1::EntropyPoint& got = runs[i].points(static_cast<int>(k));
      const dolsim::v1::EntropyPoint* in_effect = nullptr;
      for (const auto& p : trace->points()) {
        if (p.t_s() <= times[k]) in_effect = &p;
      }
      ASSERT_NE(in_effect, nullptr);
      EXPECT_EQ(got.t_s(), times[k]);
      EXPECT_EQ(got.single_linkage(), in_effect->single_linkage()) << times[k];
      EXPECT_EQ(got.balch_cu(), in_effect->balch_cu()) << times[k];
    }
    EXPECT_NE(runs[i].points(2).single_linkage(), runs[i].points(3).single_linkage());
  }

  // Refusals name the field; a prey-retrieval experiment has no entropy.
  dolsim::v1::ListEntropySamplesRequest bad;
  bad.set_experiment_id(id);
  auto none = ListEntropySamples(jm, bad);
  EXPECT_EQ(none.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(none.status().message().find("times_s"), std::string::npos) << none.status();
  bad.add_times_s(-1);
  auto negative = ListEntropySamples(jm, bad);
  EXPECT_EQ(negative.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(negative.status().message().find("times_s[0]: -1 is out of range"), std::string::npos)
      << negative.status();
  const int64_t foraging = jm.Submit(SmallSpec(1), "")->experiment_id;
  dolsim::v1::ListEntropySamplesRequest wrong;
  wrong.set_experiment_id(foraging);
  wrong.add_times_s(0);
  const auto refused = ListEntropySamples(jm, wrong);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition);
  // The kinds named through the registry, in the wording of before the seam.
  EXPECT_EQ(refused.status().message(),
            "experiment " + std::to_string(foraging) +
                " is a prey-retrieval experiment: entropy samples exist for SANET experiments (use "
                "ListRunResults)");
  wrong.set_page_token(first_token);  // issued for the SANET experiment's pages
  auto other = ListEntropySamples(jm, wrong);
  EXPECT_EQ(other.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(other.status().message().find("was issued for the entropy samples of experiment"),
            std::string::npos)
      << other.status();
  wrong.set_experiment_id(999999);
  wrong.clear_page_token();
  EXPECT_EQ(ListEntropySamples(jm, wrong).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace dolsim::service

namespace dolsim::service::internal {
namespace {

// The one page-token helper of the lists over an experiment's runs (ListRuns, ListRunResults,
// ListEntropySamples).
TEST(RunPageTokenTest, RoundTripsAndRefusesOtherExperimentsAndGarbage) {
  EXPECT_EQ(*RunPageStart("", "runs", 3), -1);
  EXPECT_EQ(*RunPageStart(RunPageToken("runs", 3, 41), "runs", 3), 41);
  auto other = RunPageStart(RunPageToken("runs", 3, 41), "runs", 4);
  EXPECT_EQ(other.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(other.status().message(), "page_token: was issued for the runs of experiment 3, not 4");
  EXPECT_EQ(RunPageStart(RunPageToken("results", 3, 41), "runs", 3).status().code(),
            absl::StatusCode::kInvalidArgument);  // another list's token
  EXPECT_EQ(RunPageStart("not a token", "runs", 3).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(RunPageStart(EncodePageToken("runs", {"3", "x"}), "runs", 3).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace dolsim::service::internal

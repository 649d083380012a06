// The ETA from robot-seconds (server/service/work_eta.h, issue 13): deterministic, on a simulated
// timeline where each run's wall time is proportional to its robots.
#include "server/service/work_eta.h"

#include <gtest/gtest.h>

#include <vector>

#include "dolsim/spec/spec_json.h"

namespace dolsim::service {
namespace {

// Group sizes 1..10, ten runs each, smallest groups first (the expansion's order when groupSizes
// ascend), run one after the other at a constant throughput of kRate robot-seconds a second.
TEST(WorkEtaTest, BigGroupsLastGetTheTrueEtaWhereARunCountIsFarTooEarly) {
  constexpr double kDuration = 900;  // simulated seconds of every run
  constexpr double kRate = 3000;     // robot-seconds simulated per wall second
  std::vector<int> groups;
  for (int g = 1; g <= 10; ++g) {
    for (int i = 0; i < 10; ++i) groups.push_back(g);
  }
  double total = 0;
  for (int g : groups) total += g * kDuration;
  const WorkEta eta(/*t0_s=*/100, total, /*done_work=*/0);
  double t = 100, done = 0;
  for (size_t i = 0; i < groups.size(); ++i) {
    // Half-way through run i: in flight, half its simulated time reached.
    const double half = groups[i] * kDuration / 2;
    const double t_half = t + half / kRate;
    EXPECT_NEAR(eta.EtaSeconds(t_half, done + half), (total - done - half) / kRate, 1e-6) << i;
    t += groups[i] * kDuration / kRate;
    done += groups[i] * kDuration;
    const double truth = (total - done) / kRate;
    if (i + 1 < groups.size()) {
      EXPECT_NEAR(eta.EtaSeconds(t, done), truth, 1e-6 * (1 + truth)) << i;
    }
    if (i + 1 == groups.size() / 2) {
      // What an ETA from runs says here: half the runs in `elapsed`, so `elapsed` again.
      const double elapsed = t - 100;
      const double by_runs = elapsed * (1 - 0.5) / 0.5;
      EXPECT_LT(by_runs, 0.4 * truth);  // 150 of 550 units of work done: 400 left, not 150
      EXPECT_NEAR(truth / elapsed, 400.0 / 150.0, 1e-9);
    }
  }
  EXPECT_EQ(eta.EtaSeconds(t, done), 0);  // finished
}

TEST(WorkEtaTest, UnknownUntilWorkIsDoneSinceTheAnchor) {
  const WorkEta eta(/*t0_s=*/10, /*total_work=*/1000, /*done_work=*/400);  // 400 done before
  EXPECT_EQ(eta.EtaSeconds(10, 400), 0);   // no time elapsed
  EXPECT_EQ(eta.EtaSeconds(50, 400), 0);   // nothing done since t0
  EXPECT_DOUBLE_EQ(eta.EtaSeconds(20, 500), 50);  // 100 in 10 s; 500 left
  EXPECT_EQ(eta.EtaSeconds(30, 1000), 0);
}

TEST(WorkEtaTest, RunWeightIsRobotsOrSanetAgents) {
  auto foraging = spec::ParseSpecJson(R"({"name":"f","seed":"1","instances":1,
      "foraging":{"robot":"SBOT","groupSizes":[2,8]}})");
  ASSERT_TRUE(foraging.ok()) << foraging.status();
  EXPECT_EQ(RunWeightsOf(*foraging).Of(8), 8);
  EXPECT_EQ(RunWeightsOf(*foraging).Of(2), 2);
  auto sanet = spec::ParseSpecJson(R"({"name":"s","seed":"1","instances":1,"sanet":{}})");
  ASSERT_TRUE(sanet.ok()) << sanet.status();
  EXPECT_EQ(RunWeightsOf(*sanet).Of(12), 25 + 12);  // the default 5 x 5 motes and the robots
  auto grid = spec::ParseSpecJson(
      R"({"name":"s","seed":"1","instances":1,"sanet":{"scenario":{"moteGridN":3}}})");
  ASSERT_TRUE(grid.ok()) << grid.status();
  EXPECT_EQ(RunWeightsOf(*grid).Of(4), 9 + 4);
}

}  // namespace
}  // namespace dolsim::service

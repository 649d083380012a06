// Sweeps over an override field (issue 11 item 7) against the real dolsimd: a factor over VD's
// delta submitted through gRPC, REST and the CLI; runs and summary rows carry the levels; the
// same spec and seed gives the same answers whichever way it came in; bad factors are refused
// (INVALID_ARGUMENT, 400, exit 2) naming the path, the value and the range, and store nothing.
#include <gtest/gtest.h>

#include "dolsim/v1/analysis_service.pb.h"
#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

std::string SweepJson(int instances, uint64_t seed, const std::string& values,
                      const std::string& path = "policyOverrides.variableDelta.delta") {
  return R"({"name": "delta sweep", "seed": )" + std::to_string(seed) +
         R"(, "instances": )" + std::to_string(instances) +
         R"(, "factors": [{"path": ")" + path + R"(", "values": )" + values + R"(}],
     "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [2], "densities": [0.02],
                  "policies": ["VARIABLE_DELTA"], "durationS": 120}})";
}

v1::ExperimentSpec SpecOf(const std::string& json) {
  v1::ExperimentSpec spec;
  EXPECT_EQ(FromJson(json, &spec), "") << json;
  return spec;
}

class SweepsTest : public DolsimdTest {
 protected:
  v1::Experiment SubmitJson(const std::string& json) {
    v1::Experiment e;
    const grpc::Status s = rpc_.Submit(SpecOf(json), "", &e);
    EXPECT_TRUE(s.ok()) << Describe(s);
    bool reached = false;
    e = rpc_.WaitTerminal(e.id(), 120, &reached);
    EXPECT_TRUE(reached);
    EXPECT_EQ(e.state(), v1::SUCCEEDED) << e.ShortDebugString();
    return e;
  }

  int64_t Experiments() {
    std::vector<v1::Experiment> all;
    EXPECT_TRUE(rpc_.AllExperiments(&all).ok());
    return static_cast<int64_t>(all.size());
  }
};

TEST_F(SweepsTest, RunsAndSummariesCarryTheLevels) {
  const std::string json = SweepJson(3, 31, "[0.001, 0.02]");
  const v1::Experiment a = SubmitJson(json);

  // Runs: level outside, instance inside; instance k is paired across the levels.
  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(a.id(), &runs).ok());
  ASSERT_EQ(runs.size(), 6u);
  for (size_t i = 0; i < runs.size(); ++i) {
    ASSERT_EQ(runs[i].factor_levels_size(), 1) << runs[i].ShortDebugString();
    EXPECT_EQ(runs[i].factor_levels(0).path(), "policyOverrides.variableDelta.delta");
    EXPECT_EQ(runs[i].factor_levels(0).value(), i < 3 ? "0.001" : "0.02");
    EXPECT_EQ(runs[i].instance(), static_cast<int>(i % 3));
  }
  // The same prey schedule at both levels: instance k's prey appear alike.
  for (int k = 0; k < 3; ++k) {
    v1::RunResult low, high;
    ASSERT_TRUE(rpc_.Result(runs[k].id(), &low).ok());
    ASSERT_TRUE(rpc_.Result(runs[k + 3].id(), &high).ok());
    EXPECT_EQ(low.prey_appeared(), high.prey_appeared()) << "instance " << k;
  }

  // Summary: one row per level.
  v1::ExperimentSummary summary;
  ASSERT_TRUE(rpc_.Summary(a.id(), &summary).ok());
  ASSERT_EQ(summary.groups_size(), 2) << summary.ShortDebugString();
  EXPECT_EQ(summary.groups(0).factor_levels(0).value(), "0.001");
  EXPECT_DOUBLE_EQ(summary.groups(1).factor_levels(0).number(), 0.02);
  EXPECT_EQ(summary.groups(0).runs(), 3);
  EXPECT_EQ(summary.groups(1).runs(), 3);

  // The same spec through REST: the same summary, bit for bit (same seed; thread count aside).
  std::optional<HttpResponse> r =
      http().Post("/v1/experiments", R"({"spec": )" + json + "}", "application/json");
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  v1::Experiment b;
  ASSERT_EQ(FromJson(r->body, &b), "") << r->body;
  bool reached = false;
  b = rpc_.WaitTerminal(b.id(), 120, &reached);
  ASSERT_EQ(b.state(), v1::SUCCEEDED);
  r = http().Get("/v1/experiments/" + std::to_string(b.id()) + "/summary");
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  v1::ExperimentSummary rest_summary;
  ASSERT_EQ(FromJson(r->body, &rest_summary), "") << r->body;
  ASSERT_EQ(rest_summary.groups_size(), 2);
  for (int g = 0; g < 2; ++g) {
    EXPECT_EQ(rest_summary.groups(g).factor_levels(0).value(),
              summary.groups(g).factor_levels(0).value());
    EXPECT_EQ(rest_summary.groups(g).median_efficiency(), summary.groups(g).median_efficiency());
    EXPECT_EQ(rest_summary.groups(g).forager_fraction(), summary.groups(g).forager_fraction());
  }

}

TEST_F(SweepsTest, BadFactorsAreRefusedEverywhereAndStoreNothing) {
  const int64_t before = Experiments();
  // gRPC.
  v1::Experiment e;
  grpc::Status s = rpc_.Submit(SpecOf(SweepJson(2, 1, "[0.01, 1.5]")), "", &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  EXPECT_NE(s.error_message().find("factors[0].values[1]: foraging.policyOverrides.variableDelta."
                                   "delta: 1.5 is out of range; allowed [0, 1]"),
            std::string::npos)
      << s.error_message();
  s = rpc_.Submit(SpecOf(SweepJson(2, 1, "[1]", "policyOverrides.variableDelta.dleta")), "", &e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  EXPECT_NE(s.error_message().find("factors[0].path"), std::string::npos) << s.error_message();
  // REST.
  std::optional<HttpResponse> r = http().Post(
      "/v1/experiments", R"({"spec": )" + SweepJson(2, 1, "[0.01, -1]") + "}", "application/json");
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status, 400) << r->body;
  EXPECT_NE(ErrorMessage(*r).find("delta: -1 is out of range; allowed [0, 1]"), std::string::npos)
      << r->body;
  // CLI: exit 2, before anything is sent.
  const std::string bad = SpecFile("bad.json", SweepJson(2, 1, "[\"x\"]"));
  ProcessResult p = RunCli({"submit", bad, "--server", address()});
  EXPECT_EQ(p.exit_code, kExitBadInput) << p.Describe();
  EXPECT_NE(p.err.find("factors[0].values[0]: \"x\" is not a number"), std::string::npos) << p.err;
  EXPECT_EQ(Experiments(), before);
}

TEST_F(SweepsTest, CliSubmitsWithAnInstanceCountAndShowsTheLevels) {
  const std::string file = SpecFile("sweep.json", SweepJson(5, 9, "[0.001, 0.005, 0.02]"));
  ProcessResult p = RunCli({"submit", file, "--instances", "1", "--watch", "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  const std::string id = FirstLine(p.out);
  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(std::stoll(id), &runs).ok());
  EXPECT_EQ(runs.size(), 3u);  // 3 levels x 1 instance, not 5
  p = RunCli({"summary", id, "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  EXPECT_NE(p.out.find("policyOverrides.variableDelta.delta=0.005"), std::string::npos) << p.out;
  p = RunCli({"runs", id, "--format", "csv", "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  EXPECT_NE(p.out.find("policyOverrides.variableDelta.delta"), std::string::npos) << p.out;
  p = RunCli({"submit", file, "--instances", "0", "--server", address()});
  EXPECT_EQ(p.exit_code, kExitBadInput) << p.Describe();
}

TEST_F(SweepsTest, FitAndCompareShowTheLevelsThroughTheCliAndRest) {
  // Two group sizes and densities (Eq. 4.5 per policy and level), VD vs always-out.
  const std::string json = R"({"name": "fit sweep", "seed": 17, "instances": 2,
      "factors": [{"path": "policyOverrides.variableDelta.delta", "values": [0.001, 0.02]}],
      "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [1, 3],
                   "densities": [0.02, 0.05], "policies": ["VARIABLE_DELTA", "ALWAYS_OUT"],
                   "durationS": 300}})";
  const v1::Experiment e = SubmitJson(json);
  const std::string id = std::to_string(e.id());
  ProcessResult p = RunCli({"fit", id, "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  EXPECT_NE(p.out.find("    at policyOverrides.variableDelta.delta=0.001"), std::string::npos)
      << p.out;
  EXPECT_NE(p.out.find("    at policyOverrides.variableDelta.delta=0.02"), std::string::npos)
      << p.out;
  // `dolsim report`: the fits beside Table 4.4 name their cell too (the two VD rows per
  // parameter would otherwise read as one policy twice).
  p = RunCli({"report", id, "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  const size_t at = p.out.find("beside the thesis's Table 4.4");
  const size_t end = p.out.find("thesis Eq. 4.6", at);  // the table's last line
  ASSERT_NE(at, std::string::npos) << p.out;
  ASSERT_NE(end, std::string::npos) << p.out;
  const std::string beside = p.out.substr(at, end - at);
  EXPECT_NE(beside.find("    at policyOverrides.variableDelta.delta=0.001"), std::string::npos)
      << beside;
  EXPECT_NE(beside.find("    at policyOverrides.variableDelta.delta=0.02"), std::string::npos)
      << beside;
  // Its thesis comparisons are made per factor cell: every group names its level.
  const size_t tests = p.out.find("comparisons the thesis reports");
  const size_t tests_end = p.out.find("class proportions", tests);
  ASSERT_NE(tests, std::string::npos) << p.out;
  ASSERT_NE(tests_end, std::string::npos) << p.out;
  const std::string compared = p.out.substr(tests, tests_end - tests);
  EXPECT_NE(compared.find("policyOverrides.variableDelta.delta=0.001"), std::string::npos)
      << compared;
  EXPECT_NE(compared.find("policyOverrides.variableDelta.delta=0.02"), std::string::npos)
      << compared;
  EXPECT_NE(compared.find("within each factor cell"), std::string::npos) << compared;
  p = RunCli({"fit", id, "--level", "policyOverrides.variableDelta.delta=0.3", "--server",
              address()});
  EXPECT_EQ(p.exit_code, kExitBadInput) << p.Describe();
  EXPECT_NE(p.err.find("0.3 is not a level of policyOverrides.variableDelta.delta; allowed "
                       "[0.001, 0.02]"),
            std::string::npos)
      << p.err;
  p = RunCli({"compare", id, "--test", "wilcoxon", "--group",
              "VARIABLE_DELTA,policyOverrides.variableDelta.delta=0.001", "--group",
              "VARIABLE_DELTA,policyOverrides.variableDelta.delta=0.02", "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  EXPECT_NE(p.out.find("VARIABLE_DELTA policyOverrides.variableDelta.delta=0.001"),
            std::string::npos)
      << p.out;
  // REST: the levels as repeated query parameters; the fits carry them.
  std::optional<HttpResponse> r = http().Get(
      "/v1/experiments/" + id +
      "/efficiency-model?factorLevels=policyOverrides.variableDelta.delta%3D0.02");
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  v1::EfficiencyModel model;
  ASSERT_EQ(FromJson(r->body, &model), "") << r->body;
  ASSERT_EQ(model.fits_size(), 2);
  EXPECT_EQ(model.fits(0).factor_levels(0).value(), "0.02");
  EXPECT_EQ(model.fits(1).factor_levels(0).value(), "0.02");
}

}  // namespace
}  // namespace dolsim::e2e

// Service-level tests of AnalysisService (issue 5) against the real dolsimd: the efficiency model
// (checked against an independent least-squares fit of the stored results), the comparisons
// (pairing by instance, statistics recomputed from the stored results, Bonferroni), the
// division-of-labour measures (against the stored final P_l), through gRPC, REST and the CLI
// (fit, compare, report), and the error codes.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <map>
#include <tuple>

#include "dolsim/v1/analysis_service.grpc.pb.h"
#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

// ln nu = alpha ln D - beta ln G + delta by the normal equations (3 x 3, Cramer's rule): an
// implementation independent of the engine's Eigen QR.
std::array<double, 3> LeastSquares(const std::vector<std::array<double, 3>>& rows /* lnD lnG lnnu */) {
  double a[3][3] = {}, b[3] = {};
  for (const auto& r : rows) {
    const double x[3] = {r[0], -r[1], 1.0};
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) a[i][j] += x[i] * x[j];
      b[i] += x[i] * r[2];
    }
  }
  auto det = [](double m[3][3]) {
    return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
           m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
           m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  };
  const double d = det(a);
  std::array<double, 3> out{};
  for (int k = 0; k < 3; ++k) {
    double m[3][3];
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) m[i][j] = j == k ? b[i] : a[i][j];
    }
    out[k] = det(m) / d;
  }
  return out;  // alpha, beta, delta
}

struct StoredRun {
  v1::Run run;
  v1::RunResult result;
};

class AnalysisTest : public DolsimdTest {
 protected:
  void SetUp() override {
    DolsimdTest::SetUp();
    if (HasFatalFailure()) return;
    analysis_ = v1::AnalysisService::NewStub(rpc_.channel);
  }

  // Submits, waits, and reads every run with its result.
  void Run(const SpecBuilder& spec, int expected_runs = 0) {
    experiment_ = SubmitAndWait(spec);
    ASSERT_EQ(experiment_.state(), v1::SUCCEEDED);
    std::vector<v1::Run> runs;
    ASSERT_TRUE(rpc_.AllRuns(experiment_.id(), &runs).ok());
    ASSERT_EQ(static_cast<int>(runs.size()), expected_runs > 0 ? expected_runs : spec.Runs());
    for (const v1::Run& r : runs) {
      StoredRun s{r, {}};
      ASSERT_TRUE(rpc_.Result(r.id(), &s.result).ok());
      runs_.push_back(s);
    }
  }

  std::string Id() const { return std::to_string(experiment_.id()); }

  std::unique_ptr<v1::AnalysisService::Stub> analysis_;
  v1::Experiment experiment_;
  std::vector<StoredRun> runs_;
};

SpecBuilder LearningVsControl() {
  SpecBuilder spec;
  spec.name = "e2e-analysis";
  spec.seed = 11;
  spec.instances = 3;
  spec.group_sizes = {1, 3};
  spec.densities = {0.02, 0.05};
  spec.policies = {"VARIABLE_DELTA", "ALWAYS_OUT"};
  spec.duration_s = 600;
  return spec;
}

TEST_F(AnalysisTest, FitCompareAndDivisionOfLabourAgreeWithTheStoredRuns) {
  ASSERT_NO_FATAL_FAILURE(Run(LearningVsControl()));

  // --- FitEfficiencyModel, no outlier rejection: equals the normal equations. ---
  v1::FitEfficiencyModelRequest fit_req;
  fit_req.set_experiment_id(experiment_.id());
  fit_req.set_outlier_passes(0);
  fit_req.set_include_points(true);
  v1::EfficiencyModel model;
  grpc::Status s = analysis_->FitEfficiencyModel(Ctx(30).get(), fit_req, &model);
  ASSERT_TRUE(s.ok()) << Describe(s);
  ASSERT_EQ(model.fits_size(), 2);
  EXPECT_DOUBLE_EQ(model.confidence(), 0.95);
  for (const v1::PolicyEfficiencyFit& f : model.fits()) {
    std::vector<std::array<double, 3>> rows;
    int zero = 0, input = 0;
    for (const StoredRun& r : runs_) {
      if (r.run.policy() != f.policy()) continue;
      ++input;
      if (r.result.efficiency() == 0) {
        ++zero;
        continue;
      }
      rows.push_back({std::log(r.run.density()), std::log(double(r.run.group_size())),
                      std::log(r.result.efficiency())});
    }
    SCOPED_TRACE(f.policy());
    EXPECT_EQ(f.n_input(), input);
    EXPECT_EQ(f.n_zero_efficiency(), zero);
    EXPECT_EQ(f.n_outliers(), 0);
    EXPECT_EQ(f.n_used(), input - zero);
    EXPECT_EQ(f.points_size(), f.n_used());
    ASSERT_GE(rows.size(), 4u);
    const std::array<double, 3> ls = LeastSquares(rows);
    EXPECT_NEAR(f.alpha().value(), ls[0], 1e-8);
    EXPECT_NEAR(f.beta().value(), ls[1], 1e-8);
    EXPECT_NEAR(f.delta().value(), ls[2], 1e-8);
    EXPECT_NEAR(f.gamma().value(), std::exp(ls[2]), 1e-8 * std::exp(ls[2]));
    EXPECT_LT(f.alpha().lower(), f.alpha().value());
    EXPECT_GT(f.alpha().upper(), f.alpha().value());
    EXPECT_EQ(f.degrees_of_freedom(), f.n_used() - 3);
    EXPECT_EQ(f.qq_size(), f.n_used());
  }
  // VD and ALWAYS_OUT: the crossover of Eq. 4.6 comes unasked.
  ASSERT_TRUE(model.has_crossover());
  EXPECT_EQ(model.crossover().policy_a(), "VARIABLE_DELTA");
  EXPECT_EQ(model.crossover().policy_b(), "ALWAYS_OUT");
  {
    const v1::PolicyEfficiencyFit& a = model.fits(0);
    const v1::PolicyEfficiencyFit& b = model.fits(1);
    const double c = std::pow(a.gamma().value() / b.gamma().value(),
                              1 / (b.alpha().value() - a.alpha().value()));
    EXPECT_NEAR(model.crossover().c(), c, 1e-9 * c);
  }

  // --- CompareGroups: sign test paired by (instance, G, D) and a rank-sum, Bonferroni m = 2. ---
  v1::CompareGroupsRequest cmp;
  cmp.set_experiment_id(experiment_.id());
  for (v1::StatisticalTest t : {v1::SIGN, v1::RANK_SUM}) {
    v1::Comparison* c = cmp.add_comparisons();
    c->set_test(t);
    c->set_metric(v1::EFFICIENCY);
    c->set_alternative(v1::GREATER);
    c->add_groups()->set_policy("VARIABLE_DELTA");
    c->add_groups()->set_policy("ALWAYS_OUT");
  }
  v1::GroupComparisons out;
  s = analysis_->CompareGroups(Ctx(30).get(), cmp, &out);
  ASSERT_TRUE(s.ok()) << Describe(s);
  ASSERT_EQ(out.results_size(), 2);
  EXPECT_EQ(out.correction(), "bonferroni (m = 2)");
  std::map<std::tuple<int, int, double>, double> vd, ao;
  for (const StoredRun& r : runs_) {
    auto& m = r.run.policy() == "VARIABLE_DELTA" ? vd : ao;
    m[{r.run.instance(), r.run.group_size(), r.run.density()}] = r.result.efficiency();
  }
  int greater = 0, differ = 0;
  for (const auto& [key, v] : vd) {
    greater += v > ao.at(key);
    differ += v != ao.at(key);
  }
  const v1::TestOutcome sign = out.results(0);  // a copy: `out` is reused below
  EXPECT_EQ(sign.pairs(), 12);
  EXPECT_EQ(sign.n(), differ);
  EXPECT_DOUBLE_EQ(sign.statistic(), greater);
  EXPECT_EQ(sign.alternative(), "greater");
  for (const v1::TestOutcome& t : out.results()) {
    EXPECT_DOUBLE_EQ(t.p_value(), std::min(1.0, 2 * t.p_value_unadjusted())) << t.test();
    ASSERT_EQ(t.groups_size(), 2);
    EXPECT_EQ(t.groups(0).label(), "VARIABLE_DELTA");
    EXPECT_EQ(t.groups(0).n(), 12);
  }
  EXPECT_EQ(out.results(1).n(), 24);

  // A paired test on groups of different cells pairs by instance only where a factor is fixed.
  v1::CompareGroupsRequest ks;
  ks.set_experiment_id(experiment_.id());
  v1::Comparison* c = ks.add_comparisons();
  c->set_test(v1::KOLMOGOROV_SMIRNOV);
  c->set_metric(v1::FINAL_PL);
  c->add_groups()->set_policy("VARIABLE_DELTA");
  c->add_groups()->set_policy("ALWAYS_OUT");
  s = analysis_->CompareGroups(Ctx(30).get(), ks, &out);
  ASSERT_TRUE(s.ok()) << Describe(s);
  ASSERT_EQ(out.results_size(), 1);
  EXPECT_EQ(out.correction(), "none");
  EXPECT_EQ(out.results(0).groups(0).n(), 3 * 2 * (1 + 3));  // robot-runs of VD
  EXPECT_EQ(out.results(0).groups(1).median(), 1.0);  // always out: P_l = 1

  // --- GetDivisionOfLabour: the end's proportions classify the stored final P_l. ---
  v1::GetDivisionOfLabourRequest dol_req;
  dol_req.set_experiment_id(experiment_.id());
  v1::DivisionOfLabour dol;
  s = analysis_->GetDivisionOfLabour(Ctx(30).get(), dol_req, &dol);
  ASSERT_TRUE(s.ok()) << Describe(s);
  ASSERT_EQ(dol.cells_size(), 8);
  EXPECT_EQ(dol.forager_tables_size(), 0);
  for (const v1::CellDivisionOfLabour& cell : dol.cells()) {
    SCOPED_TRACE(cell.policy() + " G=" + std::to_string(cell.group_size()));
    int n = 0, foragers = 0, loafers = 0;
    for (const StoredRun& r : runs_) {
      if (r.run.policy() != cell.policy() || r.run.group_size() != cell.group_size() ||
          r.run.density() != cell.density()) {
        continue;
      }
      for (const v1::RobotResult& rr : r.result.robots()) {
        ++n;
        foragers += rr.final_pl() > 0.042;
        loafers += rr.final_pl() < 0.007;
      }
    }
    EXPECT_EQ(cell.runs(), 3);
    ASSERT_EQ(cell.proportions_size(), 1);
    EXPECT_EQ(cell.proportions(0).t_s(), 600);
    EXPECT_EQ(cell.proportions(0).n(), n);
    EXPECT_EQ(cell.proportions(0).foragers(), foragers);
    EXPECT_EQ(cell.proportions(0).loafers(), loafers);
    EXPECT_NEAR(cell.proportions(0).forager_fraction() + cell.proportions(0).undecided_fraction() +
                    cell.proportions(0).loafer_fraction(),
                1.0, 1e-12);
    ASSERT_EQ(cell.most_active_size(), 7);  // 0, 100, ..., 600 s
    EXPECT_EQ(cell.most_active(0).n(), n);
    int binned = 0;
    for (int k : cell.tl_counts()) binned += k;
    EXPECT_EQ(binned, n);
    if (cell.policy() == "ALWAYS_OUT") {
      EXPECT_EQ(cell.proportions(0).foragers(), n);
      EXPECT_DOUBLE_EQ(cell.most_active(3).fraction(), 1.0);  // T_l = 1 s
    }
  }

  // --- REST: the same answers on the annotated routes. ---
  std::optional<HttpResponse> r = http().Get("/v1/experiments/" + Id() +
                                             "/efficiency-model?outlierPasses=0&policies=ALWAYS_OUT");
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  v1::EfficiencyModel rest_model;
  ASSERT_EQ(FromJson(r->body, &rest_model), "") << r->body;
  ASSERT_EQ(rest_model.fits_size(), 1);
  EXPECT_DOUBLE_EQ(rest_model.fits(0).alpha().value(), model.fits(1).alpha().value());
  r = http().Post("/v1/experiments/" + Id() + ":compare", ToJson(cmp), "application/json");
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  v1::GroupComparisons rest_cmp;
  ASSERT_EQ(FromJson(r->body, &rest_cmp), "") << r->body;
  ASSERT_EQ(rest_cmp.results_size(), 2);
  EXPECT_DOUBLE_EQ(rest_cmp.results(0).statistic(), greater);
  r = http().Get("/v1/experiments/" + Id() + "/division-of-labour?timesS=0&timesS=300");
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  v1::DivisionOfLabour rest_dol;
  ASSERT_EQ(FromJson(r->body, &rest_dol), "") << r->body;
  ASSERT_EQ(rest_dol.cells(0).proportions_size(), 2);
  r = http().Get("/v1/experiments/" + Id() + "/efficiency-model?confidence=1.5");
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status, 400) << r->body;
  EXPECT_NE(ErrorMessage(*r).find("confidence: 1.5"), std::string::npos) << r->body;
  r = http().Get("/v1/experiments/987654/efficiency-model");
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status, 404) << r->body;

  // --- CLI: fit, compare, report. ---
  ProcessResult p = RunCli({"fit", Id(), "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  EXPECT_NE(p.out.find("VARIABLE_DELTA"), std::string::npos) << p.out;
  EXPECT_NE(p.out.find("crossover: VARIABLE_DELTA is more efficient than ALWAYS_OUT"),
            std::string::npos)
      << p.out;
  p = RunCli({"fit", Id(), "--json", "--outlier-passes", "0", "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  v1::EfficiencyModel cli_model;
  ASSERT_EQ(FromJson(p.out, &cli_model), "") << p.out;
  ASSERT_EQ(cli_model.fits_size(), 2);
  EXPECT_DOUBLE_EQ(cli_model.fits(0).beta().value(), model.fits(0).beta().value());
  p = RunCli({"compare", Id(), "--test", "sign", "--test", "rank-sum", "--group",
              "VARIABLE_DELTA", "--group", "ALWAYS_OUT", "--alternative", "greater", "--json",
              "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  v1::GroupComparisons cli_cmp;
  ASSERT_EQ(FromJson(p.out, &cli_cmp), "") << p.out;
  ASSERT_EQ(cli_cmp.results_size(), 2);
  EXPECT_DOUBLE_EQ(cli_cmp.results(0).p_value(), sign.p_value());
  p = RunCli({"compare", Id(), "--test", "wilcoxon", "--group", "VARIABLE_DELTA,G=3", "--group",
              "ALWAYS_OUT,G=3", "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  EXPECT_NE(p.out.find("Wilcoxon"), std::string::npos) << p.out;
  p = RunCli({"report", Id(), "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  for (const char* want : {"per-cell medians", "Table 4.4", "4.8.3 fn.7", "4.8.3 fn.10",
                           "class proportions", "bonferroni (m = 4)"}) {
    EXPECT_NE(p.out.find(want), std::string::npos) << want << "\n" << p.out;
  }
  p = RunCli({"report", Id(), "--json", "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  std::optional<google::protobuf::Struct> report = ParseObject(p.out);
  ASSERT_TRUE(report.has_value()) << p.out;
  for (const char* key : {"experiment", "summary", "efficiency_model", "comparisons",
                          "division_of_labour"}) {
    ASSERT_TRUE(report->fields().count(key)) << key;
    EXPECT_TRUE(report->fields().at(key).has_struct_value()) << key << ": " << p.out;
  }
}

TEST_F(AnalysisTest, ErrorsNameTheFieldAndMapToCodesAndExitCodes) {
  SpecBuilder spec;  // one cell: Eq. 4.5 cannot be fitted
  spec.name = "e2e-analysis-errors";
  spec.instances = 2;
  spec.duration_s = 300;
  ASSERT_NO_FATAL_FAILURE(Run(spec));

  v1::FitEfficiencyModelRequest fit;
  fit.set_experiment_id(experiment_.id());
  v1::EfficiencyModel model;
  grpc::Status s = analysis_->FitEfficiencyModel(Ctx().get(), fit, &model);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << Describe(s);
  EXPECT_NE(s.error_message().find("VARIABLE_DELTA"), std::string::npos) << s.error_message();
  fit.add_policies("LI");
  s = analysis_->FitEfficiencyModel(Ctx().get(), fit, &model);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  EXPECT_NE(s.error_message().find("policies[0]: 'LI'"), std::string::npos) << s.error_message();
  fit.clear_policies();
  fit.set_outlier_passes(11);
  s = analysis_->FitEfficiencyModel(Ctx().get(), fit, &model);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  EXPECT_NE(s.error_message().find("outlier_passes: 11 is out of range; allowed [0, 10]"),
            std::string::npos)
      << s.error_message();
  fit.set_experiment_id(424242);
  fit.clear_outlier_passes();
  s = analysis_->FitEfficiencyModel(Ctx().get(), fit, &model);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << Describe(s);

  v1::CompareGroupsRequest cmp;
  cmp.set_experiment_id(experiment_.id());
  v1::GroupComparisons out;
  s = analysis_->CompareGroups(Ctx().get(), cmp, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  v1::Comparison* c = cmp.add_comparisons();
  c->set_test(v1::SIGN);
  c->add_groups()->set_policy("VARIABLE_DELTA");
  s = analysis_->CompareGroups(Ctx().get(), cmp, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  EXPECT_NE(s.error_message().find("comparisons[0].groups: 1 groups given"), std::string::npos)
      << s.error_message();
  c->add_groups()->set_group_size(7);
  s = analysis_->CompareGroups(Ctx().get(), cmp, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  EXPECT_NE(s.error_message().find("comparisons[0].groups[1].group_size: 7 is not a level"),
            std::string::npos)
      << s.error_message();
  // Two groups that are the same runs: every difference is 0, the sign test has no data.
  c->mutable_groups(1)->set_group_size(2);
  c->mutable_groups(1)->set_policy("VARIABLE_DELTA");
  s = analysis_->CompareGroups(Ctx().get(), cmp, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << Describe(s);

  v1::GetDivisionOfLabourRequest dol;
  dol.set_experiment_id(experiment_.id());
  dol.add_times_s(301);
  v1::DivisionOfLabour d;
  s = analysis_->GetDivisionOfLabour(Ctx().get(), dol, &d);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  EXPECT_NE(s.error_message().find("times_s[0]: 301 is out of range; allowed [0, 300]"),
            std::string::npos)
      << s.error_message();

  // The CLI: 2 bad input, 3 not found, 4 unreachable, 1 for a design that cannot be fitted.
  ProcessResult p = RunCli({"fit", Id(), "--confidence", "1", "--server", address()});
  EXPECT_EQ(p.exit_code, kExitBadInput) << p.Describe();
  EXPECT_NE(p.err.find("confidence: 1 is out of range; allowed (0, 1)"), std::string::npos)
      << p.err;
  p = RunCli({"fit", "424242", "--server", address()});
  EXPECT_EQ(p.exit_code, kExitNotFound) << p.Describe();
  p = RunCli({"fit", Id(), "--server", address()});
  EXPECT_EQ(p.exit_code, 1) << p.Describe();
  EXPECT_NE(p.err.find("cannot be fitted"), std::string::npos) << p.err;
  p = RunCli({"compare", Id(), "--test", "t-test", "--group", "VARIABLE_DELTA", "--server",
              address()});
  EXPECT_EQ(p.exit_code, kExitBadInput) << p.Describe();
  p = RunCli({"compare", "424242", "--test", "sign", "--group", "VARIABLE_DELTA", "--group",
              "G=2", "--server", address()});
  EXPECT_EQ(p.exit_code, kExitNotFound) << p.Describe();
  // The report of a one-cell experiment says why there is no fit and still prints the rest.
  p = RunCli({"report", Id(), "--server", address()});
  EXPECT_EQ(p.exit_code, kExitOk) << p.Describe();
  EXPECT_NE(p.out.find("not fitted"), std::string::npos) << p.out;
  EXPECT_NE(p.out.find("class proportions"), std::string::npos) << p.out;
  ClosedPort closed;
  const std::string nowhere = "127.0.0.1:" + std::to_string(closed.port);
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"fit", "1", "--server", nowhere},
        std::vector<std::string>{"compare", "1", "--test", "sign", "--group", "LI", "--group",
                                 "VARIABLE_DELTA", "--server", nowhere},
        std::vector<std::string>{"report", "1", "--server", nowhere}}) {
    p = RunCli(args, 60);
    EXPECT_EQ(p.exit_code, kExitUnreachable) << args[0] << ": " << p.Describe();
  }
}

// ALLIANCE and Li are classed by T_l (Sec. 5.7), VD by P_l, with the spec's thresholds; the
// summary, the stored final classes and GetDivisionOfLabour agree; Fig. 5.11's ranges come from
// the spec.
TEST_F(AnalysisTest, TimeBasedRulesAreClassifiedByRestTime) {
  SpecBuilder spec;
  spec.name = "e2e-analysis-tl-classes";
  spec.seed = 5;
  spec.instances = 2;
  spec.group_sizes = {3};
  spec.densities = {0.02};
  spec.policies = {"VARIABLE_DELTA", "ALLIANCE", "LI"};
  spec.duration_s = 600;
  spec.extra_foraging =
      R"("classThresholds": {"foragerTlS": 80, "loaferTlS": 250, "allianceMostActiveMaxS": 350})";
  ASSERT_NO_FATAL_FAILURE(Run(spec));

  v1::GetDivisionOfLabourRequest req;
  req.set_experiment_id(experiment_.id());
  v1::DivisionOfLabour dol;
  grpc::Status s = analysis_->GetDivisionOfLabour(Ctx(30).get(), req, &dol);
  ASSERT_TRUE(s.ok()) << Describe(s);
  EXPECT_EQ(dol.forager_tl_s(), 80);
  EXPECT_EQ(dol.loafer_tl_s(), 250);
  v1::ExperimentSummary summary;
  ASSERT_TRUE(rpc_.Summary(experiment_.id(), &summary).ok());
  ASSERT_EQ(dol.cells_size(), 3);
  ASSERT_EQ(summary.groups_size(), 3);
  int time_based_robots = 0;
  for (int i = 0; i < 3; ++i) {
    const v1::CellDivisionOfLabour& cell = dol.cells(i);
    const v1::GroupSummary& row = summary.groups(i);
    SCOPED_TRACE(cell.policy());
    ASSERT_EQ(row.policy(), cell.policy());
    const bool by_tl = cell.policy() != "VARIABLE_DELTA";
    EXPECT_EQ(cell.classified_by(), by_tl ? "T_L" : "P_L");
    EXPECT_EQ(row.classified_by(), cell.classified_by());
    int n = 0, foragers = 0, loafers = 0, active = 0;
    for (const StoredRun& r : runs_) {
      if (r.run.policy() != cell.policy()) continue;
      for (const v1::RobotResult& rr : r.result.robots()) {
        ++n;
        const double tl = rr.final_mean_rest_s();
        const bool forager = by_tl ? tl <= 80 : rr.final_pl() > 0.042;
        const bool loafer = by_tl ? tl > 250 : rr.final_pl() < 0.007;
        foragers += forager;
        loafers += loafer;
        EXPECT_EQ(rr.final_class(), forager ? "FORAGER" : loafer ? "LOAFER" : "UNDECIDED")
            << "T_l " << tl << " P_l " << rr.final_pl();
        active += cell.policy() == "ALLIANCE" ? tl > 200 && tl <= 350 : tl >= 0 && tl <= 100;
      }
    }
    if (by_tl) time_based_robots += n;
    ASSERT_EQ(cell.proportions_size(), 1);
    EXPECT_EQ(cell.proportions(0).n(), n);
    EXPECT_EQ(cell.proportions(0).foragers(), foragers);
    EXPECT_EQ(cell.proportions(0).loafers(), loafers);
    EXPECT_DOUBLE_EQ(row.forager_fraction(), static_cast<double>(foragers) / n);
    EXPECT_DOUBLE_EQ(row.loafer_fraction(), static_cast<double>(loafers) / n);
    EXPECT_DOUBLE_EQ(row.most_active_fraction(), static_cast<double>(active) / n);
    EXPECT_DOUBLE_EQ(cell.most_active().rbegin()->fraction(), static_cast<double>(active) / n);
    EXPECT_EQ(cell.most_active_min_s(), cell.policy() == "ALLIANCE" ? 200 : 0);
    EXPECT_EQ(cell.most_active_max_s(), cell.policy() == "ALLIANCE" ? 350 : 100);
  }
  EXPECT_EQ(time_based_robots, 2 * 2 * 3);

  // A request's T_l thresholds override the spec's; P_l thresholds leave T_l rules alone.
  req.set_forager_tl_s(1e5);
  req.set_loafer_tl_s(1e5);
  req.set_forager_above(1);
  s = analysis_->GetDivisionOfLabour(Ctx(30).get(), req, &dol);
  ASSERT_TRUE(s.ok()) << Describe(s);
  for (const v1::CellDivisionOfLabour& cell : dol.cells()) {
    const bool by_tl = cell.policy() != "VARIABLE_DELTA";
    EXPECT_EQ(cell.proportions(0).forager_fraction(), by_tl ? 1.0 : 0.0) << cell.policy();
  }
  req.set_forager_tl_s(300);
  req.set_loafer_tl_s(200);
  s = analysis_->GetDivisionOfLabour(Ctx(30).get(), req, &dol);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(),
            "forager_tl_s: 300 is above loafer_tl_s 200; allowed forager_tl_s <= loafer_tl_s");
  req.set_loafer_tl_s(-1);
  s = analysis_->GetDivisionOfLabour(Ctx(30).get(), req, &dol);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(), "loafer_tl_s: -1 is out of range; allowed [0, 100000] (s)");
}

TEST_F(AnalysisTest, HeterogeneousGroupsGiveTable46WithItsTests) {
  SpecBuilder spec;
  spec.name = "e2e-analysis-heterogeneous";
  spec.instances = 3;
  spec.group_sizes = {2};
  spec.densities = {0.03};
  spec.duration_s = 600;
  spec.extra_foraging = R"("speedFactorPool": [0.5, 1.0, 1.5])";
  ASSERT_NO_FATAL_FAILURE(Run(spec, 9));  // C(3, 2) = 3 speed groups x 3 instances

  v1::GetDivisionOfLabourRequest req;
  req.set_experiment_id(experiment_.id());
  req.set_table_forager_above(0.03);
  v1::DivisionOfLabour dol;
  grpc::Status s = analysis_->GetDivisionOfLabour(Ctx(30).get(), req, &dol);
  ASSERT_TRUE(s.ok()) << Describe(s);
  ASSERT_EQ(dol.forager_tables_size(), 1);
  const v1::ForagerTable& t = dol.forager_tables(0);
  EXPECT_DOUBLE_EQ(t.forager_above(), 0.03);
  ASSERT_EQ(t.groups_size(), 3);
  EXPECT_EQ(t.groups(0), "0.5,1");
  ASSERT_EQ(t.robots_size(), 3);
  EXPECT_DOUBLE_EQ(t.robots(2), 1.5);
  // Expected counts from the stored results: the robot of speed f is pool position of f.
  std::map<std::pair<std::string, double>, int> expected;
  for (const StoredRun& r : runs_) {
    std::string label;
    for (int i = 0; i < r.run.speed_factors_size(); ++i) {
      std::ostringstream f;
      f << r.run.speed_factors(i);
      label += (i ? "," : "") + f.str();
    }
    for (const v1::RobotResult& rr : r.result.robots()) {
      expected[{label, rr.speed_factor()}] += rr.final_pl() > 0.03;
    }
  }
  for (int g = 0; g < 3; ++g) {
    for (int k = 0; k < 3; ++k) {
      const auto it = expected.find({t.groups(g), t.robots(k)});
      if (it == expected.end()) {
        EXPECT_EQ(t.rows(g).foragers(k), -1) << g << "," << k;
        EXPECT_EQ(t.rows(g).trials(k), 0);
      } else {
        EXPECT_EQ(t.rows(g).foragers(k), it->second) << g << "," << k;
        EXPECT_EQ(t.rows(g).trials(k), 3);
      }
    }
  }
  // Chi-squared through CompareGroups equals the table's.
  v1::CompareGroupsRequest cmp;
  cmp.set_experiment_id(experiment_.id());
  v1::Comparison* c = cmp.add_comparisons();
  c->set_test(v1::CHI_SQUARED);
  c->set_forager_above(0.03);
  v1::GroupComparisons out;
  s = analysis_->CompareGroups(Ctx(30).get(), cmp, &out);
  if (t.has_chi_squared()) {
    ASSERT_TRUE(s.ok()) << Describe(s);
    ASSERT_EQ(out.results_size(), 1);
    EXPECT_DOUBLE_EQ(out.results(0).statistic(), t.chi_squared().statistic());
    EXPECT_EQ(out.results(0).df(), 2);
  } else {
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << Describe(s);
  }
  ProcessResult p = RunCli({"report", Id(), "--server", address()});
  ASSERT_EQ(p.exit_code, kExitOk) << p.Describe();
  EXPECT_NE(p.out.find("Table 4.6"), std::string::npos) << p.out;
}

}  // namespace
}  // namespace dolsim::e2e

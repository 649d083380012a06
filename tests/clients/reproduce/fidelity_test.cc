// `dolsim reproduce`'s pieces on synthetic inputs (clients/cli/fidelity.h, reproduce_specs.h):
// the embedded specs equal examples/, the instance scaling, the statistics the rows use, and each
// kind of row evaluated on made-up analyses, both where it holds and where it does not.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "clients/cli/fidelity.h"
#include "clients/cli/reproduce_specs.h"
#include "clients/cli/thesis_values.h"
#include "google/protobuf/struct.pb.h"
#include "google/protobuf/util/json_util.h"

namespace dolsim::cli {
namespace {

std::filesystem::path ExamplesDir() {
  // The source tree, compiled in (ctest passes only the first ENVIRONMENT entry).
  return std::filesystem::path(DOLSIM_SOURCE_DIR_PATH) / "examples";
}

const FidelityRow& Row(const std::string& id) {
  for (const FidelityRow& r : FidelityRows()) {
    if (r.id == id) return r;
  }
  ADD_FAILURE() << "no row " << id;
  static const FidelityRow kNone{};
  return kNone;
}

RowOutcome Evaluate(const std::string& id, const FidelityInputs& in) {
  const FidelityRow& r = Row(id);
  return r.evaluate ? r.evaluate(in) : RowOutcome{};
}

// ---- specs ----

TEST(ReproduceSpecs, EmbeddedCopiesEqualTheExampleFiles) {
  std::set<std::string> embedded;
  for (const EmbeddedSpec& e : ReproduceSpecs()) {
    std::ifstream in(ExamplesDir() / (std::string(e.name) + ".json"));
    ASSERT_TRUE(in.good()) << e.name;
    std::stringstream text;
    text << in.rdbuf();
    EXPECT_EQ(text.str(), e.json) << e.name << ": re-run cmake (the copy is stale)";
    embedded.insert(std::string(e.name));
  }
  // Every thesis experiment of examples/ is run (sanet-small is a quick try, not the thesis's).
  for (const auto& entry : std::filesystem::directory_iterator(ExamplesDir())) {
    const std::string stem = entry.path().stem().string();
    if (entry.path().extension() == ".json" && stem.rfind("ch", 0) == 0) {
      EXPECT_TRUE(embedded.count(stem)) << stem << " is not run by dolsim reproduce";
    }
  }
}

TEST(ReproduceSpecs, ScaledInstancesRoundAndKeepTwo) {
  EXPECT_EQ(ScaledInstances(50, 1), 50);
  EXPECT_EQ(ScaledInstances(50, 0.1), 5);
  EXPECT_EQ(ScaledInstances(40, 0.1), 4);
  EXPECT_EQ(ScaledInstances(40, 0.0625), 3);  // 2.5 rounds up
  EXPECT_EQ(ScaledInstances(50, 0.01), 2);    // at least 2
  EXPECT_EQ(ScaledInstances(40, 2), 80);
}

TEST(ReproduceSpecs, LoadFiltersChaptersAndScales) {
  const auto all = LoadReproduceExperiments(0.1, {});
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->size(), ReproduceSpecs().size());
  const auto ch6 = LoadReproduceExperiments(0.1, {"ch6"});
  ASSERT_TRUE(ch6.ok()) << ch6.status();
  ASSERT_EQ(ch6->size(), 1u);
  EXPECT_EQ((*ch6)[0].name, "ch6-sanet");
  EXPECT_EQ((*ch6)[0].spec.instances(), 4);
}

// Fig. 4.16's third bar: reproduce passes ch4-static to the report of ch4-dynamic (--static).
TEST(ReproduceSpecs, TheDynamicExperimentPairsWithItsStaticOne) {
  const auto all = LoadReproduceExperiments(0.1, {});
  ASSERT_TRUE(all.ok()) << all.status();
  int pairs = 0;
  for (size_t i = 0; i < all->size(); ++i) {
    const int partner = StaticPartner(*all, i);
    if ((*all)[i].name == "ch4-dynamic") {
      ASSERT_GE(partner, 0);
      EXPECT_EQ((*all)[partner].name, "ch4-static");
      // The third bar needs the dynamic experiment's final density among the static one's.
      const auto& changes = (*all)[i].spec.foraging().density_changes();
      ASSERT_FALSE(changes.empty());
      const auto& densities = (*all)[partner].spec.foraging().densities();
      EXPECT_NE(std::find(densities.begin(), densities.end(), changes.rbegin()->density()),
                densities.end());
    }
    pairs += partner >= 0;
  }
  EXPECT_EQ(pairs, 1);  // ch5-dynamic has no static partner: Fig. 5.11 needs none
  // Without ch4-static (a list that lacks it) there is no partner.
  std::vector<ReproduceExperiment> only_dynamic;
  for (const auto& e : *all) {
    if (e.name != "ch4-static") only_dynamic.push_back(e);
  }
  for (size_t i = 0; i < only_dynamic.size(); ++i) EXPECT_EQ(StaticPartner(only_dynamic, i), -1);
}

// ---- the table ----

TEST(FidelityRows, EveryRowIsCompleteAndUnique) {
  std::set<std::string> ids;
  int numeric = 0;
  for (const FidelityRow& r : FidelityRows()) {
    EXPECT_TRUE(ids.insert(r.id).second) << r.id;
    EXPECT_FALSE(r.source.empty()) << r.id;
    EXPECT_FALSE(r.claim.empty()) << r.id;
    EXPECT_FALSE(r.thesis.empty()) << r.id;
    EXPECT_FALSE(r.tolerance.empty()) << r.id;
    EXPECT_FALSE(r.method.empty()) << r.id;
    EXPECT_TRUE(r.chapter == "ch4" || r.chapter == "ch5" || r.chapter == "ch6") << r.id;
    EXPECT_TRUE(static_cast<bool>(r.evaluate)) << r.id;
    if (r.kind == RowKind::kNumeric) {
      ++numeric;
      EXPECT_TRUE(std::isfinite(r.thesis_value)) << r.id;
    }
  }
  // The rows issue 9 asks for.
  for (const char* id :
       {"Table 4.4/VARIABLE_DELTA/alpha", "Table 4.4/ALWAYS_OUT/gamma", "eq4.6/crossover",
        "fig4.11/above-0.025", "fig4.15/fn11/g6", "fig4.15/fn11/g8", "fig4.15/6-vs-8",
        "table4.6/trend", "fig4.16/bar1-to-bar2", "fig4.16/bar2-vs-bar3",
        "Table 5.5/ALLIANCE/beta", "Table 5.5/LI/gamma", "sec5.6.4/alpha-order",
        "sec5.6.4/beta-equal", "sec5.6.3/fn9", "sec5.6.3/fn14", "fig5.8/alliance-peak",
        "fig5.11/alliance-slow", "fig6.9/max-at-1200", "fig6.10-12/multimodal"}) {
    EXPECT_TRUE(ids.count(id)) << id;
  }
  EXPECT_EQ(numeric, 6 + 1 + 1 + 2 + 2 + 9);
}

TEST(FidelityRows, NothingRunMeansNothingEvaluated) {
  const auto rows = EvaluateRows(FidelityInputs{});
  const SheetSummary s = Summarise(rows);
  EXPECT_EQ(s.rows, static_cast<int>(FidelityRows().size()));
  EXPECT_EQ(s.evaluated, 0);
  for (const auto& r : rows) EXPECT_FALSE(r.outcome.note.empty()) << r.row->id;
}

// ---- numeric rows ----

dolsim::v1::ParameterEstimate Estimate(double v, double se = 0.01) {
  dolsim::v1::ParameterEstimate p;
  p.set_value(v);
  p.set_lower(v - 2 * se);
  p.set_upper(v + 2 * se);
  p.set_std_error(se);
  return p;
}

void AddFit(dolsim::v1::EfficiencyModel& m, const char* policy, double alpha, double beta,
            double gamma, double se = 0.01) {
  auto* f = m.add_fits();
  f->set_policy(policy);
  *f->mutable_alpha() = Estimate(alpha, se);
  *f->mutable_beta() = Estimate(beta, se);
  *f->mutable_gamma() = Estimate(gamma, se);
}

FidelityInputs WithModel(const char* experiment, const dolsim::v1::EfficiencyModel& m) {
  FidelityInputs in;
  in.foraging[experiment].model = m;
  return in;
}

TEST(FidelityRows, AlphaAndBetaWithinATenth) {
  dolsim::v1::EfficiencyModel m;
  AddFit(m, "VARIABLE_DELTA", 0.74, 0.90, 0.33);  // thesis 0.65, 0.78
  const FidelityInputs in = WithModel("ch4-efficiency", m);
  const RowOutcome alpha = Evaluate("Table 4.4/VARIABLE_DELTA/alpha", in);
  ASSERT_TRUE(alpha.evaluated);
  EXPECT_TRUE(alpha.holds);
  EXPECT_DOUBLE_EQ(alpha.value, 0.74);
  const RowOutcome beta = Evaluate("Table 4.4/VARIABLE_DELTA/beta", in);
  ASSERT_TRUE(beta.evaluated);
  EXPECT_FALSE(beta.holds);  // 0.12 away
  EXPECT_FALSE(Evaluate("Table 4.4/ALWAYS_OUT/alpha", in).evaluated);  // no fit for it
}

TEST(FidelityRows, GammaJudgedByNuAtTheCentre) {
  const ThesisFit& t = kTable55[1];  // ALLIANCE
  const double nu = ThesisEfficiency(t, 0.01, 4);
  // Another alpha and beta, gamma chosen so nu(0.01, 4) is 1.2 x (holds) or 1.3 x (fails).
  for (const auto& [factor, holds] : {std::pair{1.2, true}, std::pair{1.3, false},
                                      std::pair{0.8, true}, std::pair{0.7, false}}) {
    const double alpha = 0.9, beta = 0.8;
    const double gamma = factor * nu * std::pow(4.0, beta) / std::pow(0.01, alpha);
    dolsim::v1::EfficiencyModel m;
    AddFit(m, "ALLIANCE", alpha, beta, gamma);
    const RowOutcome o = Evaluate("Table 5.5/ALLIANCE/gamma", WithModel("ch5-comparison", m));
    ASSERT_TRUE(o.evaluated);
    EXPECT_NEAR(o.value / nu, factor, 1e-9);
    EXPECT_EQ(o.holds, holds) << factor;
  }
}

TEST(FidelityRows, CrossoverAtGroupOfFour) {
  const double thesis = Row("eq4.6/crossover").thesis_value;
  EXPECT_NEAR(thesis, 0.052 * std::pow(4.0, 0.53), 0.003);  // not the printed 0.52
  for (const auto& [factor, holds] : {std::pair{1.1, true}, std::pair{1.5, false}}) {
    dolsim::v1::EfficiencyModel m;
    auto* x = m.mutable_crossover();
    x->set_k(0.8);
    x->set_c(factor * thesis / std::pow(4.0, 0.8));
    x->set_a_better_below(true);
    const RowOutcome o = Evaluate("eq4.6/crossover", WithModel("ch4-efficiency", m));
    ASSERT_TRUE(o.evaluated);
    EXPECT_EQ(o.holds, holds);
  }
}

dolsim::v1::CellDivisionOfLabour* AddCell(dolsim::v1::DivisionOfLabour& d, const char* policy,
                                          int g, double density) {
  auto* c = d.add_cells();
  c->set_policy(policy);
  c->set_group_size(g);
  c->set_density(density);
  return c;
}
void AddProportions(dolsim::v1::CellDivisionOfLabour* c, double t, int foragers, int undecided,
                    int loafers) {
  auto* p = c->add_proportions();
  p->set_t_s(t);
  p->set_foragers(foragers);
  p->set_undecided(undecided);
  p->set_loafers(loafers);
  p->set_n(foragers + undecided + loafers);
}

TEST(FidelityRows, Fig411ShareAbove0025) {
  for (const auto& [k, holds] : {std::pair{40, true}, std::pair{45, true}, std::pair{20, false}}) {
    FidelityInputs in;
    auto& e = in.foraging["ch4-mindsbots"];
    e.division_of_labour.emplace();
    AddProportions(AddCell(*e.division_of_labour, "VARIABLE_DELTA", 4, 0.006), 2400, k, 0, 100 - k);
    const RowOutcome o = Evaluate("fig4.11/above-0.025", in);
    ASSERT_TRUE(o.evaluated);
    EXPECT_EQ(o.holds, holds) << k;
    EXPECT_LT(o.lower, o.value);
    EXPECT_GT(o.upper, o.value);
  }
}

// A sweep's cells (factor levels) are not the thesis's: FindCell and FindFit take only the
// design's cell, whatever comes first, and a cell only at some level is no cell of the design.
TEST(FidelityRows, ASweepsCellsAreNotTheThesisDesign) {
  auto at_level = [](auto* cell, double delta) {
    auto* l = cell->add_factor_levels();
    l->set_path("policyOverrides.variableDelta.delta");
    l->set_value(std::to_string(delta));
    l->set_number(delta);
  };
  FidelityInputs in;
  auto& e = in.foraging["ch4-mindsbots"];
  e.division_of_labour.emplace();
  auto* swept = AddCell(*e.division_of_labour, "VARIABLE_DELTA", 4, 0.006);
  at_level(swept, 0.001);
  AddProportions(swept, 2400, 20, 0, 80);  // would fail the row (20 % < 40 %)
  EXPECT_FALSE(Evaluate("fig4.11/above-0.025", in).evaluated);  // no design cell yet
  AddProportions(AddCell(*e.division_of_labour, "VARIABLE_DELTA", 4, 0.006), 2400, 40, 0, 60);
  const RowOutcome o = Evaluate("fig4.11/above-0.025", in);
  ASSERT_TRUE(o.evaluated);
  EXPECT_TRUE(o.holds);
  EXPECT_DOUBLE_EQ(o.value, 0.4);

  dolsim::v1::EfficiencyModel m;
  AddFit(m, "VARIABLE_DELTA", 0.20, 0.20, 0.33);  // far from the thesis's 0.65 / 0.78
  at_level(m.mutable_fits(0), 0.001);
  EXPECT_FALSE(Evaluate("Table 4.4/VARIABLE_DELTA/alpha", WithModel("ch4-efficiency", m)).evaluated);
  AddFit(m, "VARIABLE_DELTA", 0.66, 0.80, 0.33);
  const RowOutcome alpha = Evaluate("Table 4.4/VARIABLE_DELTA/alpha", WithModel("ch4-efficiency", m));
  ASSERT_TRUE(alpha.evaluated);
  EXPECT_DOUBLE_EQ(alpha.value, 0.66);
}

TEST(FidelityRows, Footnote11ForagersPerGroupAndSixVsEight) {
  FidelityInputs in;
  auto& e = in.foraging["ch4-efficiency"];
  e.spec.mutable_foraging()->set_duration_s(2400);
  for (double d : {0.005, 0.01, 0.02, 0.04}) e.spec.mutable_foraging()->add_densities(d);
  e.division_of_labour.emplace();
  // G=6: 300 robot-runs, 200 foragers -> 4.0 per group (thesis 3.98); G=8: 400, 150 -> 3.0 (4.23).
  for (double d : {0.005, 0.01, 0.02, 0.04}) {
    AddProportions(AddCell(*e.division_of_labour, "VARIABLE_DELTA", 6, d), 2400, 200, 50, 50);
    AddProportions(AddCell(*e.division_of_labour, "VARIABLE_DELTA", 8, d), 2400, 150, 100, 150);
  }
  const RowOutcome g6 = Evaluate("fig4.15/fn11/g6", in);
  ASSERT_TRUE(g6.evaluated);
  EXPECT_NEAR(g6.value, 4.0, 1e-9);
  EXPECT_TRUE(g6.holds);
  const RowOutcome g8 = Evaluate("fig4.15/fn11/g8", in);
  EXPECT_NEAR(g8.value, 3.0, 1e-9);
  EXPECT_FALSE(g8.holds);  // 1.23 robots off
  // 0.67 vs 0.375 forager proportions: different at every density.
  const RowOutcome same = Evaluate("fig4.15/6-vs-8", in);
  ASSERT_TRUE(same.evaluated);
  EXPECT_FALSE(same.holds);
  EXPECT_EQ(same.value, 0);
}

TEST(FidelityRows, Table46TrendAndShares) {
  FidelityInputs in;
  auto& e = in.foraging["ch4-heterogeneous"];
  e.division_of_labour.emplace();
  auto* t = e.division_of_labour->add_forager_tables();
  t->set_policy("VARIABLE_DELTA");
  for (double s : {0.5, 0.7, 0.9, 1.1, 1.3, 1.5}) t->add_robots(s);
  // All 15 groups of 4 of 6; robot j becomes a forager 5 + 4 j times of 50.
  int combos = 0;
  for (int mask = 0; mask < 64; ++mask) {
    if (__builtin_popcount(mask) != 4) continue;
    ++combos;
    auto* row = t->add_rows();
    for (int j = 0; j < 6; ++j) {
      row->add_foragers(mask >> j & 1 ? 5 + 4 * j : -1);
      row->add_trials(mask >> j & 1 ? 50 : 0);
    }
  }
  ASSERT_EQ(combos, 15);
  const RowOutcome trend = Evaluate("table4.6/trend", in);
  ASSERT_TRUE(trend.evaluated);
  EXPECT_TRUE(trend.holds);
  EXPECT_LT(trend.value, 1e-6);
  EXPECT_NEAR(Evaluate("table4.6/slowest", in).value, 0.1, 1e-12);   // thesis 0.106: holds
  EXPECT_TRUE(Evaluate("table4.6/slowest", in).holds);
  EXPECT_NEAR(Evaluate("table4.6/fastest", in).value, 0.5, 1e-12);   // thesis 0.444: holds
  // Reversed: no increasing trend.
  for (auto& row : *t->mutable_rows()) {
    for (int j = 0; j < 6; ++j) {
      if (row.foragers(j) >= 0) row.set_foragers(j, 30 - 4 * j);
    }
  }
  EXPECT_FALSE(Evaluate("table4.6/trend", in).holds);
}

TEST(FidelityRows, Fig416Bars) {
  FidelityInputs in;
  auto& dyn = in.foraging["ch4-dynamic"];
  auto* f = dyn.spec.mutable_foraging();
  f->add_group_sizes(4);
  f->add_densities(0.005);
  f->add_density_changes()->set_at_s(3600);
  f->set_duration_s(7200);
  dyn.division_of_labour.emplace();
  auto* c = AddCell(*dyn.division_of_labour, "VARIABLE_DELTA", 4, 0.005);
  AddProportions(c, 3600, 20, 30, 150);
  AddProportions(c, 7200, 80, 40, 80);
  auto& st = in.foraging["ch4-static"];
  st.spec.mutable_foraging()->add_densities(0.04);
  st.spec.mutable_foraging()->set_duration_s(3600);
  st.division_of_labour.emplace();
  AddProportions(AddCell(*st.division_of_labour, "VARIABLE_DELTA", 4, 0.04), 3600, 82, 38, 80);
  auto& eff = in.foraging["ch4-efficiency"];
  eff.spec.mutable_foraging()->set_duration_s(2400);
  eff.division_of_labour.emplace();
  AddProportions(AddCell(*eff.division_of_labour, "VARIABLE_DELTA", 4, 0.005), 2400, 60, 60, 80);

  EXPECT_TRUE(Evaluate("fig4.16/bar1-to-bar2", in).holds);
  EXPECT_TRUE(Evaluate("fig4.16/bar2-vs-bar3", in).holds);
  const RowOutcome bar1 = Evaluate("fig4.16/bar1-vs-fig4.15", in);
  ASSERT_TRUE(bar1.evaluated);
  EXPECT_FALSE(bar1.holds);  // 20/30/150 vs 60/60/80
}

// ---- Ch. 5 ----

TEST(FidelityRows, AlphaOrderAndBetaEquality) {
  dolsim::v1::EfficiencyModel m;
  // Table 5.5's values, standard errors of about its interval half-widths / 1.96.
  AddFit(m, "VARIABLE_DELTA", 0.70, 0.58, 0.16, 0.025);
  AddFit(m, "ALLIANCE", 0.60, 0.52, 0.13, 0.025);
  AddFit(m, "LI", 0.69, 0.55, 0.15, 0.025);
  FidelityInputs in = WithModel("ch5-comparison", m);
  EXPECT_TRUE(Evaluate("sec5.6.4/alpha-order", in).holds);
  EXPECT_TRUE(Evaluate("sec5.6.4/beta-equal", in).holds);
  // ALLIANCE highest: the thesis's ordering fails; betas 0.95 vs 0.75 differ.
  m.mutable_fits(1)->mutable_alpha()->set_value(1.05);
  m.mutable_fits(1)->mutable_beta()->set_value(0.95);
  in = WithModel("ch5-comparison", m);
  EXPECT_FALSE(Evaluate("sec5.6.4/alpha-order", in).holds);
  EXPECT_FALSE(Evaluate("sec5.6.4/beta-equal", in).holds);
}

TEST(FidelityRows, RankingsReadTheLabelledTests) {
  FidelityInputs in;
  auto& e = in.foraging["ch5-comparison"];
  auto add = [&](const char* label, double p) {
    auto* r = e.comparisons.add_results();
    r->set_label(label);
    r->set_p_value(p);
  };
  add("5.6.3 fn.9", 0.001);
  add("5.6.3 fn.10", 0.01);
  add("5.6.3 fn.10#2", 0.2);
  add("5.6.3 fn.11", 0.6);
  EXPECT_TRUE(Evaluate("sec5.6.3/fn9", in).holds);
  EXPECT_FALSE(Evaluate("sec5.6.3/fn10", in).holds);  // one of the two not significant
  EXPECT_TRUE(Evaluate("sec5.6.3/fn11", in).holds);   // no difference, as the thesis
  EXPECT_FALSE(Evaluate("sec5.6.3/fn12", in).evaluated);
}

TEST(FidelityRows, AlliancePeakAndAdaptation) {
  FidelityInputs in;
  auto& e = in.foraging["ch5-comparison"];
  e.division_of_labour.emplace();
  auto* c = AddCell(*e.division_of_labour, "ALLIANCE", 4, 0.01);
  c->set_tl_bin_s(100);
  for (int n : {0, 5, 70, 10, 5, 5, 5}) c->add_tl_counts(n);
  EXPECT_TRUE(Evaluate("fig5.8/alliance-peak", in).holds);
  c->set_tl_counts(2, 40);
  c->set_tl_counts(1, 40);
  EXPECT_FALSE(Evaluate("fig5.8/alliance-peak", in).holds);

  auto& d = in.foraging["ch5-dynamic"];
  d.spec.mutable_foraging()->add_density_changes()->set_at_s(3600);
  d.spec.mutable_foraging()->set_duration_s(7200);
  d.division_of_labour.emplace();
  auto share = [](dolsim::v1::CellDivisionOfLabour* cell, double t, double f) {
    auto* m = cell->add_most_active();
    m->set_t_s(t);
    m->set_n(160);
    m->set_fraction(f);
  };
  auto* vd = AddCell(*d.division_of_labour, "VARIABLE_DELTA", 4, 0.005);
  share(vd, 3600, 0.2);
  share(vd, 7200, 0.5);
  auto* al = AddCell(*d.division_of_labour, "ALLIANCE", 4, 0.005);
  share(al, 3600, 0.3);
  share(al, 7200, 0.25);
  EXPECT_TRUE(Evaluate("fig5.11/vd-li-adapt", in).holds);
  EXPECT_TRUE(Evaluate("fig5.11/alliance-slow", in).holds);
  // A cell with every robot most active before the change cannot rise: not tested.
  auto* li = AddCell(*d.division_of_labour, "LI", 2, 0.005);
  share(li, 3600, 1.0);
  share(li, 7200, 1.0);
  const RowOutcome adapt = Evaluate("fig5.11/vd-li-adapt", in);
  EXPECT_TRUE(adapt.holds);
  EXPECT_NE(adapt.ours.find("not tested"), std::string::npos) << adapt.ours;
  li->mutable_most_active(0)->set_fraction(0.5);  // 50 % -> 100 % of 160 robot-runs: rises
  EXPECT_TRUE(Evaluate("fig5.11/vd-li-adapt", in).holds);
  li->mutable_most_active(1)->set_fraction(0.5);  // 50 % -> 50 %: does not
  EXPECT_FALSE(Evaluate("fig5.11/vd-li-adapt", in).holds);
  al->mutable_most_active(1)->set_fraction(0.6);
  EXPECT_FALSE(Evaluate("fig5.11/alliance-slow", in).holds);
}

// ---- Ch. 6 ----

TEST(FidelityRows, EntropyTiming) {
  FidelityInputs in;
  in.sanet.emplace();
  for (int i = 0; i < 12; ++i) {
    SanetRunEntropy r;
    r.robots = 4;
    const double e = 0.01 * i;  // run-to-run spread
    r.s = {{0, 0.9}, {120, 1.5 + e}, {1200, 1.8 + e}, {2400, 1.8 + e + (i % 2 ? 0.01 : -0.01)},
           {3600, 1.6 + e}};
    in.sanet->runs.push_back(r);
  }
  EXPECT_TRUE(Evaluate("fig6.9/max-at-1200", in).holds);
  EXPECT_TRUE(Evaluate("fig6.9/kept-to-2400", in).holds);
  EXPECT_TRUE(Evaluate("fig6.9/falls-after", in).holds);
  for (auto& r : in.sanet->runs) r.s[120] = 2.0;  // the peak at 120 s instead
  EXPECT_FALSE(Evaluate("fig6.9/max-at-1200", in).holds);
}

// "Keeps its maximum till 2400 s" tolerates a fall of up to 5 %, not more.
TEST(FidelityRows, EntropyKeptWithinFivePercent) {
  FidelityInputs in;
  in.sanet.emplace();
  for (int i = 0; i < 40; ++i) {
    SanetRunEntropy r;
    r.robots = 4;
    r.s = {{1200, 1.8 + 0.01 * (i % 7)}, {2400, 0}};
    in.sanet->runs.push_back(r);
  }
  auto fall = [&](double f) {
    for (auto& r : in.sanet->runs) r.s[2400] = (1 - f) * r.s[1200];
    return Evaluate("fig6.9/kept-to-2400", in);
  };
  EXPECT_TRUE(fall(0.02).holds);  // significant as a fall, but within 5 %
  const RowOutcome far = fall(0.10);
  EXPECT_FALSE(far.holds);
  EXPECT_NE(far.note.find("0.95 S(1200)"), std::string::npos) << far.note;
  EXPECT_NE(far.ours.find("S(1200) 1.8"), std::string::npos) << far.ours;  // S(1200) itself
}

TEST(FidelityStatistics, Multimodality) {
  EXPECT_TRUE(IsMultimodal({30, 5, 2, 4, 40, 10, 0, 0, 0, 0}));
  EXPECT_FALSE(IsMultimodal({1, 5, 10, 20, 10, 5, 1, 0, 0, 0}));
  EXPECT_FALSE(IsMultimodal({10, 9, 10, 0, 0, 0, 0, 0, 0, 0}));  // the valley is noise
  EXPECT_FALSE(IsMultimodal({0, 0, 0, 0, 0, 0, 0, 0, 0, 0}));
  FidelityInputs in;
  in.sanet.emplace();
  in.sanet->final_tasks.push_back({4, 25e-6, "T1_TEMPERATURE", {30, 5, 2, 4, 40, 10, 0, 0, 0, 0}});
  EXPECT_TRUE(Evaluate("fig6.10-12/multimodal", in).holds);
  in.sanet->final_tasks.push_back({4, 25e-6, "T4_HELP", {100, 2, 0, 0, 0, 0, 0, 0, 0, 0}});
  EXPECT_FALSE(Evaluate("fig6.10-12/multimodal", in).holds);
}

TEST(FidelityStatistics, ClopperPearsonMatchesR) {
  // binom.test(5, 10)$conf.int: 0.1870860 0.8129140; binom.test(0, 10): 0 0.3084971.
  auto [lo, hi] = ClopperPearson(5, 10);
  EXPECT_NEAR(lo, 0.1870860, 1e-6);
  EXPECT_NEAR(hi, 0.8129140, 1e-6);
  std::tie(lo, hi) = ClopperPearson(0, 10);
  EXPECT_EQ(lo, 0);
  EXPECT_NEAR(hi, 0.3084971, 1e-6);
}

TEST(FidelityStatistics, TwoProportionAndPage) {
  EXPECT_LT(TwoProportionGreaterP(60, 100, 40, 100), 0.01);
  EXPECT_GT(TwoProportionGreaterP(40, 100, 60, 100), 0.99);
  EXPECT_NEAR(TwoProportionGreaterP(50, 100, 50, 100), 0.5, 1e-12);
  // One complete block of 3 in order: L = 14, E = 3 * 16 / 4 = 12, Var = 9 * 4 * 8 / 144 = 2.
  EXPECT_NEAR(PageTrendP({{{0, 1.0}, {1, 2.0}, {2, 3.0}}}), 0.5 * std::erfc(1.0), 1e-12);
}

TEST(FidelitySheet, MarkdownAndJsonCarryEveryRow) {
  dolsim::v1::EfficiencyModel m;
  AddFit(m, "VARIABLE_DELTA", 0.66, 0.69, 0.36);
  const auto rows = EvaluateRows(WithModel("ch4-efficiency", m));
  SheetContext ctx;
  ctx.scale = 0.1;
  ctx.figures_note = "not drawn (test)";
  ctx.experiments.push_back({"ch4-efficiency", 1, 200, 5, "SUCCEEDED"});
  const std::string md = SheetMarkdown(rows, ctx);
  EXPECT_NE(md.find(SummaryLine(Summarise(rows))), std::string::npos);
  EXPECT_NE(md.find("| Table 4.4/VARIABLE_DELTA/alpha |"), std::string::npos);
  google::protobuf::Struct parsed;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(SheetJson(rows, ctx), &parsed).ok());
  const auto& list = parsed.fields().at("rows").list_value();
  ASSERT_EQ(list.values_size(), static_cast<int>(FidelityRows().size()));
  const auto& first = list.values(0).struct_value().fields();
  EXPECT_EQ(first.at("id").string_value(), "Table 4.4/VARIABLE_DELTA/alpha");
  EXPECT_TRUE(first.at("evaluated").bool_value());
  EXPECT_TRUE(first.at("holds").bool_value());
  EXPECT_DOUBLE_EQ(parsed.fields().at("summary").struct_value().fields().at("evaluated").number_value(),
                   Summarise(rows).evaluated);
}

// `reproduce --only ch5` into a DIR whose sheet has the Chapter 4 rows: those rows are kept, the
// rows of the chapter run are this run's, and a sheet of another scale is not merged.
TEST(FidelitySheet, OnlyMergesTheOtherChaptersOfAnEarlierSheet) {
  dolsim::v1::EfficiencyModel m;
  AddFit(m, "VARIABLE_DELTA", 0.66, 0.69, 0.36);
  const auto earlier_rows = EvaluateRows(WithModel("ch4-efficiency", m));
  SheetContext earlier;
  earlier.scale = 0.1;
  earlier.experiments.push_back({"ch4-efficiency", 1, 200, 5, "SUCCEEDED"});
  const std::string json = SheetJson(earlier_rows, earlier);
  const int earlier_evaluated = Summarise(earlier_rows).evaluated;
  ASSERT_GT(earlier_evaluated, 0);

  auto rows = EvaluateRows(FidelityInputs{});  // this run: ch5, nothing evaluated here
  SheetContext ctx;
  ctx.scale = 0.1;
  ctx.experiments.push_back({"ch5-comparison", 2, 100, 4, "SUCCEEDED"});
  const absl::StatusOr<int> merged = MergePreviousSheet(json, {"ch5"}, &rows, &ctx);
  ASSERT_TRUE(merged.ok()) << merged.status();
  EXPECT_EQ(*merged, earlier_evaluated);
  EXPECT_EQ(Summarise(rows).evaluated, earlier_evaluated);
  EXPECT_EQ(Summarise(rows).held, Summarise(earlier_rows).held);
  for (size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(rows[i].outcome.evaluated, earlier_rows[i].outcome.evaluated) << rows[i].row->id;
    if (!rows[i].outcome.evaluated) continue;
    EXPECT_EQ(rows[i].outcome.ours, earlier_rows[i].outcome.ours);
    EXPECT_EQ(rows[i].outcome.holds, earlier_rows[i].outcome.holds);
  }
  ASSERT_EQ(ctx.experiments.size(), 2u);
  EXPECT_EQ(ctx.experiments[0].name, "ch4-efficiency");
  EXPECT_EQ(ctx.experiments[1].name, "ch5-comparison");

  // Re-running ch4 replaces its rows: nothing is taken over.
  auto rerun = EvaluateRows(FidelityInputs{});
  SheetContext ctx4;
  ctx4.scale = 0.1;
  EXPECT_EQ(*MergePreviousSheet(json, {"ch4"}, &rerun, &ctx4), 0);
  EXPECT_EQ(Summarise(rerun).evaluated, 0);
  EXPECT_TRUE(ctx4.experiments.empty());
  // All chapters run: nothing to keep.
  EXPECT_EQ(*MergePreviousSheet(json, {}, &rerun, &ctx4), 0);

  // Another scale, or not a sheet: an error, and the rows are left alone.
  SheetContext full;
  full.scale = 1;
  EXPECT_FALSE(MergePreviousSheet(json, {"ch5"}, &rerun, &full).ok());
  EXPECT_FALSE(MergePreviousSheet("not json", {"ch5"}, &rerun, &full).ok());
  EXPECT_FALSE(MergePreviousSheet("{}", {"ch5"}, &rerun, &full).ok());
  EXPECT_EQ(Summarise(rerun).evaluated, 0);
}

}  // namespace
}  // namespace dolsim::cli

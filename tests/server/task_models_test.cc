// The kinds' models (server/tasks/models.cc, dolsim/tasks/model.h): one per spec::RunKind, in its
// order, each found by its kind, its spec's oneof case and its stored name; the whole-spec calls
// of server/spec dispatch to them.
#include <gtest/gtest.h>

#include <string>

#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"
#include "dolsim/tasks/model.h"

namespace dolsim::tasks {
namespace {

v1::ExperimentSpec Parse(const std::string& json) {
  absl::StatusOr<v1::ExperimentSpec> spec = spec::ParseSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status();
  return spec.ok() ? *spec : v1::ExperimentSpec();
}

const char kForaging[] = R"({"seed": 3, "instances": 2, "foraging": {"robot": "SBOT",
    "groupSizes": [2], "densities": [0.01], "policies": ["VARIABLE_DELTA"], "durationS": 120}})";
const char kSanet[] = R"({"seed": 3, "instances": 2, "sanet": {"robots": [4],
    "helpDensities": [25e-6], "durationS": 90, "scenario": {"moteGridN": 4}}})";

TEST(TaskModelsTest, OneModelPerKindInRunKindOrder) {
  ASSERT_EQ(AllModels().size(), 2u);
  EXPECT_EQ(AllModels()[0]->kind(), spec::RunKind::kForaging);
  EXPECT_EQ(AllModels()[1]->kind(), spec::RunKind::kSanet);
  for (const TaskModel* m : AllModels()) {
    EXPECT_EQ(&ModelFor(m->kind()), m);
    EXPECT_EQ(FindModel(m->name()), m);
  }
  EXPECT_EQ(ModelFor(spec::RunKind::kForaging).name(), "foraging");
  EXPECT_EQ(ModelFor(spec::RunKind::kSanet).name(), "sanet");
  EXPECT_EQ(FindModel("Sanet"), nullptr);  // stored names are exact
}

TEST(TaskModelsTest, TheSpecsOneofChoosesTheModel) {
  const v1::ExperimentSpec foraging = Parse(kForaging);
  const v1::ExperimentSpec sanet = Parse(kSanet);
  EXPECT_EQ(ModelFor(foraging).kind(), spec::RunKind::kForaging);
  EXPECT_EQ(ModelFor(sanet).kind(), spec::RunKind::kSanet);
  EXPECT_EQ(ModelFor(v1::ExperimentSpec()).kind(), spec::RunKind::kForaging);  // no kind
  EXPECT_EQ(&ModelFor(sanet).KindMessage(sanet), &sanet.sanet());
  EXPECT_EQ(&ModelFor(foraging).KindMessage(foraging), &foraging.foraging());
}

TEST(TaskModelsTest, WholeSpecCallsDispatchToTheKind) {
  const v1::ExperimentSpec foraging = Parse(kForaging);
  const v1::ExperimentSpec sanet = Parse(kSanet);
  EXPECT_EQ(spec::RunDurationS(foraging), 120);
  EXPECT_EQ(spec::RunDurationS(sanet), 90);
  EXPECT_EQ(spec::RunDurationS(Parse(R"({"instances": 1, "sanet": {}})")), 3600);  // default
  for (const v1::ExperimentSpec* s : {&foraging, &sanet}) {
    ASSERT_TRUE(spec::ValidateSpec(*s).ok()) << spec::ValidateSpec(*s);
    const std::vector<spec::RunPlan> runs = spec::ExpandRuns(*s);
    ASSERT_EQ(runs.size(), 2u);
    for (const spec::RunPlan& r : runs) EXPECT_EQ(r.kind(), ModelFor(*s).kind());
    EXPECT_EQ(spec::ExpandRuns(*s, 3).size(), 3u);
  }
  // A spec without a kind: the first model names the field, every model is allowed.
  EXPECT_EQ(spec::ValidateSpec(Parse(R"({"instances": 1})")).message(),
            "foraging: missing; a spec needs its task (allowed: foraging, sanet)");
}

TEST(TaskModelsTest, WorkPerSimulatedSecondByKind) {
  const v1::ExperimentSpec foraging = Parse(kForaging);
  const v1::ExperimentSpec sanet = Parse(kSanet);
  const TaskModel::WorkWeights f = ModelFor(foraging).WorkPerSimulatedSecond(foraging);
  EXPECT_EQ(f.per_run, 0);
  EXPECT_EQ(f.per_robot, 1);
  const TaskModel::WorkWeights s = ModelFor(sanet).WorkPerSimulatedSecond(sanet);
  EXPECT_EQ(s.per_run, 16);  // moteGridN 4: 16 motes
  EXPECT_EQ(s.per_robot, 1);
  const v1::ExperimentSpec defaults = Parse(R"({"instances": 1, "sanet": {}})");
  EXPECT_EQ(ModelFor(defaults).WorkPerSimulatedSecond(defaults).per_run, 25);  // 5 x 5
}

}  // namespace
}  // namespace dolsim::tasks

// PathTemplate, RouteTable and BindRequest (server/rest/): templates, the routes read from
// dolsim.v1's google.api.http annotations, and binding onto request messages.
#include "server/rest/route_table.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>

#include "dolsim/v1/analysis_service.pb.h"
#include "dolsim/v1/service.pb.h"
#include "server/rest/path_template.h"
#include "server/rest/request_binder.h"

namespace dolsim::rest {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::Pair;

std::vector<std::string> Split(std::string_view path) {
  std::vector<std::string> segments, without_verb;
  std::string verb;
  EXPECT_TRUE(SplitRequestPath(path, &segments, &without_verb, &verb));
  return verb.empty() ? segments : without_verb;
}

TEST(PathTemplateTest, ParsesVariablesWildcardsAndVerbs) {
  absl::StatusOr<PathTemplate> t = PathTemplate::Parse("/v1/experiments/{id}:cancel");
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->verb(), "cancel");
  PathBindings b;
  EXPECT_TRUE(t->Match(Split("/v1/experiments/12:cancel"), &b));
  EXPECT_THAT(b, ElementsAre(Pair("id", "12")));

  t = PathTemplate::Parse("/v1/{name=shelves/*}/books/**");
  ASSERT_TRUE(t.ok()) << t.status();
  b.clear();
  EXPECT_TRUE(t->Match(Split("/v1/shelves/s1/books/a/b"), &b));
  EXPECT_THAT(b, ElementsAre(Pair("name", "shelves/s1")));
  b.clear();
  EXPECT_FALSE(t->Match(Split("/v1/racks/s1/books/a"), &b));

  t = PathTemplate::Parse("/v1/{a.b}/*/{c=**}");
  ASSERT_TRUE(t.ok()) << t.status();
  b.clear();
  EXPECT_TRUE(t->Match(Split("/v1/x/y/z/w"), &b));
  EXPECT_THAT(b, ElementsAre(Pair("a.b", "x"), Pair("c", "z/w")));
}

TEST(PathTemplateTest, RefusesMalformedTemplates) {
  for (const char* bad : {"v1/x", "/v1/{id", "/v1/{}", "/v1//x", "/v1/**/x", "/v1/{id}:",
                          "/v1/a*b", "/v1/{a=b/{c}}"}) {
    EXPECT_FALSE(PathTemplate::Parse(bad).ok()) << bad;
  }
}

TEST(PathTemplateTest, DecodesSegmentsAndEmptySegmentsDoNotBind) {
  absl::StatusOr<PathTemplate> t = PathTemplate::Parse("/v1/items/{id}");
  ASSERT_TRUE(t.ok());
  PathBindings b;
  EXPECT_TRUE(t->Match(Split("/v1/items/a%20b%3Ac"), &b));
  EXPECT_THAT(b, ElementsAre(Pair("id", "a b:c")));
  b.clear();
  EXPECT_FALSE(t->Match(Split("/v1/items/"), &b));
  EXPECT_EQ(PercentDecode("100%"), "100%");
  EXPECT_EQ(PercentDecode("%zz%41"), "%zzA");
}

RouteTable DolsimRoutes() {
  const google::protobuf::FileDescriptor* file = v1::Experiment::descriptor()->file();
  absl::StatusOr<RouteTable> table =
      RouteTable::FromServices({file->FindServiceByName("ExperimentService"),
                                file->FindServiceByName("TraceService"),
                                v1::FitEfficiencyModelRequest::descriptor()->file()->FindServiceByName(
                                    "AnalysisService")});
  EXPECT_TRUE(table.ok()) << table.status();
  return table.ok() ? *std::move(table) : RouteTable();
}

TEST(RouteTableTest, EveryAnnotatedMethodHasItsRoute) {
  const RouteTable table = DolsimRoutes();
  std::set<std::string> routes;
  for (const Route& r : table.routes()) {
    routes.insert(r.http_method + " " + r.path.text() + " -> " + r.method->name() +
                  (r.body.empty() ? "" : " body " + r.body));
  }
  EXPECT_THAT(routes,
              ::testing::UnorderedElementsAre(
                  "POST /v1/experiments -> SubmitExperiment body *",
                  "GET /v1/experiments/{id} -> GetExperiment",
                  "GET /v1/experiments -> ListExperiments",
                  "POST /v1/experiments/{id}:cancel -> CancelExperiment body *",
                  "GET /v1/experiments/{id}:watch -> WatchExperiment",
                  "GET /v1/experiments/{experiment_id}/runs -> ListRuns",
                  "GET /v1/experiments/{experiment_id}/results -> ListRunResults",
                  "GET /v1/runs/{run_id}/pl -> GetPlTrace",
                  "GET /v1/runs/{run_id}/result -> GetRunResult",
                  "GET /v1/experiments/{experiment_id}/summary -> GetExperimentSummary",
                  "GET /v1/experiments/{experiment_id}/pl-distribution -> GetPlDistribution",
                  "GET /v1/runs/{run_id}:export -> ExportTrace",
                  "GET /v1/runs/{run_id}/entropy -> GetEntropyTrace",
                  "GET /v1/experiments/{experiment_id}/entropy-samples -> ListEntropySamples",
                  "GET /v1/runs/{run_id}/tasks -> GetTaskSnapshots",
                  "GET /v1/experiments/{experiment_id}/task-distribution -> GetTaskDistribution",
                  "GET /v1/experiments/{experiment_id}/efficiency-model -> FitEfficiencyModel",
                  "POST /v1/experiments/{experiment_id}:compare -> CompareGroups body *",
                  "GET /v1/experiments/{experiment_id}/division-of-labour -> GetDivisionOfLabour"));
}

TEST(RouteTableTest, MatchesVerbsBeforePlainVariables) {
  const RouteTable table = DolsimRoutes();
  RouteMatch m;
  std::string allowed;
  ASSERT_EQ(table.Match("GET", "/v1/experiments/4:watch", &m, &allowed),
            RouteTable::Outcome::kMatched);
  EXPECT_EQ(m.route->method->name(), "WatchExperiment");
  EXPECT_THAT(m.bindings, ElementsAre(Pair("id", "4")));
  ASSERT_EQ(table.Match("GET", "/v1/experiments/4", &m, &allowed),
            RouteTable::Outcome::kMatched);
  EXPECT_EQ(m.route->method->name(), "GetExperiment");
  EXPECT_EQ(table.Match("GET", "/v1/experiments/4:cancel", &m, &allowed),
            RouteTable::Outcome::kMethodNotAllowed);
  EXPECT_EQ(allowed, "POST");
  // An unknown verb is part of the value.
  ASSERT_EQ(table.Match("GET", "/v1/experiments/4:frobnicate", &m, &allowed),
            RouteTable::Outcome::kMatched);
  EXPECT_THAT(m.bindings, ElementsAre(Pair("id", "4:frobnicate")));
  EXPECT_EQ(table.Match("GET", "/v1/nothing", &m, &allowed), RouteTable::Outcome::kNotFound);
  EXPECT_EQ(table.Match("GET", "relative", &m, &allowed), RouteTable::Outcome::kNotFound);
  ASSERT_EQ(table.Match("HEAD", "/v1/experiments", &m, &allowed), RouteTable::Outcome::kMatched);
}

TEST(BindRequestTest, RepeatedAndOptionalScalarsFromTheQuery) {
  v1::Run run;
  const QueryParams q = {{"speedFactors", "0.5"}, {"speed_factors", "1.5"}, {"policy", "LI"},
                         {"state", "RUNNING"},    {"groupSize", "-3"}};
  ASSERT_TRUE(BindRequest("", "", q, {}, &run).ok());
  EXPECT_THAT(run.speed_factors(), ElementsAre(0.5, 1.5));
  EXPECT_EQ(run.policy(), "LI");
  EXPECT_EQ(run.state(), v1::RUNNING);
  EXPECT_EQ(run.group_size(), -3);

  v1::GetPlTraceRequest trace;
  ASSERT_TRUE(BindRequest("", "", {{"robot", "0"}, {"toS", "Infinity"}}, {{"run_id", "8"}}, &trace)
                  .ok());
  EXPECT_TRUE(trace.has_robot());
  EXPECT_EQ(trace.robot(), 0);
  EXPECT_FALSE(trace.has_from_s());
  EXPECT_TRUE(std::isinf(trace.to_s()));
  EXPECT_EQ(trace.run_id(), 8);
}

TEST(BindRequestTest, NestedFieldsAndBodyFields) {
  v1::SubmitExperimentRequest req;
  ASSERT_TRUE(BindRequest("", "", {{"spec.name", "n"}, {"spec.foraging.durationS", "60"},
                                   {"requestId", "r"}},
                          {}, &req)
                  .ok());
  EXPECT_EQ(req.spec().name(), "n");
  EXPECT_DOUBLE_EQ(req.spec().foraging().duration_s(), 60);
  EXPECT_EQ(req.request_id(), "r");

  // body: "spec" parses the body into that field; the rest comes from the query.
  v1::SubmitExperimentRequest by_field;
  ASSERT_TRUE(BindRequest("spec", R"({"name": "b", "seed": 2})", {{"request_id", "q"}}, {},
                          &by_field)
                  .ok());
  EXPECT_EQ(by_field.spec().name(), "b");
  EXPECT_EQ(by_field.request_id(), "q");
  const absl::Status twice =
      BindRequest("spec", R"({"name": "b"})", {{"spec.seed", "1"}}, {}, &by_field);
  EXPECT_THAT(std::string(twice.message()), HasSubstr("set by the JSON body"));
  const absl::Status unknown = BindRequest("spec", R"({"nom": "b"})", {}, {}, &by_field);
  EXPECT_EQ(unknown.code(), absl::StatusCode::kInvalidArgument);
}

TEST(ParseQueryStringTest, DecodesNamesAndValues) {
  EXPECT_THAT(ParseQueryString("a=1&b=x%20y+z&a=2&c&&d="),
              ElementsAre(Pair("a", "1"), Pair("a", "2"), Pair("b", "x y z"), Pair("c", ""),
                          Pair("d", "")));
  EXPECT_TRUE(ParseQueryString("").empty());
}

TEST(BindRequestTest, PathOverridesTheBody) {
  v1::CancelExperimentRequest req;
  ASSERT_TRUE(BindRequest("*", R"({"id": "5"})", {}, {{"id", "6"}}, &req).ok());
  EXPECT_EQ(req.id(), 6);
}

TEST(BindRequestTest, RefusesWhatDoesNotFit) {
  v1::Run run;
  EXPECT_THAT(std::string(BindRequest("", "", {{"robot", "x"}}, {{"speed_factors", "1"}}, &run)
                              .message()),
              HasSubstr("repeated"));
  EXPECT_THAT(std::string(BindRequest("", "", {{"id", "1.5"}}, {}, &run).message()),
              HasSubstr(R"(query parameter "id": "1.5" is not a valid int64)"));
  EXPECT_THAT(std::string(BindRequest("", "", {{"groupSize", "3000000000"}}, {}, &run).message()),
              HasSubstr("int32"));
  v1::SubmitExperimentRequest req;
  EXPECT_THAT(std::string(BindRequest("", "", {{"spec", "x"}}, {}, &req).message()),
              HasSubstr("is a message"));
  EXPECT_THAT(std::string(BindRequest("", "", {{"requestId.x", "x"}}, {}, &req).message()),
              HasSubstr("not a message field"));
}

}  // namespace
}  // namespace dolsim::rest

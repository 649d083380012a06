// Service-level tests: P_l traces read whole, by robot, windowed and resampled, through gRPC,
// REST and the CLI; pagination of traces and of the experiment and run lists (AIP-158); the P_l
// distribution and the CSV export.
#include <gtest/gtest.h>

#include <set>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

constexpr double kDuration = 1200;
constexpr int kRobots = 3;

// One experiment of two runs (Variable Delta and Li, 3 s-bots, 1200 s), finished before each
// test; `whole_` holds each run's change points as GetPlTrace returns them by default.
class TraceTest : public DolsimdTest {
 protected:
  void SetUp() override {
    DolsimdTest::SetUp();
    if (HasFatalFailure()) return;
    SpecBuilder spec;
    spec.name = "e2e-traces";
    spec.seed = 3;
    spec.group_sizes = {kRobots};
    spec.densities = {0.02};
    spec.policies = {"VARIABLE_DELTA", "LI"};
    spec.duration_s = kDuration;
    experiment_ = SubmitAndWait(spec);
    ASSERT_EQ(experiment_.state(), v1::SUCCEEDED);
    std::vector<v1::Run> runs;
    ASSERT_TRUE(rpc_.AllRuns(experiment_.id(), &runs).ok());
    ASSERT_EQ(runs.size(), 2u);
    for (const v1::Run& r : runs) {
      (r.policy() == "LI" ? li_run_ : vd_run_) = r.id();
    }
    ASSERT_GT(vd_run_, 0);
    ASSERT_GT(li_run_, 0);
    for (int64_t run : {vd_run_, li_run_}) {
      v1::GetPlTraceRequest req;
      req.set_run_id(run);
      TracePage page = ReadTracePage(*rpc_.traces, req);
      ASSERT_TRUE(page.status.ok()) << Describe(page.status);
      EXPECT_EQ(page.next_page_token, "") << "a short trace must fit one page";
      whole_[run] = page.points;
    }
  }

  v1::GetPlTraceRequest Request(int64_t run) const {
    v1::GetPlTraceRequest req;
    req.set_run_id(run);
    return req;
  }

  // The points of `whole_[run]` for `robot` (or all) with from <= t <= to.
  std::vector<v1::PlPoint> Filter(int64_t run, std::optional<int> robot, double from,
                                  double to) const {
    std::vector<v1::PlPoint> out;
    for (const v1::PlPoint& p : whole_.at(run)) {
      if ((!robot || p.robot() == *robot) && p.t_s() >= from && p.t_s() <= to) out.push_back(p);
    }
    return out;
  }

  // The resampled trace expected from the change points: for each robot (or one), the value
  // holding at from + k step for every such time <= to.
  std::vector<v1::PlPoint> Resampled(int64_t run, std::optional<int> robot, double from,
                                     double to, double step) const {
    std::vector<v1::PlPoint> out;
    for (int r = 0; r < kRobots; ++r) {
      if (robot && r != *robot) continue;
      for (int k = 0;; ++k) {
        const double t = from + k * step;
        if (t > to + 1e-9 * step) break;
        const v1::PlPoint* holding = HoldingAt(whole_.at(run), r, t);
        if (holding == nullptr) continue;
        v1::PlPoint p = *holding;
        p.set_t_s(t);
        out.push_back(p);
      }
    }
    return out;
  }

  // Compares a resampled answer with the expectation: grid times within 1e-9 s, values exact.
  static std::string ResampleDiff(const std::vector<v1::PlPoint>& got,
                                  const std::vector<v1::PlPoint>& want) {
    if (got.size() != want.size()) {
      return "sizes " + std::to_string(got.size()) + " vs " + std::to_string(want.size());
    }
    for (size_t i = 0; i < got.size(); ++i) {
      v1::PlPoint g = got[i];
      if (std::abs(g.t_s() - want[i].t_s()) > 1e-9) {
        return "point " + std::to_string(i) + ": " + PointString(g) + " vs " +
               PointString(want[i]);
      }
      g.set_t_s(want[i].t_s());
      if (!SamePoint(g, want[i])) {
        return "point " + std::to_string(i) + ": " + PointString(got[i]) + " vs " +
               PointString(want[i]);
      }
    }
    return "";
  }

  // REST: every page of GET `target` (NDJSON), its points concatenated; `pages` counted.
  std::vector<v1::PlPoint> RestTrace(const std::string& target, int* pages = nullptr) {
    std::vector<v1::PlPoint> points;
    std::string token;
    int n = 0;
    do {
      std::string t = target;
      if (!token.empty()) t += (t.find('?') == std::string::npos ? "?" : "&") +
                               std::string("pageToken=") + token;
      std::optional<HttpResponse> r = http().Get(t);
      if (!r || r->status != 200) {
        ADD_FAILURE() << t << ": " << DescribeHttp(r);
        return points;
      }
      EXPECT_TRUE(r->complete) << t;
      token.clear();
      for (const std::string& line : Lines(r->body)) {
        v1::PlTraceChunk chunk;
        const std::string error = FromJson(line, &chunk);
        if (!error.empty()) {
          ADD_FAILURE() << t << ": line is not a PlTraceChunk (" << error << "): " << line;
          return points;
        }
        points.insert(points.end(), chunk.points().begin(), chunk.points().end());
        if (!chunk.next_page_token().empty()) token = chunk.next_page_token();
      }
      ++n;
    } while (!token.empty() && n < 100000);
    if (pages) *pages = n;
    return points;
  }

  std::vector<v1::PlPoint> CliTrace(const std::vector<std::string>& extra, bool json = false) {
    std::vector<std::string> args = {"trace"};
    args.insert(args.end(), extra.begin(), extra.end());
    args.push_back("--server");
    args.push_back(address());
    if (json) {
      args.push_back("--format");
      args.push_back("json");
    }
    const ProcessResult r = RunCli(args);
    EXPECT_EQ(r.exit_code, kExitOk) << r.Describe();
    std::vector<v1::PlPoint> points;
    if (json) {
      v1::PlTraceChunk all;  // {"run_id": N, "points": [...]}: the points, the run id ignored
      const std::string error = FromJson(r.out, &all, /*ignore_unknown=*/true);
      EXPECT_EQ(error, "") << r.Describe();
      points.assign(all.points().begin(), all.points().end());
      std::optional<google::protobuf::Struct> object = ParseObject(r.out);
      EXPECT_TRUE(object && object->fields().count("run_id")) << r.out.substr(0, 200);
    } else {
      std::string error;
      std::optional<std::vector<v1::PlPoint>> parsed = ParseTraceCsv(r.out, &error);
      EXPECT_TRUE(parsed.has_value()) << error << "\n" << r.Describe();
      if (parsed) points = *parsed;
    }
    return points;
  }

  v1::Experiment experiment_;
  int64_t vd_run_ = 0, li_run_ = 0;
  std::map<int64_t, std::vector<v1::PlPoint>> whole_;
};

// The whole trace: ordered by (robot, t), every robot from t = 0, within the run, ending at the
// final P_l of the run result; T_l only for Li. CLI (CSV and JSON) and REST (NDJSON and JSON)
// answer the same points.
TEST_F(TraceTest, WholeTraceIsConsistentEverywhere) {
  for (int64_t run : {vd_run_, li_run_}) {
    SCOPED_TRACE("run " + std::to_string(run));
    const std::vector<v1::PlPoint>& points = whole_[run];
    ASSERT_GT(points.size(), static_cast<size_t>(kRobots)) << "no P_l changes at all";
    std::set<int> robots;
    for (size_t i = 0; i < points.size(); ++i) {
      const v1::PlPoint& p = points[i];
      robots.insert(p.robot());
      EXPECT_GE(p.t_s(), 0);
      EXPECT_LE(p.t_s(), kDuration);
      EXPECT_GE(p.pl(), 0);
      EXPECT_LE(p.pl(), 1);
      EXPECT_EQ(p.has_tl_s(), run == li_run_) << PointString(p);
      if (i == 0 || points[i - 1].robot() != p.robot()) {
        EXPECT_EQ(p.t_s(), 0) << "robot " << p.robot() << " starts at " << p.t_s();
      }
      if (i > 0) {
        const v1::PlPoint& q = points[i - 1];
        EXPECT_TRUE(q.robot() < p.robot() || (q.robot() == p.robot() && q.t_s() <= p.t_s()))
            << "out of order at " << i << ": " << PointString(q) << " then " << PointString(p);
      }
    }
    EXPECT_EQ(robots, std::set<int>({0, 1, 2}));

    v1::RunResult result;
    ASSERT_TRUE(rpc_.Result(run, &result).ok());
    ASSERT_EQ(result.robots_size(), kRobots);
    for (const v1::RobotResult& r : result.robots()) {
      const v1::PlPoint* last = HoldingAt(points, r.robot(), kDuration);
      ASSERT_NE(last, nullptr);
      EXPECT_EQ(last->pl(), r.final_pl()) << "robot " << r.robot();
      if (run == li_run_) {
        EXPECT_EQ(last->tl_s(), r.final_mean_rest_s()) << "robot " << r.robot();
      }
    }

    const std::string id = std::to_string(run);
    EXPECT_EQ(TraceDiff(CliTrace({id}), points), "") << "CLI CSV";
    EXPECT_EQ(TraceDiff(CliTrace({id}, true), points), "") << "CLI JSON";
    EXPECT_EQ(TraceDiff(RestTrace("/v1/runs/" + id + "/pl"), points), "") << "REST NDJSON";
    std::optional<HttpResponse> json = http().Get("/v1/runs/" + id + "/pl?format=json");
    ASSERT_TRUE(json && json->status == 200) << DescribeHttp(json);
    v1::PlTraceChunk merged;
    ASSERT_EQ(FromJson(json->body, &merged), "") << json->body.substr(0, 300);
    EXPECT_EQ(TraceDiff({merged.points().begin(), merged.points().end()}, points), "")
        << "REST JSON";
    EXPECT_EQ(merged.next_page_token(), "");
  }
}

// One robot, a window, both: exactly the change points of the whole trace that qualify.
TEST_F(TraceTest, RobotAndWindowSelectTheChangePoints) {
  struct Case {
    std::optional<int> robot;
    std::optional<double> from, to;
  };
  const std::vector<Case> cases = {
      {1, std::nullopt, std::nullopt}, {std::nullopt, 300.0, 900.0}, {2, 250.5, 1000.0},
      {0, 0.0, 0.0},                   {std::nullopt, 600.0, std::nullopt},
      {std::nullopt, std::nullopt, 450.0}};
  for (int64_t run : {vd_run_, li_run_}) {
    for (const Case& c : cases) {
      std::ostringstream label;
      label << "run " << run << " robot " << (c.robot ? std::to_string(*c.robot) : "-")
            << " from " << (c.from ? std::to_string(*c.from) : "-") << " to "
            << (c.to ? std::to_string(*c.to) : "-");
      SCOPED_TRACE(label.str());
      v1::GetPlTraceRequest req = Request(run);
      if (c.robot) req.set_robot(*c.robot);
      if (c.from) req.set_from_s(*c.from);
      if (c.to) req.set_to_s(*c.to);
      const std::vector<v1::PlPoint> want =
          Filter(run, c.robot, c.from.value_or(-1e300), c.to.value_or(1e300));
      ASSERT_FALSE(want.empty()) << "the case selects nothing; pick another window";
      std::vector<v1::PlPoint> got;
      const grpc::Status s = ReadWholeTrace(*rpc_.traces, req, &got);
      ASSERT_TRUE(s.ok()) << Describe(s);
      EXPECT_EQ(TraceDiff(got, want), "") << "gRPC";

      std::vector<std::string> cli = {std::to_string(run)};
      std::string query;
      auto add = [&](const char* flag, const char* param, const std::string& value) {
        cli.push_back(flag);
        cli.push_back(value);
        query += (query.empty() ? "?" : "&") + std::string(param) + "=" + value;
      };
      if (c.robot) add("--robot", "robot", std::to_string(*c.robot));
      if (c.from) add("--from", "fromS", std::to_string(*c.from));
      if (c.to) add("--to", "toS", std::to_string(*c.to));
      EXPECT_EQ(TraceDiff(CliTrace(cli), want), "") << "CLI";
      EXPECT_EQ(TraceDiff(RestTrace("/v1/runs/" + std::to_string(run) + "/pl" + query), want),
                "")
          << "REST";
    }
  }
}

// Resampling: on the grid from + k step (<= to), the value of the last change at or before each
// grid time, for every robot or one; T_l carried along for Li.
TEST_F(TraceTest, ResampledValuesAreTheValuesHoldingAtTheGridTimes) {
  struct Case {
    std::optional<int> robot;
    double from, to, step;
    bool explicit_window;
  };
  const std::vector<Case> cases = {{std::nullopt, 0, kDuration, 50, false},
                                   {std::nullopt, 125, 1000, 75, true},
                                   {2, 0, kDuration, 7, false},
                                   {1, 333.3, 334.0, 0.1, true},
                                   {0, 1199, 1200, 0.5, true}};
  for (int64_t run : {vd_run_, li_run_}) {
    for (const Case& c : cases) {
      SCOPED_TRACE("run " + std::to_string(run) + " step " + std::to_string(c.step) + " from " +
                   std::to_string(c.from) + " to " + std::to_string(c.to));
      v1::GetPlTraceRequest req = Request(run);
      if (c.robot) req.set_robot(*c.robot);
      if (c.explicit_window) {
        req.set_from_s(c.from);
        req.set_to_s(c.to);
      }
      req.set_step_s(c.step);
      const std::vector<v1::PlPoint> want = Resampled(run, c.robot, c.from, c.to, c.step);
      const size_t grid = static_cast<size_t>(std::floor((c.to - c.from) / c.step + 1e-9)) + 1;
      EXPECT_EQ(want.size(), grid * (c.robot ? 1 : kRobots));
      std::vector<v1::PlPoint> got;
      const grpc::Status s = ReadWholeTrace(*rpc_.traces, req, &got);
      ASSERT_TRUE(s.ok()) << Describe(s);
      EXPECT_EQ(ResampleDiff(got, want), "") << "gRPC";

      std::vector<std::string> cli = {std::to_string(run), "--step", std::to_string(c.step)};
      std::string query = "?stepS=" + std::to_string(c.step);
      if (c.robot) {
        cli.insert(cli.end(), {"--robot", std::to_string(*c.robot)});
        query += "&robot=" + std::to_string(*c.robot);
      }
      if (c.explicit_window) {
        char from[32], to[32];
        std::snprintf(from, sizeof from, "%.17g", c.from);
        std::snprintf(to, sizeof to, "%.17g", c.to);
        cli.insert(cli.end(), {"--from", from, "--to", to});
        query += std::string("&fromS=") + from + "&toS=" + to;
      }
      EXPECT_EQ(ResampleDiff(CliTrace(cli), want), "") << "CLI";
      EXPECT_EQ(
          ResampleDiff(RestTrace("/v1/runs/" + std::to_string(run) + "/pl" + query), want), "")
          << "REST";
    }
  }
}

// Pages smaller than the data: every page within the size, the token on all but the last, and
// the pages together equal the one-page answer (change points and resampled, gRPC, REST, CLI).
TEST_F(TraceTest, TracePagesConcatenateToTheWholeAnswer) {
  for (int64_t run : {vd_run_, li_run_}) {
    SCOPED_TRACE("run " + std::to_string(run));
    const std::vector<v1::PlPoint>& whole = whole_[run];
    for (int page_size : {1, 3, 7}) {
      ASSERT_GT(whole.size(), static_cast<size_t>(2 * page_size));
      v1::GetPlTraceRequest req = Request(run);
      req.set_page_size(page_size);
      std::vector<v1::PlPoint> got;
      int pages = 0;
      const grpc::Status s = ReadWholeTrace(*rpc_.traces, req, &got, &pages, page_size);
      ASSERT_TRUE(s.ok()) << Describe(s);
      EXPECT_EQ(TraceDiff(got, whole), "") << "page size " << page_size;
      EXPECT_GE(pages, static_cast<int>((whole.size() + page_size - 1) / page_size));
      EXPECT_LE(pages, static_cast<int>(whole.size() / page_size) + 1);
    }
    // The first page of 7 carries a token; the first page of everything does not.
    v1::GetPlTraceRequest req = Request(run);
    req.set_page_size(7);
    TracePage first = ReadTracePage(*rpc_.traces, req);
    ASSERT_TRUE(first.status.ok());
    EXPECT_EQ(first.points.size(), 7u);
    EXPECT_NE(first.next_page_token, "");

    // Resampled, one robot, in pages of 5.
    v1::GetPlTraceRequest resampled = Request(run);
    resampled.set_robot(1);
    resampled.set_step_s(10);
    std::vector<v1::PlPoint> one_page, paged;
    ASSERT_TRUE(ReadWholeTrace(*rpc_.traces, resampled, &one_page).ok());
    EXPECT_EQ(one_page.size(), 121u);
    resampled.set_page_size(5);
    int pages = 0;
    const grpc::Status s = ReadWholeTrace(*rpc_.traces, resampled, &paged, &pages, 5);
    ASSERT_TRUE(s.ok()) << Describe(s);
    EXPECT_EQ(TraceDiff(paged, one_page), "");
    EXPECT_GE(pages, 25);

    // A window in pages of 2, over REST.
    int rest_pages = 0;
    const std::vector<v1::PlPoint> rest = RestTrace(
        "/v1/runs/" + std::to_string(run) + "/pl?fromS=100&toS=1100&pageSize=2", &rest_pages);
    EXPECT_EQ(TraceDiff(rest, Filter(run, std::nullopt, 100, 1100)), "") << "REST pages";
    EXPECT_GE(rest_pages, static_cast<int>(Filter(run, std::nullopt, 100, 1100).size() / 2));

    // The CLI follows every page.
    EXPECT_EQ(TraceDiff(CliTrace({std::to_string(run), "--page-size", "3"}), whole), "")
        << "CLI pages";
  }
}

// A long answer (the resampled grid every 0.01 s: 3 x 120001 points): pages at the server's cap
// of 100000 points, each streamed in chunks of at most 10000, together equal to the grid; REST and
// the CLI deliver all of it too.
TEST_F(TraceTest, LongAnswersComeInChunksAndCappedPages) {
  v1::GetPlTraceRequest req = Request(vd_run_);
  req.set_step_s(0.01);
  const std::vector<v1::PlPoint> want = Resampled(vd_run_, std::nullopt, 0, kDuration, 0.01);
  ASSERT_EQ(want.size(), 3u * 120001);

  TracePage first = ReadTracePage(*rpc_.traces, req);
  ASSERT_TRUE(first.status.ok()) << Describe(first.status);
  EXPECT_EQ(first.points.size(), 100000u) << "the default page is the cap, 100000 points";
  EXPECT_LE(first.max_chunk_points, 10000);
  EXPECT_GE(first.chunks, 10);
  EXPECT_NE(first.next_page_token, "");

  std::vector<v1::PlPoint> got;
  int pages = 0;
  const grpc::Status s = ReadWholeTrace(*rpc_.traces, req, &got, &pages, 100000);
  ASSERT_TRUE(s.ok()) << Describe(s);
  EXPECT_EQ(pages, 4);
  EXPECT_EQ(ResampleDiff(got, want), "");

  // A page size above the cap is capped.
  req.set_page_size(250000);
  TracePage capped = ReadTracePage(*rpc_.traces, req);
  ASSERT_TRUE(capped.status.ok()) << Describe(capped.status);
  EXPECT_LE(capped.points.size(), 100000u);

  // REST: NDJSON lines of at most 10000 points, the page token on the last one.
  int rest_pages = 0;
  const std::vector<v1::PlPoint> rest =
      RestTrace("/v1/runs/" + std::to_string(vd_run_) + "/pl?stepS=0.01", &rest_pages);
  EXPECT_EQ(rest_pages, 4);
  EXPECT_EQ(ResampleDiff(rest, want), "") << "REST";

  // The CLI prints every page.
  EXPECT_EQ(ResampleDiff(CliTrace({std::to_string(vd_run_), "--step", "0.01"}), want), "")
      << "CLI";
}

// Trace arguments the server must refuse, naming the field.
TEST_F(TraceTest, BadTraceArgumentsAreInvalidArgument) {
  struct Case {
    const char* what;
    std::function<void(v1::GetPlTraceRequest*)> set;
    const char* field;  // a word the message must contain
  };
  const std::vector<Case> cases = {
      {"robot out of range", [](auto* r) { r->set_robot(kRobots); }, "robot"},
      {"negative robot", [](auto* r) { r->set_robot(-1); }, "robot"},
      {"from after to", [](auto* r) { r->set_from_s(900); r->set_to_s(300); }, "from"},
      {"negative step", [](auto* r) { r->set_step_s(-5); }, "step"},
      {"NaN step", [](auto* r) { r->set_step_s(std::nan("")); }, "step"},
      {"negative page size", [](auto* r) { r->set_page_size(-1); }, "page"},
      {"garbage page token", [](auto* r) { r->set_page_token("not-a-token"); }, "token"},
  };
  for (const Case& c : cases) {
    v1::GetPlTraceRequest req = Request(vd_run_);
    c.set(&req);
    TracePage page = ReadTracePage(*rpc_.traces, req);
    EXPECT_EQ(page.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << c.what << ": " << Describe(page.status);
    std::string message = page.status.error_message();
    std::transform(message.begin(), message.end(), message.begin(),
                   [](unsigned char ch) { return std::tolower(ch); });
    EXPECT_NE(message.find(c.field), std::string::npos) << c.what << ": " << message;
  }
  // A page token is bound to its request: run B does not take run A's token.
  v1::GetPlTraceRequest a = Request(vd_run_);
  a.set_page_size(3);
  TracePage first = ReadTracePage(*rpc_.traces, a);
  ASSERT_TRUE(first.status.ok());
  ASSERT_NE(first.next_page_token, "");
  v1::GetPlTraceRequest b = Request(li_run_);
  b.set_page_size(3);
  b.set_page_token(first.next_page_token);
  TracePage wrong = ReadTracePage(*rpc_.traces, b);
  EXPECT_EQ(wrong.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
      << "another run's page token: " << Describe(wrong.status) << ", "
      << wrong.points.size() << " points";
  // REST: 400 with the same message.
  std::optional<HttpResponse> r =
      http().Get("/v1/runs/" + std::to_string(vd_run_) + "/pl?robot=" + std::to_string(kRobots));
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status, 400) << DescribeHttp(r);
  EXPECT_EQ(ErrorStatus(*r), "INVALID_ARGUMENT") << r->body;
}

// GetPlDistribution over the cell of the Variable Delta run: each time bin counts every robot
// once, in the bin of the P_l holding at the bin's start.
TEST_F(TraceTest, PlDistributionCountsTheRobotsOfTheCell) {
  v1::GetPlDistributionRequest req;
  req.set_experiment_id(experiment_.id());
  req.set_policy("VARIABLE_DELTA");
  req.set_group_size(kRobots);
  req.set_density(0.02);
  req.set_time_bin_s(100);
  req.set_value_bins(10);
  req.set_value_min(0);
  req.set_value_max(0.05);
  v1::PlDistribution d;
  const grpc::Status s = rpc_.traces->GetPlDistribution(Ctx().get(), req, &d);
  ASSERT_TRUE(s.ok()) << Describe(s);
  EXPECT_EQ(d.runs(), 1);
  ASSERT_EQ(d.value_edges_size(), 11);
  EXPECT_DOUBLE_EQ(d.value_edges(0), 0);
  EXPECT_DOUBLE_EQ(d.value_edges(10), 0.05);
  ASSERT_GE(d.time_edges_s_size(), 13);
  EXPECT_DOUBLE_EQ(d.time_edges_s(0), 0);
  ASSERT_EQ(d.counts_size(), d.time_edges_s_size() - 1);
  for (int t = 0; t < d.counts_size(); ++t) {
    ASSERT_EQ(d.counts(t).counts_size(), 10);
    std::vector<int> want(10, 0);
    for (int r = 0; r < kRobots; ++r) {
      const v1::PlPoint* p = HoldingAt(whole_[vd_run_], r, d.time_edges_s(t));
      ASSERT_NE(p, nullptr);
      int bin = static_cast<int>(std::floor(p->pl() / 0.005));
      want[std::clamp(bin, 0, 9)]++;
    }
    std::vector<int> got(d.counts(t).counts().begin(), d.counts(t).counts().end());
    // A value exactly on an inner edge may go either way; compare totals and, away from
    // edges, the bins.
    EXPECT_EQ(std::accumulate(got.begin(), got.end(), 0), kRobots) << "time bin " << t;
    bool on_edge = false;
    for (int r = 0; r < kRobots; ++r) {
      const double x = HoldingAt(whole_[vd_run_], r, d.time_edges_s(t))->pl() / 0.005;
      if (std::abs(x - std::round(x)) < 1e-9) on_edge = true;
    }
    if (!on_edge) {
      EXPECT_EQ(got, want) << "time bin " << t;
    }
  }
  // REST answers the same histogram.
  std::optional<HttpResponse> r = http().Get(
      "/v1/experiments/" + std::to_string(experiment_.id()) +
      "/pl-distribution?policy=VARIABLE_DELTA&groupSize=3&density=0.02&timeBinS=100&valueBins=10"
      "&valueMin=0&valueMax=0.05");
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  v1::PlDistribution via_rest;
  ASSERT_EQ(FromJson(r->body, &via_rest), "");
  EXPECT_EQ(Diff(via_rest, d), "");
}

// ExportTrace: CSV with a header, one row per change point.
TEST_F(TraceTest, ExportTraceIsCsvOfTheChangePoints) {
  v1::ExportTraceRequest req;
  req.set_run_id(li_run_);
  auto ctx = Ctx();
  auto reader = rpc_.traces->ExportTrace(ctx.get(), req);
  std::string csv;
  v1::ExportTraceChunk chunk;
  while (reader->Read(&chunk)) csv += chunk.csv();
  const grpc::Status s = reader->Finish();
  ASSERT_TRUE(s.ok()) << Describe(s);
  const std::vector<std::string> lines = Lines(csv);
  ASSERT_FALSE(lines.empty());
  EXPECT_NE(lines[0].find("t_s"), std::string::npos) << lines[0];
  EXPECT_EQ(lines.size(), whole_[li_run_].size() + 1) << csv.substr(0, 500);
  std::optional<HttpResponse> r =
      http().Get("/v1/runs/" + std::to_string(li_run_) + ":export");
  ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
  EXPECT_EQ(r->body, csv);
}

// ---------------------------------------------------------------------------------------------
// Lists
// ---------------------------------------------------------------------------------------------

using ListTest = DolsimdTest;

// ListExperiments and ListRuns in pages smaller than the data, through gRPC and REST; bad page
// arguments are INVALID_ARGUMENT.
TEST_F(ListTest, ExperimentsAndRunsPaginate) {
  SpecBuilder small;
  small.duration_s = 300;
  std::vector<int64_t> ids;
  for (int i = 0; i < 5; ++i) {
    small.name = "e2e-list-" + std::to_string(i);
    small.seed = 100 + i;
    small.instances = i == 4 ? 5 : 1;
    v1::Experiment e;
    ASSERT_TRUE(rpc_.Submit(small.Proto(), "", &e).ok());
    ids.push_back(e.id());
  }

  // gRPC, pages of 2: 2 + 2 + 1, in id order, the last token empty.
  v1::ListExperimentsRequest req;
  req.set_page_size(2);
  std::vector<int64_t> seen;
  std::vector<int> sizes;
  for (int guard = 0; guard < 100; ++guard) {
    v1::ListExperimentsResponse resp;
    const grpc::Status s = rpc_.experiments->ListExperiments(Ctx().get(), req, &resp);
    ASSERT_TRUE(s.ok()) << Describe(s);
    sizes.push_back(resp.experiments_size());
    EXPECT_LE(resp.experiments_size(), 2);
    for (const v1::Experiment& e : resp.experiments()) seen.push_back(e.id());
    if (resp.next_page_token().empty()) break;
    req.set_page_token(resp.next_page_token());
  }
  EXPECT_EQ(seen, ids);
  EXPECT_LE(sizes.size(), 3u);

  // REST, pages of 3.
  std::vector<int64_t> rest_seen;
  std::string token;
  int pages = 0;
  do {
    std::optional<HttpResponse> r =
        http().Get("/v1/experiments?pageSize=3" + (token.empty() ? "" : "&pageToken=" + token));
    ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
    v1::ListExperimentsResponse resp;
    ASSERT_EQ(FromJson(r->body, &resp), "") << r->body;
    EXPECT_LE(resp.experiments_size(), 3);
    for (const v1::Experiment& e : resp.experiments()) rest_seen.push_back(e.id());
    token = resp.next_page_token();
    ++pages;
  } while (!token.empty() && pages < 100);
  EXPECT_EQ(rest_seen, ids);
  EXPECT_EQ(pages, 2);

  // The CLI lists them all.
  const ProcessResult list = RunCli({"list", "--server", address()});
  EXPECT_EQ(list.exit_code, kExitOk) << list.Describe();
  for (int i = 0; i < 5; ++i) {
    EXPECT_NE(list.out.find("e2e-list-" + std::to_string(i)), std::string::npos)
        << list.Describe();
  }

  // The runs of the 5-run experiment, pages of 2, in run_index order.
  const int64_t five = ids.back();
  v1::ListRunsRequest runs_req;
  runs_req.set_experiment_id(five);
  runs_req.set_page_size(2);
  std::vector<int> indexes;
  std::string first_runs_token;
  for (int guard = 0; guard < 100; ++guard) {
    v1::ListRunsResponse resp;
    const grpc::Status s = rpc_.experiments->ListRuns(Ctx().get(), runs_req, &resp);
    ASSERT_TRUE(s.ok()) << Describe(s);
    EXPECT_LE(resp.runs_size(), 2);
    for (const v1::Run& r : resp.runs()) {
      EXPECT_EQ(r.experiment_id(), five);
      indexes.push_back(r.run_index());
    }
    if (first_runs_token.empty()) first_runs_token = resp.next_page_token();
    if (resp.next_page_token().empty()) break;
    runs_req.set_page_token(resp.next_page_token());
  }
  EXPECT_EQ(indexes, std::vector<int>({0, 1, 2, 3, 4}));
  ASSERT_NE(first_runs_token, "");

  std::vector<int> rest_indexes;
  token.clear();
  pages = 0;
  do {
    std::optional<HttpResponse> r = http().Get("/v1/experiments/" + std::to_string(five) +
                                               "/runs?pageSize=2" +
                                               (token.empty() ? "" : "&pageToken=" + token));
    ASSERT_TRUE(r && r->status == 200) << DescribeHttp(r);
    v1::ListRunsResponse resp;
    ASSERT_EQ(FromJson(r->body, &resp), "") << r->body;
    for (const v1::Run& run : resp.runs()) rest_indexes.push_back(run.run_index());
    token = resp.next_page_token();
    ++pages;
  } while (!token.empty() && pages < 100);
  EXPECT_EQ(rest_indexes, std::vector<int>({0, 1, 2, 3, 4}));

  // Bigger than the cap: coerced, not refused (AIP-158).
  v1::ListRunsRequest big;
  big.set_experiment_id(five);
  big.set_page_size(1000000);
  v1::ListRunsResponse all;
  grpc::Status s = rpc_.experiments->ListRuns(Ctx().get(), big, &all);
  EXPECT_TRUE(s.ok()) << Describe(s);
  EXPECT_EQ(all.runs_size(), 5);
  v1::ListExperimentsRequest big_e;
  big_e.set_page_size(1000000);
  v1::ListExperimentsResponse all_e;
  s = rpc_.experiments->ListExperiments(Ctx().get(), big_e, &all_e);
  EXPECT_TRUE(s.ok()) << Describe(s);
  EXPECT_EQ(all_e.experiments_size(), 5);

  // Refused: a negative page size, a garbage token, another experiment's token.
  v1::ListExperimentsRequest bad_e;
  bad_e.set_page_size(-1);
  s = rpc_.experiments->ListExperiments(Ctx().get(), bad_e, &all_e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  bad_e.set_page_size(2);
  bad_e.set_page_token("garbage!");
  s = rpc_.experiments->ListExperiments(Ctx().get(), bad_e, &all_e);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  v1::ListRunsRequest bad_r;
  bad_r.set_experiment_id(five);
  bad_r.set_page_size(-3);
  s = rpc_.experiments->ListRuns(Ctx().get(), bad_r, &all);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << Describe(s);
  bad_r.set_page_size(2);
  bad_r.set_experiment_id(ids[0]);
  bad_r.set_page_token(first_runs_token);
  s = rpc_.experiments->ListRuns(Ctx().get(), bad_r, &all);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
      << "experiment " << five << "'s token used for experiment " << ids[0] << ": "
      << Describe(s);
  std::optional<HttpResponse> r = http().Get("/v1/experiments?pageSize=-1");
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status, 400) << DescribeHttp(r);

  for (int64_t id : ids) {
    bool reached = false;
    rpc_.WaitTerminal(id, 60, &reached);
    EXPECT_TRUE(reached);
  }
}

}  // namespace
}  // namespace dolsim::e2e

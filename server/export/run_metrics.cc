#include "dolsim/export/run_metrics.h"

#include <charconv>
#include <functional>
#include <map>

#include "dolsim/v1/service.grpc.pb.h"

namespace dolsim::exports {
namespace {

constexpr int kPageSize = 10000;  // the server's cap
constexpr int kResultsPageSize = 200;  // a few hundred KiB a page
constexpr std::chrono::seconds kCallTimeout{30};

// Shortest text that reads back as the same double.
std::string Num(double v) {
  char buf[32];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  return ec == std::errc() ? std::string(buf, end) : std::string();
}
std::string Int(int64_t v) { return std::to_string(v); }

struct Column {
  MetricColumn meta;
  bool number;
  std::function<std::string(const RunRow&)> value;
};

bool Foraging(const RunRow& r) { return r.run.kind() != "sanet"; }
bool ForagingResult(const RunRow& r) { return Foraging(r) && r.result.has_value(); }
bool SanetResult(const RunRow& r) { return !Foraging(r) && r.result.has_value(); }

int CountClass(const RunRow& r, const char* cls) {
  int n = 0;
  for (const dolsim::v1::RobotResult& b : r.result->robots()) n += b.final_class() == cls;
  return n;
}

const std::vector<Column>& Columns() {
  static const std::vector<Column> columns = {
      {{"run_id", "", "the run's id (dolsim trace RUN_ID)"}, true,
       [](const RunRow& r) { return Int(r.run.id()); }},
      {{"run_index", "", "position in the experiment's expansion, from 0"}, true,
       [](const RunRow& r) { return Int(r.run.run_index()); }},
      {{"state", "", "QUEUED, RUNNING, SUCCEEDED, FAILED or CANCELLED"}, false,
       [](const RunRow& r) { return dolsim::v1::JobState_Name(r.run.state()); }},
      {{"kind", "", "foraging (prey retrieval, Ch. 4-5) or sanet (Ch. 6)"}, false,
       [](const RunRow& r) { return r.run.kind(); }},
      {{"policy", "", "rest policy (prey retrieval): VARIABLE_DELTA, FIXED_DELTA, ALWAYS_OUT, ALLIANCE, LI"},
       false, [](const RunRow& r) { return r.run.policy(); }},
      {{"robot", "", "robot model (prey retrieval): SBOT or MINDSBOT"}, false,
       [](const RunRow& r) { return r.run.robot(); }},
      {{"physics", "", "physics fidelity (prey retrieval): PLANAR or WHEELED"}, false,
       [](const RunRow& r) { return r.run.physics(); }},
      {{"group_size", "robots", "robots in the group (prey retrieval)"}, true,
       [](const RunRow& r) { return Foraging(r) ? Int(r.run.group_size()) : ""; }},
      {{"density", "1/s", "initial prey density D: probability per second that a prey appears"},
       true, [](const RunRow& r) { return Foraging(r) ? Num(r.run.density()) : ""; }},
      {{"robots", "robots", "robots in the network (SANET)"}, true,
       [](const RunRow& r) { return Foraging(r) ? "" : Int(r.run.robots()); }},
      {{"help_density", "1/s", "help requests per mote per second (SANET)"}, true,
       [](const RunRow& r) { return Foraging(r) ? "" : Num(r.run.help_density()); }},
      {{"instance", "", "instance number; runs of the same instance share the arena's random streams"},
       true, [](const RunRow& r) { return Int(r.run.instance()); }},
      {{"speed_factors", "", "heterogeneous groups: the robots' speed factors, separated by ';'"},
       false,
       [](const RunRow& r) {
         std::string out;
         for (double f : r.run.speed_factors()) out += (out.empty() ? "" : ";") + Num(f);
         return out;
       }},
      {{"factor_levels", "",
        "the run's levels of the spec's factors, path=value separated by ';' (empty without)"},
       false,
       [](const RunRow& r) {
         std::string out;
         for (const dolsim::v1::FactorLevel& l : r.run.factor_levels()) {
           out += (out.empty() ? "" : ";") + l.path() + "=" + l.value();
         }
         return out;
       }},
      {{"simulated_s", "s", "simulated time reached"}, true,
       [](const RunRow& r) { return Num(r.run.simulated_s()); }},
      {{"wall_s", "s", "wall-clock time the run took"}, true,
       [](const RunRow& r) { return Num(r.run.wall_seconds()); }},
      {{"prey_appeared", "prey", "prey that appeared in the arena"}, true,
       [](const RunRow& r) { return ForagingResult(r) ? Int(r.result->prey_appeared()) : ""; }},
      {{"prey_retrieved", "prey", "performance: prey retrieved to the nest"}, true,
       [](const RunRow& r) { return ForagingResult(r) ? Int(r.result->prey_retrieved()) : ""; }},
      {{"relative_performance", "", "prey retrieved / prey appeared (empty when none appeared)"},
       true,
       [](const RunRow& r) {
         if (!ForagingResult(r) || r.result->prey_appeared() == 0) return std::string();
         return Num(static_cast<double>(r.result->prey_retrieved()) / r.result->prey_appeared());
       }},
      {{"group_duty_time_s", "s", "sum over robots of the time spent out of the nest"}, true,
       [](const RunRow& r) { return ForagingResult(r) ? Num(r.result->group_duty_time_s()) : ""; }},
      {{"efficiency", "1/s", "nu = prey retrieved / group duty time (Eq. 4.4)"}, true,
       [](const RunRow& r) { return ForagingResult(r) ? Num(r.result->efficiency()) : ""; }},
      {{"foragers", "robots", "robots whose final class is FORAGER (spec classThresholds)"}, true,
       [](const RunRow& r) { return ForagingResult(r) ? Int(CountClass(r, "FORAGER")) : ""; }},
      {{"undecided", "robots", "robots whose final class is UNDECIDED"}, true,
       [](const RunRow& r) { return ForagingResult(r) ? Int(CountClass(r, "UNDECIDED")) : ""; }},
      {{"loafers", "robots", "robots whose final class is LOAFER"}, true,
       [](const RunRow& r) { return ForagingResult(r) ? Int(CountClass(r, "LOAFER")) : ""; }},
      {{"final_entropy", "bits", "SANET: hierarchic social entropy at the end (spec's method)"},
       true, [](const RunRow& r) { return SanetResult(r) ? Num(r.result->sanet().final_entropy()) : ""; }},
      {{"entropy_lower_bound", "bits", "SANET: entropy with uniform task probabilities (t = 0)"},
       true, [](const RunRow& r) { return SanetResult(r) ? Num(r.result->sanet().lower_bound()) : ""; }},
      {{"entropy_upper_bound_estimate", "bits", "SANET: median of the upper-bound search's local maxima"},
       true,
       [](const RunRow& r) {
         return SanetResult(r) ? Num(r.result->sanet().upper_bound_estimate()) : "";
       }},
      {{"delivery_ratio", "", "SANET: data packets delivered to the base / originated"}, true,
       [](const RunRow& r) { return SanetResult(r) ? Num(r.result->sanet().delivery_ratio()) : ""; }},
      {{"help_raised", "requests", "SANET: help requests raised by motes"}, true,
       [](const RunRow& r) { return SanetResult(r) ? Int(r.result->sanet().help_raised()) : ""; }},
      {{"help_served", "requests", "SANET: help requests a robot arrived for"}, true,
       [](const RunRow& r) { return SanetResult(r) ? Int(r.result->sanet().help_served()) : ""; }},
      {{"error", "", "why the run failed, if it did"}, false,
       [](const RunRow& r) { return r.run.error(); }},
  };
  return columns;
}

}  // namespace

grpc::Status FetchRunRows(grpc::Channel& channel, int64_t id, const ContextFactory& context,
                          std::vector<RunRow>* rows) {
  rows->clear();
  std::shared_ptr<grpc::Channel> shared(&channel, [](grpc::Channel*) {});
  auto experiments = dolsim::v1::ExperimentService::NewStub(shared);
  auto traces = dolsim::v1::TraceService::NewStub(shared);
  dolsim::v1::ListRunsRequest request;
  request.set_experiment_id(id);
  request.set_page_size(kPageSize);
  do {
    dolsim::v1::ListRunsResponse page;
    const std::shared_ptr<grpc::ClientContext> ctx = context(kCallTimeout);
    if (grpc::Status s = experiments->ListRuns(ctx.get(), request, &page); !s.ok()) return s;
    for (const dolsim::v1::Run& run : page.runs()) rows->push_back({run, std::nullopt});
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());
  // The results, a page at a time, matched to the rows by run id.
  std::map<int64_t, RunRow*> by_id;
  for (RunRow& row : *rows) by_id[row.run.id()] = &row;
  dolsim::v1::ListRunResultsRequest results;
  results.set_experiment_id(id);
  results.set_page_size(kResultsPageSize);
  do {
    dolsim::v1::ListRunResultsResponse page;
    const std::shared_ptr<grpc::ClientContext> ctx = context(kCallTimeout);
    if (grpc::Status s = traces->ListRunResults(ctx.get(), results, &page); !s.ok()) return s;
    for (dolsim::v1::RunResult& r : *page.mutable_results()) {
      auto it = by_id.find(r.run_id());
      // A run that SUCCEEDED after ListRuns read it keeps the state it was listed with.
      if (it != by_id.end() && it->second->run.state() == dolsim::v1::SUCCEEDED) {
        it->second->result = std::move(r);
      }
    }
    results.set_page_token(page.next_page_token());
  } while (!results.page_token().empty());
  return grpc::Status::OK;
}

const std::vector<MetricColumn>& RunColumns() {
  static const std::vector<MetricColumn> meta = [] {
    std::vector<MetricColumn> m;
    for (const Column& c : Columns()) m.push_back(c.meta);
    return m;
  }();
  return meta;
}

std::vector<std::string> RunValues(const RunRow& row) {
  std::vector<std::string> values;
  for (const Column& c : Columns()) values.push_back(c.value(row));
  return values;
}

bool RunColumnIsNumber(size_t i) { return Columns().at(i).number; }

const std::vector<MetricColumn>& RobotColumns() {
  static const std::vector<MetricColumn> columns = {
      {"run_id", "", "the run's id (runs.csv)"},
      {"robot", "", "robot index in the group, from 0"},
      {"speed_factor", "", "multiplier of the robot's maximum speed (1 in homogeneous groups)"},
      {"retrieved", "prey", "prey this robot retrieved"},
      {"failures", "trips", "searches that ended without a prey (give-ups)"},
      {"duty_time_s", "s", "time this robot spent out of the nest"},
      {"final_pl", "1/s", "P_l at the end: probability per second of leaving the nest"},
      {"final_mean_rest_s", "s", "mean rest time at the end: T_l (ALLIANCE, Li) or 1 / P_l"},
      {"final_class", "", "FORAGER, UNDECIDED or LOAFER (spec classThresholds)"},
  };
  return columns;
}

std::vector<std::vector<std::string>> RobotValues(const RunRow& row) {
  std::vector<std::vector<std::string>> out;
  if (!ForagingResult(row)) return out;
  for (const dolsim::v1::RobotResult& b : row.result->robots()) {
    out.push_back({Int(row.run.id()), Int(b.robot()), Num(b.speed_factor()), Int(b.retrieved()),
                   Int(b.failures()), Num(b.duty_time_s()), Num(b.final_pl()),
                   Num(b.final_mean_rest_s()), b.final_class()});
  }
  return out;
}

std::string CsvField(const std::string& value) {
  if (value.find_first_of(",\"\r\n") == std::string::npos) return value;
  std::string out = "\"";
  for (char c : value) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

std::string CsvLine(const std::vector<std::string>& values) {
  std::string line;
  for (size_t i = 0; i < values.size(); ++i) {
    if (i) line += ',';
    line += CsvField(values[i]);
  }
  return line + "\n";
}

}  // namespace dolsim::exports

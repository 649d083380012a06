// dolsim runs ID [--format table|csv|json] [--server ADDR]: an experiment's runs (all pages) with
// each SUCCEEDED run's metrics (GetRunResult): efficiency, performance, group duty time, final
// classes; SANET runs: final entropy, bounds, delivery ratio, help requests.
// table: one line a run (SANET runs show policy "SANET", G = robots, D = help density);
// csv: every column of run_metrics.h with a header line (`dolsim export` writes the same as
// runs.csv and names the units in its README); json: one array of objects, numbers unquoted,
// null where a column does not apply.
#include <cstdio>
#include <memory>
#include <string>

#include "commands.h"
#include "dolsim/common/json.h"
#include "dolsim/export/run_metrics.h"
#include "experiment_format.h"
#include "rpc.h"

namespace dolsim::cli {
namespace {

using exports::CsvLine;
using exports::MetricColumn;
using exports::RunColumnIsNumber;
using exports::RunColumns;
using exports::RunRow;
using exports::RunValues;

struct RunsOptions {
  int64_t id = 0;
  std::string format = "table";
  std::string server;
};

void PrintTable(const std::vector<RunRow>& rows) {
  std::printf("%8s %5s  %-9s  %-15s %3s %8s %4s %9s %8s  %9s %5s %8s %9s\n", "id", "index",
              "state", "policy", "G", "D", "inst", "simulated", "wall_s", "nu", "ret", "duty_s",
              "F/U/L");
  for (const RunRow& r : rows) {
    const dolsim::v1::Run& run = r.run;
    const bool sanet = run.kind() == "sanet";
    std::printf("%8lld %5d  %-9s  %-15s %3d %8.4g %4d %9.1f %8.2f", static_cast<long long>(run.id()),
                run.run_index(), dolsim::v1::JobState_Name(run.state()).c_str(),
                sanet ? "SANET" : run.policy().c_str(), sanet ? run.robots() : run.group_size(),
                sanet ? run.help_density() : run.density(), run.instance(), run.simulated_s(),
                run.wall_seconds());
    if (r.result && !sanet) {
      int f = 0, u = 0, l = 0;
      for (const dolsim::v1::RobotResult& b : r.result->robots()) {
        f += b.final_class() == "FORAGER";
        u += b.final_class() == "UNDECIDED";
        l += b.final_class() == "LOAFER";
      }
      std::printf("  %9.4g %5d %8.1f %9s", r.result->efficiency(), r.result->prey_retrieved(),
                  r.result->group_duty_time_s(),
                  (std::to_string(f) + "/" + std::to_string(u) + "/" + std::to_string(l)).c_str());
    } else if (r.result) {
      std::printf("  S=%.3f delivery=%.3f help %d/%d", r.result->sanet().final_entropy(),
                  r.result->sanet().delivery_ratio(), r.result->sanet().help_served(),
                  r.result->sanet().help_raised());
    }
    if (const std::string where = PlacementText(run.placement()); !where.empty()) {
      std::printf("  on %s", where.c_str());
    }
    for (const dolsim::v1::FactorLevel& l : run.factor_levels()) {
      std::printf("  %s=%s", l.path().c_str(), l.value().c_str());
    }
    std::printf("\n");
    if (!run.error().empty()) std::printf("    error: %s\n", run.error().c_str());
  }
}

int RunRuns(const RunsOptions& o) {
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  std::vector<RunRow> rows;
  if (const grpc::Status s = exports::FetchRunRows(
          *channel, o.id, [](std::chrono::seconds t) { return NewContext(t); }, &rows); !s.ok()) {
    return ReportRpcError("runs", o.server, s, *channel);
  }
  if (o.format == "table") {
    PrintTable(rows);
    return kExitOk;
  }
  const std::vector<MetricColumn>& columns = RunColumns();
  if (o.format == "csv") {
    std::vector<std::string> names;
    for (const MetricColumn& c : columns) names.push_back(c.name);
    std::fputs(CsvLine(names).c_str(), stdout);
    for (const RunRow& r : rows) std::fputs(CsvLine(RunValues(r)).c_str(), stdout);
    return kExitOk;
  }
  std::string out = "[";
  for (size_t i = 0; i < rows.size(); ++i) {
    const std::vector<std::string> values = RunValues(rows[i]);
    out += i ? ",\n {" : "\n {";
    for (size_t c = 0; c < columns.size(); ++c) {
      if (c) out += ", ";
      out += JsonQuote(columns[c].name) + ": ";
      if (RunColumnIsNumber(c)) {
        out += values[c].empty() ? "null" : values[c];
      } else {
        out += JsonQuote(values[c]);
      }
    }
    out += "}";
  }
  out += rows.empty() ? "]\n" : "\n]\n";
  std::fputs(out.c_str(), stdout);
  return kExitOk;
}

}  // namespace

Command AddRunsCommand(CLI::App& app) {
  auto o = std::make_shared<RunsOptions>();
  CLI::App* sub = app.add_subcommand("runs", "List an experiment's runs with their metrics");
  AddIdArgument(sub, "id", "experiment id", &o->id);
  sub->add_option("--format", o->format, "table (default), csv or json")
      ->check(CLI::IsMember({"table", "csv", "json"}));
  AddServerOption(sub, &o->server);
  return {sub, [o] { return RunRuns(*o); }};
}

}  // namespace dolsim::cli

// dolsim export ID --out DIR [--force] [--server ADDR]: an experiment's data as files, for
// spreadsheets and scripts:
//   README.md        every file and every column, with its unit
//   spec.json        the spec as submitted (dolsim submit takes it back)
//   experiment.json  the experiment: state, counts, times
//   summary.json     the per-cell summary (as `dolsim summary --json`)
//   runs.csv         one line a run, the columns of run_metrics.h (as `dolsim runs --format csv`)
//   robots.csv       prey retrieval: one line per robot of each SUCCEEDED run
//   pl.csv, transitions.csv   prey retrieval: the P_l change points and the state transitions
//   entropy.csv, tasks.csv    SANET: the entropy traces and the task-probability snapshots
// The traces are those of the SUCCEEDED runs (ExportTrace), each line prefixed with its run_id.
// DIR is created; an existing non-empty DIR is refused (exit 2) unless --force.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "commands.h"
#include "dolsim/summary/experiment_summary.h"
#include "dolsim/v1/service.grpc.pb.h"
#include "google/protobuf/util/json_util.h"
#include "rpc.h"
#include "run_metrics.h"

namespace dolsim::cli {
namespace {

namespace fs = std::filesystem;

// Reading a trace of a long run can take a while.
constexpr std::chrono::seconds kTraceTimeout{600};

struct ExportOptions {
  int64_t id = 0;
  std::string out;
  bool force = false;
  std::string server;
};

struct TraceFile {
  const char* file;
  dolsim::v1::ExportTraceRequest::Kind kind;
  bool sanet;
  // The columns after run_id (the server's CSV header), with units.
  std::vector<MetricColumn> columns;
  const char* about;
};

const std::vector<TraceFile>& TraceFiles() {
  static const std::vector<TraceFile> files = {
      {"pl.csv", dolsim::v1::ExportTraceRequest::PL, false,
       {{"robot", "", "robot index in the group, from 0"},
        {"t_s", "s", "simulated time of the change"},
        {"pl", "1/s", "P_l from t_s on: probability per second of leaving the nest"},
        {"tl_s", "s", "T_l from t_s on (ALLIANCE, Li); empty for the probability rules"}},
       "Every robot's P_l (and T_l) change points: a value holds from its t_s until that robot's "
       "next line, and to the end of the run after the last."},
      {"transitions.csv", dolsim::v1::ExportTraceRequest::TRANSITIONS, false,
       {{"robot", "", "robot index in the group, from 0"},
        {"seq", "", "emission order within the run: of two transitions at the same t_s, the later has the larger seq"},
        {"t_s", "s", "simulated time of the transition"},
        {"from_state", "", "REST, SEARCH, RETRIEVE, DEPOSIT or GIVE_UP (Fig. 4.2)"},
        {"to_state", "", "the state entered"}},
       "Every robot's controller state transitions."},
      {"entropy.csv", dolsim::v1::ExportTraceRequest::ENTROPY, true,
       {{"t_s", "s", "simulated time of the sample"},
        {"single_linkage", "bits x m", "hierarchic social entropy S, single-linkage clustering"},
        {"balch_cu", "bits x m", "S by Balch's U-diametric clustering"}},
       "The hierarchic social entropy of each run over time (Sec. 6.8.1)."},
      {"tasks.csv", dolsim::v1::ExportTraceRequest::TASKS, true,
       {{"t_s", "s", "simulated time of the snapshot"},
        {"agent", "", "agent id: motes 0..motes-1, then the robots"},
        {"kind", "", "MOTE or ROBOT"},
        {"x_m", "m", "position, x"},
        {"y_m", "m", "position, y"},
        {"p1", "", "probability of task T1 (temperature), Eq. 6.1"},
        {"p2", "", "probability of task T2 (sound)"},
        {"p3", "", "probability of task T3 (video)"},
        {"p4", "", "probability of task T4 (help)"}},
       "Every agent's task probabilities and position at each snapshot."},
  };
  return files;
}

std::string ColumnsTable(const std::vector<MetricColumn>& columns, bool with_run_id) {
  std::string out = "| column | unit | what |\n| --- | --- | --- |\n";
  if (with_run_id) out += "| run_id |  | the run (runs.csv) |\n";
  for (const MetricColumn& c : columns) {
    out += std::string("| ") + c.name + " | " + c.unit + " | " + c.description + " |\n";
  }
  return out;
}

bool WriteFile(const fs::path& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << text;
  return static_cast<bool>(f);
}

// Appends the run's trace of `kind` to `out`: its lines after the header, prefixed with run_id.
grpc::Status AppendTrace(dolsim::v1::TraceService::Stub& stub, int64_t run_id,
                         dolsim::v1::ExportTraceRequest::Kind kind, std::ofstream& out) {
  dolsim::v1::ExportTraceRequest req;
  req.set_run_id(run_id);
  req.set_kind(kind);
  const std::unique_ptr<grpc::ClientContext> ctx = NewContext(kTraceTimeout);
  auto reader = stub.ExportTrace(ctx.get(), req);
  dolsim::v1::ExportTraceChunk chunk;
  std::string pending;
  bool header = true;
  const std::string prefix = std::to_string(run_id) + ",";
  while (reader->Read(&chunk)) {
    pending += chunk.csv();
    size_t start = 0;
    for (size_t nl; (nl = pending.find('\n', start)) != std::string::npos; start = nl + 1) {
      if (header) {
        header = false;
        continue;
      }
      out << prefix;
      out.write(pending.data() + start, static_cast<std::streamsize>(nl + 1 - start));
    }
    pending.erase(0, start);
  }
  return reader->Finish();
}

int Fail(const char* what, const fs::path& path) {
  std::fprintf(stderr, "dolsim export: cannot %s %s\n", what, path.c_str());
  return kExitFailure;
}

int RunExport(const ExportOptions& o) {
  const fs::path dir(o.out);
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec)) {
    std::fprintf(stderr, "dolsim export: --out %s is not a directory\n", dir.c_str());
    return kExitBadInput;
  }
  if (fs::is_directory(dir, ec) && !fs::is_empty(dir, ec) && !o.force) {
    std::fprintf(stderr, "dolsim export: --out %s is not empty; --force overwrites its files\n",
                 dir.c_str());
    return kExitBadInput;
  }
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto experiments = dolsim::v1::ExperimentService::NewStub(channel);
  auto traces = dolsim::v1::TraceService::NewStub(channel);

  dolsim::v1::Experiment experiment;
  {
    dolsim::v1::GetExperimentRequest req;
    req.set_id(o.id);
    const std::unique_ptr<grpc::ClientContext> ctx = NewContext();
    if (grpc::Status s = experiments->GetExperiment(ctx.get(), req, &experiment); !s.ok()) {
      return ReportRpcError("export", o.server, s, *channel);
    }
  }
  std::vector<RunRow> rows;
  if (grpc::Status s = FetchRunRows(*channel, o.id, &rows); !s.ok()) {
    return ReportRpcError("export", o.server, s, *channel);
  }
  dolsim::v1::ExperimentSummary summary;
  {
    dolsim::v1::GetExperimentSummaryRequest req;
    req.set_experiment_id(o.id);
    const std::unique_ptr<grpc::ClientContext> ctx = NewContext();
    if (grpc::Status s = traces->GetExperimentSummary(ctx.get(), req, &summary); !s.ok()) {
      return ReportRpcError("export", o.server, s, *channel);
    }
  }
  fs::create_directories(dir, ec);
  if (ec) return Fail("create", dir);

  google::protobuf::util::JsonPrintOptions pretty;
  pretty.add_whitespace = true;
  pretty.always_print_primitive_fields = true;
  std::string json;
  if (!google::protobuf::util::MessageToJsonString(experiment.spec(), &json, pretty).ok() ||
      !WriteFile(dir / "spec.json", json)) {
    return Fail("write", dir / "spec.json");
  }
  json.clear();
  if (!google::protobuf::util::MessageToJsonString(experiment, &json, pretty).ok() ||
      !WriteFile(dir / "experiment.json", json)) {
    return Fail("write", dir / "experiment.json");
  }
  if (!WriteFile(dir / "summary.json", summary::SummaryToJson(summary) + "\n")) {
    return Fail("write", dir / "summary.json");
  }

  const bool sanet = experiment.spec().has_sanet();
  std::vector<std::string> names;
  for (const MetricColumn& c : RunColumns()) names.push_back(c.name);
  std::string runs_csv = CsvLine(names);
  for (const RunRow& r : rows) runs_csv += CsvLine(RunValues(r));
  if (!WriteFile(dir / "runs.csv", runs_csv)) return Fail("write", dir / "runs.csv");
  if (!sanet) {
    names.clear();
    for (const MetricColumn& c : RobotColumns()) names.push_back(c.name);
    std::string robots_csv = CsvLine(names);
    for (const RunRow& r : rows) {
      for (const std::vector<std::string>& line : RobotValues(r)) robots_csv += CsvLine(line);
    }
    if (!WriteFile(dir / "robots.csv", robots_csv)) return Fail("write", dir / "robots.csv");
  }

  int succeeded = 0;
  for (const RunRow& r : rows) succeeded += r.run.state() == dolsim::v1::SUCCEEDED;
  std::string readme = "# Experiment " + std::to_string(experiment.id()) + ": " +
                       experiment.name() + "\n\nExported by `dolsim export` from dolsimd: state " +
                       dolsim::v1::JobState_Name(experiment.state()) + ", " +
                       std::to_string(rows.size()) + " runs, " + std::to_string(succeeded) +
                       " succeeded. CSV files have a header line; numbers are in the shortest "
                       "form that reads back exactly; an empty field means the column does not "
                       "apply to that line.\n\n"
                       "| file | what |\n| --- | --- |\n"
                       "| spec.json | the spec as submitted (`dolsim submit spec.json` runs it again) |\n"
                       "| experiment.json | the experiment: state, run counts, created and finished times (Unix ms) |\n"
                       "| summary.json | the per-cell summary, as `dolsim summary --json` |\n"
                       "| runs.csv | one line a run: its factors and, for SUCCEEDED runs, its metrics |\n";
  if (!sanet) readme += "| robots.csv | one line per robot of each SUCCEEDED run |\n";
  for (const TraceFile& t : TraceFiles()) {
    if (t.sanet == sanet) readme += std::string("| ") + t.file + " | " + t.about + " |\n";
  }
  readme += "\n## runs.csv\n\n" + ColumnsTable(RunColumns(), false);
  if (!sanet) readme += "\n## robots.csv\n\n" + ColumnsTable(RobotColumns(), false);

  for (const TraceFile& t : TraceFiles()) {
    if (t.sanet != sanet) continue;
    const fs::path path = dir / t.file;
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    std::string header = "run_id";
    for (const MetricColumn& c : t.columns) header += std::string(",") + c.name;
    out << header << "\n";
    for (const RunRow& r : rows) {
      if (r.run.state() != dolsim::v1::SUCCEEDED) continue;
      if (grpc::Status s = AppendTrace(*traces, r.run.id(), t.kind, out); !s.ok()) {
        return ReportRpcError("export", o.server, s, *channel);
      }
    }
    if (!out) return Fail("write", path);
    readme += std::string("\n## ") + t.file + "\n\n" + t.about + "\n\n" + ColumnsTable(t.columns, true);
  }
  if (!WriteFile(dir / "README.md", readme)) return Fail("write", dir / "README.md");
  std::fprintf(stderr, "exported experiment %lld (%zu runs, %d succeeded) to %s\n",
               static_cast<long long>(experiment.id()), rows.size(), succeeded, dir.c_str());
  return kExitOk;
}

}  // namespace

Command AddExportCommand(CLI::App& app) {
  auto o = std::make_shared<ExportOptions>();
  CLI::App* sub = app.add_subcommand(
      "export", "Write an experiment's spec, run metrics and traces as CSV files in a directory");
  AddIdArgument(sub, "id", "experiment id", &o->id);
  sub->add_option("--out", o->out, "directory to write (created)")->required();
  sub->add_flag("--force", o->force, "write into a non-empty directory, overwriting its files");
  AddServerOption(sub, &o->server);
  return {sub, [o] { return RunExport(*o); }};
}

}  // namespace dolsim::cli

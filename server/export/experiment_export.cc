#include "dolsim/export/experiment_export.h"

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "dolsim/summary/experiment_summary.h"
#include "dolsim/v1/service.grpc.pb.h"
#include "google/protobuf/util/json_util.h"

namespace dolsim::exports {
namespace {

constexpr std::chrono::seconds kCallTimeout{30};
// Reading a trace of a long run can take a while.
constexpr std::chrono::seconds kTraceTimeout{600};

}  // namespace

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

namespace {

std::string ColumnsTable(const std::vector<MetricColumn>& columns, bool with_run_id) {
  std::string out = "| column | unit | what |\n| --- | --- | --- |\n";
  if (with_run_id) out += "| run_id |  | the run (runs.csv) |\n";
  for (const MetricColumn& c : columns) {
    out += std::string("| ") + c.name + " | " + c.unit + " | " + c.description + " |\n";
  }
  return out;
}

bool Sanet(const ExportData& data) { return data.experiment.spec().has_sanet(); }

std::string Readme(const ExportData& data) {
  const bool sanet = Sanet(data);
  const dolsim::v1::Experiment& experiment = data.experiment;
  std::string readme = "# Experiment " + std::to_string(experiment.id()) + ": " +
                       experiment.name() + "\n\nExported by `dolsim export` from dolsimd: state " +
                       dolsim::v1::JobState_Name(experiment.state()) + ", " +
                       std::to_string(data.rows.size()) + " runs, " +
                       std::to_string(data.succeeded) +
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
    readme += std::string("\n## ") + t.file + "\n\n" + t.about + "\n\n" +
              ColumnsTable(t.columns, true);
  }
  return readme;
}

grpc::Status SinkFailed(const FileSink& sink) {
  return grpc::Status(grpc::StatusCode::ABORTED, sink.error());
}

// The whole of `text` as file `name`.
grpc::Status WriteWhole(FileSink& sink, const std::string& name, const std::string& text) {
  if (!sink.Open(name) || !sink.Write(text) || !sink.Close()) return SinkFailed(sink);
  return grpc::Status::OK;
}

// Appends the run's trace of `kind` to the open file: its lines after the header, prefixed with
// run_id.
grpc::Status AppendTrace(dolsim::v1::TraceService::Stub& stub, const ContextFactory& context,
                         int64_t run_id, dolsim::v1::ExportTraceRequest::Kind kind,
                         FileSink& sink) {
  dolsim::v1::ExportTraceRequest req;
  req.set_run_id(run_id);
  req.set_kind(kind);
  const std::shared_ptr<grpc::ClientContext> ctx = context(kTraceTimeout);
  auto reader = stub.ExportTrace(ctx.get(), req);
  dolsim::v1::ExportTraceChunk chunk;
  std::string pending;
  std::string out;
  bool header = true;
  const std::string prefix = std::to_string(run_id) + ",";
  while (reader->Read(&chunk)) {
    pending += chunk.csv();
    size_t start = 0;
    out.clear();
    for (size_t nl; (nl = pending.find('\n', start)) != std::string::npos; start = nl + 1) {
      if (header) {
        header = false;
        continue;
      }
      out += prefix;
      out.append(pending, start, nl + 1 - start);
    }
    pending.erase(0, start);
    if (!out.empty() && !sink.Write(out)) {
      ctx->TryCancel();
      reader->Finish();
      return SinkFailed(sink);
    }
  }
  return reader->Finish();
}

}  // namespace

grpc::Status FetchExport(grpc::Channel& channel, int64_t experiment_id,
                         const ContextFactory& context, ExportData* data) {
  std::shared_ptr<grpc::Channel> shared(&channel, [](grpc::Channel*) {});
  auto experiments = dolsim::v1::ExperimentService::NewStub(shared);
  auto traces = dolsim::v1::TraceService::NewStub(shared);
  {
    dolsim::v1::GetExperimentRequest req;
    req.set_id(experiment_id);
    const std::shared_ptr<grpc::ClientContext> ctx = context(kCallTimeout);
    if (grpc::Status s = experiments->GetExperiment(ctx.get(), req, &data->experiment); !s.ok()) {
      return s;
    }
  }
  if (grpc::Status s = FetchRunRows(channel, experiment_id, context, &data->rows); !s.ok()) {
    return s;
  }
  {
    dolsim::v1::GetExperimentSummaryRequest req;
    req.set_experiment_id(experiment_id);
    const std::shared_ptr<grpc::ClientContext> ctx = context(kCallTimeout);
    if (grpc::Status s = traces->GetExperimentSummary(ctx.get(), req, &data->summary); !s.ok()) {
      return s;
    }
  }
  data->succeeded = 0;
  for (const RunRow& r : data->rows) data->succeeded += r.run.state() == dolsim::v1::SUCCEEDED;
  return grpc::Status::OK;
}

std::vector<std::string> ExportFileNames(const ExportData& data) {
  const bool sanet = Sanet(data);
  std::vector<std::string> names = {"README.md", "spec.json", "experiment.json", "summary.json",
                                    "runs.csv"};
  if (!sanet) names.push_back("robots.csv");
  for (const TraceFile& t : TraceFiles()) {
    if (t.sanet == sanet) names.push_back(t.file);
  }
  return names;
}

grpc::Status WriteExport(grpc::Channel& channel, const ExportData& data,
                         const ContextFactory& context, FileSink& sink) {
  std::shared_ptr<grpc::Channel> shared(&channel, [](grpc::Channel*) {});
  auto traces = dolsim::v1::TraceService::NewStub(shared);
  const bool sanet = Sanet(data);
  if (grpc::Status s = WriteWhole(sink, "README.md", Readme(data)); !s.ok()) return s;

  google::protobuf::util::JsonPrintOptions pretty;
  pretty.add_whitespace = true;
  pretty.always_print_primitive_fields = true;
  std::string json;
  if (!google::protobuf::util::MessageToJsonString(data.experiment.spec(), &json, pretty).ok()) {
    return grpc::Status(grpc::StatusCode::INTERNAL, "cannot print the spec as JSON");
  }
  if (grpc::Status s = WriteWhole(sink, "spec.json", json); !s.ok()) return s;
  json.clear();
  if (!google::protobuf::util::MessageToJsonString(data.experiment, &json, pretty).ok()) {
    return grpc::Status(grpc::StatusCode::INTERNAL, "cannot print the experiment as JSON");
  }
  if (grpc::Status s = WriteWhole(sink, "experiment.json", json); !s.ok()) return s;
  if (grpc::Status s = WriteWhole(sink, "summary.json", summary::SummaryToJson(data.summary) + "\n");
      !s.ok()) {
    return s;
  }

  std::vector<std::string> names;
  for (const MetricColumn& c : RunColumns()) names.push_back(c.name);
  if (!sink.Open("runs.csv") || !sink.Write(CsvLine(names))) return SinkFailed(sink);
  for (const RunRow& r : data.rows) {
    if (!sink.Write(CsvLine(RunValues(r)))) return SinkFailed(sink);
  }
  if (!sink.Close()) return SinkFailed(sink);
  if (!sanet) {
    names.clear();
    for (const MetricColumn& c : RobotColumns()) names.push_back(c.name);
    if (!sink.Open("robots.csv") || !sink.Write(CsvLine(names))) return SinkFailed(sink);
    for (const RunRow& r : data.rows) {
      std::string lines;
      for (const std::vector<std::string>& line : RobotValues(r)) lines += CsvLine(line);
      if (!sink.Write(lines)) return SinkFailed(sink);
    }
    if (!sink.Close()) return SinkFailed(sink);
  }

  for (const TraceFile& t : TraceFiles()) {
    if (t.sanet != sanet) continue;
    std::string header = "run_id";
    for (const MetricColumn& c : t.columns) header += std::string(",") + c.name;
    if (!sink.Open(t.file) || !sink.Write(header + "\n")) return SinkFailed(sink);
    for (const RunRow& r : data.rows) {
      if (r.run.state() != dolsim::v1::SUCCEEDED) continue;
      if (grpc::Status s = AppendTrace(*traces, context, r.run.id(), t.kind, sink); !s.ok()) {
        return s;
      }
    }
    if (!sink.Close()) return SinkFailed(sink);
  }
  return grpc::Status::OK;
}

}  // namespace dolsim::exports

// An experiment's export (issue 13, item 3): the files of `dolsim export ID --out DIR`, which
// REST `GET /v1/experiments/{id}:export` streams as a zip or a tar. One implementation, over gRPC
// calls on a channel (the CLI's to dolsimd, the REST gateway's to its own gRPC server with the
// HTTP caller's credentials), so both give the same files:
//   README.md        every file and every column, with its unit
//   spec.json        the spec as submitted (dolsim submit takes it back)
//   experiment.json  the experiment: state, counts, times
//   summary.json     the per-cell summary (as `dolsim summary --json`)
//   runs.csv         one line a run, the columns of run_metrics.h (as `dolsim runs --format csv`)
//   robots.csv       prey retrieval: one line per robot of each SUCCEEDED run
//   pl.csv, transitions.csv   prey retrieval: the P_l change points and the state transitions
//   entropy.csv, tasks.csv    SANET: the entropy traces and the task-probability snapshots
// The traces are those of the SUCCEEDED runs (ExportTrace), each line prefixed with its run_id,
// written run by run as they arrive: memory holds the runs' rows and one trace chunk.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <grpcpp/channel.h>
#include <grpcpp/support/status.h>

#include "dolsim/export/run_metrics.h"
#include "dolsim/v1/service.pb.h"

namespace dolsim::exports {

// Where the files go: a directory, an archive. Files are written one at a time: Open, Write*,
// Close. A false return stops the export; error() says why.
class FileSink {
 public:
  virtual ~FileSink() = default;
  virtual bool Open(const std::string& name) = 0;  // a plain file name, no directory
  virtual bool Write(std::string_view data) = 0;
  virtual bool Close() = 0;
  virtual std::string error() const = 0;
};

// A trace file of the export: its name, the ExportTrace kind it holds (each line prefixed with
// run_id), whether SANET experiments have it (else prey retrieval), its columns after run_id
// (the server's CSV header) with units, and what it holds (README.md). The Python client's
// export takes these lists, RunColumns() and RobotColumns() from a module generated from them at
// build time (export_columns_py.cc), so they are written once.
struct TraceFile {
  const char* file;
  dolsim::v1::ExportTraceRequest::Kind kind;
  bool sanet;
  std::vector<MetricColumn> columns;
  const char* about;
};
const std::vector<TraceFile>& TraceFiles();

// What an export needs before its first byte: read first so that an unknown id (NOT_FOUND) or a
// refused caller (UNAUTHENTICATED, PERMISSION_DENIED) is answered before anything is written.
struct ExportData {
  dolsim::v1::Experiment experiment;
  std::vector<RunRow> rows;
  dolsim::v1::ExperimentSummary summary;
  int succeeded = 0;
};
grpc::Status FetchExport(grpc::Channel& channel, int64_t experiment_id,
                         const ContextFactory& context, ExportData* data);

// The names of the files WriteExport writes, in order.
std::vector<std::string> ExportFileNames(const ExportData& data);

// Writes every file into `sink`. A failed call (a trace) returns its status; a failed sink
// returns ABORTED with the sink's error.
grpc::Status WriteExport(grpc::Channel& channel, const ExportData& data,
                         const ContextFactory& context, FileSink& sink);

}  // namespace dolsim::exports

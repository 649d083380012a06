// The calls of dolsim.v1.TraceService as plain functions and cursors (the gRPC class in
// grpc_services.h streams the cursors' chunks). Errors: InvalidArgument naming the field,
// NotFound for unknown ids, FailedPrecondition for the result of a run that has not succeeded.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "dolsim/service/job_manager.h"
#include "dolsim/storage/rows.h"
#include "dolsim/v1/service.pb.h"
#include "dolsim/v1/summary.pb.h"

namespace dolsim::service {

inline constexpr int kMaxPlTracePageSize = 100000;  // points per GetPlTrace response (default)
inline constexpr int kMaxPlTraceChunk = 10000;      // points per streamed chunk
inline constexpr int kCsvChunkRows = 10000;         // rows per ExportTrace chunk
inline constexpr int kMaxDistributionTimeBins = 100000;
inline constexpr int kMaxDistributionValueBins = 10000;
inline constexpr int kMaxTaskSnapshotsPageSize = 100000;  // snapshots per GetTaskSnapshots page

// GetPlTrace's answer, one chunk at a time: change points (step_s = 0) or the resampled grid
// (step_s > 0, computed in SQL one chunk at a time). Each chunk is one short read.
class PlTraceCursor {
 public:
  // Checks the request (run exists, robot in range, window, step, page size and token).
  static absl::StatusOr<std::unique_ptr<PlTraceCursor>> Open(
      JobManager& jobs, const dolsim::v1::GetPlTraceRequest& request);

  // The next chunk (at most kMaxPlTraceChunk points); the last one carries next_page_token when
  // the page cap cut the answer. false once the last chunk was returned (the first call always
  // returns a chunk, possibly empty).
  absl::StatusOr<bool> Next(dolsim::v1::PlTraceChunk* chunk);

 private:
  explicit PlTraceCursor(JobManager& jobs) : jobs_(jobs) {}
  std::string Token() const;

  JobManager& jobs_;
  int64_t run_id_ = 0;
  std::optional<int32_t> robot_;
  double from_s_ = 0, to_s_ = 0, step_s_ = 0;
  int page_size_ = 0;
  int sent_ = 0;
  bool done_ = false;
  // Cursor: the key of the last point read.
  std::optional<storage::PlKey> after_change_;
  std::optional<storage::PlGridKey> after_grid_;
};

// ExportTrace's CSV, one chunk at a time (header first).
class TraceCsvCursor {
 public:
  static absl::StatusOr<std::unique_ptr<TraceCsvCursor>> Open(
      JobManager& jobs, const dolsim::v1::ExportTraceRequest& request);
  // The next chunk of CSV text; false once the last one was returned (the first call returns
  // at least the header).
  absl::StatusOr<bool> Next(std::string* csv);

 private:
  explicit TraceCsvCursor(JobManager& jobs) : jobs_(jobs) {}

  JobManager& jobs_;
  int64_t run_id_ = 0;
  bool transitions_ = false;
  bool entropy_ = false;  // SANET: the entropy trace
  bool tasks_ = false;    // SANET: the task snapshots
  std::optional<storage::SnapshotKey> after_snapshot_;
  bool header_sent_ = false;
  bool done_ = false;
  std::optional<storage::PlKey> after_;
  std::vector<storage::TransitionRow> transitions_rows_;  // read once, sent in chunks
  size_t next_transition_ = 0;
};

absl::StatusOr<dolsim::v1::RunResult> GetRunResult(JobManager& jobs,
                                                   const dolsim::v1::GetRunResultRequest& request);
// A result is up to a few KiB (a SANET run's help records): pages stay well under gRPC's 4 MiB.
inline constexpr int kDefaultResultsPageSize = 100;
inline constexpr int kMaxResultsPageSize = 1000;
// The results of the SUCCEEDED runs among a page of an experiment's runs (one reader, one query
// a run): the same messages as GetRunResult.
absl::StatusOr<dolsim::v1::ListRunResultsResponse> ListRunResults(
    JobManager& jobs, const dolsim::v1::ListRunResultsRequest& request);

// The entropy of a page of an experiment's SUCCEEDED SANET runs at the requested times
// (entropy_samples.cc; issue 13): per run, the sample in effect at each time. times_s: 1 to
// kMaxEntropySampleTimes finite times >= 0 (InvalidArgument naming times_s otherwise);
// FailedPrecondition for a prey-retrieval experiment.
inline constexpr int kDefaultEntropySamplesPageSize = 1000;
inline constexpr int kMaxEntropySamplesPageSize = 1000;
inline constexpr int kMaxEntropySampleTimes = 64;
absl::StatusOr<dolsim::v1::ListEntropySamplesResponse> ListEntropySamples(
    JobManager& jobs, const dolsim::v1::ListEntropySamplesRequest& request);

// tasks::SummarizeExperiment (the kind's Task::Summarize): the rows of `dolsim sim --json`;
// wall_seconds is the sum of the runs' wall times.
absl::StatusOr<dolsim::v1::ExperimentSummary> GetExperimentSummary(
    JobManager& jobs, const dolsim::v1::GetExperimentSummaryRequest& request);

// The 2-D histogram behind Figs. 4.13, 4.14 and 5.10: for each time bin, the value (P_l, or the
// mean rest time 1 / P_l or T_l) of every robot of every stored run of the cell at the bin's
// start (storage PlAtTime), counted in value bins.
absl::StatusOr<dolsim::v1::PlDistribution> GetPlDistribution(
    JobManager& jobs, const dolsim::v1::GetPlDistributionRequest& request);

// SANET (Ch. 6). A run of the other kind is InvalidArgument naming run_id / experiment_id.

// A run's entropy samples in [from_s, to_s], both methods, in time order.
absl::StatusOr<dolsim::v1::EntropyTrace> GetEntropyTrace(
    JobManager& jobs, const dolsim::v1::GetEntropyTraceRequest& request);

// A run's task snapshots in (t_s, agent) order, one page (keyset token).
absl::StatusOr<dolsim::v1::TaskSnapshots> GetTaskSnapshots(
    JobManager& jobs, const dolsim::v1::GetTaskSnapshotsRequest& request);

// The histograms behind Figs. 6.10-6.15: per task, snapshots of every agent (or of motes or
// robots) of every stored run of the (robots, help density) cell, counted per time bin x value
// bin in SQL (storage GetTaskHistograms). robots and help_density must be levels of the
// experiment.
absl::StatusOr<dolsim::v1::TaskDistribution> GetTaskDistribution(
    JobManager& jobs, const dolsim::v1::GetTaskDistributionRequest& request);

}  // namespace dolsim::service

// The gRPC services of dolsimd: thin classes over the plain functions of experiments.h and
// traces.h. Unary methods use the synchronous API (gRPC's thread pool may block on SQLite or on
// the writer); so are GetPlTrace and ExportTrace (each open stream holds one gRPC thread while it
// reads the database). WatchExperiment, whose streams stay open for the whole of an experiment,
// uses the asynchronous API on a completion queue and a thread of its own (watch_streams.h), so
// that 1 000 open watches hold no thread. No method uses the callback API: with it, gRPC 1.51
// starts a CallbackAlternativeCQ whose polling threads sleep 100 ms every second and stall
// in-flight synchronous calls by that much. absl::Status codes are gRPC's, so the mapping is one line (ToGrpcStatus). Every call
// logs one line: method, status, duration.
#pragma once

#include <chrono>
#include <memory>
#include <string>
#include <string_view>
#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "dolsim/service/auth.h"
#include "dolsim/service/job_manager.h"
#include "dolsim/v1/service.grpc.pb.h"

namespace dolsim::service {

grpc::Status ToGrpcStatus(const absl::Status& status);

// The one log line of a call: method, status, duration since start, peer, extra ("key=value").
void LogRequest(std::string_view method, const std::string& peer, const absl::Status& status,
                std::chrono::steady_clock::time_point start, std::string_view extra = {});

// A unary call: runs fn (returning absl::StatusOr<Response>), copies its value into *response,
// logs, maps the status. Shared by every service of dolsimd.
template <typename Response, typename Fn>
grpc::Status Respond(std::string_view method, grpc::ServerContext* context, Response* response,
                     Fn&& fn) {
  const std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  absl::StatusOr<Response> result = fn();
  const absl::Status status = result.status();
  if (result.ok()) *response = *std::move(result);
  LogRequest(method, context->peer(), status, start);
  return ToGrpcStatus(status);
}

// Respond, after the caller was authorized for `needed` (auth.h): fn takes the Caller. `auth`
// null: open mode.
template <typename Response, typename Fn>
grpc::Status RespondAs(std::string_view method, const Authenticator* auth, auth::Role needed,
                       grpc::ServerContext* context, Response* response, Fn&& fn) {
  return Respond(method, context, response, [&]() -> absl::StatusOr<Response> {
    const Authenticator& a = auth != nullptr ? *auth : Authenticator::Open();
    absl::StatusOr<Caller> caller = a.Authorize(*context, needed, method);
    if (!caller.ok()) return caller.status();
    return fn(*caller);
  });
}

// InvalidArgument naming the first repeated field (path in JSON names, e.g.
// `spec.foraging.policies`) that has more than max_elements elements, anywhere in `message`.
// Called on requests before any work, so that a 1 MB message of 1 M packed enums is refused before
// it is validated or expanded.
absl::Status CheckRepeatedFieldSizes(const google::protobuf::Message& message, size_t max_elements);

// Repeated fields of a request longer than this are refused (the REST gateway's JSON arrays have
// the same limit). A spec's factor lists have tens of elements.
inline constexpr size_t kMaxRepeatedElements = 4096;

// The caps on open WatchExperiment streams (dolsimd --max-watch-streams, and
// --max-watch-streams-per-client: a client is the peer's address without its port). An open
// stream holds no thread; each costs its call's memory (a few KiB).
struct WatchLimits {
  int max_streams = 2048;
  int max_streams_per_client = 1024;
};

class WatchStreams;  // the open WatchExperiment streams (server/service/watch_streams.h)

// WatchExperiment is asynchronous; every other method synchronous.
using ExperimentServiceBase = dolsim::v1::ExperimentService::WithAsyncMethod_WatchExperiment<
    dolsim::v1::ExperimentService::Service>;

// Its life with a server:
//   ExperimentServiceImpl experiments(jobs, limits, auth);
//   experiments.RegisterWith(builder);          // instead of builder.RegisterService
//   server = builder.BuildAndStart();
//   experiments.Start();                        // serves WatchExperiment
//   ...
//   experiments.Shutdown();                     // ends the open watches with UNAVAILABLE
//   server->Shutdown(deadline);
//   experiments.Stop();                         // after the server's Shutdown (the destructor
//                                               // does it too; the server must be shut down)
class ExperimentServiceImpl final : public ExperimentServiceBase {
 public:
  // jobs (and auth, when given; null: open mode) must outlive this service.
  explicit ExperimentServiceImpl(JobManager& jobs, const WatchLimits& limits = {},
                                 const Authenticator* auth = nullptr);
  ~ExperimentServiceImpl() override;

  // Registers the service and the completion queue of its WatchExperiment streams.
  void RegisterWith(grpc::ServerBuilder& builder);
  // After BuildAndStart: starts the thread that serves WatchExperiment.
  void Start();
  // Ends every open WatchExperiment stream with UNAVAILABLE and refuses new ones. Call before
  // grpc::Server::Shutdown so that the server does not wait for them.
  void Shutdown();
  // After grpc::Server::Shutdown: drains the streams' queue and joins their thread.
  void Stop();
  // Open WatchExperiment streams.
  int open_watch_streams() const;

  grpc::Status SubmitExperiment(grpc::ServerContext* context,
                                const dolsim::v1::SubmitExperimentRequest* request,
                                dolsim::v1::Experiment* response) override;
  grpc::Status GetExperiment(grpc::ServerContext* context,
                             const dolsim::v1::GetExperimentRequest* request,
                             dolsim::v1::Experiment* response) override;
  grpc::Status ListExperiments(grpc::ServerContext* context,
                               const dolsim::v1::ListExperimentsRequest* request,
                               dolsim::v1::ListExperimentsResponse* response) override;
  grpc::Status CancelExperiment(grpc::ServerContext* context,
                                const dolsim::v1::CancelExperimentRequest* request,
                                dolsim::v1::Experiment* response) override;
  grpc::Status ListRuns(grpc::ServerContext* context, const dolsim::v1::ListRunsRequest* request,
                        dolsim::v1::ListRunsResponse* response) override;

 private:
  JobManager& jobs_;
  const Authenticator& auth_;
  std::unique_ptr<WatchStreams> watches_;
};

class TraceServiceImpl final : public dolsim::v1::TraceService::Service {
 public:
  // jobs (and auth, when given; null: open mode) must outlive this service.
  explicit TraceServiceImpl(JobManager& jobs, const Authenticator* auth = nullptr)
      : jobs_(jobs), auth_(auth != nullptr ? *auth : Authenticator::Open()) {}

  grpc::Status GetPlTrace(grpc::ServerContext* context,
                          const dolsim::v1::GetPlTraceRequest* request,
                          grpc::ServerWriter<dolsim::v1::PlTraceChunk>* writer) override;
  grpc::Status GetRunResult(grpc::ServerContext* context,
                            const dolsim::v1::GetRunResultRequest* request,
                            dolsim::v1::RunResult* response) override;
  grpc::Status ListRunResults(grpc::ServerContext* context,
                              const dolsim::v1::ListRunResultsRequest* request,
                              dolsim::v1::ListRunResultsResponse* response) override;
  grpc::Status ListEntropySamples(grpc::ServerContext* context,
                                  const dolsim::v1::ListEntropySamplesRequest* request,
                                  dolsim::v1::ListEntropySamplesResponse* response) override;
  grpc::Status GetExperimentSummary(grpc::ServerContext* context,
                                    const dolsim::v1::GetExperimentSummaryRequest* request,
                                    dolsim::v1::ExperimentSummary* response) override;
  grpc::Status GetPlDistribution(grpc::ServerContext* context,
                                 const dolsim::v1::GetPlDistributionRequest* request,
                                 dolsim::v1::PlDistribution* response) override;
  grpc::Status GetEntropyTrace(grpc::ServerContext* context,
                               const dolsim::v1::GetEntropyTraceRequest* request,
                               dolsim::v1::EntropyTrace* response) override;
  grpc::Status GetTaskSnapshots(grpc::ServerContext* context,
                                const dolsim::v1::GetTaskSnapshotsRequest* request,
                                dolsim::v1::TaskSnapshots* response) override;
  grpc::Status GetTaskDistribution(grpc::ServerContext* context,
                                   const dolsim::v1::GetTaskDistributionRequest* request,
                                   dolsim::v1::TaskDistribution* response) override;
  grpc::Status ExportTrace(grpc::ServerContext* context,
                           const dolsim::v1::ExportTraceRequest* request,
                           grpc::ServerWriter<dolsim::v1::ExportTraceChunk>* writer) override;

 private:
  JobManager& jobs_;
  const Authenticator& auth_;
};

}  // namespace dolsim::service

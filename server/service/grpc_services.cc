#include "dolsim/service/grpc_services.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <atomic>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/service/experiments.h"
#include "dolsim/service/traces.h"
#include "server/service/service_util.h"
#include "server/service/watch_streams.h"

namespace dolsim::service {

void LogRequest(std::string_view method, const std::string& peer, const absl::Status& status,
                std::chrono::steady_clock::time_point start, std::string_view extra) {
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  const std::string code = absl::StatusCodeToString(status.code());
  if (status.ok()) {
    spdlog::info("event=request method={} status={} duration_ms={:.3f} peer={}{}", method, code, ms,
                 peer, extra);
  } else {
    spdlog::info("event=request method={} status={} duration_ms={:.3f} peer={}{} error=\"{}\"",
                 method, code, ms, peer, extra, std::string(status.message()));
  }
}

namespace {

using Clock = std::chrono::steady_clock;

// A stream of chunks pulled from a cursor (PlTraceCursor, TraceCsvCursor), written one at a time
// on the handler's thread; stops when the client goes away (a write fails). Logs the call.
template <typename Message, typename Cursor, typename Fill>
grpc::Status StreamCursor(std::string_view method, grpc::ServerContext* context,
                          Clock::time_point start, Cursor& cursor, Fill fill,
                          grpc::ServerWriter<Message>* writer) {
  Message message;
  absl::Status status;
  int64_t messages = 0;
  for (;;) {
    absl::StatusOr<bool> more = fill(cursor, &message);
    if (!more.ok()) {
      status = more.status();
      break;
    }
    if (!*more) break;
    ++messages;
    if (!writer->Write(message)) {
      status = absl::CancelledError("the client went away");
      break;
    }
  }
  LogRequest(method, context->peer(), status, start, absl::StrCat(" messages=", messages));
  return ToGrpcStatus(status);
}

}  // namespace

namespace {

absl::Status CheckRepeatedFieldsIn(const google::protobuf::Message& m, size_t max_elements,
                                   const std::string& path, int depth) {
  if (depth > 32) return absl::InvalidArgumentError("request nested too deeply");
  const google::protobuf::Reflection& r = *m.GetReflection();
  std::vector<const google::protobuf::FieldDescriptor*> fields;
  r.ListFields(m, &fields);
  for (const google::protobuf::FieldDescriptor* f : fields) {
    const std::string here = path.empty() ? f->json_name() : absl::StrCat(path, ".", f->json_name());
    if (f->is_repeated()) {
      const int n = r.FieldSize(m, f);
      if (static_cast<size_t>(n) > max_elements) {
        return absl::InvalidArgumentError(absl::StrCat(here, ": ", n, " elements; at most ",
                                                       max_elements, " are allowed"));
      }
      if (f->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE) {
        for (int i = 0; i < n; ++i) {
          RETURN_IF_ERROR(CheckRepeatedFieldsIn(r.GetRepeatedMessage(m, f, i), max_elements,
                                                absl::StrCat(here, "[", i, "]"), depth + 1));
        }
      }
    } else if (f->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE) {
      if (absl::Status s =
              CheckRepeatedFieldsIn(r.GetMessage(m, f), max_elements, here, depth + 1);
          !s.ok()) {
        return s;
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status CheckRepeatedFieldSizes(const google::protobuf::Message& message, size_t max_elements) {
  return CheckRepeatedFieldsIn(message, max_elements, "", 0);
}

grpc::Status ToGrpcStatus(const absl::Status& status) {
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}


// --- ExperimentService ---

ExperimentServiceImpl::ExperimentServiceImpl(JobManager& jobs, const WatchLimits& limits,
                                             const Authenticator* auth)
    : jobs_(jobs),
      auth_(auth != nullptr ? *auth : Authenticator::Open()),
      watches_(std::make_unique<WatchStreams>(*this, jobs, limits, auth_)) {}

ExperimentServiceImpl::~ExperimentServiceImpl() = default;

void ExperimentServiceImpl::RegisterWith(grpc::ServerBuilder& builder) {
  builder.RegisterService(this);
  watches_->AddQueue(builder);
}

void ExperimentServiceImpl::Start() { watches_->Start(); }

void ExperimentServiceImpl::Shutdown() { watches_->Shutdown(); }

void ExperimentServiceImpl::Stop() { watches_->Stop(); }

int ExperimentServiceImpl::open_watch_streams() const { return watches_->open_streams(); }

grpc::Status ExperimentServiceImpl::SubmitExperiment(
    grpc::ServerContext* context, const dolsim::v1::SubmitExperimentRequest* request,
    dolsim::v1::Experiment* response) {
  return RespondAs("SubmitExperiment", &auth_, auth::Role::kSubmitter, context, response,
                   [&](const Caller& caller) -> absl::StatusOr<dolsim::v1::Experiment> {
                     RETURN_IF_ERROR(CheckRepeatedFieldSizes(*request, kMaxRepeatedElements));
                     return service::SubmitExperiment(jobs_, *request, caller.client_key,
                                                      caller.principal);
                   });
}

grpc::Status ExperimentServiceImpl::GetExperiment(grpc::ServerContext* context,
                                                  const dolsim::v1::GetExperimentRequest* request,
                                                  dolsim::v1::Experiment* response) {
  return RespondAs("GetExperiment", &auth_, auth::Role::kReader, context, response,
                   [&](const Caller&) { return service::GetExperiment(jobs_, *request); });
}

grpc::Status ExperimentServiceImpl::ListExperiments(
    grpc::ServerContext* context, const dolsim::v1::ListExperimentsRequest* request,
    dolsim::v1::ListExperimentsResponse* response) {
  return RespondAs("ListExperiments", &auth_, auth::Role::kReader, context, response,
                   [&](const Caller&) { return service::ListExperiments(jobs_, *request); });
}

grpc::Status ExperimentServiceImpl::CancelExperiment(
    grpc::ServerContext* context, const dolsim::v1::CancelExperimentRequest* request,
    dolsim::v1::Experiment* response) {
  return RespondAs("CancelExperiment", &auth_, auth::Role::kSubmitter, context, response,
                   [&](const Caller& caller) {
                     return service::CancelExperiment(jobs_, *request, &caller);
                   });
}

grpc::Status ExperimentServiceImpl::ListRuns(grpc::ServerContext* context,
                                             const dolsim::v1::ListRunsRequest* request,
                                             dolsim::v1::ListRunsResponse* response) {
  return RespondAs("ListRuns", &auth_, auth::Role::kReader, context, response,
                   [&](const Caller&) { return service::ListRuns(jobs_, *request); });
}

// --- TraceService ---

grpc::Status TraceServiceImpl::GetPlTrace(grpc::ServerContext* context,
                                          const dolsim::v1::GetPlTraceRequest* request,
                                          grpc::ServerWriter<dolsim::v1::PlTraceChunk>* writer) {
  const Clock::time_point start = Clock::now();
  if (absl::StatusOr<Caller> caller = auth_.Authorize(*context, auth::Role::kReader, "GetPlTrace");
      !caller.ok()) {
    LogRequest("GetPlTrace", context->peer(), caller.status(), start);
    return ToGrpcStatus(caller.status());
  }
  absl::StatusOr<std::unique_ptr<PlTraceCursor>> cursor = PlTraceCursor::Open(jobs_, *request);
  if (!cursor.ok()) {
    LogRequest("GetPlTrace", context->peer(), cursor.status(), start);
    return ToGrpcStatus(cursor.status());
  }
  return StreamCursor(
      "GetPlTrace", context, start, **cursor,
      [](PlTraceCursor& c, dolsim::v1::PlTraceChunk* chunk) { return c.Next(chunk); }, writer);
}

grpc::Status TraceServiceImpl::GetRunResult(grpc::ServerContext* context,
                                            const dolsim::v1::GetRunResultRequest* request,
                                            dolsim::v1::RunResult* response) {
  return RespondAs("GetRunResult", &auth_, auth::Role::kReader, context, response,
                   [&](const Caller&) { return service::GetRunResult(jobs_, *request); });
}

grpc::Status TraceServiceImpl::ListRunResults(grpc::ServerContext* context,
                                              const dolsim::v1::ListRunResultsRequest* request,
                                              dolsim::v1::ListRunResultsResponse* response) {
  return RespondAs("ListRunResults", &auth_, auth::Role::kReader, context, response,
                   [&](const Caller&) { return service::ListRunResults(jobs_, *request); });
}

grpc::Status TraceServiceImpl::ListEntropySamples(
    grpc::ServerContext* context, const dolsim::v1::ListEntropySamplesRequest* request,
    dolsim::v1::ListEntropySamplesResponse* response) {
  return RespondAs("ListEntropySamples", &auth_, auth::Role::kReader, context, response,
                   [&](const Caller&) { return service::ListEntropySamples(jobs_, *request); });
}

grpc::Status TraceServiceImpl::GetExperimentSummary(
    grpc::ServerContext* context, const dolsim::v1::GetExperimentSummaryRequest* request,
    dolsim::v1::ExperimentSummary* response) {
  return RespondAs("GetExperimentSummary", &auth_, auth::Role::kReader, context, response,
                   [&](const Caller&) { return service::GetExperimentSummary(jobs_, *request); });
}

grpc::Status TraceServiceImpl::GetPlDistribution(
    grpc::ServerContext* context, const dolsim::v1::GetPlDistributionRequest* request,
    dolsim::v1::PlDistribution* response) {
  return RespondAs("GetPlDistribution", &auth_, auth::Role::kReader, context, response,
                   [&](const Caller&) { return service::GetPlDistribution(jobs_, *request); });
}

grpc::Status TraceServiceImpl::GetEntropyTrace(grpc::ServerContext* context,
                                               const dolsim::v1::GetEntropyTraceRequest* request,
                                               dolsim::v1::EntropyTrace* response) {
  return RespondAs("GetEntropyTrace", &auth_, auth::Role::kReader, context, response,
                   [&](const Caller&) { return service::GetEntropyTrace(jobs_, *request); });
}

grpc::Status TraceServiceImpl::GetTaskSnapshots(grpc::ServerContext* context,
                                                const dolsim::v1::GetTaskSnapshotsRequest* request,
                                                dolsim::v1::TaskSnapshots* response) {
  return RespondAs("GetTaskSnapshots", &auth_, auth::Role::kReader, context, response,
                   [&](const Caller&) { return service::GetTaskSnapshots(jobs_, *request); });
}

grpc::Status TraceServiceImpl::GetTaskDistribution(
    grpc::ServerContext* context, const dolsim::v1::GetTaskDistributionRequest* request,
    dolsim::v1::TaskDistribution* response) {
  return RespondAs("GetTaskDistribution", &auth_, auth::Role::kReader, context, response,
                   [&](const Caller&) { return service::GetTaskDistribution(jobs_, *request); });
}

grpc::Status TraceServiceImpl::ExportTrace(
    grpc::ServerContext* context, const dolsim::v1::ExportTraceRequest* request,
    grpc::ServerWriter<dolsim::v1::ExportTraceChunk>* writer) {
  const Clock::time_point start = Clock::now();
  if (absl::StatusOr<Caller> caller = auth_.Authorize(*context, auth::Role::kReader, "ExportTrace");
      !caller.ok()) {
    LogRequest("ExportTrace", context->peer(), caller.status(), start);
    return ToGrpcStatus(caller.status());
  }
  absl::StatusOr<std::unique_ptr<TraceCsvCursor>> cursor = TraceCsvCursor::Open(jobs_, *request);
  if (!cursor.ok()) {
    LogRequest("ExportTrace", context->peer(), cursor.status(), start);
    return ToGrpcStatus(cursor.status());
  }
  return StreamCursor(
      "ExportTrace", context, start, **cursor,
      [](TraceCsvCursor& c, dolsim::v1::ExportTraceChunk* chunk) -> absl::StatusOr<bool> {
        chunk->Clear();
        std::string csv;
        absl::StatusOr<bool> more = c.Next(&csv);
        if (more.ok() && *more) chunk->set_csv(std::move(csv));
        return more;
      },
      writer);
}

}  // namespace dolsim::service

#include "dolsim/service/grpc_services.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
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

// While an experiment is not finished, a WatchExperiment stream gets an event at least this
// often (the API promises once a second)...
constexpr auto kWatchHeartbeat = std::chrono::milliseconds(500);
// ... and, after a change, not more often than this (changes in between are coalesced).
constexpr auto kWatchMinInterval = std::chrono::milliseconds(100);
// A waiting stream wakes this often to notice a client that went away (the sync API has no
// notification for it); 1 000 open streams make 5 000 cheap wake-ups a second.
constexpr auto kWatchTick = std::chrono::milliseconds(200);
// The streams of one experiment share its event: rebuilt (one database read) when it changed or
// is older than this, so 1 000 watches of one experiment read it at most 10 times a second.
constexpr auto kWatchEventMaxAge = std::chrono::milliseconds(100);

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

// The latest event of one watched experiment, shared by its streams.
struct WatchedExperiment {
  std::atomic<uint64_t> generation{0};  // bumped on every committed change
  std::mutex mu;                        // one rebuild at a time
  std::optional<dolsim::v1::ExperimentEvent> event ABSL_GUARDED_BY(mu);
  uint64_t event_generation ABSL_GUARDED_BY(mu) = 0;
  Clock::time_point built_at ABSL_GUARDED_BY(mu);
  int streams = 0;  // guarded by the hub's mutex
};

// One open WatchExperiment stream: its handler thread waits on cv for a change (dirty), the
// server's shutdown or the next tick.
struct Watch {
  Watch(int64_t id, std::string client_key) : experiment_id(id), client(std::move(client_key)) {}
  const int64_t experiment_id;
  const std::string client;
  std::shared_ptr<WatchedExperiment> shared;  // set by WatchHub::Add
  std::mutex mu;
  std::condition_variable cv;
  bool dirty ABSL_GUARDED_BY(mu) = true;  // something changed since the last event
  bool shutting_down ABSL_GUARDED_BY(mu) = false;
};

}  // namespace

// The open WatchExperiment streams. The JobManager's listener marks the watches of a changed
// experiment dirty and wakes their handlers; Shutdown wakes them all and refuses new ones. The
// handlers build their events themselves, from a reader connection, never on the writer thread.
class WatchHub {
 public:
  WatchHub(JobManager& jobs, const WatchLimits& limits) : jobs_(jobs), limits_(limits) {
    listener_ = jobs_.AddListener([this](int64_t id) { Changed(id); });
  }
  ~WatchHub() {
    Shutdown();
    jobs_.RemoveListener(listener_);
  }

  // Unavailable once shut down; ResourceExhausted over a cap.
  absl::Status Add(const std::shared_ptr<Watch>& w) {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopped_) return absl::UnavailableError("the server is shutting down");
    if (static_cast<int>(watches_.size()) >= limits_.max_streams) {
      return absl::ResourceExhaustedError(absl::StrCat(
          limits_.max_streams, " WatchExperiment streams are open (dolsimd --max-watch-streams)"));
    }
    int& mine = per_client_[w->client];
    if (mine >= limits_.max_streams_per_client) {
      if (mine == 0) per_client_.erase(w->client);
      return absl::ResourceExhaustedError(
          absl::StrCat("this client (", w->client, ") has ", limits_.max_streams_per_client,
                       " WatchExperiment streams open (dolsimd --max-watch-streams-per-client)"));
    }
    ++mine;
    std::shared_ptr<WatchedExperiment>& shared = experiments_[w->experiment_id];
    if (shared == nullptr) shared = std::make_shared<WatchedExperiment>();
    ++shared->streams;
    w->shared = shared;
    watches_.emplace(w.get(), w);
    return absl::OkStatus();
  }
  void Remove(Watch* w) {
    std::lock_guard<std::mutex> lock(mu_);
    if (watches_.erase(w) == 0) return;
    auto c = per_client_.find(w->client);
    if (c != per_client_.end() && --c->second <= 0) per_client_.erase(c);
    auto e = experiments_.find(w->experiment_id);
    if (e != experiments_.end() && --e->second->streams <= 0) experiments_.erase(e);
  }

  // The experiment's event now: the shared one while it is fresh, else rebuilt.
  absl::StatusOr<dolsim::v1::ExperimentEvent> EventFor(const Watch& w) {
    WatchedExperiment& e = *w.shared;
    std::lock_guard<std::mutex> lock(e.mu);
    const uint64_t generation = e.generation.load();
    const Clock::time_point now = Clock::now();
    if (e.event && e.event_generation == generation && now - e.built_at < kWatchEventMaxAge) {
      return *e.event;
    }
    ASSIGN_OR_RETURN(dolsim::v1::ExperimentEvent event, ExperimentEventNow(jobs_, w.experiment_id));
    e.event = event;
    e.event_generation = generation;
    e.built_at = now;
    return event;
  }

  void Shutdown() {
    std::lock_guard<std::mutex> lock(mu_);
    stopped_ = true;
    for (auto& [ptr, w] : watches_) {
      {
        std::lock_guard<std::mutex> wlock(w->mu);
        w->shutting_down = true;
      }
      w->cv.notify_all();
    }
  }

 private:
  void Changed(int64_t experiment_id) {
    std::lock_guard<std::mutex> lock(mu_);
    auto e = experiments_.find(experiment_id);
    if (e == experiments_.end()) return;
    ++e->second->generation;
    for (auto& [ptr, w] : watches_) {
      if (w->experiment_id != experiment_id) continue;
      {
        std::lock_guard<std::mutex> wlock(w->mu);
        w->dirty = true;
      }
      w->cv.notify_all();
    }
  }

  JobManager& jobs_;
  const WatchLimits limits_;
  int listener_ = 0;
  std::mutex mu_;
  std::map<Watch*, std::shared_ptr<Watch>> watches_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, int> per_client_ ABSL_GUARDED_BY(mu_);
  std::map<int64_t, std::shared_ptr<WatchedExperiment>> experiments_ ABSL_GUARDED_BY(mu_);
  bool stopped_ ABSL_GUARDED_BY(mu_) = false;
};

namespace {

// The body of a WatchExperiment stream, on its handler's thread: an event at once, then one after
// a change (not more often than kWatchMinInterval) and at least every kWatchHeartbeat, until the
// event with a terminal state. Client cancellation is noticed within kWatchTick.
absl::Status ServeWatch(WatchHub& hub, Watch& w, const Authenticator& auth,
                        grpc::ServerContext* context,
                        grpc::ServerWriter<dolsim::v1::ExperimentEvent>* writer, int64_t* events) {
  Clock::time_point last_sent{};
  double last_progress = 0;
  uint64_t tokens_seen = auth.generation();
  for (;;) {
    // The token file changed (SIGHUP or a new mtime): a stream whose token was removed, or whose
    // principal lost the reader role, ends before its next message (within kWatchHeartbeat).
    if (const uint64_t g = auth.generation(); g != tokens_seen) {
      tokens_seen = g;
      if (absl::StatusOr<Caller> still = auth.Authorize(*context, auth::Role::kReader, "WatchExperiment");
          !still.ok()) {
        return still.status();
      }
    }
    {
      std::unique_lock<std::mutex> lock(w.mu);
      for (;;) {
        if (w.shutting_down) return absl::UnavailableError("the server is shutting down");
        if (context->IsCancelled()) return absl::CancelledError("the client went away");
        const Clock::time_point now = Clock::now();
        if (*events == 0) break;
        const Clock::time_point due = last_sent + (w.dirty ? kWatchMinInterval : kWatchHeartbeat);
        if (now >= due) break;
        w.cv.wait_until(lock, std::min(due, now + kWatchTick));
      }
      w.dirty = false;
    }
    ASSIGN_OR_RETURN(dolsim::v1::ExperimentEvent event, hub.EventFor(w));
    // Progress never goes back within a stream (in-flight progress is read apart from the
    // counts, so a run finishing in between may be counted twice for a moment).
    dolsim::v1::Experiment* e = event.mutable_experiment();
    e->set_progress(std::max(e->progress(), last_progress));
    last_progress = e->progress();
    const bool terminal = internal::IsTerminal(e->state());
    last_sent = Clock::now();
    ++*events;
    if (!writer->Write(event)) return absl::CancelledError("the client went away");
    if (terminal) return absl::OkStatus();
  }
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
      hub_(std::make_unique<WatchHub>(jobs, limits)) {}

ExperimentServiceImpl::~ExperimentServiceImpl() = default;

void ExperimentServiceImpl::Shutdown() { hub_->Shutdown(); }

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

grpc::Status ExperimentServiceImpl::WatchExperiment(
    grpc::ServerContext* context, const dolsim::v1::WatchExperimentRequest* request,
    grpc::ServerWriter<dolsim::v1::ExperimentEvent>* writer) {
  const Clock::time_point start = Clock::now();
  // Check the id before the stream opens, so that a bad one is an error, not an empty stream.
  absl::StatusOr<Caller> caller =
      auth_.Authorize(*context, auth::Role::kReader, "WatchExperiment");
  absl::Status status = caller.status();
  if (status.ok()) status = internal::RequireId(request->id(), "id");
  if (status.ok()) status = service::ExperimentEventNow(jobs_, request->id()).status();
  if (!status.ok()) {
    LogRequest("WatchExperiment", context->peer(), status, start);
    return ToGrpcStatus(status);
  }
  auto watch = std::make_shared<Watch>(request->id(), caller->client_key);
  int64_t events = 0;
  status = hub_->Add(watch);
  if (status.ok()) {
    status = ServeWatch(*hub_, *watch, auth_, context, writer, &events);
    hub_->Remove(watch.get());
  }
  LogRequest("WatchExperiment", context->peer(), status, start,
             absl::StrCat(" experiment=", request->id(), " messages=", events));
  return ToGrpcStatus(status);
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

#include "server/service/watch_streams.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdlib>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "dolsim/common/status_macros.h"
#include "dolsim/service/experiments.h"
#include "server/service/service_util.h"

namespace dolsim::service {
namespace {

using Clock = std::chrono::steady_clock;

// While an experiment is not finished, a WatchExperiment stream gets an event at least this
// often (the API promises once a second)...
constexpr auto kWatchHeartbeat = std::chrono::milliseconds(500);
// ... and, after a change, not more often than this (changes in between are coalesced).
constexpr auto kWatchMinInterval = std::chrono::milliseconds(100);
// The serving thread looks at its open streams this often for events that are due; with none
// open it sleeps until a call or a shutdown arrives (at most kIdleWait).
constexpr auto kWatchScan = std::chrono::milliseconds(20);
constexpr auto kIdleWait = std::chrono::seconds(1);
// The streams of one experiment share its event: rebuilt (one database read) when it changed or
// is older than this, so 1 000 watches of one experiment read it at most 10 times a second.
constexpr auto kWatchEventMaxAge = std::chrono::milliseconds(100);

// The latest event of one watched experiment, shared by its streams.
struct WatchedExperiment {
  std::atomic<uint64_t> generation{0};  // bumped on every committed change
  std::mutex mu;                        // one rebuild at a time
  std::optional<dolsim::v1::ExperimentEvent> event ABSL_GUARDED_BY(mu);
  uint64_t event_generation ABSL_GUARDED_BY(mu) = 0;
  Clock::time_point built_at ABSL_GUARDED_BY(mu);
  int streams = 0;  // guarded by the hub's mutex
};

// One open stream's registration: the JobManager's listener (on the writer thread) marks it
// dirty; the serving thread reads and clears the mark.
struct Watch {
  Watch(int64_t id, std::string client_key) : experiment_id(id), client(std::move(client_key)) {}
  const int64_t experiment_id;
  const std::string client;
  std::shared_ptr<WatchedExperiment> shared;  // set by WatchHub::Add
  std::mutex mu;
  bool dirty ABSL_GUARDED_BY(mu) = true;  // something changed since the last event
};

std::chrono::system_clock::time_point Deadline(Clock::duration wait) {
  return std::chrono::system_clock::now() + wait;
}

}  // namespace

// The open streams' registrations: the caps, the per-experiment shared event, and the
// JobManager's listener that marks the watches of a changed experiment dirty. Events are built
// from a reader connection, never on the writer thread.
class WatchHub {
 public:
  WatchHub(JobManager& jobs, const WatchLimits& limits) : jobs_(jobs), limits_(limits) {
    listener_ = jobs_.AddListener([this](int64_t id) { Changed(id); });
  }
  ~WatchHub() { jobs_.RemoveListener(listener_); }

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

  // New streams are refused from here on.
  void Stop() {
    std::lock_guard<std::mutex> lock(mu_);
    stopped_ = true;
  }

 private:
  void Changed(int64_t experiment_id) {
    std::lock_guard<std::mutex> lock(mu_);
    auto e = experiments_.find(experiment_id);
    if (e == experiments_.end()) return;
    ++e->second->generation;
    for (auto& [ptr, w] : watches_) {
      if (w->experiment_id != experiment_id) continue;
      std::lock_guard<std::mutex> wlock(w->mu);
      w->dirty = true;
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

// One WatchExperiment call, from its request to its last completion. It is deleted once the
// call is done (the done tag came) and no write or finish of it is in flight.
struct WatchStreams::Call {
  Call() : writer(&ctx) {}
  grpc::ServerContext ctx;
  dolsim::v1::WatchExperimentRequest request;
  grpc::ServerAsyncWriter<dolsim::v1::ExperimentEvent> writer;
  Tag tags[4] = {{this, Op::kRequest}, {this, Op::kWrite}, {this, Op::kFinish}, {this, Op::kDone}};
  Clock::time_point start;
  std::shared_ptr<Watch> watch;  // registered with the hub while set
  bool started = false;  // matched to a client's call
  bool writing = false, finishing = false, finished = false, done = false, logged = false;
  std::optional<absl::Status> finish_after_write;
  absl::Status status;  // how the stream ended, for the log
  int64_t events = 0;
  Clock::time_point last_sent{};
  double last_progress = 0;
  uint64_t tokens_seen = 0;
  dolsim::v1::ExperimentEvent out;  // alive until its write completes
};

WatchStreams::WatchStreams(ExperimentServiceImpl& service, JobManager& jobs,
                           const WatchLimits& limits, const Authenticator& auth)
    : service_(service), jobs_(jobs), auth_(auth),
      hub_(std::make_unique<WatchHub>(jobs, limits)) {}

WatchStreams::~WatchStreams() { Stop(); }

void WatchStreams::AddQueue(grpc::ServerBuilder& builder) { cq_ = builder.AddCompletionQueue(); }

void WatchStreams::Start() {
  if (cq_ == nullptr) {
    spdlog::critical("event=watch_streams_not_registered note=\"ExperimentServiceImpl::RegisterWith "
                     "must be used instead of ServerBuilder::RegisterService\"");
    std::abort();
  }
  started_ = true;
  thread_ = std::thread([this] {
    RequestNext();
    Run();
  });
}

void WatchStreams::Shutdown() {
  hub_->Stop();
  shutdown_requested_ = true;
  if (started_ && !wake_set_.exchange(true)) wake_.Set(cq_.get(), Deadline({}), &wake_tag_);
}

void WatchStreams::Stop() {
  if (stopped_) return;
  stopped_ = true;
  Shutdown();
  if (cq_ != nullptr) cq_->Shutdown();
  if (thread_.joinable()) thread_.join();
  // Without a started thread the queue still has to be drained before it is destroyed.
  if (!started_ && cq_ != nullptr) {
    void* tag;
    bool ok;
    while (cq_->Next(&tag, &ok)) {
    }
  }
  for (Call* c : calls_) delete c;
  calls_.clear();
}

void WatchStreams::Run() {
  for (;;) {
    void* raw;
    bool ok = false;
    const auto wait = active_.empty() ? Clock::duration(kIdleWait) : Clock::duration(kWatchScan);
    const grpc::CompletionQueue::NextStatus next = cq_->AsyncNext(&raw, &ok, Deadline(wait));
    if (next == grpc::CompletionQueue::SHUTDOWN) return;
    if (next == grpc::CompletionQueue::GOT_EVENT) Dispatch(*static_cast<Tag*>(raw), ok);
    if (shutdown_requested_ && !shutting_down_) BeginShutdown();
    if (!shutting_down_ && Clock::now() >= next_scan_) SendDueEvents();
  }
}

void WatchStreams::Dispatch(const Tag& tag, bool ok) {
  switch (tag.op) {
    case Op::kRequest: OnRequest(tag.call, ok); break;
    case Op::kWrite: OnWrite(tag.call, ok); break;
    case Op::kFinish: OnFinish(tag.call); break;
    case Op::kDone: OnDone(tag.call); break;
    case Op::kWake: break;  // Shutdown's alarm: Run looks at the flag
  }
}

void WatchStreams::RequestNext() {
  if (shutting_down_) return;
  Call* c = new Call;
  calls_.insert(c);
  c->ctx.AsyncNotifyWhenDone(&c->tags[static_cast<int>(Op::kDone)]);
  service_.RequestWatchExperiment(&c->ctx, &c->request, &c->writer, cq_.get(), cq_.get(),
                                  &c->tags[static_cast<int>(Op::kRequest)]);
}

void WatchStreams::OnRequest(Call* c, bool ok) {
  if (!ok) {  // the server is shutting down: no call was matched, no done tag will come
    calls_.erase(c);
    delete c;
    return;
  }
  c->started = true;
  c->start = Clock::now();
  RequestNext();
  // Check the id before the stream opens, so that a bad one is an error, not an empty stream.
  absl::StatusOr<Caller> caller = auth_.Authorize(c->ctx, auth::Role::kReader, "WatchExperiment");
  absl::Status status = caller.status();
  if (status.ok() && shutting_down_) status = absl::UnavailableError("the server is shutting down");
  if (status.ok()) status = internal::RequireId(c->request.id(), "id");
  if (status.ok()) status = ExperimentEventNow(jobs_, c->request.id()).status();
  if (status.ok()) {
    auto watch = std::make_shared<Watch>(c->request.id(), caller->client_key);
    status = hub_->Add(watch);
    if (status.ok()) c->watch = std::move(watch);
  }
  if (!status.ok()) {
    FinishWith(c, status);
    return;
  }
  c->tokens_seen = auth_.generation();
  active_.insert(c);
  ++open_;
  SendIfDue(c, Clock::now());  // the first event at once
}

void WatchStreams::SendDueEvents() {
  const Clock::time_point now = Clock::now();
  next_scan_ = now + kWatchScan;
  // SendIfDue may end a stream (and so leave active_): iterate over a copy.
  const std::vector<Call*> open(active_.begin(), active_.end());
  for (Call* c : open) {
    if (!c->writing && !c->finishing && !c->done) SendIfDue(c, now);
  }
}

void WatchStreams::SendIfDue(Call* c, Clock::time_point now) {
  // The token file changed (SIGHUP or a new mtime): a stream whose token was removed, or whose
  // principal lost the reader role, ends before its next message (within kWatchHeartbeat).
  if (const uint64_t g = auth_.generation(); g != c->tokens_seen) {
    c->tokens_seen = g;
    if (absl::StatusOr<Caller> still =
            auth_.Authorize(c->ctx, auth::Role::kReader, "WatchExperiment");
        !still.ok()) {
      FinishWith(c, still.status());
      return;
    }
  }
  {
    Watch& w = *c->watch;
    std::lock_guard<std::mutex> lock(w.mu);
    if (c->events > 0) {
      const Clock::time_point due = c->last_sent + (w.dirty ? kWatchMinInterval : kWatchHeartbeat);
      if (now < due) return;
    }
    w.dirty = false;
  }
  absl::StatusOr<dolsim::v1::ExperimentEvent> event = hub_->EventFor(*c->watch);
  if (!event.ok()) {
    FinishWith(c, event.status());
    return;
  }
  c->out = *std::move(event);
  // Progress never goes back within a stream (in-flight progress is read apart from the counts,
  // so a run finishing in between may be counted twice for a moment).
  dolsim::v1::Experiment* e = c->out.mutable_experiment();
  e->set_progress(std::max(e->progress(), c->last_progress));
  c->last_progress = e->progress();
  c->last_sent = Clock::now();
  ++c->events;
  if (internal::IsTerminal(e->state())) {
    Detach(c);
    c->status = absl::OkStatus();
    c->finishing = true;
    c->writer.WriteAndFinish(c->out, grpc::WriteOptions(), grpc::Status::OK,
                             &c->tags[static_cast<int>(Op::kFinish)]);
    return;
  }
  c->writing = true;
  c->writer.Write(c->out, &c->tags[static_cast<int>(Op::kWrite)]);
}

void WatchStreams::OnWrite(Call* c, bool ok) {
  c->writing = false;
  if (!ok) {
    FinishWith(c, absl::CancelledError("the client went away"));
    return;
  }
  if (c->finish_after_write) {
    FinishWith(c, *c->finish_after_write);
    return;
  }
  if (c->done) {  // the client cancelled while the write was in flight
    Detach(c);
    c->status = absl::CancelledError("the client went away");
    Log(c);
    MaybeDelete(c);
    return;
  }
  if (shutting_down_) FinishWith(c, absl::UnavailableError("the server is shutting down"));
}

void WatchStreams::FinishWith(Call* c, absl::Status status) {
  Detach(c);
  if (c->finishing || c->finished) return;
  if (c->writing) {  // one write at a time: finish once this one completed
    c->finish_after_write = std::move(status);
    return;
  }
  c->status = std::move(status);
  if (c->done) {  // the call is over already: nothing can be sent
    Log(c);
    MaybeDelete(c);
    return;
  }
  c->finishing = true;
  c->writer.Finish(ToGrpcStatus(c->status), &c->tags[static_cast<int>(Op::kFinish)]);
}

void WatchStreams::OnFinish(Call* c) {
  c->finishing = false;
  c->finished = true;
  Log(c);
  MaybeDelete(c);
}

void WatchStreams::OnDone(Call* c) {
  c->done = true;
  if (c->writing || c->finishing) return;  // their completions come next
  if (!c->finished) {
    Detach(c);
    c->status = absl::CancelledError("the client went away");
    Log(c);
  }
  MaybeDelete(c);
}

void WatchStreams::BeginShutdown() {
  shutting_down_ = true;
  const std::vector<Call*> open(active_.begin(), active_.end());
  for (Call* c : open) FinishWith(c, absl::UnavailableError("the server is shutting down"));
}

void WatchStreams::Detach(Call* c) {
  if (c->watch == nullptr) return;
  hub_->Remove(c->watch.get());
  c->watch.reset();
  active_.erase(c);
  --open_;
}

void WatchStreams::Log(Call* c) {
  if (c->logged) return;
  c->logged = true;
  LogRequest("WatchExperiment", c->ctx.peer(), c->status, c->start,
             absl::StrCat(" experiment=", c->request.id(), " messages=", c->events));
}

void WatchStreams::MaybeDelete(Call* c) {
  if (!c->done || c->writing || c->finishing) return;
  calls_.erase(c);
  delete c;
}

}  // namespace dolsim::service

#include "dolsim/workers/worker_service.h"

#include <arpa/inet.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "dolsim/service/auth.h"
#include "dolsim/service/grpc_services.h"
#include "dolsim/workers/wire.h"

namespace dolsim::workers {
namespace {

using Clock = std::chrono::steady_clock;
constexpr int kMaxHeartbeatLeases = 4096;
constexpr size_t kMaxIdentityBytes = 256;
// When nothing is queued: ask again after this long (workers add jitter).
constexpr double kRetryAfterS = 1.0;

absl::Status CheckIdentity(const dolsim::v1::WorkerIdentity& w) {
  for (auto [field, value] : {std::pair<const char*, const std::string*>{"hostname", &w.hostname()},
                              {"slurm_job_id", &w.slurm_job_id()},
                              {"slurm_array_job_id", &w.slurm_array_job_id()},
                              {"slurm_array_task_id", &w.slurm_array_task_id()}}) {
    if (value->size() > kMaxIdentityBytes) {
      return absl::InvalidArgumentError(absl::StrCat("worker.", field, ": ", value->size(),
                                                     " bytes; at most ", kMaxIdentityBytes));
    }
  }
  if (w.pid() < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("worker.pid: ", w.pid(), " is out of range; allowed >= 0"));
  }
  return absl::OkStatus();
}

}  // namespace

bool IsLoopbackPeer(const std::string& peer) {
  if (peer.empty() || peer == "unknown" || peer.rfind("inproc", 0) == 0 ||
      peer.rfind("unix:", 0) == 0 || peer.rfind("unix-abstract:", 0) == 0) {
    return true;
  }
  std::string host;
  if (peer.rfind("ipv4:", 0) == 0) {
    host = peer.substr(5);
    host = host.substr(0, host.rfind(':'));
    in_addr v4{};
    return inet_pton(AF_INET, host.c_str(), &v4) == 1 && (ntohl(v4.s_addr) >> 24) == 127;
  }
  if (peer.rfind("ipv6:", 0) == 0) {
    host = peer.substr(5);
    if (!host.empty() && host.front() == '[') {
      const size_t close = host.find(']');
      if (close == std::string::npos) return false;
      host = host.substr(1, close - 1);
    }
    // gRPC writes zone ids as %25; none is loopback.
    in6_addr v6{};
    if (inet_pton(AF_INET6, host.c_str(), &v6) != 1) return false;
    if (IN6_IS_ADDR_LOOPBACK(&v6)) return true;
    return IN6_IS_ADDR_V4MAPPED(&v6) && v6.s6_addr[12] == 127;
  }
  return false;
}

WorkerAuth WorkerAuth::Tokens(std::shared_ptr<const service::Authenticator> tokens) {
  WorkerAuth a;
  a.mode_ = Mode::kTokens;
  a.tokens_ = std::move(tokens);
  return a;
}
WorkerAuth WorkerAuth::LoopbackOnly() {
  WorkerAuth a;
  a.mode_ = Mode::kLoopback;
  return a;
}
WorkerAuth WorkerAuth::Closed() { return WorkerAuth(); }

const char* WorkerAuth::mode() const {
  switch (mode_) {
    case Mode::kTokens: return "tokens";
    case Mode::kLoopback: return "loopback";
    case Mode::kClosed: return "closed";
  }
  return "closed";
}

absl::Status WorkerAuth::Check(const grpc::ServerContextBase& context) const {
  switch (mode_) {
    case Mode::kTokens:
      // The same parsing, messages and failure limit as the other services' tokens.
      return tokens_->Authorize(context, auth::Role::kReader, "WorkerService").status();
    case Mode::kLoopback:
      if (IsLoopbackPeer(context.peer())) return absl::OkStatus();
      return absl::UnauthenticatedError(absl::StrCat(
          "WorkerService: peer ", context.peer(), " is not local, and dolsimd has no "
          "--worker-token-file: start dolsimd with --worker-token-file FILE and the worker with "
          "--token-file"));
    case Mode::kClosed:
      return absl::UnauthenticatedError(
          "WorkerService is closed: dolsimd runs with --auth-tokens but without "
          "--worker-token-file; start it with --worker-token-file FILE");
  }
  return absl::UnauthenticatedError("WorkerService is closed");
}

WorkerServiceImpl::WorkerServiceImpl(service::JobManager& jobs, WorkerAuth auth,
                                     WorkerServiceOptions options)
    : jobs_(jobs), auth_(std::move(auth)), options_(options) {}

absl::Status WorkerServiceImpl::Enter() {
  if (active_.fetch_add(1) >= options_.max_active_calls) {
    active_.fetch_sub(1);
    return absl::UnavailableError(absl::StrCat(
        "the coordinator is busy: ", options_.max_active_calls,
        " WorkerService calls are in progress; retry with backoff"));
  }
  return absl::OkStatus();
}

grpc::ServerUnaryReactor* WorkerServiceImpl::Lease(grpc::CallbackServerContext* context,
                                                   const dolsim::v1::LeaseRequest* request,
                                                   dolsim::v1::LeaseResponse* response) {
  const auto start = Clock::now();
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  absl::Status status = auth_.Check(*context);
  if (status.ok()) status = CheckIdentity(request->worker());
  if (status.ok()) status = Enter();
  if (!status.ok()) {
    service::LogRequest("Lease", context->peer(), status, start, " runs=0");
    reactor->Finish(service::ToGrpcStatus(status));
    return reactor;
  }
  storage::Placement worker;
  worker.host = request->worker().hostname();
  worker.pid = request->worker().pid();
  worker.slurm_job_id = request->worker().slurm_job_id();
  worker.slurm_array_job_id = request->worker().slurm_array_job_id();
  worker.slurm_array_task_id = request->worker().slurm_array_task_id();
  // Answered on the writer thread after its commit (or here, refused at once).
  jobs_.LeaseAsync(
      worker, request->max_runs(),
      [this, context, response, reactor,
       start](absl::StatusOr<std::vector<service::LeaseGrant>> grants) {
        absl::Status granted = grants.status();
        if (grants.ok()) {
          response->set_lease_seconds(jobs_.options().lease_seconds);
          response->set_retry_after_s(grants->empty() ? kRetryAfterS : 0);
          for (service::LeaseGrant& g : *grants) {
            dolsim::v1::LeasedRun& run = *response->add_runs();
            FillLeasedRun(g.run, &run);
            run.set_lease_id(std::move(g.lease_id));
            run.set_spec_json(std::move(g.spec_json));
            run.set_expires_at_ms(g.expires_at_ms);
          }
        }
        if (!granted.ok() || response->runs_size() > 0) {
          service::LogRequest("Lease", context->peer(), granted, start,
                              absl::StrCat(" runs=", response->runs_size()));
        }
        Leave();
        reactor->Finish(service::ToGrpcStatus(granted));
      });
  return reactor;
}

// Heartbeat writes nothing (JobManager's flight table under its mutex): answered at once.
grpc::ServerUnaryReactor* WorkerServiceImpl::Heartbeat(
    grpc::CallbackServerContext* context, const dolsim::v1::HeartbeatRequest* request,
    dolsim::v1::HeartbeatResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  absl::Status status = auth_.Check(*context);
  if (status.ok() && request->leases_size() > kMaxHeartbeatLeases) {
    status = absl::InvalidArgumentError(absl::StrCat("leases: ", request->leases_size(),
                                                     " elements; at most ",
                                                     kMaxHeartbeatLeases, " are allowed"));
  }
  if (status.ok()) {
    std::vector<std::pair<std::string, double>> leases;
    leases.reserve(static_cast<size_t>(request->leases_size()));
    for (const dolsim::v1::LeaseProgress& l : request->leases()) {
      leases.emplace_back(l.lease_id(), l.simulated_s());
    }
    const service::HeartbeatAnswer answer = jobs_.Heartbeat(leases);
    response->set_expires_at_ms(answer.expires_at_ms);
    for (const auto& [lease_id, reason] : answer.cancel) {
      dolsim::v1::LeaseCancel& c = *response->add_cancel();
      c.set_lease_id(lease_id);
      c.set_reason(reason == service::LeaseCancelReason::kExperimentCancelled
                       ? dolsim::v1::EXPERIMENT_CANCELLED
                       : dolsim::v1::LEASE_LOST);
    }
  }
  if (!status.ok() || response->cancel_size() > 0) {
    service::LogRequest("Heartbeat", context->peer(), status, Clock::now(),
                        absl::StrCat(" leases=", request->leases_size(),
                                     " cancel=", response->cancel_size()));
  }
  reactor->Finish(service::ToGrpcStatus(status));
  return reactor;
}

// A Complete stream: chunks read one at a time into the assembler, then the run handed to the
// writer; the answer is sent from the writer's callback. Deletes itself when gRPC is done.
class WorkerServiceImpl::CompleteReactor final
    : public grpc::ServerReadReactor<dolsim::v1::CompleteChunk> {
 public:
  CompleteReactor(WorkerServiceImpl& service, grpc::CallbackServerContext* context,
                  dolsim::v1::CompleteResponse* response)
      : service_(service), context_(context), response_(response), start_(Clock::now()) {
    absl::Status status = service_.auth_.Check(*context_);
    if (status.ok()) status = service_.Enter();
    if (!status.ok()) {
      End(status, /*entered=*/false);
      return;
    }
    StartRead(&chunk_);
  }

  void OnReadDone(bool ok) override {
    if (ok) {
      ++chunks_;
      if (absl::Status status = assembler_.Add(chunk_); !status.ok()) {
        End(status);
        return;
      }
      StartRead(&chunk_);
      return;
    }
    // The end of the stream (or the call was cancelled: the counts then do not match).
    absl::StatusOr<runner::ExecutedRun> run = assembler_.Finish();
    if (!run.ok()) {
      End(run.status());
      return;
    }
    service_.jobs_.CompleteAsync(assembler_.lease_id(), *std::move(run),
                                 [this](absl::StatusOr<service::CompleteAnswer> answer) {
                                   if (answer.ok()) {
                                     response_->set_run_id(answer->run_id);
                                     response_->set_duplicate(answer->duplicate);
                                   }
                                   End(answer.status());
                                 });
  }

  void OnDone() override { delete this; }

 private:
  void End(const absl::Status& status, bool entered = true) {
    service::LogRequest("Complete", context_->peer(), status, start_,
                        absl::StrCat(" lease=", assembler_.lease_id(), " chunks=", chunks_,
                                     response_->duplicate() ? " duplicate=true" : ""));
    if (entered) service_.Leave();
    Finish(service::ToGrpcStatus(status));
  }

  WorkerServiceImpl& service_;
  grpc::CallbackServerContext* const context_;
  dolsim::v1::CompleteResponse* const response_;
  const Clock::time_point start_;
  CompleteAssembler assembler_;
  dolsim::v1::CompleteChunk chunk_;
  int64_t chunks_ = 0;
};

grpc::ServerReadReactor<dolsim::v1::CompleteChunk>* WorkerServiceImpl::Complete(
    grpc::CallbackServerContext* context, dolsim::v1::CompleteResponse* response) {
  return new CompleteReactor(*this, context, response);
}

grpc::ServerUnaryReactor* WorkerServiceImpl::Fail(grpc::CallbackServerContext* context,
                                                  const dolsim::v1::FailRequest* request,
                                                  dolsim::v1::FailResponse* /*response*/) {
  const auto start = Clock::now();
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  absl::Status status = auth_.Check(*context);
  if (status.ok() && request->lease_id().empty()) {
    status = absl::InvalidArgumentError("lease_id: empty");
  }
  if (status.ok()) status = Enter();
  const std::string extra =
      absl::StrCat(" lease=", request->lease_id(), request->requeue() ? " requeue=true" : "");
  if (!status.ok()) {
    service::LogRequest("Fail", context->peer(), status, start, extra);
    reactor->Finish(service::ToGrpcStatus(status));
    return reactor;
  }
  jobs_.FailAsync(request->lease_id(), request->reason(), request->requeue(),
                  [this, context, reactor, start, extra](absl::Status failed) {
                    service::LogRequest("Fail", context->peer(), failed, start, extra);
                    Leave();
                    reactor->Finish(service::ToGrpcStatus(failed));
                  });
  return reactor;
}

}  // namespace dolsim::workers

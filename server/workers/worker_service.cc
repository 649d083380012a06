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

absl::Status WorkerAuth::Check(const grpc::ServerContext& context) const {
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

WorkerServiceImpl::WorkerServiceImpl(service::JobManager& jobs, WorkerAuth auth)
    : jobs_(jobs), auth_(std::move(auth)) {}

grpc::Status WorkerServiceImpl::Lease(grpc::ServerContext* context,
                                      const dolsim::v1::LeaseRequest* request,
                                      dolsim::v1::LeaseResponse* response) {
  const auto start = Clock::now();
  absl::Status status = auth_.Check(*context);
  if (status.ok()) status = CheckIdentity(request->worker());
  if (status.ok()) {
    storage::Placement worker;
    worker.host = request->worker().hostname();
    worker.pid = request->worker().pid();
    worker.slurm_job_id = request->worker().slurm_job_id();
    worker.slurm_array_job_id = request->worker().slurm_array_job_id();
    worker.slurm_array_task_id = request->worker().slurm_array_task_id();
    absl::StatusOr<std::vector<service::LeaseGrant>> grants =
        jobs_.Lease(worker, request->max_runs());
    if (grants.ok()) {
      response->set_lease_seconds(jobs_.options().lease_seconds);
      response->set_retry_after_s(grants->empty() ? kRetryAfterS : 0);
      for (const service::LeaseGrant& g : *grants) {
        dolsim::v1::LeasedRun& run = *response->add_runs();
        FillLeasedRun(g.run, &run);
        run.set_lease_id(g.lease_id);
        run.set_spec_json(g.spec_json);
        run.set_expires_at_ms(g.expires_at_ms);
      }
    } else {
      status = grants.status();
    }
  }
  if (!status.ok() || response->runs_size() > 0) {
    service::LogRequest("Lease", context->peer(), status, start,
                        absl::StrCat(" runs=", response->runs_size()));
  }
  return service::ToGrpcStatus(status);
}

grpc::Status WorkerServiceImpl::Heartbeat(grpc::ServerContext* context,
                                          const dolsim::v1::HeartbeatRequest* request,
                                          dolsim::v1::HeartbeatResponse* response) {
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
  return service::ToGrpcStatus(status);
}

grpc::Status WorkerServiceImpl::Complete(grpc::ServerContext* context,
                                         grpc::ServerReader<dolsim::v1::CompleteChunk>* reader,
                                         dolsim::v1::CompleteResponse* response) {
  const auto start = Clock::now();
  absl::Status status = auth_.Check(*context);
  CompleteAssembler assembler;
  int64_t chunks = 0;
  if (status.ok()) {
    dolsim::v1::CompleteChunk chunk;
    while (reader->Read(&chunk)) {
      ++chunks;
      status = assembler.Add(chunk);
      if (!status.ok()) break;
    }
  }
  if (status.ok()) {
    absl::StatusOr<runner::ExecutedRun> run = assembler.Finish();
    if (run.ok()) {
      absl::StatusOr<service::CompleteAnswer> answer =
          jobs_.Complete(assembler.lease_id(), *std::move(run));
      if (answer.ok()) {
        response->set_run_id(answer->run_id);
        response->set_duplicate(answer->duplicate);
      } else {
        status = answer.status();
      }
    } else {
      status = run.status();
    }
  }
  service::LogRequest("Complete", context->peer(), status, start,
                      absl::StrCat(" lease=", assembler.lease_id(), " chunks=", chunks,
                                   response->duplicate() ? " duplicate=true" : ""));
  return service::ToGrpcStatus(status);
}

grpc::Status WorkerServiceImpl::Fail(grpc::ServerContext* context,
                                     const dolsim::v1::FailRequest* request,
                                     dolsim::v1::FailResponse* /*response*/) {
  const auto start = Clock::now();
  absl::Status status = auth_.Check(*context);
  if (status.ok() && request->lease_id().empty()) {
    status = absl::InvalidArgumentError("lease_id: empty");
  }
  if (status.ok()) status = jobs_.Fail(request->lease_id(), request->reason(), request->requeue());
  service::LogRequest("Fail", context->peer(), status, start,
                      absl::StrCat(" lease=", request->lease_id(),
                                   request->requeue() ? " requeue=true" : ""));
  return service::ToGrpcStatus(status);
}

}  // namespace dolsim::workers

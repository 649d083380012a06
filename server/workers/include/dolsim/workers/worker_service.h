// dolsim.v1.WorkerService (proto/dolsim/v1/worker.proto) over JobManager's lease API (issue 12;
// docs/workers.md): Lease, Heartbeat, Complete (client streaming, reassembled by
// CompleteAssembler) and Fail. Every call is authorized first (WorkerAuth) and logged like the
// other services (event=request method=... status=... duration_ms=...).
//
// The service uses gRPC's callback API: a Lease, Complete or Fail waiting for the writer holds
// no thread (JobManager::LeaseAsync and the others answer from the writer after its commit), so
// 1 000 workers calling at once cost 1 000 pending calls, not 1 000 threads created and ended.
// Calls in progress are bounded (WorkerServiceOptions::max_active_calls): beyond, UNAVAILABLE,
// which workers retry with backoff.
#pragma once

#include <atomic>
#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>

#include "absl/status/status.h"
#include "dolsim/service/auth.h"
#include "dolsim/service/job_manager.h"
#include "dolsim/v1/worker.grpc.pb.h"

namespace dolsim::workers {

// Who may call WorkerService.
//   tokens (dolsimd --worker-token-file): `authorization: Bearer <token>` with a token of the
//     file (an Authenticator of its own: the --auth-tokens format and parser, reloaded when the
//     file changes, failures limited per peer like --auth-tokens'; the role column is ignored),
//     else UNAUTHENTICATED;
//   loopback only (no token file, dolsimd in open mode): callers from 127.0.0.0/8, ::1, a Unix
//     socket or in-process; any other peer UNAUTHENTICATED;
//   closed (no token file but --auth-tokens): every call UNAUTHENTICATED.
class WorkerAuth {
 public:
  static WorkerAuth Tokens(std::shared_ptr<const service::Authenticator> tokens);
  static WorkerAuth LoopbackOnly();
  static WorkerAuth Closed();
  // OK, or UNAUTHENTICATED saying why.
  absl::Status Check(const grpc::ServerContextBase& context) const;
  const char* mode() const;

 private:
  enum class Mode { kTokens, kLoopback, kClosed };
  Mode mode_ = Mode::kClosed;
  std::shared_ptr<const service::Authenticator> tokens_;
};

// Whether a gRPC peer string ("ipv4:127.0.0.1:5000", "ipv6:[::1]:5000", "unix:...") is local.
bool IsLoopbackPeer(const std::string& peer);

struct WorkerServiceOptions {
  // WorkerService calls in progress at once (reading a Complete stream, or waiting for the
  // writer); a call beyond is UNAVAILABLE ("busy", retried by workers). Default: 4096.
  int max_active_calls = 4096;
};

class WorkerServiceImpl final : public dolsim::v1::WorkerService::CallbackService {
 public:
  WorkerServiceImpl(service::JobManager& jobs, WorkerAuth auth, WorkerServiceOptions options = {});

  grpc::ServerUnaryReactor* Lease(grpc::CallbackServerContext* context,
                                  const dolsim::v1::LeaseRequest* request,
                                  dolsim::v1::LeaseResponse* response) override;
  grpc::ServerUnaryReactor* Heartbeat(grpc::CallbackServerContext* context,
                                      const dolsim::v1::HeartbeatRequest* request,
                                      dolsim::v1::HeartbeatResponse* response) override;
  grpc::ServerReadReactor<dolsim::v1::CompleteChunk>* Complete(
      grpc::CallbackServerContext* context, dolsim::v1::CompleteResponse* response) override;
  grpc::ServerUnaryReactor* Fail(grpc::CallbackServerContext* context,
                                 const dolsim::v1::FailRequest* request,
                                 dolsim::v1::FailResponse* response) override;

  // Calls in progress now (tests).
  int active_calls() const { return active_.load(); }

 private:
  class CompleteReactor;
  // Counts a call in; UNAVAILABLE when max_active_calls are in progress already.
  absl::Status Enter();
  void Leave() { active_.fetch_sub(1); }

  service::JobManager& jobs_;
  const WorkerAuth auth_;
  const WorkerServiceOptions options_;
  std::atomic<int> active_{0};
};

}  // namespace dolsim::workers

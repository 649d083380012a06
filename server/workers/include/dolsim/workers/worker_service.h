// dolsim.v1.WorkerService (proto/dolsim/v1/worker.proto) over JobManager's lease API (issue 12;
// docs/workers.md): Lease, Heartbeat, Complete (client streaming, reassembled by
// CompleteAssembler) and Fail. Every call is authorized first (WorkerAuth) and logged like the
// other services (event=request method=... status=... duration_ms=...).
#pragma once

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
  absl::Status Check(const grpc::ServerContext& context) const;
  const char* mode() const;

 private:
  enum class Mode { kTokens, kLoopback, kClosed };
  Mode mode_ = Mode::kClosed;
  std::shared_ptr<const service::Authenticator> tokens_;
};

// Whether a gRPC peer string ("ipv4:127.0.0.1:5000", "ipv6:[::1]:5000", "unix:...") is local.
bool IsLoopbackPeer(const std::string& peer);

class WorkerServiceImpl final : public dolsim::v1::WorkerService::Service {
 public:
  WorkerServiceImpl(service::JobManager& jobs, WorkerAuth auth);

  grpc::Status Lease(grpc::ServerContext* context, const dolsim::v1::LeaseRequest* request,
                     dolsim::v1::LeaseResponse* response) override;
  grpc::Status Heartbeat(grpc::ServerContext* context,
                         const dolsim::v1::HeartbeatRequest* request,
                         dolsim::v1::HeartbeatResponse* response) override;
  grpc::Status Complete(grpc::ServerContext* context,
                        grpc::ServerReader<dolsim::v1::CompleteChunk>* reader,
                        dolsim::v1::CompleteResponse* response) override;
  grpc::Status Fail(grpc::ServerContext* context, const dolsim::v1::FailRequest* request,
                    dolsim::v1::FailResponse* response) override;

 private:
  service::JobManager& jobs_;
  const WorkerAuth auth_;
};

}  // namespace dolsim::workers

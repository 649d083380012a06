// dolsim cancel ID [--server ADDR]: cancels an experiment's queued and running runs.
// An experiment that had already ended (SUCCEEDED, FAILED, CANCELLED) is left as it is; the
// command says so on stderr, with its state, and exits 0: cancel is idempotent, and afterwards
// nothing of the experiment runs, which is what it asks for (README, exit codes).
#include <cstdio>
#include <memory>
#include <string>

#include "commands.h"
#include "dolsim/v1/service.grpc.pb.h"
#include "experiment_format.h"
#include "rpc.h"

namespace dolsim::cli {
namespace {

struct CancelOptions {
  int64_t id = 0;
  std::string server;
};

bool Ended(dolsim::v1::JobState s) {
  return s == dolsim::v1::SUCCEEDED || s == dolsim::v1::FAILED || s == dolsim::v1::CANCELLED;
}

int AlreadyEnded(const dolsim::v1::Experiment& e) {
  std::printf("%s\n", ExperimentLine(e).c_str());
  std::fprintf(stderr, "dolsim cancel: experiment %lld had already ended (%s); nothing cancelled\n",
               static_cast<long long>(e.id()), dolsim::v1::JobState_Name(e.state()).c_str());
  return kExitOk;
}

int RunCancel(const CancelOptions& o) {
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto stub = dolsim::v1::ExperimentService::NewStub(channel);
  dolsim::v1::Experiment before;
  {
    dolsim::v1::GetExperimentRequest request;
    request.set_id(o.id);
    const std::unique_ptr<grpc::ClientContext> ctx = NewContext();
    const grpc::Status status = stub->GetExperiment(ctx.get(), request, &before);
    if (!status.ok()) return ReportRpcError("cancel", o.server, status, *channel);
  }
  if (Ended(before.state())) return AlreadyEnded(before);
  dolsim::v1::CancelExperimentRequest request;
  request.set_id(o.id);
  dolsim::v1::Experiment experiment;
  const std::unique_ptr<grpc::ClientContext> ctx = NewContext();
  const grpc::Status status = stub->CancelExperiment(ctx.get(), request, &experiment);
  if (!status.ok()) return ReportRpcError("cancel", o.server, status, *channel);
  // It may have ended between the two calls.
  if (experiment.state() != dolsim::v1::CANCELLED) return AlreadyEnded(experiment);
  std::printf("%s\n", ExperimentLine(experiment).c_str());
  return kExitOk;
}

}  // namespace

Command AddCancelCommand(CLI::App& app) {
  auto o = std::make_shared<CancelOptions>();
  CLI::App* sub = app.add_subcommand("cancel", "Cancel an experiment");
  AddIdArgument(sub, "id", "experiment id", &o->id);
  AddServerOption(sub, &o->server);
  return {sub, [o] { return RunCancel(*o); }};
}

}  // namespace dolsim::cli

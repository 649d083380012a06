// dolsim status ID [--server ADDR]: an experiment's state and run counts.
#include <memory>
#include <string>

#include "commands.h"
#include "dolsim/v1/service.grpc.pb.h"
#include "experiment_format.h"
#include "rpc.h"

namespace dolsim::cli {
namespace {

struct StatusOptions {
  int64_t id = 0;
  std::string server;
};

int RunStatus(const StatusOptions& o) {
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto stub = dolsim::v1::ExperimentService::NewStub(channel);
  dolsim::v1::GetExperimentRequest request;
  request.set_id(o.id);
  dolsim::v1::Experiment experiment;
  const std::unique_ptr<grpc::ClientContext> ctx = NewContext();
  const grpc::Status status = stub->GetExperiment(ctx.get(), request, &experiment);
  if (!status.ok()) return ReportRpcError("status", o.server, status, *channel);
  PrintExperimentStatus(experiment);
  return kExitOk;
}

}  // namespace

Command AddStatusCommand(CLI::App& app) {
  auto o = std::make_shared<StatusOptions>();
  CLI::App* sub = app.add_subcommand("status", "Show an experiment's state and runs");
  AddIdArgument(sub, "id", "experiment id", &o->id);
  AddServerOption(sub, &o->server);
  return {sub, [o] { return RunStatus(*o); }};
}

}  // namespace dolsim::cli

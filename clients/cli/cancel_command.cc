// dolsim cancel ID [--server ADDR]: cancels an experiment's queued and running runs.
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

int RunCancel(const CancelOptions& o) {
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto stub = dolsim::v1::ExperimentService::NewStub(channel);
  dolsim::v1::CancelExperimentRequest request;
  request.set_id(o.id);
  dolsim::v1::Experiment experiment;
  const std::unique_ptr<grpc::ClientContext> ctx = NewContext();
  const grpc::Status status = stub->CancelExperiment(ctx.get(), request, &experiment);
  if (!status.ok()) return ReportRpcError("cancel", o.server, status, *channel);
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

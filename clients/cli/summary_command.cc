// dolsim summary ID [--json] [--server ADDR]: the per-cell summary the service computes, printed
// as `dolsim sim` prints its own (same rows, same field names).
#include <cstdio>
#include <memory>
#include <string>

#include "commands.h"
#include "dolsim/summary/experiment_summary.h"
#include "dolsim/v1/service.grpc.pb.h"
#include "rpc.h"
#include "summary_table.h"

namespace dolsim::cli {
namespace {

struct SummaryOptions {
  int64_t id = 0;
  std::string server;
  bool json = false;
};

int RunSummary(const SummaryOptions& o) {
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto stub = dolsim::v1::TraceService::NewStub(channel);
  dolsim::v1::GetExperimentSummaryRequest request;
  request.set_experiment_id(o.id);
  dolsim::v1::ExperimentSummary summary;
  const std::unique_ptr<grpc::ClientContext> ctx = NewContext();
  const grpc::Status status = stub->GetExperimentSummary(ctx.get(), request, &summary);
  if (!status.ok()) return ReportRpcError("summary", o.server, status, *channel);
  if (o.json) {
    std::printf("%s\n", summary::SummaryToJson(summary).c_str());
    return kExitOk;
  }
  std::printf("experiment %lld \"%s\": %d runs, %.0f simulated s, %.1f wall s over runs\n",
              static_cast<long long>(summary.experiment_id()), summary.name().c_str(),
              summary.runs(), summary.simulated_seconds(), summary.wall_seconds());
  PrintSummaryTable(summary);
  return kExitOk;
}

}  // namespace

Command AddSummaryCommand(CLI::App& app) {
  auto o = std::make_shared<SummaryOptions>();
  CLI::App* sub = app.add_subcommand("summary", "Show an experiment's per-cell summary");
  AddIdArgument(sub, "id", "experiment id", &o->id);
  AddServerOption(sub, &o->server);
  sub->add_flag("--json", o->json,
                "print the summary as one JSON object, as `dolsim sim --json` does");
  return {sub, [o] { return RunSummary(*o); }};
}

}  // namespace dolsim::cli

// dolsim list [--server ADDR]: every experiment, one line each (all pages).
#include <cstdio>
#include <memory>
#include <string>

#include "commands.h"
#include "dolsim/v1/service.grpc.pb.h"
#include "experiment_format.h"
#include "rpc.h"

namespace dolsim::cli {
namespace {

constexpr int kPageSize = 1000;  // the server's cap

struct ListOptions {
  std::string server;
};

int RunList(const ListOptions& o) {
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto stub = dolsim::v1::ExperimentService::NewStub(channel);
  dolsim::v1::ListExperimentsRequest request;
  request.set_page_size(kPageSize);
  bool header = false;
  do {
    dolsim::v1::ListExperimentsResponse page;
    const std::unique_ptr<grpc::ClientContext> ctx = NewContext();
    const grpc::Status status = stub->ListExperiments(ctx.get(), request, &page);
    if (!status.ok()) return ReportRpcError("list", o.server, status, *channel);
    if (!header) {
      std::printf("%8s  %-9s  %8s  %13s  %-20s  %8s  %s\n", "id", "state", "progress", "runs",
                  "created", "ahead", "name");
      header = true;
    }
    for (const dolsim::v1::Experiment& e : page.experiments()) {
      char runs[32];
      // A cancelled experiment: the runs that ran to an end, not the server's 100 %.
      const bool cancelled = e.state() == dolsim::v1::CANCELLED;
      std::snprintf(runs, sizeof runs, "%d/%d",
                    cancelled ? e.runs_succeeded() + e.runs_failed() : RunsDone(e),
                    e.runs_total());
      // A QUEUED experiment's position in the queue: the runs claimed before its first.
      const std::string ahead =
          e.has_queue_position() ? std::to_string(e.queue_position()) : std::string("-");
      std::printf("%8lld  %-9s  %7.1f%%  %13s  %-20s  %8s  %s\n", static_cast<long long>(e.id()),
                  dolsim::v1::JobState_Name(e.state()).c_str(), 100 * ShownProgress(e), runs,
                  FormatTimestamp(e.created_at_ms()).c_str(), ahead.c_str(), e.name().c_str());
    }
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());
  return kExitOk;
}

}  // namespace

Command AddListCommand(CLI::App& app) {
  auto o = std::make_shared<ListOptions>();
  CLI::App* sub = app.add_subcommand("list", "List the server's experiments");
  AddServerOption(sub, &o->server);
  return {sub, [o] { return RunList(*o); }};
}

}  // namespace dolsim::cli

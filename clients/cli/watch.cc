#include "watch.h"

#include <chrono>
#include <cstdio>
#include <memory>
#include <thread>

#include "commands.h"
#include "dolsim/v1/service.grpc.pb.h"
#include "experiment_format.h"
#include "progress.h"
#include "rpc.h"

namespace dolsim::cli {
namespace {

// One watch stream lasts at most this long, then is reopened: long experiments are watched to
// the end and a dead server is still noticed.
constexpr std::chrono::seconds kStreamTimeout{600};

double NowUnixS() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

int WatchExperiment(const char* command, const std::string& server,
                    const std::shared_ptr<grpc::Channel>& channel, int64_t id) {
  auto stub = dolsim::v1::ExperimentService::NewStub(channel);
  dolsim::v1::WatchExperimentRequest request;
  request.set_id(id);
  ProgressReporter progress;
  dolsim::v1::Experiment last;
  bool any = false;
  while (true) {
    std::unique_ptr<grpc::ClientContext> ctx = NewContext(kStreamTimeout);
    auto reader = stub->WatchExperiment(ctx.get(), request);
    dolsim::v1::ExperimentEvent event;
    bool this_stream = false;
    while (reader->Read(&event)) {
      any = this_stream = true;
      last = event.experiment();
      // Elapsed since submission (the server's clock), so a late watcher sees the real age.
      const double elapsed =
          last.created_at_ms() > 0 ? std::max(0.0, NowUnixS() - last.created_at_ms() / 1000.0)
                                   : 0.0;
      const bool finished = IsTerminal(last.state());
      // eta_s is 0 when unknown: extrapolate then, unless finished.
      const double eta = finished ? 0 : event.eta_s() > 0 ? event.eta_s() : -1;
      char label[96];
      std::snprintf(label, sizeof label, "%s %s%s%s",
                    dolsim::v1::JobState_Name(last.state()).c_str(), RunsText(last).c_str(),
                    last.has_queue_position() ? ", " : "", QueueText(last).c_str());
      progress.Update(last.state() == dolsim::v1::CANCELLED ? ShownProgress(last)
                      : finished                            ? 1.0
                                                            : last.progress(),
                      elapsed, eta, label);
    }
    const grpc::Status status = reader->Finish();
    if (status.ok()) break;
    // Our own stream deadline while the experiment goes on: watch again.
    if (status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED && this_stream &&
        !IsTerminal(last.state())) {
      continue;
    }
    progress.Finish();
    return ReportRpcError(command, server, status, *channel);
  }
  progress.Finish();
  if (!any || !IsTerminal(last.state())) {
    std::fprintf(stderr,
                 "dolsim %s: the server ended the watch of experiment %lld before it finished\n",
                 command, static_cast<long long>(id));
    return kExitFailure;
  }
  std::printf("%s\n", ExperimentLine(last).c_str());
  return last.state() == dolsim::v1::SUCCEEDED ? kExitOk : kExitFailure;
}

int WatchExperiments(const char* command, const std::string& server,
                     const std::shared_ptr<grpc::Channel>& channel, const std::vector<int64_t>& ids,
                     const std::vector<double>& weights, std::vector<dolsim::v1::Experiment>* last,
                     double period_s) {
  auto stub = dolsim::v1::ExperimentService::NewStub(channel);
  last->assign(ids.size(), dolsim::v1::Experiment());
  double total_weight = 0;
  for (double w : weights) total_weight += w;
  ProgressReporter progress;
  const double start = NowUnixS();
  while (true) {
    double done_weight = 0;
    int finished = 0, runs_done = 0, runs_total = 0;
    for (size_t i = 0; i < ids.size(); ++i) {
      if (IsTerminal((*last)[i].state())) {
        ++finished;
        done_weight += weights[i];
        runs_done += RunsDone((*last)[i]);
        runs_total += (*last)[i].runs_total();
        continue;
      }
      dolsim::v1::GetExperimentRequest request;
      request.set_id(ids[i]);
      const auto ctx = NewContext();
      const grpc::Status status = stub->GetExperiment(ctx.get(), request, &(*last)[i]);
      if (!status.ok()) {
        progress.Finish();
        return ReportRpcError(command, server, status, *channel);
      }
      const dolsim::v1::Experiment& e = (*last)[i];
      const bool terminal = IsTerminal(e.state());
      finished += terminal;
      done_weight += weights[i] * (terminal ? 1.0 : e.progress());
      runs_done += RunsDone(e);
      runs_total += e.runs_total();
    }
    char label[96];
    std::snprintf(label, sizeof label, "%d/%zu experiments %d/%d runs", finished, ids.size(),
                  runs_done, runs_total);
    const bool all = finished == static_cast<int>(ids.size());
    progress.Update(all ? 1.0 : total_weight > 0 ? done_weight / total_weight : 0,
                    NowUnixS() - start, all ? 0 : -1, label);
    if (all) break;
    std::this_thread::sleep_for(std::chrono::duration<double>(period_s));
  }
  progress.Finish();
  int code = kExitOk;
  for (const dolsim::v1::Experiment& e : *last) {
    if (e.state() != dolsim::v1::SUCCEEDED) {
      std::fprintf(stderr, "dolsim %s: %s\n", command, ExperimentLine(e).c_str());
      code = kExitFailure;
    }
  }
  return code;
}

}  // namespace dolsim::cli

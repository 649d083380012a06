// worker_bench ADDR [--workers W] [--runs N] [--trace-rows R] [--channels C] [--slots K]: drives
// a dolsimd (started with --workers 0) through WorkerService with W simulated workers, each a
// thread with blocking calls: Lease(K), one Heartbeat of its leases, one Complete per run (a
// small made-up output: 4 robots, R P_l changes and R transitions), again and again until N runs
// are done. K = 1 (the default) is a worker with one slot; K > 1 is `dolsim worker --slots K`
// with all its slots free at once. Nothing is simulated, so the
// figures are the coordinator's: leases and completions per second and the latency of each call
// (p50, p99, max) as the workers see it. A first "burst" phase has every worker lease one run,
// then all of them complete at the same moment (runs finishing at once).
// Not a test: it prints figures and asserts nothing. bench/workers/run.sh starts the server.
#include <google/protobuf/util/json_util.h>
#include <grpcpp/grpcpp.h>
#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <barrier>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "dolsim/v1/service.grpc.pb.h"
#include "dolsim/v1/worker.grpc.pb.h"
#include "dolsim/workers/wire.h"

namespace {

using Clock = std::chrono::steady_clock;
namespace v1 = dolsim::v1;

struct Options {
  std::string address;
  int workers = 1000;
  int runs = 20000;
  int trace_rows = 20;
  int channels = 16;
  int slots = 1;
};

struct Latencies {
  std::mutex mu;
  std::vector<double> lease_ms, heartbeat_ms, complete_ms;
  void Add(std::vector<double>& v, double ms) {
    std::lock_guard<std::mutex> lock(mu);
    v.push_back(ms);
  }
};

double Ms(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

void Print(const char* what, std::vector<double> v) {
  if (v.empty()) return;
  std::sort(v.begin(), v.end());
  const auto at = [&](double q) {
    return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
  };
  std::printf("  %-10s calls %7zu  p50 %7.2f ms  p99 %7.2f ms  max %7.2f ms\n", what, v.size(),
              at(0.50), at(0.99), v.back());
}

dolsim::runner::ExecutedRun Output(int rows) {
  dolsim::runner::ExecutedRun run;
  auto& r = run.foraging().result;
  r.prey_appeared = 10;
  r.prey_retrieved = 7;
  r.group_duty_time_s = 900;
  r.efficiency = 7.0 / 900;
  r.simulated_s = 600;
  for (int i = 0; i < 4; ++i) {
    r.robots.push_back(dolsim::storage::RobotResultRow{i, 1.0, 2, 1, 225, 0.01, 100,
                                                       dolsim::storage::RobotClass::kForager});
  }
  for (int i = 0; i < rows; ++i) {
    run.foraging().pl_changes.push_back(
        dolsim::storage::PlChangeRow{i % 4, i * 1.5, 0, 0.01 + i * 1e-4, std::nan("")});
    run.foraging().transitions.push_back(
        dolsim::storage::TransitionRow{i % 4, 0, i * 1.5, i % 5, (i + 1) % 5});
  }
  run.foraging().wall_seconds = 0.2;
  return run;
}

std::unique_ptr<grpc::ClientContext> Ctx(double s = 60) {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() +
                    std::chrono::milliseconds(static_cast<int64_t>(s * 1000)));
  return ctx;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  if (argc < 2) {
    std::fprintf(stderr, "usage: worker_bench ADDR [--workers W] [--runs N] [--trace-rows R] "
                         "[--channels C] [--slots K]\n");
    return 2;
  }
  o.address = argv[1];
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const int v = std::atoi(argv[i + 1]);
    if (flag == "--workers") o.workers = v;
    else if (flag == "--runs") o.runs = v;
    else if (flag == "--trace-rows") o.trace_rows = v;
    else if (flag == "--channels") o.channels = v;
    else if (flag == "--slots") o.slots = std::clamp(v, 1, 64);
    else {
      std::fprintf(stderr, "unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  o.runs = std::max(o.runs, o.workers);
  std::vector<std::shared_ptr<grpc::Channel>> channels;
  for (int c = 0; c < o.channels; ++c) {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);  // one connection per channel
    args.SetInt("bench.channel", c);
    channels.push_back(grpc::CreateCustomChannel(o.address, grpc::InsecureChannelCredentials(), args));
  }
  // The queue: one experiment of o.runs runs (4 group sizes x o.runs / 4 instances).
  {
    auto stub = v1::ExperimentService::NewStub(channels[0]);
    const int instances = (o.runs + 3) / 4;
    const std::string json =
        "{\"name\": \"worker-bench\", \"seed\": 1, \"instances\": " + std::to_string(instances) +
        ", \"foraging\": {\"robot\": \"SBOT\", \"physics\": \"PLANAR\", \"groupSizes\": [2, 3, 4, "
        "5], \"densities\": [0.01], \"policies\": [\"VARIABLE_DELTA\"], \"durationS\": 600}}";
    v1::SubmitExperimentRequest req;
    if (!google::protobuf::util::JsonStringToMessage(json, req.mutable_spec()).ok()) return 1;
    v1::Experiment e;
    const auto t0 = Clock::now();
    const grpc::Status s = stub->SubmitExperiment(Ctx().get(), req, &e);
    if (!s.ok()) {
      std::fprintf(stderr, "submit: %s\n", s.error_message().c_str());
      return 1;
    }
    std::printf("queued %d runs (experiment %lld) in %.0f ms\n", instances * 4,
                static_cast<long long>(e.id()), Ms(t0));
    o.runs = instances * 4;
  }
  const dolsim::runner::ExecutedRun output = Output(o.trace_rows);
  Latencies lat;
  std::atomic<int> remaining{o.runs};
  std::atomic<int> completed{0}, leased{0}, empty_leases{0}, errors{0};
  std::barrier burst(o.workers + 1);
  Clock::time_point burst_start, burst_end;
  std::atomic<int> burst_done{0};

  // Leases up to `want` runs; returns how many were granted.
  const auto lease = [&](v1::WorkerService::Stub& stub, int w, v1::LeaseResponse* resp,
                         int want) {
    v1::LeaseRequest req;
    req.mutable_worker()->set_hostname("bench-" + std::to_string(w));
    req.mutable_worker()->set_pid(w + 1);
    req.set_max_runs(want);
    const auto t0 = Clock::now();
    const grpc::Status s = stub.Lease(Ctx().get(), req, resp);
    lat.Add(lat.lease_ms, Ms(t0));
    if (!s.ok()) {
      errors.fetch_add(1);
      std::fprintf(stderr, "Lease: %s\n", s.error_message().c_str());
      return 0;
    }
    if (resp->runs_size() == 0) {
      empty_leases.fetch_add(1);
      return 0;
    }
    leased.fetch_add(resp->runs_size());
    return resp->runs_size();
  };
  // Takes up to `slots` runs off the runs left to lease; 0 when none are left.
  const auto take = [&](int slots) {
    const int before = remaining.fetch_sub(slots);
    const int want = std::min(slots, before);
    if (want < slots) remaining.fetch_add(slots - std::max(want, 0));
    return std::max(want, 0);
  };
  const auto complete = [&](v1::WorkerService::Stub& stub, const std::string& lease_id) {
    v1::CompleteResponse resp;
    auto ctx = Ctx();
    const auto t0 = Clock::now();
    auto writer = stub.Complete(ctx.get(), &resp);
    dolsim::workers::WriteCompleteChunks(lease_id, output, [&](const v1::CompleteChunk& c) {
      return writer->Write(c);
    });
    writer->WritesDone();
    const grpc::Status s = writer->Finish();
    lat.Add(lat.complete_ms, Ms(t0));
    if (!s.ok()) {
      errors.fetch_add(1);
      std::fprintf(stderr, "Complete: %s\n", s.error_message().c_str());
      return;
    }
    completed.fetch_add(1);
  };
  const auto heartbeat_and_complete = [&](v1::WorkerService::Stub& stub,
                                          const v1::LeaseResponse& leases) {
    {
      v1::HeartbeatRequest req;
      for (const v1::LeasedRun& run : leases.runs()) req.add_leases()->set_lease_id(run.lease_id());
      v1::HeartbeatResponse resp;
      const auto t0 = Clock::now();
      const grpc::Status s = stub.Heartbeat(Ctx().get(), req, &resp);
      lat.Add(lat.heartbeat_ms, Ms(t0));
      if (!s.ok() || resp.cancel_size() > 0) errors.fetch_add(1);
    }
    for (const v1::LeasedRun& run : leases.runs()) complete(stub, run.lease_id());
  };

  const auto t_start = Clock::now();
  std::vector<std::thread> threads;
  threads.reserve(static_cast<size_t>(o.workers));
  for (int w = 0; w < o.workers; ++w) {
    threads.emplace_back([&, w] {
      auto stub = v1::WorkerService::NewStub(channels[static_cast<size_t>(w) % channels.size()]);
      // Burst: lease `slots` runs each, wait for everybody, complete all at once.
      v1::LeaseResponse first;
      const int first_want = take(o.slots);
      const int first_got = first_want > 0 ? lease(*stub, w, &first, first_want) : 0;
      if (first_got < first_want) remaining.fetch_add(first_want - first_got);
      burst.arrive_and_wait();
      if (first_got > 0) heartbeat_and_complete(*stub, first);
      if (burst_done.fetch_add(1) + 1 == o.workers) burst_end = Clock::now();
      // Steady state.
      for (;;) {
        const int want = take(o.slots);
        if (want == 0) break;
        v1::LeaseResponse resp;
        const int got = lease(*stub, w, &resp, want);
        if (got < want) remaining.fetch_add(want - got);
        if (got == 0) {
          if (completed.load() + errors.load() >= o.runs) break;
          std::this_thread::sleep_for(std::chrono::milliseconds(20));
          continue;
        }
        heartbeat_and_complete(*stub, resp);
      }
    });
  }
  burst.arrive_and_wait();
  burst_start = Clock::now();
  const auto leases_done = burst_start;
  for (std::thread& t : threads) t.join();
  const double total_s = std::chrono::duration<double>(Clock::now() - t_start).count();
  const double burst_s = std::chrono::duration<double>(burst_end - burst_start).count();
  const double first_leases_s = std::chrono::duration<double>(leases_done - t_start).count();

  std::printf("simulated workers %d, slots %d, runs %d, trace rows per run %d pl + %d "
              "transitions, channels %d\n",
              o.workers, o.slots, o.runs, o.trace_rows, o.trace_rows, o.channels);
  const int burst_runs = std::min(o.runs, o.workers * o.slots);
  std::printf("burst: %d runs leased in %.2f s (%.0f leases/s, all workers asking at once), then "
              "%d completions at once in %.2f s (%.0f completions/s)\n",
              burst_runs, first_leases_s, burst_runs / first_leases_s, burst_runs, burst_s,
              burst_runs / burst_s);
  std::printf("overall: %d completed in %.2f s: %.0f completions/s, %.0f leases/s "
              "(Lease calls: %zu, Heartbeat calls: %zu, Complete calls: %zu); %d empty leases, "
              "%d errors\n",
              completed.load(), total_s, completed.load() / total_s, leased.load() / total_s,
              lat.lease_ms.size(), lat.heartbeat_ms.size(), lat.complete_ms.size(),
              empty_leases.load(), errors.load());
  rusage self{};
  getrusage(RUSAGE_SELF, &self);
  const double client_cpu_s = static_cast<double>(self.ru_utime.tv_sec + self.ru_stime.tv_sec) +
                              1e-6 * static_cast<double>(self.ru_utime.tv_usec + self.ru_stime.tv_usec);
  std::printf("the simulated workers' own CPU (this process, on the same cores): %.2f s "
              "(%.3f ms per completion)\n",
              client_cpu_s, 1000 * client_cpu_s / std::max(1, completed.load()));
  Print("Lease", lat.lease_ms);
  Print("Heartbeat", lat.heartbeat_ms);
  Print("Complete", lat.complete_ms);
  return errors.load() == 0 ? 0 : 1;
}

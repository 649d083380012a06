// service_bench: figures of dolsimd (issue 3, "Performance") measured through its gRPC API on
// loopback. Not a test: it prints numbers and asserts nothing about them. bench/service/run.sh
// starts the servers and calls each mode.
//
//   service_bench submit ADDR [--count N] [--clients C]
//       N SubmitExperiment calls of a small spec (1 run, 300 s) from C clients: submissions/s and
//       the call latency. Run it against a server with --workers 1 and a large
//       --max-queued-runs, so that the queue fills instead of draining.
//   service_bench latency ADDR [--clients C] [--seconds S] [--busy-runs R] [--period-ms P]
//       Submits R long runs (1e5 simulated s), waits until the workers run them, then C clients
//       call GetExperiment in a loop for S seconds: p50 / p99 / max latency and calls/s. With P,
//       each client calls once every P ms instead of back to back. Cancels the long runs at the
//       end.
//   service_bench trace ADDR [--robots K] [--duration S] [--repeat N]
//       Runs one Variable Delta run (K s-bots, S simulated s) and reads its whole P_l trace N
//       times (change points, then resampled every second): time per read.
//   service_bench distribution ADDR [--runs N] [--duration S] [--repeat R]
//       Runs one factor cell of N instances (4 s-bots, Variable Delta, D = 0.02) and computes its
//       GetPlDistribution R times (100 s time bins x 20 P_l bins): time per call.
//   service_bench load ADDR --http HOST:PORT --pid PID [--grpc-clients 64] [--rest-clients 32]
//                    [--watches 1000] [--seconds 10] [--period-ms 20] [--settle-s 5]
//                    [--warmup-s 2]
//       Issue 10's load test. Keeps the workers busy (two long runs) with nine experiments
//       queued behind them, then measures dolsimd (pid PID) in phases: before (16 paced
//       GetExperiment clients, one call per 10 ms each), with W WatchExperiment streams open
//       (the same 16 paced clients), under load (W streams plus G gRPC and R REST clients, each
//       calling GetExperiment once per period), and after everything closed and S seconds of
//       rest. Each phase: p50 / p99 latency and dolsimd's RSS and thread count. The RSS baseline
//       ("before") is taken after a warm-up (--warmup-s of 20 watches, 4 gRPC and 4 REST clients,
//       then S seconds of rest); the RSS at start is printed too.
//
// Each figure is one line "name: value unit [details]".
#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <mutex>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <google/protobuf/util/json_util.h>

#include "dolsim/v1/service.grpc.pb.h"

namespace {

namespace v1 = ::dolsim::v1;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

std::unique_ptr<grpc::ClientContext> Ctx(double timeout_s = 60) {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() +
                    std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000)));
  return ctx;
}

std::shared_ptr<grpc::Channel> Channel(const std::string& address) {
  // Each client its own connection (a distinct channel argument defeats subchannel sharing).
  static std::atomic<int> n{0};
  grpc::ChannelArguments args;
  args.SetInt("dolsim.bench.client", n++);
  return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
}

[[noreturn]] void Die(const std::string& what) {
  std::fprintf(stderr, "service_bench: %s\n", what.c_str());
  std::exit(1);
}

void Check(const grpc::Status& s, const char* call) {
  if (!s.ok()) {
    Die(std::string(call) + ": " + std::to_string(s.error_code()) + " " + s.error_message());
  }
}

v1::ExperimentSpec Spec(const std::string& name, uint64_t seed, int instances, int robots,
                        double duration_s) {
  const std::string json = R"({"name": ")" + name + R"(", "seed": )" + std::to_string(seed) +
                           R"(, "instances": )" + std::to_string(instances) +
                           R"(, "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [)" +
                           std::to_string(robots) +
                           R"(], "densities": [0.02], "policies": ["VARIABLE_DELTA"], "durationS": )" +
                           std::to_string(duration_s) + "}}";
  v1::ExperimentSpec spec;
  if (!google::protobuf::util::JsonStringToMessage(json, &spec).ok()) Die("bad spec " + json);
  return spec;
}

// Percentile (0..100) of sorted values, nearest rank.
double Percentile(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return 0;
  const size_t rank = static_cast<size_t>(std::ceil(p / 100 * sorted.size()));
  return sorted[std::min(sorted.size() - 1, rank == 0 ? 0 : rank - 1)];
}

std::string Summary(std::vector<double> ms) {
  std::sort(ms.begin(), ms.end());
  const size_t slow = static_cast<size_t>(
      ms.end() - std::upper_bound(ms.begin(), ms.end(), 50.0));
  char buf[240];
  std::snprintf(buf, sizeof buf,
                "min %.3f, p50 %.3f, p90 %.3f, p99 %.3f, max %.3f ms (n=%zu, %zu over 50 ms)",
                ms.front(), Percentile(ms, 50), Percentile(ms, 90), Percentile(ms, 99),
                ms.back(), ms.size(), slow);
  return buf;
}

v1::Experiment WaitFor(v1::ExperimentService::Stub& stub, int64_t id,
                       const std::function<bool(const v1::Experiment&)>& done,
                       double timeout_s) {
  const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
  while (Clock::now() < deadline) {
    v1::GetExperimentRequest req;
    req.set_id(id);
    v1::Experiment e;
    Check(stub.GetExperiment(Ctx().get(), req, &e), "GetExperiment");
    if (done(e)) return e;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  Die("experiment " + std::to_string(id) + " did not get there in time");
}

bool Terminal(const v1::Experiment& e) {
  return e.state() == v1::SUCCEEDED || e.state() == v1::FAILED || e.state() == v1::CANCELLED;
}

v1::Experiment SubmitAndWait(v1::ExperimentService::Stub& stub, const v1::ExperimentSpec& spec,
                             double timeout_s) {
  v1::SubmitExperimentRequest req;
  *req.mutable_spec() = spec;
  v1::Experiment e;
  Check(stub.SubmitExperiment(Ctx().get(), req, &e), "SubmitExperiment");
  const auto start = Clock::now();
  e = WaitFor(stub, e.id(), Terminal, timeout_s);
  if (e.state() != v1::SUCCEEDED) Die("experiment " + std::to_string(e.id()) + " failed");
  std::printf("  (setup: experiment %lld, %d runs, simulated in %.1f s)\n",
              static_cast<long long>(e.id()), e.runs_total(), Seconds(Clock::now() - start));
  return e;
}

std::map<std::string, std::string> Flags(int argc, char** argv, int first) {
  std::map<std::string, std::string> flags;
  for (int i = first; i < argc; ++i) {
    std::string a = argv[i];
    if (a.rfind("--", 0) != 0 || i + 1 >= argc) Die("bad argument " + a);
    flags[a.substr(2)] = argv[++i];
  }
  return flags;
}

int IntFlag(const std::map<std::string, std::string>& f, const char* name, int def) {
  auto it = f.find(name);
  return it == f.end() ? def : std::atoi(it->second.c_str());
}
double DoubleFlag(const std::map<std::string, std::string>& f, const char* name, double def) {
  auto it = f.find(name);
  return it == f.end() ? def : std::atof(it->second.c_str());
}

// --- modes ---------------------------------------------------------------------------------

int Submit(const std::string& address, const std::map<std::string, std::string>& f) {
  const int count = IntFlag(f, "count", 2000);
  const int clients = IntFlag(f, "clients", 16);
  const v1::ExperimentSpec spec = Spec("bench-submit", 1, 1, 2, 300);
  std::atomic<int> next{0};
  std::vector<std::vector<double>> latencies(clients);
  std::vector<std::thread> threads;
  // Warm the connections up first.
  std::vector<std::unique_ptr<v1::ExperimentService::Stub>> stubs;
  for (int c = 0; c < clients; ++c) {
    stubs.push_back(v1::ExperimentService::NewStub(Channel(address)));
    v1::ListExperimentsRequest req;
    req.set_page_size(1);
    v1::ListExperimentsResponse resp;
    Check(stubs.back()->ListExperiments(Ctx().get(), req, &resp), "ListExperiments");
  }
  const auto start = Clock::now();
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      while (next.fetch_add(1) < count) {
        v1::SubmitExperimentRequest req;
        *req.mutable_spec() = spec;
        v1::Experiment e;
        const auto t0 = Clock::now();
        Check(stubs[c]->SubmitExperiment(Ctx().get(), req, &e), "SubmitExperiment");
        latencies[c].push_back(Seconds(Clock::now() - t0) * 1000);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  const double elapsed = Seconds(Clock::now() - start);
  std::vector<double> all;
  for (const auto& l : latencies) all.insert(all.end(), l.begin(), l.end());
  std::printf("submissions per second (%d clients, 1-run specs): %.0f /s (%d in %.2f s)\n",
              clients, count / elapsed, count, elapsed);
  std::printf("SubmitExperiment latency (%d clients): %s\n", clients, Summary(all).c_str());
  return 0;
}

int Latency(const std::string& address, const std::map<std::string, std::string>& f) {
  const int clients = IntFlag(f, "clients", 16);
  const double seconds = DoubleFlag(f, "seconds", 5);
  const int busy_runs = IntFlag(f, "busy-runs", 2);
  // 0: closed loop, each client calls again as soon as it has its answer (saturation). Otherwise
  // each client calls once per period (a dashboard polling status), sleeping in between.
  const double period_ms = DoubleFlag(f, "period-ms", 0);
  auto stub = v1::ExperimentService::NewStub(Channel(address));
  v1::Experiment busy;
  if (busy_runs > 0) {
    v1::SubmitExperimentRequest sub;
    *sub.mutable_spec() = Spec("bench-busy", 2, busy_runs, 8, 100000);
    Check(stub->SubmitExperiment(Ctx().get(), sub, &busy), "SubmitExperiment");
    WaitFor(*stub, busy.id(),
            [&](const v1::Experiment& e) { return e.runs_running() >= busy_runs; }, 60);
  } else {  // idle workers: read a finished experiment
    busy = SubmitAndWait(*stub, Spec("bench-idle", 2, 1, 2, 300), 60);
  }

  std::vector<std::vector<double>> latencies(clients);
  std::vector<std::unique_ptr<v1::ExperimentService::Stub>> stubs;
  for (int c = 0; c < clients; ++c) {
    stubs.push_back(v1::ExperimentService::NewStub(Channel(address)));
    v1::GetExperimentRequest req;
    req.set_id(busy.id());
    v1::Experiment e;
    Check(stubs.back()->GetExperiment(Ctx().get(), req, &e), "GetExperiment");
  }
  const auto until = Clock::now() + std::chrono::duration<double>(seconds);
  std::vector<std::thread> threads;
  const auto start = Clock::now();
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      v1::GetExperimentRequest req;
      req.set_id(busy.id());
      // Paced clients start spread over one period, so that they do not call in lockstep.
      auto next = start + std::chrono::duration<double, std::milli>(period_ms * c / clients);
      while (Clock::now() < until) {
        if (period_ms > 0) {
          std::this_thread::sleep_until(next);
          next += std::chrono::duration<double, std::milli>(period_ms);
        }
        v1::Experiment e;
        const auto t0 = Clock::now();
        Check(stubs[c]->GetExperiment(Ctx().get(), req, &e), "GetExperiment");
        latencies[c].push_back(Seconds(Clock::now() - t0) * 1000);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  const double elapsed = Seconds(Clock::now() - start);
  std::vector<double> all;
  for (const auto& l : latencies) all.insert(all.end(), l.begin(), l.end());
  v1::GetExperimentRequest req;
  req.set_id(busy.id());
  v1::Experiment e;
  Check(stub->GetExperiment(Ctx().get(), req, &e), "GetExperiment");
  std::string label = std::to_string(clients) + " clients, " +
                      std::to_string(e.runs_running()) + " workers busy";
  if (period_ms > 0) {
    char period[32];
    std::snprintf(period, sizeof period, "%g", period_ms);
    label += std::string(", one call per ") + period + " ms each";
  }
  std::vector<double> sorted = all;
  std::sort(sorted.begin(), sorted.end());
  std::printf("GetExperiment p50 latency (%s): %.3f ms\n", label.c_str(), Percentile(sorted, 50));
  std::printf("GetExperiment p99 latency (%s): %.3f ms\n", label.c_str(), Percentile(sorted, 99));
  std::printf("GetExperiment latency distribution (%s): %s\n", label.c_str(),
              Summary(all).c_str());
  std::printf("GetExperiment throughput (%s): %.0f calls/s\n", label.c_str(),
              all.size() / elapsed);
  if (busy_runs > 0) {
    v1::CancelExperimentRequest cancel;
    cancel.set_id(busy.id());
    Check(stub->CancelExperiment(Ctx().get(), cancel, &e), "CancelExperiment");
  }
  return 0;
}

int Trace(const std::string& address, const std::map<std::string, std::string>& f) {
  const int robots = IntFlag(f, "robots", 8);
  const double duration = DoubleFlag(f, "duration", 7200);
  const int repeat = IntFlag(f, "repeat", 20);
  auto channel = Channel(address);
  auto stub = v1::ExperimentService::NewStub(channel);
  auto traces = v1::TraceService::NewStub(channel);
  const v1::Experiment e = SubmitAndWait(*stub, Spec("bench-trace", 3, 1, robots, duration), 600);
  v1::ListRunsRequest lr;
  lr.set_experiment_id(e.id());
  v1::ListRunsResponse runs;
  Check(stub->ListRuns(Ctx().get(), lr, &runs), "ListRuns");
  const int64_t run_id = runs.runs(0).id();
  std::printf("  (setup: trace run id %lld)\n", static_cast<long long>(run_id));

  for (double step : {0.0, 1.0}) {
    std::vector<double> ms;
    size_t points = 0;
    int chunks = 0;
    for (int i = 0; i < repeat + 1; ++i) {
      v1::GetPlTraceRequest req;
      req.set_run_id(run_id);
      req.set_step_s(step);
      size_t n = 0;
      int c = 0;
      const auto t0 = Clock::now();
      do {
        auto ctx = Ctx();
        auto reader = traces->GetPlTrace(ctx.get(), req);
        v1::PlTraceChunk chunk;
        std::string next;
        while (reader->Read(&chunk)) {
          n += chunk.points_size();
          ++c;
          if (!chunk.next_page_token().empty()) next = chunk.next_page_token();
        }
        Check(reader->Finish(), "GetPlTrace");
        req.set_page_token(next);
      } while (!req.page_token().empty());
      if (i > 0) ms.push_back(Seconds(Clock::now() - t0) * 1000);  // the first one warms up
      points = n;
      chunks = c;
    }
    std::sort(ms.begin(), ms.end());
    if (step == 0) {
      std::printf("full P_l trace read (%d s-bots, %.0f s, VARIABLE_DELTA; %zu change points, "
                  "%d chunks): p50 %.3f ms (%s)\n",
                  robots, duration, points, chunks, Percentile(ms, 50), Summary(ms).c_str());
    } else {
      std::printf("resampled P_l trace read (step 1 s; %zu points, %d chunks): p50 %.3f ms (%s)\n",
                  points, chunks, Percentile(ms, 50), Summary(ms).c_str());
    }
  }
  return 0;
}

int Distribution(const std::string& address, const std::map<std::string, std::string>& f) {
  const int runs = IntFlag(f, "runs", 50);
  const double duration = DoubleFlag(f, "duration", 2400);
  const int repeat = IntFlag(f, "repeat", 20);
  auto channel = Channel(address);
  auto stub = v1::ExperimentService::NewStub(channel);
  auto traces = v1::TraceService::NewStub(channel);
  const v1::Experiment e =
      SubmitAndWait(*stub, Spec("bench-distribution", 4, runs, 4, duration), 1800);
  for (v1::GetPlDistributionRequest::Value value :
       {v1::GetPlDistributionRequest::PL, v1::GetPlDistributionRequest::MEAN_REST_S}) {
    std::vector<double> ms;
    int bins = 0, counted = 0;
    for (int i = 0; i < repeat + 1; ++i) {
      v1::GetPlDistributionRequest req;
      req.set_experiment_id(e.id());
      req.set_policy("VARIABLE_DELTA");
      req.set_group_size(4);
      req.set_density(0.02);
      req.set_value(value);
      req.set_time_bin_s(100);
      req.set_value_bins(20);
      v1::PlDistribution d;
      const auto t0 = Clock::now();
      Check(traces->GetPlDistribution(Ctx().get(), req, &d), "GetPlDistribution");
      if (i > 0) ms.push_back(Seconds(Clock::now() - t0) * 1000);
      bins = d.counts_size();
      counted = d.runs();
    }
    std::sort(ms.begin(), ms.end());
    std::printf("GetPlDistribution %s over %d runs (%d time bins x 20): p50 %.3f ms (%s)\n",
                value == v1::GetPlDistributionRequest::PL ? "P_l" : "mean rest time", counted,
                bins, Percentile(ms, 50), Summary(ms).c_str());
  }
  return 0;
}

// --- load (issue 10) -----------------------------------------------------------------------

// A field of /proc/PID/status in kB or a count (VmRSS, VmHWM, Threads); -1 if unreadable.
long ProcField(int pid, const char* field) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  const std::string prefix = std::string(field) + ":";
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(prefix, 0) == 0) return std::strtol(line.c_str() + prefix.size(), nullptr, 10);
  }
  return -1;
}

// One HTTP/1.1 keep-alive connection for GET requests (Content-Length answers only).
class RestConnection {
 public:
  explicit RestConnection(const std::string& host_port) {
    const size_t colon = host_port.rfind(':');
    port_ = std::atoi(host_port.c_str() + colon + 1);
  }
  ~RestConnection() {
    if (fd_ >= 0) close(fd_);
  }
  // The status code, or -1 on a transport error (the next call reconnects).
  int Get(const std::string& target) {
    if (fd_ < 0 && !Connect()) return -1;
    const std::string req = "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
    if (send(fd_, req.data(), req.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(req.size())) {
      return Reset();
    }
    std::string got;
    char buf[8192];
    size_t head_end;
    while ((head_end = got.find("\r\n\r\n")) == std::string::npos) {
      const ssize_t n = recv(fd_, buf, sizeof buf, 0);
      if (n <= 0) return Reset();
      got.append(buf, static_cast<size_t>(n));
    }
    const int status = std::atoi(got.c_str() + 9);
    size_t length = 0;
    const size_t cl = got.find("Content-Length: ");
    if (cl != std::string::npos && cl < head_end) length = std::strtoul(got.c_str() + cl + 16, nullptr, 10);
    while (got.size() < head_end + 4 + length) {
      const ssize_t n = recv(fd_, buf, sizeof buf, 0);
      if (n <= 0) return Reset();
      got.append(buf, static_cast<size_t>(n));
    }
    return status;
  }

 private:
  bool Connect() {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<uint16_t>(port_));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
      close(fd_);
      fd_ = -1;
      return false;
    }
    return true;
  }
  int Reset() {
    close(fd_);
    fd_ = -1;
    return -1;
  }
  int port_ = 0;
  int fd_ = -1;
};

// W WatchExperiment streams read on one completion queue by one thread.
class WatchCrowd {
 public:
  WatchCrowd(const std::string& address, const std::vector<int64_t>& ids, int count) {
    const int per_channel = 200;  // under dolsimd's --grpc-max-concurrent-streams (256)
    for (int i = 0; i < count; ++i) {
      if (i % per_channel == 0) stubs_.push_back(v1::ExperimentService::NewStub(Channel(address)));
      auto w = std::make_unique<Stream>();
      w->ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::hours(1));
      v1::WatchExperimentRequest req;
      req.set_id(ids[static_cast<size_t>(i) % ids.size()]);
      w->reader = stubs_.back()->PrepareAsyncWatchExperiment(&w->ctx, req, &cq_);
      w->reader->StartCall(w.get());
      streams_.push_back(std::move(w));
    }
    drain_ = std::thread([this] { Drain(); });
  }
  ~WatchCrowd() { Close(); }

  int opened() const { return opened_; }
  long events() const { return events_; }
  int failed() const { return failed_; }

  void Close() {
    if (closed_) return;
    closed_ = true;
    for (auto& w : streams_) w->ctx.TryCancel();
    while (finished_ < static_cast<int>(streams_.size())) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    cq_.Shutdown();
    drain_.join();
  }

 private:
  struct Stream {
    grpc::ClientContext ctx;
    std::unique_ptr<grpc::ClientAsyncReader<v1::ExperimentEvent>> reader;
    v1::ExperimentEvent event;
    grpc::Status status;
    int state = 0;  // 0 starting, 1 reading, 2 finishing
    bool got_first = false;
  };
  void Drain() {
    void* tag;
    bool ok;
    while (cq_.Next(&tag, &ok)) {
      Stream* w = static_cast<Stream*>(tag);
      if (w->state == 2) {
        if (!w->got_first) ++failed_;
        ++finished_;
        continue;
      }
      if (ok) {
        if (w->state == 1) {
          if (!w->got_first) {
            w->got_first = true;
            ++opened_;
          }
          ++events_;
        }
        w->state = 1;
        w->reader->Read(&w->event, w);
      } else {
        w->state = 2;
        w->reader->Finish(&w->status, w);
      }
    }
  }

  std::vector<std::unique_ptr<v1::ExperimentService::Stub>> stubs_;
  std::vector<std::unique_ptr<Stream>> streams_;
  grpc::CompletionQueue cq_;
  std::thread drain_;
  std::atomic<int> opened_{0}, finished_{0}, failed_{0};
  std::atomic<long> events_{0};
  bool closed_ = false;
};

// `clients` threads, each calling `call` once per period_ms for `seconds`; the latencies (ms).
std::vector<double> Paced(int clients, double seconds, double period_ms,
                          const std::function<std::function<bool()>(int)>& make_call,
                          std::atomic<int>* errors) {
  std::vector<std::vector<double>> latencies(clients);
  std::vector<std::thread> threads;
  const auto start = Clock::now();
  const auto until = start + std::chrono::duration<double>(seconds);
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      std::function<bool()> call = make_call(c);
      auto next = start + std::chrono::duration<double, std::milli>(period_ms * c / clients);
      while (Clock::now() < until) {
        std::this_thread::sleep_until(next);
        next += std::chrono::duration<double, std::milli>(period_ms);
        const auto t0 = Clock::now();
        if (!call()) ++*errors;
        latencies[c].push_back(Seconds(Clock::now() - t0) * 1000);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  std::vector<double> all;
  for (const auto& l : latencies) all.insert(all.end(), l.begin(), l.end());
  return all;
}

int Load(const std::string& address, const std::map<std::string, std::string>& f) {
  const int grpc_clients = IntFlag(f, "grpc-clients", 64);
  const int rest_clients = IntFlag(f, "rest-clients", 32);
  const int watches = IntFlag(f, "watches", 1000);
  const double seconds = DoubleFlag(f, "seconds", 10);
  const double period_ms = DoubleFlag(f, "period-ms", 20);
  const double settle_s = DoubleFlag(f, "settle-s", 5);
  const double warmup_s = DoubleFlag(f, "warmup-s", 2);
  const int pid = IntFlag(f, "pid", 0);
  auto it = f.find("http");
  if (it == f.end() || pid <= 0) Die("load needs --http HOST:PORT and --pid PID");
  const std::string http = it->second;

  auto stub = v1::ExperimentService::NewStub(Channel(address));
  v1::SubmitExperimentRequest sub;
  *sub.mutable_spec() = Spec("bench-load-busy", 5, 2, 8, 100000);
  v1::Experiment busy;
  Check(stub->SubmitExperiment(Ctx().get(), sub, &busy), "SubmitExperiment");
  std::vector<int64_t> ids = {busy.id()};
  for (int i = 0; i < 9; ++i) {
    *sub.mutable_spec() = Spec("bench-load-queued", 6 + i, 1, 2, 300);
    v1::Experiment e;
    Check(stub->SubmitExperiment(Ctx().get(), sub, &e), "SubmitExperiment");
    ids.push_back(e.id());
  }
  WaitFor(*stub, busy.id(), [](const v1::Experiment& e) { return e.runs_running() >= 2; }, 60);

  std::atomic<int> errors{0};
  auto grpc_call = [&](int) -> std::function<bool()> {
    auto s = std::make_shared<std::unique_ptr<v1::ExperimentService::Stub>>(
        v1::ExperimentService::NewStub(Channel(address)));
    auto n = std::make_shared<int>(0);
    return [s, n, &ids] {
      v1::GetExperimentRequest req;
      req.set_id(ids[static_cast<size_t>((*n)++) % ids.size()]);
      v1::Experiment e;
      return (*s)->GetExperiment(Ctx().get(), req, &e).ok();
    };
  };
  auto rest_call = [&](int) -> std::function<bool()> {
    auto conn = std::make_shared<RestConnection>(http);
    auto n = std::make_shared<int>(0);
    return [conn, n, &ids] {
      return conn->Get("/v1/experiments/" +
                       std::to_string(ids[static_cast<size_t>((*n)++) % ids.size()])) == 200;
    };
  };
  auto report = [&](const char* phase, std::vector<double> ms) {
    std::sort(ms.begin(), ms.end());
    std::printf("load %s: GetExperiment p50 %.3f ms, p99 %.3f ms, max %.3f ms (n=%zu); dolsimd "
                "RSS %.1f MiB, %ld threads\n",
                phase, Percentile(ms, 50), Percentile(ms, 99), ms.empty() ? 0.0 : ms.back(),
                ms.size(), ProcField(pid, "VmRSS") / 1024.0, ProcField(pid, "Threads"));
  };

  // Warm-up: a small dose of every kind of call (a few watches, gRPC and REST clients), then the
  // same rest as after the load, so that "before" holds what the first calls of each kind touch
  // for good (code pages, one-time initialisations, the reader pool's first connections) and
  // "after" shows only what the load itself leaves behind.
  const long rss_cold = ProcField(pid, "VmRSS");
  if (warmup_s > 0) {
    auto warm = std::make_unique<WatchCrowd>(address, ids, std::min(watches, 20));
    std::vector<double> ignored;
    std::thread rest_warm([&] { ignored = Paced(std::min(rest_clients, 4), warmup_s, period_ms, rest_call, &errors); });
    Paced(std::min(grpc_clients, 4), warmup_s, period_ms, grpc_call, &errors);
    rest_warm.join();
    warm->Close();
    warm.reset();
    std::this_thread::sleep_for(std::chrono::duration<double>(settle_s));
  }
  const long rss_before = ProcField(pid, "VmRSS");
  std::printf("load: dolsimd RSS %.1f MiB at start, %.1f MiB after a %.0f s warm-up and %.0f s of rest "
              "(the baseline below)\n",
              rss_cold / 1024.0, rss_before / 1024.0, warmup_s, settle_s);
  report("before (16 gRPC clients, 1 call / 10 ms each)",
         Paced(16, 3, 10, grpc_call, &errors));

  const auto open_start = Clock::now();
  auto crowd = std::make_unique<WatchCrowd>(address, ids, watches);
  while (crowd->opened() + crowd->failed() < watches && Clock::now() - open_start < std::chrono::seconds(60)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::printf("load: %d of %d WatchExperiment streams open in %.2f s (%d refused)\n",
              crowd->opened(), watches, Seconds(Clock::now() - open_start), crowd->failed());
  char label[160];
  std::snprintf(label, sizeof label, "with %d watches open (16 gRPC clients, 1 call / 10 ms each)",
                crowd->opened());
  report(label, Paced(16, 3, 10, grpc_call, &errors));

  // Under load: the watches, G gRPC and R REST clients at once; RSS sampled meanwhile.
  std::atomic<bool> sampling{true};
  long rss_peak = 0;
  std::thread sampler([&] {
    while (sampling) {
      rss_peak = std::max(rss_peak, ProcField(pid, "VmRSS"));
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
  std::vector<double> grpc_ms, rest_ms;
  std::thread rest_thread([&] { rest_ms = Paced(rest_clients, seconds, period_ms, rest_call, &errors); });
  grpc_ms = Paced(grpc_clients, seconds, period_ms, grpc_call, &errors);
  rest_thread.join();
  sampling = false;
  sampler.join();
  std::snprintf(label, sizeof label, "under load, gRPC (%d gRPC + %d REST clients, 1 call / %g ms each, %d watches)",
                grpc_clients, rest_clients, period_ms, crowd->opened());
  report(label, grpc_ms);
  std::snprintf(label, sizeof label, "under load, REST (%d REST clients, keep-alive)", rest_clients);
  report(label, rest_ms);
  std::printf("load: dolsimd peak RSS under load %.1f MiB; watch events received %ld\n",
              rss_peak / 1024.0, crowd->events());

  crowd->Close();
  crowd.reset();
  std::this_thread::sleep_for(std::chrono::duration<double>(settle_s));
  const long rss_after = ProcField(pid, "VmRSS");
  report("after (all closed, 16 gRPC clients, 1 call / 10 ms each)",
         Paced(16, 3, 10, grpc_call, &errors));
  std::printf("load: dolsimd RSS %.1f MiB before, %.1f MiB peak, %.1f MiB after (%+.0f %%); "
              "%d failed calls\n",
              rss_before / 1024.0, rss_peak / 1024.0, rss_after / 1024.0,
              100.0 * (rss_after - rss_before) / rss_before, errors.load());
  v1::CancelExperimentRequest cancel;
  for (int64_t id : ids) {
    cancel.set_id(id);
    v1::Experiment e;
    Check(stub->CancelExperiment(Ctx().get(), cancel, &e), "CancelExperiment");
  }
  return 0;
}

// Issue 10's slowloris test: `connections` sockets each send a request line and then one header
// line every 2-4 s, never ending the header (a closed one is opened again, as an attacker
// would); meanwhile a prober GETs /healthz every 100 ms on a new connection each time. Reports the
// /healthz latencies (p50, p99, max) and how many failed.
int Slowloris(const std::map<std::string, std::string>& f) {
  const int connections = IntFlag(f, "connections", 140);
  const double seconds = DoubleFlag(f, "seconds", 20);
  auto it = f.find("http");
  if (it == f.end()) Die("slowloris needs --http HOST:PORT");
  const std::string http = it->second;
  const int port = std::atoi(http.c_str() + http.rfind(':') + 1);
  auto open_slow = [port]() -> int {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<uint16_t>(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
      close(fd);
      return -1;
    }
    const std::string start = "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n";
    send(fd, start.data(), start.size(), MSG_NOSIGNAL);
    return fd;
  };
  struct Slow {
    int fd;
    Clock::time_point next;
  };
  std::vector<Slow> slow;
  uint64_t rng = 88172645463325252ull;
  auto gap = [&rng] {  // 2-4 s, xorshift
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return std::chrono::milliseconds(2000 + static_cast<int>(rng % 2001));
  };
  const auto start = Clock::now();
  for (int i = 0; i < connections; ++i) slow.push_back({open_slow(), start + gap()});
  std::atomic<bool> running{true};
  long reopened = 0, lines = 0;
  std::thread dribbler([&] {
    while (running) {
      const auto now = Clock::now();
      for (Slow& c : slow) {
        if (now < c.next) continue;
        const std::string line = "X-Slow: " + std::to_string(lines) + "\r\n";
        if (c.fd < 0 || send(c.fd, line.data(), line.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(line.size())) {
          if (c.fd >= 0) close(c.fd);
          c.fd = open_slow();  // the server closed it (header deadline): come back
          ++reopened;
        }
        ++lines;
        c.next = now + gap();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  std::this_thread::sleep_for(std::chrono::seconds(1));  // all slow connections are in
  std::vector<double> ms;
  int failed = 0;
  const auto until = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < until) {
    const auto t0 = Clock::now();
    RestConnection probe(http);  // a new client each time
    if (probe.Get("/healthz") != 200) ++failed;
    ms.push_back(Seconds(Clock::now() - t0) * 1000);
    std::this_thread::sleep_until(t0 + std::chrono::milliseconds(100));
  }
  running = false;
  dribbler.join();
  for (Slow& c : slow) {
    if (c.fd >= 0) close(c.fd);
  }
  std::sort(ms.begin(), ms.end());
  std::printf("slowloris: %d slow connections (one header line every 2-4 s; %ld reopened after the "
              "server closed them) for %.0f s: GET /healthz p50 %.3f ms, p99 %.3f ms, max %.3f ms "
              "(n=%zu, %d failed)\n",
              connections, reopened, seconds, Percentile(ms, 50), Percentile(ms, 99),
              ms.empty() ? 0.0 : ms.back(), ms.size(), failed);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr,
                 "usage: service_bench submit|latency|trace|distribution|load|slowloris HOST:PORT [--flag v]...\n");
    return 2;
  }
  const std::string mode = argv[1];
  const std::string address = argv[2];
  const std::map<std::string, std::string> flags = Flags(argc, argv, 3);
  if (mode == "submit") return Submit(address, flags);
  if (mode == "latency") return Latency(address, flags);
  if (mode == "trace") return Trace(address, flags);
  if (mode == "distribution") return Distribution(address, flags);
  if (mode == "load") return Load(address, flags);
  if (mode == "slowloris") return Slowloris(flags);
  std::fprintf(stderr, "service_bench: unknown mode %s\n", mode.c_str());
  return 2;
}

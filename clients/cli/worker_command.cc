// dolsim worker --server HOST:PORT [--slots N] [--max-runs K] [--idle-exit S] [--token-file F]:
// a remote worker of dolsimd (issue 12; docs/workers.md). It leases runs from WorkerService,
// executes each with the code of dolsimd's worker threads (runner::RunPlanFromRow, then
// runner::ExecuteRunIsolated: each run in its own supervised process, so an engine fault fails
// that run alone), heartbeats its leases every lease_seconds / 3, streams each output back with
// Complete (retried while the coordinator is unreachable), and exits after K runs or S idle
// seconds. SIGTERM / SIGINT stop its runs at once and hand their leases back (Fail, requeue).
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <list>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "commands.h"
#include "dolsim/foraging/foraging_run.h"
#include "dolsim/ode/ode_thread.h"
#include "dolsim/runner/execute_run.h"
#include "dolsim/runner/isolated_run.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"
#include "dolsim/v1/worker.grpc.pb.h"
#include "dolsim/workers/wire.h"
#include "rpc.h"

namespace dolsim::cli {
namespace {

using Clock = std::chrono::steady_clock;
using dolsim::v1::WorkerService;

struct WorkerOptions {
  std::string server;
  int slots = 1;
  int64_t max_runs = 0;
  double idle_exit_s = 0;
  std::string token_file;
  std::string isolation = "process";
  int64_t memory_limit_mb = runner::RunLimits{}.max_memory_bytes >> 20;
  int64_t cpu_limit_s = runner::RunLimits{}.max_cpu_seconds;
};

// One leased run and the thread executing it.
struct Task {
  dolsim::v1::LeasedRun leased;
  std::atomic<bool> cancel{false};      // stop the run (heartbeat said so, or shutdown)
  std::atomic<bool> lost{false};        // the coordinator no longer wants its output
  std::atomic<double> progress_s{0};
  std::atomic<bool> finished{false};
  std::thread thread;
};

std::string Env(const char* name) {
  const char* v = std::getenv(name);
  return v == nullptr ? std::string() : std::string(v);
}

dolsim::v1::WorkerIdentity Identity() {
  dolsim::v1::WorkerIdentity id;
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0) std::snprintf(host, sizeof host, "localhost");
  id.set_hostname(host);
  id.set_pid(getpid());
  id.set_slurm_job_id(Env("SLURM_JOB_ID"));
  id.set_slurm_array_job_id(Env("SLURM_ARRAY_JOB_ID"));
  id.set_slurm_array_task_id(Env("SLURM_ARRAY_TASK_ID"));
  return id;
}

bool Retryable(grpc::StatusCode code) {
  return code == grpc::StatusCode::UNAVAILABLE || code == grpc::StatusCode::DEADLINE_EXCEEDED ||
         code == grpc::StatusCode::RESOURCE_EXHAUSTED || code == grpc::StatusCode::ABORTED ||
         code == grpc::StatusCode::INTERNAL || code == grpc::StatusCode::UNKNOWN ||
         code == grpc::StatusCode::CANCELLED;
}

class Worker {
 public:
  Worker(const WorkerOptions& o, std::shared_ptr<grpc::Channel> channel)
      : o_(o), channel_(std::move(channel)), stub_(WorkerService::NewStub(channel_)),
        identity_(Identity()) {
    runner::ParseRunIsolation(o.isolation, &isolation_);
    limits_.max_memory_bytes = o.memory_limit_mb << 20;
    limits_.max_cpu_seconds = o.cpu_limit_s;
  }

  int Run();

 private:
  void Execute(Task& task);
  grpc::Status SendComplete(const Task& task, const runner::ExecutedRun& run);
  void SendFail(const Task& task, const std::string& reason, bool requeue);
  void HeartbeatLoop();
  void SignalLoop();
  void Wake() { cv_.notify_all(); }
  // Waits until `until`, a task finishing, or a stop.
  void WaitUntil(Clock::time_point until) {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait_until(lock, until, [&] { return stop_.load() || task_finished_; });
    task_finished_ = false;
  }

  const WorkerOptions& o_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<WorkerService::Stub> stub_;
  const dolsim::v1::WorkerIdentity identity_;
  runner::RunIsolation isolation_ = runner::RunIsolation::kProcess;
  runner::RunLimits limits_;

  std::atomic<bool> stop_{false};       // SIGTERM / SIGINT
  std::atomic<bool> done_{false};       // Run() is returning: helper threads end
  std::atomic<double> lease_seconds_{30};
  std::mutex mu_;
  std::condition_variable cv_;
  bool task_finished_ = false;          // mu_
  std::list<std::unique_ptr<Task>> tasks_;  // mu_ (the list; a task's fields are atomics)
  std::atomic<int64_t> completed_{0}, failed_{0};
};

void Worker::SignalLoop() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  const timespec tick{0, 200'000'000};
  while (!done_.load()) {
    const int sig = sigtimedwait(&set, nullptr, &tick);
    if (sig == SIGTERM || sig == SIGINT) {
      std::fprintf(stderr, "dolsim worker: signal %d: handing the leases back\n", sig);
      stop_.store(true);
      std::lock_guard<std::mutex> lock(mu_);
      for (auto& t : tasks_) t->cancel.store(true);
      cv_.notify_all();
    }
  }
}

void Worker::HeartbeatLoop() {
  // Every lease_seconds / 3 (the coordinator's, from the last Lease answer), checked every 50 ms.
  auto last = Clock::now();
  while (!done_.load()) {
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait_for(lock, std::chrono::milliseconds(50), [&] { return done_.load(); });
      if (done_.load()) return;
    }
    const auto period = std::chrono::duration<double>(lease_seconds_.load() / 3);
    if (Clock::now() - last < period) continue;
    last = Clock::now();
    dolsim::v1::HeartbeatRequest request;
    {
      std::lock_guard<std::mutex> lock(mu_);
      for (auto& t : tasks_) {
        if (t->finished.load() || t->lost.load()) continue;
        dolsim::v1::LeaseProgress& p = *request.add_leases();
        p.set_lease_id(t->leased.lease_id());
        p.set_simulated_s(t->progress_s.load(std::memory_order_relaxed));
      }
    }
    if (request.leases_size() == 0) continue;
    dolsim::v1::HeartbeatResponse response;
    const std::unique_ptr<grpc::ClientContext> ctx = NewContext(std::chrono::seconds(
        std::max<int64_t>(1, static_cast<int64_t>(lease_seconds_.load() / 3))));
    const grpc::Status status = stub_->Heartbeat(ctx.get(), request, &response);
    if (!status.ok()) {
      std::fprintf(stderr, "dolsim worker: heartbeat failed: %s\n",
                   status.error_message().c_str());
      continue;
    }
    std::lock_guard<std::mutex> lock(mu_);
    for (const dolsim::v1::LeaseCancel& c : response.cancel()) {
      for (auto& t : tasks_) {
        if (t->leased.lease_id() != c.lease_id()) continue;
        std::fprintf(stderr, "dolsim worker: run %lld lease %s: %s; stopping it\n",
                     static_cast<long long>(t->leased.run_id()), c.lease_id().c_str(),
                     c.reason() == dolsim::v1::EXPERIMENT_CANCELLED ? "experiment cancelled"
                                                                    : "lease lost");
        t->lost.store(true);
        t->cancel.store(true);
      }
    }
  }
}

grpc::Status Worker::SendComplete(const Task& task, const runner::ExecutedRun& run) {
  const std::unique_ptr<grpc::ClientContext> ctx = NewContext(std::chrono::seconds(120));
  dolsim::v1::CompleteResponse response;
  std::unique_ptr<grpc::ClientWriter<dolsim::v1::CompleteChunk>> writer =
      stub_->Complete(ctx.get(), &response);
  workers::WriteCompleteChunks(task.leased.lease_id(), run,
                               [&](const dolsim::v1::CompleteChunk& c) {
                                 return writer->Write(c);
                               });
  writer->WritesDone();
  grpc::Status status = writer->Finish();
  if (status.ok() && response.duplicate()) {
    std::fprintf(stderr, "dolsim worker: run %lld lease %s: already stored\n",
                 static_cast<long long>(task.leased.run_id()), task.leased.lease_id().c_str());
  }
  return status;
}

void Worker::SendFail(const Task& task, const std::string& reason, bool requeue) {
  dolsim::v1::FailRequest request;
  request.set_lease_id(task.leased.lease_id());
  request.set_reason(reason.substr(0, 4096));
  request.set_requeue(requeue);
  for (int attempt = 0; attempt < 5; ++attempt) {
    dolsim::v1::FailResponse response;
    const std::unique_ptr<grpc::ClientContext> ctx = NewContext(std::chrono::seconds(5));
    const grpc::Status status = stub_->Fail(ctx.get(), request, &response);
    if (status.ok()) return;
    if (!Retryable(status.error_code()) || (stop_.load() && attempt >= 1)) {
      std::fprintf(stderr, "dolsim worker: run %lld lease %s: Fail refused: %s\n",
                   static_cast<long long>(task.leased.run_id()), task.leased.lease_id().c_str(),
                   status.error_message().c_str());
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200 << attempt));
  }
}

void Worker::Execute(Task& task) {
  ode::ThreadInit();
  const auto t0 = Clock::now();
  const dolsim::v1::LeasedRun& leased = task.leased;
  absl::StatusOr<dolsim::v1::ExperimentSpec> spec = spec::ParseSpecJson(leased.spec_json());
  absl::Status ok = spec.ok() ? spec::ValidateSpec(*spec) : spec.status();
  absl::StatusOr<spec::RunPlan> plan = ok.ok() ? runner::RunPlanFromRow(
                                                     workers::RowOfLeasedRun(leased), *spec)
                                               : absl::StatusOr<spec::RunPlan>(ok);
  if (!plan.ok()) {
    SendFail(task, absl::StrCat("the worker cannot run it: ", plan.status().ToString()), false);
    failed_.fetch_add(1);
  } else {
    const foraging::RunControl control{&task.cancel, &task.progress_s};
    absl::StatusOr<runner::ExecutedRun> executed =
        runner::ExecuteRunIsolated(*spec, *plan, control, isolation_, limits_);
    const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
    if (task.lost.load()) {
      // Cancelled or re-leased elsewhere: the coordinator wants nothing back.
    } else if (stop_.load() && (task.cancel.load() || (executed.ok() && executed->cancelled))) {
      SendFail(task, "the worker is shutting down (SIGTERM/SIGINT)", true);
    } else if (!executed.ok()) {
      std::fprintf(stderr, "dolsim worker: run %lld lease %s: failed: %s\n",
                   static_cast<long long>(leased.run_id()), leased.lease_id().c_str(),
                   std::string(executed.status().message()).c_str());
      SendFail(task, std::string(executed.status().message()), false);
      failed_.fetch_add(1);
    } else if (executed->cancelled) {
      SendFail(task, "the run was stopped on the worker", true);
    } else {
      // Complete, retried while the coordinator is unreachable or its storage fails (the lease
      // is kept alive by the heartbeats meanwhile; a coordinator restart restores it).
      auto delay = std::chrono::milliseconds(100);
      const auto give_up = Clock::now() + std::chrono::minutes(10);
      for (;;) {
        const grpc::Status status = SendComplete(task, *executed);
        if (status.ok()) {
          completed_.fetch_add(1);
          std::fprintf(stderr, "dolsim worker: run %lld lease %s: done in %.2f s\n",
                       static_cast<long long>(leased.run_id()), leased.lease_id().c_str(), wall);
          break;
        }
        if (!Retryable(status.error_code()) || task.lost.load() || Clock::now() > give_up) {
          std::fprintf(stderr, "dolsim worker: run %lld lease %s: Complete refused: %s\n",
                       static_cast<long long>(leased.run_id()), leased.lease_id().c_str(),
                       status.error_message().c_str());
          break;
        }
        if (stop_.load()) {
          // Shutting down with an output the coordinator could not take: hand the lease back
          // (a rerun gives the same result) rather than wait.
          SendFail(task, "the worker is shutting down (SIGTERM/SIGINT)", true);
          break;
        }
        std::this_thread::sleep_for(delay);
        delay = std::min(delay * 2, std::chrono::milliseconds(2000));
      }
    }
  }
  ode::ThreadCleanup();
  task.finished.store(true);
  {
    std::lock_guard<std::mutex> lock(mu_);
    task_finished_ = true;
  }
  cv_.notify_all();
}

int Worker::Run() {
  ode::GlobalInit();
  std::printf("dolsim worker: serving %s slots=%d host=%s pid=%lld\n", o_.server.c_str(), o_.slots,
              identity_.hostname().c_str(), static_cast<long long>(identity_.pid()));
  std::fflush(stdout);
  std::thread signals([this] { SignalLoop(); });
  std::thread heartbeats([this] { HeartbeatLoop(); });
  std::mt19937_64 rng{std::random_device{}()};
  int64_t leased_total = 0;
  bool connected = false;
  int exit_code = kExitOk;
  auto idle_since = Clock::now();
  auto backoff = std::chrono::milliseconds(200);
  for (;;) {
    int active = 0;
    {
      std::lock_guard<std::mutex> lock(mu_);
      for (auto it = tasks_.begin(); it != tasks_.end();) {
        if ((*it)->finished.load()) {
          (*it)->thread.join();
          it = tasks_.erase(it);
        } else {
          ++it;
        }
      }
      active = static_cast<int>(tasks_.size());
    }
    if (stop_.load()) break;
    if (o_.max_runs > 0 && leased_total >= o_.max_runs) {
      if (active == 0) break;
      WaitUntil(Clock::now() + std::chrono::seconds(1));
      continue;
    }
    int free = o_.slots - active;
    if (o_.max_runs > 0) free = static_cast<int>(std::min<int64_t>(free, o_.max_runs - leased_total));
    if (free <= 0) {
      WaitUntil(Clock::now() + std::chrono::seconds(1));
      continue;
    }
    if (active > 0) idle_since = Clock::now();
    dolsim::v1::LeaseRequest request;
    *request.mutable_worker() = identity_;
    request.set_max_runs(std::min(free, 64));
    dolsim::v1::LeaseResponse response;
    const std::unique_ptr<grpc::ClientContext> ctx = NewContext(std::chrono::seconds(30));
    const grpc::Status status = stub_->Lease(ctx.get(), request, &response);
    const bool idle_over = active == 0 && o_.idle_exit_s > 0 &&
                           std::chrono::duration<double>(Clock::now() - idle_since).count() >=
                               o_.idle_exit_s;
    if (!status.ok()) {
      if (!Retryable(status.error_code())) {
        exit_code = ReportRpcError("worker", o_.server, status, *channel_);
        break;
      }
      if (idle_over) {
        if (!connected) exit_code = ReportRpcError("worker", o_.server, status, *channel_);
        break;
      }
      std::uniform_int_distribution<int> jitter(0, static_cast<int>(backoff.count() / 2));
      WaitUntil(Clock::now() + backoff + std::chrono::milliseconds(jitter(rng)));
      backoff = std::min(backoff * 2, std::chrono::milliseconds(5000));
      continue;
    }
    connected = true;
    backoff = std::chrono::milliseconds(200);
    if (response.lease_seconds() > 0) lease_seconds_.store(response.lease_seconds());
    if (response.runs_size() == 0) {
      if (idle_over) break;
      double wait_s = response.retry_after_s() > 0 ? response.retry_after_s() : 1.0;
      std::uniform_real_distribution<double> jitter(0.75, 1.25);
      wait_s *= jitter(rng);
      if (active == 0 && o_.idle_exit_s > 0) {
        const double left =
            o_.idle_exit_s - std::chrono::duration<double>(Clock::now() - idle_since).count();
        wait_s = std::max(0.01, std::min(wait_s, left));
      }
      WaitUntil(Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                   std::chrono::duration<double>(wait_s)));
      continue;
    }
    idle_since = Clock::now();
    std::lock_guard<std::mutex> lock(mu_);
    for (const dolsim::v1::LeasedRun& run : response.runs()) {
      ++leased_total;
      auto task = std::make_unique<Task>();
      task->leased = run;
      Task* t = task.get();
      if (stop_.load()) t->cancel.store(true);
      tasks_.push_back(std::move(task));
      t->thread = std::thread([this, t] { Execute(*t); });
    }
  }
  // Stop: cancel what runs (their threads hand the leases back), then wait for them.
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stop_.load()) {
      for (auto& t : tasks_) t->cancel.store(true);
    }
  }
  for (;;) {
    std::unique_ptr<Task> t;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (tasks_.empty()) break;
      t = std::move(tasks_.front());
      tasks_.pop_front();
    }
    t->thread.join();
  }
  done_.store(true);
  cv_.notify_all();
  heartbeats.join();
  signals.join();
  std::fprintf(stderr, "dolsim worker: stopped: %lld runs completed, %lld failed\n",
               static_cast<long long>(completed_.load()), static_cast<long long>(failed_.load()));
  return exit_code;
}

int RunWorker(WorkerOptions& o) {
  if (!o.token_file.empty()) {
    std::ifstream in(o.token_file);
    std::string token;
    if (!in || !std::getline(in, token)) {
      std::fprintf(stderr, "dolsim worker: --token-file '%s': cannot be read\n",
                   o.token_file.c_str());
      return kExitBadInput;
    }
    while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
    if (token.empty()) {
      std::fprintf(stderr, "dolsim worker: --token-file '%s': the first line is empty\n",
                   o.token_file.c_str());
      return kExitBadInput;
    }
    Security().token = token;
    if (!LoadClientSecurity()) return kExitBadInput;
  }
  // The stop signals are taken by the worker's signal thread (sigtimedwait): block them in every
  // thread, which inherit the mask.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  Worker worker(o, Connect(o.server));
  return worker.Run();
}

}  // namespace

Command AddWorkerCommand(CLI::App& app) {
  auto o = std::make_shared<WorkerOptions>();
  CLI::App* sub = app.add_subcommand(
      "worker", "Execute runs of a dolsimd (its WorkerService) on this machine: a remote worker");
  AddServerOption(sub, &o->server);
  sub->add_option("--slots", o->slots, "runs executed at once")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  sub->add_option("--max-runs", o->max_runs, "exit after this many runs; 0: no limit")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--idle-exit", o->idle_exit_s,
                  "exit after this many seconds without a run (nothing queued, or the server "
                  "unreachable); 0: never")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1e7));
  sub->add_option("--token-file", o->token_file,
                  "a file whose first line is the worker token (dolsimd --worker-token-file); "
                  "else --token / DOLSIM_TOKEN");
  sub->add_option("--run-isolation", o->isolation,
                  "process: each run in a supervised child process (an engine fault fails that "
                  "run alone); thread: in the worker's thread")
      ->capture_default_str()
      ->check(CLI::IsMember({"process", "thread"}));
  sub->add_option("--run-memory-limit-mb", o->memory_limit_mb,
                  "memory each run's process may add to the worker's (RLIMIT_AS); 0: no limit")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 30));
  sub->add_option("--run-cpu-limit-s", o->cpu_limit_s,
                  "CPU seconds each run's process may use (RLIMIT_CPU); 0: no limit")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 40));
  return {sub, [o] { return RunWorker(*o); }};
}

}  // namespace dolsim::cli

// The WatchExperiment streams of ExperimentServiceImpl, served with gRPC's asynchronous API on one
// thread of their own (WatchStreams), so that an open stream holds no thread.
//
// Why not the synchronous API: each open stream held one of gRPC's threads; 1 000 streams made
// 1 021 threads, and their per-thread state (Abseil's LowLevelAlloc, glibc arenas and caches)
// stayed resident after they closed (README, "Where the RSS after the load is"). Why not the
// callback API: with a callback method gRPC 1.51 starts a CallbackAlternativeCQ whose polling
// threads stall in-flight synchronous calls by ~100 ms every second (server/service/README.md).
// A completion queue of our own (ServerBuilder::AddCompletionQueue), polled by our thread, has
// neither cost.
//
// The stream's contract is the synchronous version's: an event at once, then one after a change
// (not more often than kWatchMinInterval) and at least every kWatchHeartbeat, until the event with
// a terminal state; the streams of one experiment share its event; a stream whose token was
// removed ends before its next message; Shutdown ends every stream with UNAVAILABLE.
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <set>
#include <thread>

#include <grpcpp/alarm.h>
#include <grpcpp/grpcpp.h>

#include "absl/status/status.h"
#include "dolsim/service/auth.h"
#include "dolsim/service/grpc_services.h"
#include "dolsim/service/job_manager.h"

namespace dolsim::service {

class WatchHub;

class WatchStreams {
 public:
  WatchStreams(ExperimentServiceImpl& service, JobManager& jobs, const WatchLimits& limits,
               const Authenticator& auth);
  ~WatchStreams();

  // Before BuildAndStart: the queue the streams' calls arrive on.
  void AddQueue(grpc::ServerBuilder& builder);
  // After BuildAndStart: the thread that serves them.
  void Start();
  // Any thread: ends every open stream with UNAVAILABLE and refuses new ones (the thread does it
  // within a moment; the server's Shutdown then waits for those ends).
  void Shutdown();
  // After grpc::Server::Shutdown: shuts the queue down, drains it and joins the thread.
  void Stop();

  // Open streams (ExperimentServiceImpl::open_watch_streams; GrpcServicesTest reads it).
  int open_streams() const { return open_.load(); }

 private:
  struct Call;
  enum class Op { kRequest, kWrite, kFinish, kDone, kWake };
  struct Tag {
    Call* call;
    Op op;
  };

  void Run();
  void Dispatch(const Tag& tag, bool ok);
  void RequestNext();
  void OnRequest(Call* c, bool ok);
  void OnWrite(Call* c, bool ok);
  void OnFinish(Call* c);
  void OnDone(Call* c);
  void BeginShutdown();
  void SendDueEvents();
  void SendIfDue(Call* c, std::chrono::steady_clock::time_point now);
  void FinishWith(Call* c, absl::Status status);
  void Detach(Call* c);  // leaves the hub and the active set
  void Log(Call* c);
  void MaybeDelete(Call* c);

  ExperimentServiceImpl& service_;
  JobManager& jobs_;
  const Authenticator& auth_;
  std::unique_ptr<WatchHub> hub_;
  std::unique_ptr<grpc::ServerCompletionQueue> cq_;
  std::thread thread_;
  grpc::Alarm wake_;
  Tag wake_tag_{nullptr, Op::kWake};
  std::atomic<bool> shutdown_requested_{false};
  std::atomic<bool> wake_set_{false};
  std::atomic<int> open_{0};
  bool started_ = false, stopped_ = false;
  // The serving thread's own state.
  bool shutting_down_ = false;
  std::set<Call*> calls_;   // every Call alive, the pending request included
  std::set<Call*> active_;  // streams registered with the hub, events still to send
  std::chrono::steady_clock::time_point next_scan_{};
};

}  // namespace dolsim::service

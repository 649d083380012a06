// Service-level tests: many clients at once. Concurrent submissions under one requestId make one
// experiment; readers are served while the workers are busy; open REST watch streams do not
// starve the other REST requests.
#include <gtest/gtest.h>

#include <atomic>
#include <future>
#include <set>

#include <poll.h>

#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

// GET `target` and wait up to `timeout_s` for the status line: its code, or 0 if none came.
int StatusWithin(int port, const std::string& target, double timeout_s) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return 0;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  int status = 0;
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0) {
    const std::string wire =
        "GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n";
    if (send(fd, wire.data(), wire.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(wire.size())) {
      std::string got;
      const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
      while (got.find("\r\n") == std::string::npos && Clock::now() < deadline) {
        pollfd p{fd, POLLIN, 0};
        const int left_ms = static_cast<int>(
            std::chrono::duration<double, std::milli>(deadline - Clock::now()).count());
        if (poll(&p, 1, std::max(1, left_ms)) <= 0) break;
        char buf[512];
        const ssize_t n = recv(fd, buf, sizeof buf, 0);
        if (n <= 0) break;
        got.append(buf, static_cast<size_t>(n));
      }
      if (got.compare(0, 9, "HTTP/1.1 ") == 0) status = std::atoi(got.c_str() + 9);
    }
  }
  close(fd);
  return status;
}

using ConcurrencyTest = DolsimdTest;

SpecBuilder LongSpec() {
  SpecBuilder s;
  s.name = "e2e-long";
  s.instances = 3;
  s.group_sizes = {4};
  s.duration_s = 100000;
  return s;
}

// 16 clients submit the same spec under one requestId at the same moment: all get the same
// experiment. Then 8 clients race two different specs under a fresh key: one spec wins, its
// submitters share one id, the others get ALREADY_EXISTS.
TEST_F(ConcurrencyTest, ConcurrentSubmissionsUnderOneRequestIdMakeOneExperiment) {
  SpecBuilder spec;
  spec.name = "e2e-race";
  spec.duration_s = 300;
  const v1::ExperimentSpec proto = spec.Proto();
  std::atomic<bool> go{false};
  std::vector<std::future<std::pair<grpc::Status, int64_t>>> results;
  for (int i = 0; i < 16; ++i) {
    results.push_back(std::async(std::launch::async, [&] {
      Clients own(address());
      while (!go.load()) std::this_thread::yield();
      v1::Experiment e;
      const grpc::Status s = own.Submit(proto, "race-key", &e);
      return std::make_pair(s, e.id());
    }));
  }
  go = true;
  std::set<int64_t> ids;
  for (auto& f : results) {
    const auto [s, id] = f.get();
    EXPECT_TRUE(s.ok()) << Describe(s);
    if (s.ok()) ids.insert(id);
  }
  EXPECT_EQ(ids.size(), 1u);
  std::vector<v1::Experiment> all;
  ASSERT_TRUE(rpc_.AllExperiments(&all).ok());
  EXPECT_EQ(all.size(), 1u);

  SpecBuilder other = spec;
  other.seed = 77;
  const v1::ExperimentSpec protos[2] = {spec.Proto(), other.Proto()};
  go = false;
  results.clear();
  for (int i = 0; i < 8; ++i) {
    results.push_back(std::async(std::launch::async, [&, i] {
      Clients own(address());
      while (!go.load()) std::this_thread::yield();
      v1::Experiment e;
      const grpc::Status s = own.Submit(protos[i % 2], "race-key-2", &e);
      return std::make_pair(s, e.id() * 10 + (i % 2));
    }));
  }
  go = true;
  std::set<int64_t> winners;
  int ok = 0, exists = 0;
  for (auto& f : results) {
    const auto [s, tagged] = f.get();
    if (s.ok()) {
      ++ok;
      winners.insert(tagged);
    } else {
      EXPECT_EQ(s.error_code(), grpc::StatusCode::ALREADY_EXISTS) << Describe(s);
      ++exists;
    }
  }
  EXPECT_EQ(winners.size(), 1u) << "several (experiment, spec) pairs won the key";
  EXPECT_EQ(ok, 4);
  EXPECT_EQ(exists, 4);
  ASSERT_TRUE(rpc_.AllExperiments(&all).ok());
  EXPECT_EQ(all.size(), 2u);
}

// While two workers simulate, 8 readers issue GetExperiment, ListRuns, GetPlTrace and
// GetExperimentSummary for two seconds: every call succeeds.
TEST_F(ConcurrencyTest, ReadersAreServedWhileWorkersAreBusy) {
  SpecBuilder small;
  small.duration_s = 600;
  small.group_sizes = {3};
  const v1::Experiment done = SubmitAndWait(small);
  std::vector<v1::Run> done_runs;
  ASSERT_TRUE(rpc_.AllRuns(done.id(), &done_runs).ok());
  ASSERT_EQ(done_runs.size(), 1u);

  v1::Experiment busy;
  ASSERT_TRUE(rpc_.Submit(LongSpec().Proto(), "", &busy).ok());
  bool reached = false;
  rpc_.WaitFor(busy.id(), [](const v1::Experiment& x) { return x.runs_running() == 2; }, 30,
               &reached);
  ASSERT_TRUE(reached);

  std::atomic<int> calls{0};
  std::vector<std::future<std::string>> readers;
  const auto until = Clock::now() + std::chrono::seconds(2);
  for (int i = 0; i < 8; ++i) {
    readers.push_back(std::async(std::launch::async, [&, i] {
      Clients own(address());
      while (Clock::now() < until) {
        grpc::Status s;
        switch (i % 4) {
          case 0: {
            v1::Experiment e;
            s = own.Get(busy.id(), &e);
            break;
          }
          case 1: {
            std::vector<v1::Run> runs;
            s = own.AllRuns(busy.id(), &runs);
            break;
          }
          case 2: {
            v1::GetPlTraceRequest req;
            req.set_run_id(done_runs[0].id());
            req.set_step_s(1);
            s = ReadTracePage(*own.traces, req).status;
            break;
          }
          default: {
            v1::ExperimentSummary summary;
            s = own.Summary(done.id(), &summary);
          }
        }
        if (!s.ok()) return "call kind " + std::to_string(i % 4) + ": " + Describe(s);
        ++calls;
      }
      return std::string();
    }));
  }
  for (auto& f : readers) EXPECT_EQ(f.get(), "");
  EXPECT_GT(calls.load(), 8);
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Cancel(busy.id(), &e).ok());
}

// 40 REST watch streams are open on a running experiment (more than the gateway's HTTP
// threads): /healthz and GET /v1/experiments/{id} still answer at once.
TEST_F(ConcurrencyTest, OpenRestWatchStreamsDoNotStarveOtherRequests) {
  v1::Experiment busy;
  ASSERT_TRUE(rpc_.Submit(LongSpec().Proto(), "", &busy).ok());
  bool reached = false;
  rpc_.WaitFor(busy.id(), [](const v1::Experiment& x) { return x.runs_running() == 2; }, 30,
               &reached);
  ASSERT_TRUE(reached);

  const int port = server_.http_port();
  const std::string watch = "/v1/experiments/" + std::to_string(busy.id()) + ":watch";
  std::vector<std::future<std::optional<HttpResponse>>> watchers;
  for (int i = 0; i < 40; ++i) {
    watchers.push_back(std::async(std::launch::async, [port, watch] {
      return rest::test_http::Fetch(port, {"GET", watch, "", "", true});
    }));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));

  for (const std::string& target :
       {std::string("/healthz"), "/v1/experiments/" + std::to_string(busy.id())}) {
    EXPECT_EQ(StatusWithin(port, target, 3), 200)
        << "GET " << target << " got no answer within 3 s while 40 REST watch streams were open";
  }

  v1::Experiment e;
  ASSERT_TRUE(rpc_.Cancel(busy.id(), &e).ok());
  for (auto& w : watchers) {
    ASSERT_EQ(w.wait_for(std::chrono::seconds(30)), std::future_status::ready);
    w.get();
  }
}

}  // namespace
}  // namespace dolsim::e2e

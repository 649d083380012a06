// Helpers of the service-level tests (issue 3, "Tests"): each test starts the real dolsimd on
// 127.0.0.1 with ephemeral ports (port 0) and a temporary database, and talks to it as a user
// would: through the `dolsim` CLI, through REST (a raw HTTP/1.1 client over a socket) and through
// the generated gRPC stubs.
//
// ctest sets DOLSIM_DOLSIMD (the server binary) and DOLSIM_CLI (the dolsim binary). Only
// processes these helpers spawned are ever signalled, by their pid.
//
// Header-only (every *_test.cc of tests/e2e/ is one e2e_tests binary; helpers are inline).
#pragma once

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>
#include <netinet/in.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <numeric>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/message_differencer.h>
#include <grpcpp/grpcpp.h>

#include "dolsim/v1/service.grpc.pb.h"
#include "tests/common/temp_files.h"
#include "tests/rest/raw_http_client.h"

extern char** environ;

namespace dolsim::e2e {

namespace fs = std::filesystem;
namespace v1 = ::dolsim::v1;
using Clock = std::chrono::steady_clock;
using rest::test_http::HttpResponse;
using rest::test_http::RawHttpClient;

// CLI exit codes (issue 3, "CLI client").
inline constexpr int kExitOk = 0;
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitNotFound = 3;
inline constexpr int kExitUnreachable = 4;

// ---------------------------------------------------------------------------------------------
// Files
// ---------------------------------------------------------------------------------------------

// TempDir, ReadFileOrEmpty, WriteFile: tests/common/temp_files.h.
using test_files::TempDir;
using test_files::ReadFileOrEmpty;
using test_files::WriteFile;

inline std::string Tail(const std::string& text, size_t n = 4000) {
  return text.size() <= n ? text : "..." + text.substr(text.size() - n);
}

// ---------------------------------------------------------------------------------------------
// Processes
// ---------------------------------------------------------------------------------------------

inline std::string EnvPath(const char* name) {
  const char* v = std::getenv(name);
  return v != nullptr ? v : "";
}
// $DOLSIM_CLI, else the path compiled in (DOLSIM_CLI_PATH), else "".
inline std::string CliPath() {
  std::string path = EnvPath("DOLSIM_CLI");
#ifdef DOLSIM_CLI_PATH
  if (path.empty()) path = DOLSIM_CLI_PATH;
#endif
  return path;
}

// $DOLSIM_DOLSIMD, else the path compiled in (DOLSIM_DOLSIMD_PATH), else the build tree's place
// next to the CLI (BUILD/clients/cli/dolsim -> BUILD/server/dolsimd/dolsimd). The fallbacks
// matter: gtest_discover_tests (CMake 3.25) keeps only the first entry of a list-valued
// ENVIRONMENT property, so under ctest only DOLSIM_CLI may arrive.
inline std::string DolsimdPath() {
  std::string path = EnvPath("DOLSIM_DOLSIMD");
#ifdef DOLSIM_DOLSIMD_PATH
  if (path.empty()) path = DOLSIM_DOLSIMD_PATH;
#endif
  if (path.empty()) {
    const fs::path cli = CliPath();
    if (!cli.empty() && cli.filename() == "dolsim" && cli.parent_path().filename() == "cli") {
      const fs::path derived =
          cli.parent_path().parent_path().parent_path() / "server" / "dolsimd" / "dolsimd";
      std::error_code ec;
      if (fs::exists(derived, ec)) path = derived.string();
    }
  }
  return path;
}

// Spawns `path args...` with stdin from /dev/null and stdout, stderr to the given files. The
// child gets SIGKILL if this process dies first (PR_SET_PDEATHSIG), so that a test killed by a
// timeout leaves no server behind. Returns the pid, or -1 with `error` set.
inline pid_t Spawn(const std::string& path, const std::vector<std::string>& args,
                   const std::string& out_path, const std::string& err_path, std::string* error) {
  if (path.empty()) {
    *error = "binary path is empty (ctest sets DOLSIM_CLI and DOLSIM_DOLSIMD)";
    return -1;
  }
  if (access(path.c_str(), X_OK) != 0) {
    *error = path + ": " + std::strerror(errno);
    return -1;
  }
  // Everything the child needs is prepared before fork: after it, only async-signal-safe calls.
  std::vector<std::string> argv_storage;
  argv_storage.push_back(path);
  argv_storage.insert(argv_storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : argv_storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) {
    *error = std::string("fork: ") + std::strerror(errno);
    return -1;
  }
  if (pid == 0) {
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != parent) _exit(127);  // the parent is already gone
    const int in = open("/dev/null", O_RDONLY);
    const int out = open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    const int err = open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
    if (in < 0 || out < 0 || err < 0) _exit(127);
    dup2(in, STDIN_FILENO);
    dup2(out, STDOUT_FILENO);
    dup2(err, STDERR_FILENO);
    // Signals blocked or ignored here must not leak into the child.
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    execve(path.c_str(), argv.data(), environ);
    _exit(127);
  }
  return pid;
}

struct WaitResult {
  bool exited = false;  // false: still running at the deadline
  int exit_code = -1;   // -1 unless it exited normally
  int signal = 0;       // the signal that ended it
};

// Waits up to `timeout_s` for our child `pid`.
inline WaitResult WaitChild(pid_t pid, double timeout_s) {
  WaitResult w;
  const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
  int status = 0;
  for (;;) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) break;
    if (r < 0 && errno != EINTR) return w;
    if (Clock::now() > deadline) return w;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  w.exited = true;
  if (WIFEXITED(status)) w.exit_code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) w.signal = WTERMSIG(status);
  return w;
}

struct ProcessResult {
  int exit_code = -1;  // -1 unless the process exited normally
  int signal = 0;
  bool timed_out = false;
  double seconds = 0;  // wall time
  std::string spawn_error;
  std::string out, err;

  std::string Describe() const {
    std::ostringstream ss;
    ss << "exit code " << exit_code;
    if (signal != 0) ss << ", killed by signal " << signal;
    if (timed_out) ss << " (timed out)";
    if (!spawn_error.empty()) ss << ", spawn failed: " << spawn_error;
    ss << " after " << seconds << " s\n--- stdout ---\n"
       << Tail(out) << "\n--- stderr ---\n" << Tail(err);
    return ss.str();
  }
};

// Runs `binary ARGS...` to completion (killed after `timeout_s`), stdout and stderr captured.
inline ProcessResult RunProcess(const std::string& binary, const std::vector<std::string>& args,
                                double timeout_s = 120) {
  ProcessResult result;
  TempDir capture;
  const std::string out_path = capture.File("stdout");
  const std::string err_path = capture.File("stderr");
  const auto start = Clock::now();
  const pid_t pid = Spawn(binary, args, out_path, err_path, &result.spawn_error);
  if (pid < 0) return result;
  WaitResult w = WaitChild(pid, timeout_s);
  if (!w.exited) {
    kill(pid, SIGKILL);  // our own child, by its pid
    w = WaitChild(pid, 10);
    result.timed_out = true;
  }
  result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  result.exit_code = w.exit_code;
  result.signal = w.signal;
  result.out = ReadFileOrEmpty(out_path);
  result.err = ReadFileOrEmpty(err_path);
  return result;
}

// `dolsim ARGS...`
inline ProcessResult RunCli(const std::vector<std::string>& args, double timeout_s = 120) {
  return RunProcess(CliPath(), args, timeout_s);
}

inline std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (!line.empty()) lines.push_back(line);
  }
  return lines;
}

inline std::string FirstLine(const std::string& text) {
  const std::vector<std::string> lines = Lines(text);
  return lines.empty() ? "" : lines.front();
}
inline std::string LastLine(const std::string& text) {
  const std::vector<std::string> lines = Lines(text);
  return lines.empty() ? "" : lines.back();
}

// A loopback TCP port that is bound but not listening: connections to it are refused, and no
// other process can take it while `fd` is open.
struct ClosedPort {
  int fd = -1;
  int port = 0;
  ClosedPort() {
    fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    addr.sin_port = 0;
    if (fd >= 0 && bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0) {
      socklen_t len = sizeof addr;
      getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
      port = ntohs(addr.sin_port);
    }
  }
  ~ClosedPort() {
    if (fd >= 0) close(fd);
  }
  ClosedPort(const ClosedPort&) = delete;
  ClosedPort& operator=(const ClosedPort&) = delete;
};

// ---------------------------------------------------------------------------------------------
// dolsimd
// ---------------------------------------------------------------------------------------------

struct ServerOptions {
  std::string db;  // required
  std::string grpc_listen = "127.0.0.1:0";
  int workers = 2;
  std::optional<int64_t> max_queued_runs;
  std::vector<std::string> extra_args;  // more flags, e.g. {"--max-queued-runs-per-client", "5"}
};

// One dolsimd process on 127.0.0.1, ports 0, started with Start(), stopped with Terminate()
// (SIGTERM) or Kill9(). The destructor SIGKILLs a process still running.
class Dolsimd {
 public:
  Dolsimd() = default;
  ~Dolsimd() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);  // our own child
      WaitChild(pid_, 10);
    }
  }
  Dolsimd(const Dolsimd&) = delete;
  Dolsimd& operator=(const Dolsimd&) = delete;

  // Starts the server and waits (up to `timeout_s`) for its "dolsimd listening" line. `logdir`
  // holds the captured stdout and stderr (one pair per start: `tag`).
  bool Start(const ServerOptions& o, const fs::path& logdir, const std::string& tag,
             std::string* error, double timeout_s = 30) {
    out_path_ = (logdir / ("dolsimd-" + tag + ".out")).string();
    err_path_ = (logdir / ("dolsimd-" + tag + ".err")).string();
    std::vector<std::string> args = {"--db",          o.db,        "--grpc-listen",
                                      o.grpc_listen,  "--http-listen", "127.0.0.1:0",
                                      "--workers",    std::to_string(o.workers)};
    if (o.max_queued_runs) {
      args.push_back("--max-queued-runs");
      args.push_back(std::to_string(*o.max_queued_runs));
    }
    args.insert(args.end(), o.extra_args.begin(), o.extra_args.end());
    pid_ = Spawn(DolsimdPath(), args, out_path_, err_path_, error);
    if (pid_ < 0) return false;
    static const std::regex kListening(
        R"(dolsimd listening grpc=([0-9.]+):([0-9]+) http=([0-9.]+):([0-9]+))");
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    while (Clock::now() < deadline) {
      const std::string out = ReadFileOrEmpty(out_path_);
      std::smatch m;
      if (std::regex_search(out, m, kListening)) {
        grpc_address_ = m.str(1) + ":" + m.str(2);
        http_port_ = std::stoi(m.str(4));
        return true;
      }
      const WaitResult w = WaitChild(pid_, 0);
      if (w.exited) {
        pid_ = -1;
        *error = "dolsimd exited (code " + std::to_string(w.exit_code) + ", signal " +
                 std::to_string(w.signal) + ") before listening; stdout: " + out +
                 "\nstderr: " + Tail(ReadFileOrEmpty(err_path_));
        return false;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    *error = "no 'dolsimd listening' line within " + std::to_string(timeout_s) +
             " s; stdout: " + ReadFileOrEmpty(out_path_) +
             "\nstderr: " + Tail(ReadFileOrEmpty(err_path_));
    return false;
  }

  // SIGTERM, then waits up to `timeout_s`; SIGKILL if it did not exit (then exited = false).
  WaitResult Terminate(double timeout_s = 20) {
    WaitResult w;
    if (pid_ <= 0) return w;
    kill(pid_, SIGTERM);
    w = WaitChild(pid_, timeout_s);
    if (!w.exited) {
      kill(pid_, SIGKILL);
      WaitChild(pid_, 10);
    }
    pid_ = -1;
    return w;
  }

  // kill -9: no chance to clean up.
  void Kill9() {
    if (pid_ <= 0) return;
    kill(pid_, SIGKILL);
    WaitChild(pid_, 10);
    pid_ = -1;
  }

  bool running() const { return pid_ > 0; }
  pid_t pid() const { return pid_; }
  const std::string& grpc_address() const { return grpc_address_; }
  int http_port() const { return http_port_; }
  std::string Stderr() const { return ReadFileOrEmpty(err_path_); }

 private:
  pid_t pid_ = -1;
  std::string out_path_, err_path_;
  std::string grpc_address_;
  int http_port_ = 0;
};

// ---------------------------------------------------------------------------------------------
// JSON (protobuf's JSON mapping)
// ---------------------------------------------------------------------------------------------

template <typename M>
std::string ToJson(const M& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = false;
  (void)google::protobuf::util::MessageToJsonString(m, &out, options);
  return out;
}

// Parses `json` into `m`; "" on success, else the parser's message.
template <typename M>
std::string FromJson(const std::string& json, M* m, bool ignore_unknown = false) {
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = ignore_unknown;
  const auto status = google::protobuf::util::JsonStringToMessage(json, m, options);
  return status.ok() ? "" : std::string(status.ToString());
}

// A JSON object as a google.protobuf.Struct (nullopt if it is not one).
inline std::optional<google::protobuf::Struct> ParseObject(const std::string& json) {
  google::protobuf::Struct s;
  if (!FromJson(json, &s).empty()) return std::nullopt;
  return s;
}

// The differences between two messages ("" when equal).
template <typename M>
std::string Diff(const M& a, const M& b) {
  std::string report;
  google::protobuf::util::MessageDifferencer differencer;
  differencer.ReportDifferencesToString(&report);
  if (differencer.Compare(a, b)) return "";
  return report.empty() ? "differ" : report;
}

// A summary JSON (`dolsim summary --json`, `dolsim sim --json`) without its "wall_seconds"
// (wall-clock) and, if asked, without "experiment_id".
inline std::string StripSummaryJson(std::string json, bool strip_experiment_id) {
  json = std::regex_replace(json, std::regex(R"("wall_seconds":[^,}]*,?)"), "");
  if (strip_experiment_id) {
    json = std::regex_replace(json, std::regex(R"("experiment_id":[^,}]*,?)"), "");
  }
  return json;
}

// ---------------------------------------------------------------------------------------------
// Specs
// ---------------------------------------------------------------------------------------------

// A small prey-retrieval spec (PLANAR s-bots), as JSON.
struct SpecBuilder {
  std::string name = "e2e";
  uint64_t seed = 1;
  int instances = 1;
  std::vector<int> group_sizes = {2};
  std::vector<double> densities = {0.02};
  std::vector<std::string> policies = {"VARIABLE_DELTA"};
  double duration_s = 600;
  std::string extra_foraging;  // e.g. R"("densityChanges": [...])", without a leading comma

  std::string Json() const {
    std::ostringstream s;
    s.precision(17);
    s << R"({"name": ")" << name << R"(", "seed": )" << seed << R"(, "instances": )"
      << instances << R"(, "foraging": {"robot": "SBOT", "physics": "PLANAR", "groupSizes": [)";
    for (size_t i = 0; i < group_sizes.size(); ++i) s << (i ? ", " : "") << group_sizes[i];
    s << R"(], "densities": [)";
    for (size_t i = 0; i < densities.size(); ++i) s << (i ? ", " : "") << densities[i];
    s << R"(], "policies": [)";
    for (size_t i = 0; i < policies.size(); ++i) {
      s << (i ? ", " : "") << '"' << policies[i] << '"';
    }
    s << R"(], "durationS": )" << duration_s;
    if (!extra_foraging.empty()) s << ", " << extra_foraging;
    s << "}}";
    return s.str();
  }
  int Runs() const {
    return instances * static_cast<int>(group_sizes.size() * densities.size() * policies.size());
  }
  v1::ExperimentSpec Proto() const {
    v1::ExperimentSpec spec;
    const std::string error = FromJson(Json(), &spec);
    EXPECT_EQ(error, "") << Json();
    return spec;
  }
};

// ---------------------------------------------------------------------------------------------
// gRPC
// ---------------------------------------------------------------------------------------------

inline std::unique_ptr<grpc::ClientContext> Ctx(double timeout_s = 15) {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() +
                    std::chrono::microseconds(static_cast<int64_t>(timeout_s * 1e6)));
  return ctx;
}

inline const char* CodeName(grpc::StatusCode code) {
  static const char* const kNames[] = {
      "OK",        "CANCELLED",          "UNKNOWN",  "INVALID_ARGUMENT", "DEADLINE_EXCEEDED",
      "NOT_FOUND", "ALREADY_EXISTS",     "PERMISSION_DENIED", "RESOURCE_EXHAUSTED",
      "FAILED_PRECONDITION", "ABORTED", "OUT_OF_RANGE", "UNIMPLEMENTED", "INTERNAL",
      "UNAVAILABLE", "DATA_LOSS", "UNAUTHENTICATED"};
  const int i = static_cast<int>(code);
  return i >= 0 && i < 17 ? kNames[i] : "?";
}

inline std::string Describe(const grpc::Status& s) {
  return std::string(CodeName(s.error_code())) + ": " + s.error_message();
}

inline bool IsTerminal(v1::JobState s) {
  return s == v1::SUCCEEDED || s == v1::FAILED || s == v1::CANCELLED;
}

// Channel and stubs of one server address.
struct Clients {
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::ExperimentService::Stub> experiments;
  std::unique_ptr<v1::TraceService::Stub> traces;

  explicit Clients(const std::string& address = "") {
    if (!address.empty()) Connect(address);
  }
  void Connect(const std::string& address) {
    channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
    experiments = v1::ExperimentService::NewStub(channel);
    traces = v1::TraceService::NewStub(channel);
  }

  grpc::Status Submit(const v1::ExperimentSpec& spec, const std::string& request_id,
                      v1::Experiment* out) {
    v1::SubmitExperimentRequest req;
    *req.mutable_spec() = spec;
    req.set_request_id(request_id);
    return experiments->SubmitExperiment(Ctx().get(), req, out);
  }
  grpc::Status Get(int64_t id, v1::Experiment* out) {
    v1::GetExperimentRequest req;
    req.set_id(id);
    return experiments->GetExperiment(Ctx().get(), req, out);
  }
  grpc::Status Cancel(int64_t id, v1::Experiment* out) {
    v1::CancelExperimentRequest req;
    req.set_id(id);
    return experiments->CancelExperiment(Ctx().get(), req, out);
  }
  grpc::Status Summary(int64_t id, v1::ExperimentSummary* out) {
    v1::GetExperimentSummaryRequest req;
    req.set_experiment_id(id);
    return traces->GetExperimentSummary(Ctx().get(), req, out);
  }
  grpc::Status Result(int64_t run_id, v1::RunResult* out) {
    v1::GetRunResultRequest req;
    req.set_run_id(run_id);
    return traces->GetRunResult(Ctx().get(), req, out);
  }

  // Every run of an experiment (every page, `page_size` per call).
  grpc::Status AllRuns(int64_t experiment_id, std::vector<v1::Run>* runs, int page_size = 0) {
    runs->clear();
    v1::ListRunsRequest req;
    req.set_experiment_id(experiment_id);
    req.set_page_size(page_size);
    for (int pages = 0; pages < 100000; ++pages) {
      v1::ListRunsResponse resp;
      const grpc::Status s = experiments->ListRuns(Ctx().get(), req, &resp);
      if (!s.ok()) return s;
      runs->insert(runs->end(), resp.runs().begin(), resp.runs().end());
      if (resp.next_page_token().empty()) return s;
      req.set_page_token(resp.next_page_token());
    }
    return grpc::Status(grpc::StatusCode::INTERNAL, "ListRuns never ended");
  }

  grpc::Status AllExperiments(std::vector<v1::Experiment>* out, int page_size = 0) {
    out->clear();
    v1::ListExperimentsRequest req;
    req.set_page_size(page_size);
    for (int pages = 0; pages < 100000; ++pages) {
      v1::ListExperimentsResponse resp;
      const grpc::Status s = experiments->ListExperiments(Ctx().get(), req, &resp);
      if (!s.ok()) return s;
      out->insert(out->end(), resp.experiments().begin(), resp.experiments().end());
      if (resp.next_page_token().empty()) return s;
      req.set_page_token(resp.next_page_token());
    }
    return grpc::Status(grpc::StatusCode::INTERNAL, "ListExperiments never ended");
  }

  // Polls GetExperiment every `poll_ms` until `done(experiment)` or `timeout_s`. Returns the last
  // experiment read; `*reached` says whether `done` held.
  v1::Experiment WaitFor(int64_t id, const std::function<bool(const v1::Experiment&)>& done,
                         double timeout_s, bool* reached, int poll_ms = 20) {
    v1::Experiment e;
    *reached = false;
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    while (Clock::now() < deadline) {
      v1::Experiment now;
      if (Get(id, &now).ok()) {
        e = now;
        if (done(e)) {
          *reached = true;
          return e;
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(poll_ms));
    }
    return e;
  }
  v1::Experiment WaitTerminal(int64_t id, double timeout_s, bool* reached) {
    return WaitFor(
        id, [](const v1::Experiment& e) { return IsTerminal(e.state()); }, timeout_s, reached);
  }
};

// One GetPlTrace call (one page): its chunks' points and the page token.
struct TracePage {
  grpc::Status status;
  std::vector<v1::PlPoint> points;
  std::string next_page_token;
  int chunks = 0;
  int max_chunk_points = 0;
};

inline TracePage ReadTracePage(v1::TraceService::Stub& stub, const v1::GetPlTraceRequest& req,
                               double timeout_s = 60) {
  TracePage page;
  auto ctx = Ctx(timeout_s);
  auto reader = stub.GetPlTrace(ctx.get(), req);
  v1::PlTraceChunk chunk;
  while (reader->Read(&chunk)) {
    ++page.chunks;
    page.max_chunk_points = std::max(page.max_chunk_points, chunk.points_size());
    page.points.insert(page.points.end(), chunk.points().begin(), chunk.points().end());
    if (!chunk.next_page_token().empty()) page.next_page_token = chunk.next_page_token();
  }
  page.status = reader->Finish();
  return page;
}

// Every page of a trace request. `pages` (optional) gets the page count.
inline grpc::Status ReadWholeTrace(v1::TraceService::Stub& stub, v1::GetPlTraceRequest req,
                                   std::vector<v1::PlPoint>* points, int* pages = nullptr,
                                   int max_page_points_seen_limit = 0) {
  points->clear();
  int n = 0;
  for (; n < 1000000; ++n) {
    TracePage page = ReadTracePage(stub, req);
    if (!page.status.ok()) return page.status;
    if (max_page_points_seen_limit > 0 &&
        static_cast<int>(page.points.size()) > max_page_points_seen_limit) {
      return grpc::Status(grpc::StatusCode::INTERNAL,
                          "a page held " + std::to_string(page.points.size()) +
                              " points, more than the page size " +
                              std::to_string(max_page_points_seen_limit));
    }
    points->insert(points->end(), page.points.begin(), page.points.end());
    if (page.next_page_token.empty()) break;
    req.set_page_token(page.next_page_token);
  }
  if (pages != nullptr) *pages = n + 1;
  return grpc::Status::OK;
}

inline std::string PointString(const v1::PlPoint& p) {
  char buf[160];
  if (p.has_tl_s()) {
    std::snprintf(buf, sizeof buf, "(robot %d, t %.17g, pl %.17g, tl %.17g)", p.robot(), p.t_s(),
                  p.pl(), p.tl_s());
  } else {
    std::snprintf(buf, sizeof buf, "(robot %d, t %.17g, pl %.17g)", p.robot(), p.t_s(), p.pl());
  }
  return buf;
}

inline bool SamePoint(const v1::PlPoint& a, const v1::PlPoint& b) {
  return a.robot() == b.robot() && a.t_s() == b.t_s() && a.pl() == b.pl() &&
         a.has_tl_s() == b.has_tl_s() && (!a.has_tl_s() || a.tl_s() == b.tl_s());
}

// "" when the two traces are identical (bitwise doubles), else the first difference.
inline std::string TraceDiff(const std::vector<v1::PlPoint>& a, const std::vector<v1::PlPoint>& b) {
  const size_t n = std::min(a.size(), b.size());
  for (size_t i = 0; i < n; ++i) {
    if (!SamePoint(a[i], b[i])) {
      return "point " + std::to_string(i) + ": " + PointString(a[i]) + " vs " +
             PointString(b[i]) + " (sizes " + std::to_string(a.size()) + ", " +
             std::to_string(b.size()) + ")";
    }
  }
  if (a.size() != b.size()) {
    return "sizes " + std::to_string(a.size()) + " vs " + std::to_string(b.size()) +
           (a.size() > n ? "; first extra " + PointString(a[n]) : "; first missing " + PointString(b[n]));
  }
  return "";
}

// The CLI's CSV trace (robot,t_s,pl,tl_s), parsed.
inline std::optional<std::vector<v1::PlPoint>> ParseTraceCsv(const std::string& csv,
                                                             std::string* error) {
  std::vector<std::string> lines = Lines(csv);
  if (lines.empty() || lines[0] != "robot,t_s,pl,tl_s") {
    *error = "no CSV header 'robot,t_s,pl,tl_s'";
    return std::nullopt;
  }
  std::vector<v1::PlPoint> points;
  for (size_t i = 1; i < lines.size(); ++i) {
    std::vector<std::string> cells;
    std::string cell;
    std::istringstream in(lines[i]);
    while (std::getline(in, cell, ',')) cells.push_back(cell);
    if (!lines[i].empty() && lines[i].back() == ',') cells.push_back("");
    if (cells.size() != 4) {
      *error = "line " + std::to_string(i + 1) + " has " + std::to_string(cells.size()) +
               " cells: " + lines[i];
      return std::nullopt;
    }
    v1::PlPoint p;
    p.set_robot(std::stoi(cells[0]));
    p.set_t_s(std::strtod(cells[1].c_str(), nullptr));
    p.set_pl(std::strtod(cells[2].c_str(), nullptr));
    if (!cells[3].empty()) p.set_tl_s(std::strtod(cells[3].c_str(), nullptr));
    points.push_back(p);
  }
  return points;
}

// The value holding at `t` for `robot` in change points sorted by (robot, t_s, seq): the last
// change at or before t (nullptr before the first).
inline const v1::PlPoint* HoldingAt(const std::vector<v1::PlPoint>& changes, int robot, double t) {
  const v1::PlPoint* holding = nullptr;
  for (const v1::PlPoint& p : changes) {
    if (p.robot() == robot && p.t_s() <= t) holding = &p;
  }
  return holding;
}

// ---------------------------------------------------------------------------------------------
// REST
// ---------------------------------------------------------------------------------------------

// The "message" of a REST error body ({"code":..,"status":..,"message":..}), "" if none.
inline std::string ErrorMessage(const HttpResponse& r) {
  std::optional<google::protobuf::Struct> body = ParseObject(r.body);
  if (!body) return "";
  auto it = body->fields().find("message");
  return it == body->fields().end() ? "" : it->second.string_value();
}
inline std::string ErrorStatus(const HttpResponse& r) {
  std::optional<google::protobuf::Struct> body = ParseObject(r.body);
  if (!body) return "";
  auto it = body->fields().find("status");
  return it == body->fields().end() ? "" : it->second.string_value();
}

inline std::string DescribeHttp(const std::optional<HttpResponse>& r) {
  if (!r) return "no HTTP response";
  return "HTTP " + std::to_string(r->status) + " " + Tail(r->body, 2000);
}

// ---------------------------------------------------------------------------------------------
// The local runner's database (`dolsim sim --db`), read with the sqlite3 C API
// ---------------------------------------------------------------------------------------------

// The change points of run `run_index` of experiment `experiment_id` in (robot, t_s, seq) order.
inline std::vector<v1::PlPoint> LocalPlTrace(const std::string& db_path, int64_t experiment_id,
                                             int run_index) {
  std::vector<v1::PlPoint> points;
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    ADD_FAILURE() << "cannot open " << db_path;
    sqlite3_close(db);
    return points;
  }
  sqlite3_stmt* st = nullptr;
  const char* sql =
      "SELECT p.robot, p.t_s, p.pl, p.tl_s FROM pl_changes p JOIN runs r ON r.id = p.run_id "
      "WHERE r.experiment_id = ? AND r.run_index = ? ORDER BY p.robot, p.t_s, p.seq";
  if (sqlite3_prepare_v2(db, sql, -1, &st, nullptr) != SQLITE_OK) {
    ADD_FAILURE() << "prepare: " << sqlite3_errmsg(db);
    sqlite3_close(db);
    return points;
  }
  sqlite3_bind_int64(st, 1, experiment_id);
  sqlite3_bind_int(st, 2, run_index);
  while (sqlite3_step(st) == SQLITE_ROW) {
    v1::PlPoint p;
    p.set_robot(sqlite3_column_int(st, 0));
    p.set_t_s(sqlite3_column_double(st, 1));
    p.set_pl(sqlite3_column_double(st, 2));
    if (sqlite3_column_type(st, 3) != SQLITE_NULL) p.set_tl_s(sqlite3_column_double(st, 3));
    points.push_back(p);
  }
  sqlite3_finalize(st);
  sqlite3_close(db);
  return points;
}

// ---------------------------------------------------------------------------------------------
// The fixture
// ---------------------------------------------------------------------------------------------

// Starts dolsimd (workers 2, temp database) before each test and stops it with SIGTERM after,
// expecting a clean exit (code 0). On failure the server's log tail is printed.
class DolsimdTest : public ::testing::Test {
 protected:
  // Override to change the server's flags.
  virtual ServerOptions Options() {
    ServerOptions o;
    o.db = db_path();
    return o;
  }

  void SetUp() override {
    ASSERT_FALSE(DolsimdPath().empty())
        << "no dolsimd: set DOLSIM_DOLSIMD (or DOLSIM_CLI inside the build tree)";
    ASSERT_FALSE(CliPath().empty()) << "DOLSIM_CLI is not set (ctest sets it)";
    ASSERT_NO_FATAL_FAILURE(StartServer());
  }

  void TearDown() override {
    if (server_.running()) {
      // Our channel goes first: the server's shutdown waits (up to its 5 s grace) for connected
      // clients to go away, and a test's idle channel would make every teardown take that long.
      rpc_ = Clients();
      const auto start = Clock::now();
      const WaitResult w = server_.Terminate(20);
      EXPECT_TRUE(w.exited) << "dolsimd did not exit within 20 s of SIGTERM";
      if (w.exited) {
        EXPECT_EQ(w.exit_code, 0) << "dolsimd's exit after SIGTERM (signal " << w.signal << ")";
      }
      shutdown_seconds_ = std::chrono::duration<double>(Clock::now() - start).count();
    }
    if (HasFailure()) {
      for (const std::string& log : logs_) {
        std::printf("--- %s (tail) ---\n%s\n", log.c_str(), Tail(ReadFileOrEmpty(log)).c_str());
      }
    }
  }

  // (Re)starts the server on the same database; new ports, new channel.
  void StartServer() {
    std::string error;
    ++starts_;
    const std::string tag = std::to_string(starts_);
    ASSERT_TRUE(server_.Start(Options(), dir_.path(), tag, &error)) << error;
    logs_.push_back((dir_.path() / ("dolsimd-" + tag + ".err")).string());
    rpc_.Connect(server_.grpc_address());
    http_ = std::make_unique<RawHttpClient>(server_.http_port());
  }

  std::string db_path() const { return dir_.File("dolsim.db"); }
  const std::string& address() const { return server_.grpc_address(); }
  RawHttpClient& http() { return *http_; }

  // Writes `spec` to a file in the temp dir and returns its path.
  std::string SpecFile(const std::string& name, const std::string& json) {
    const std::string path = dir_.File(name);
    WriteFile(path, json);
    return path;
  }

  // Submits through gRPC and waits for a terminal state; fails the test otherwise.
  v1::Experiment SubmitAndWait(const SpecBuilder& spec, const std::string& request_id = "",
                               double timeout_s = 120) {
    v1::Experiment e;
    const grpc::Status s = rpc_.Submit(spec.Proto(), request_id, &e);
    EXPECT_TRUE(s.ok()) << Describe(s);
    if (!s.ok()) return e;
    bool reached = false;
    e = rpc_.WaitTerminal(e.id(), timeout_s, &reached);
    EXPECT_TRUE(reached) << "experiment " << e.id() << " did not finish in " << timeout_s
                         << " s: " << e.ShortDebugString();
    EXPECT_EQ(e.state(), v1::SUCCEEDED) << e.ShortDebugString();
    return e;
  }

  TempDir dir_;
  Dolsimd server_;
  Clients rpc_;
  std::unique_ptr<RawHttpClient> http_;
  std::vector<std::string> logs_;
  int starts_ = 0;
  double shutdown_seconds_ = 0;
};

// A dolsimd with one worker: runs execute one at a time, in claim order.
class OneWorkerDolsimdTest : public DolsimdTest {
 protected:
  ServerOptions Options() override {
    ServerOptions o = DolsimdTest::Options();
    o.workers = 1;
    return o;
  }
};

}  // namespace dolsim::e2e

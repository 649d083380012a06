// dolsim reproduce [--scale F] [--only ch4,ch5,ch6] [--server ADDR] [--out DIR]: every thesis
// experiment (the specs of examples/, embedded; reproduce_specs.h), its analyses, the figures, and
// the fidelity sheet DIR/fidelity.md and DIR/fidelity.json (fidelity.h).
//
// Everything goes through the service API, locally too: without --server, a private dolsimd is
// started on an ephemeral loopback port (no REST) with its database in DIR/reproduce.db and
// stopped at the end, so a local reproduction and one against a shared server run the same code
// path (Submit with a request id, GetExperiment for the one progress bar, the summaries and the
// AnalysisService). Submissions carry a request id made of the spec's name, instances and hash
// (RequestId): a second `dolsim reproduce` against the same server or DIR reuses the experiments
// already run.
//
// Exit codes: 0 the experiments ran and the sheet was written (whether rows hold is in the
// sheet), 1 an experiment failed or dolsimd could not be started, 2 bad input, 4 the server is
// unreachable.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "commands.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/v1/analysis_service.grpc.pb.h"
#include "dolsim/v1/service.grpc.pb.h"
#include "experiment_format.h"
#include "fidelity.h"
#include "reproduce_specs.h"
#include "rpc.h"
#include "watch.h"

extern char** environ;

namespace dolsim::cli {
namespace {

namespace fs = std::filesystem;

constexpr std::chrono::seconds kAnalysisTimeout{600};  // analyses read every run of a sweep
constexpr int kStartTimeoutMs = 30000;

struct ReproduceOptions {
  double scale = 1;
  std::vector<std::string> only;
  std::string server;  // empty: a private dolsimd
  std::string out = "reproduce";
  int workers = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::string dolsimd;      // empty: found next to this binary or on PATH
  std::string report_tool;  // empty: the build tree's python/bin/dolsim-report, if present
  bool figures = true;
};

fs::path SelfDir() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path() : self.parent_path();
}

// --dolsimd, else $DOLSIM_DOLSIMD, else the build tree's server/dolsimd/dolsimd, else dolsimd
// beside this binary, else "dolsimd" (PATH).
std::string FindDolsimd(const std::string& flag) {
  if (!flag.empty()) return flag;
  if (const char* env = std::getenv("DOLSIM_DOLSIMD"); env != nullptr && *env) return env;
  const fs::path dir = SelfDir();
  for (const fs::path& p : {dir / "../../server/dolsimd/dolsimd", dir / "dolsimd"}) {
    if (!dir.empty() && access(p.c_str(), X_OK) == 0) return fs::weakly_canonical(p).string();
  }
  return "dolsimd";
}

// --report-tool, else $DOLSIM_REPORT, else the build tree's python/bin/dolsim-report; "" if none.
std::string FindReportTool(const std::string& flag) {
  if (!flag.empty()) return flag;
  if (const char* env = std::getenv("DOLSIM_REPORT"); env != nullptr && *env) return env;
  const fs::path dir = SelfDir();
  const fs::path p = dir / "../../python/bin/dolsim-report";
  if (!dir.empty() && access(p.c_str(), X_OK) == 0) return fs::weakly_canonical(p).string();
  return "";
}

// Spawns argv with stdout to `stdout_fd` (or a new pipe whose read end is returned in
// *pipe_read) and stderr appended to `log`. Returns the pid, or -1.
pid_t Spawn(const std::vector<std::string>& args, const std::string& log, int* pipe_read,
            const std::string& stdout_file = "") {
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  int fds[2] = {-1, -1};
  if (pipe_read != nullptr) {
    if (pipe(fds) != 0) return -1;
    posix_spawn_file_actions_adddup2(&actions, fds[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&actions, fds[0]);
    posix_spawn_file_actions_addclose(&actions, fds[1]);
  } else {
    posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO,
                                     (stdout_file.empty() ? log : stdout_file).c_str(),
                                     O_WRONLY | O_CREAT | O_APPEND, 0644);
  }
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, log.c_str(),
                                   O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  pid_t pid = -1;
  const int rc = posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (pipe_read != nullptr) {
    close(fds[1]);
    if (rc != 0) {
      close(fds[0]);
      return -1;
    }
    *pipe_read = fds[0];
  }
  return rc == 0 ? pid : -1;
}

// The private dolsimd: started on 127.0.0.1:0 without REST; stopped (SIGTERM, then SIGKILL after
// 30 s) when this goes out of scope.
class PrivateServer {
 public:
  ~PrivateServer() { Stop(); }

  // On success the gRPC address; on failure a message.
  bool Start(const std::string& binary, const fs::path& db, int workers, const fs::path& log,
             std::string* address_or_error) {
    // fork + exec rather than posix_spawn: the server must get SIGTERM if we die (PDEATHSIG), so
    // that a killed reproduce (a test timeout, a kill -9) leaves no dolsimd behind.
    const std::vector<std::string> args = {binary, "--db", db.string(), "--grpc-listen",
                                           "127.0.0.1:0", "--http-listen", "", "--workers",
                                           std::to_string(workers), "--log-level", "warn"};
    std::vector<char*> argv;
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    int fds[2];
    const int log_fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (log_fd < 0 || pipe2(fds, O_CLOEXEC) != 0) {
      if (log_fd >= 0) close(log_fd);
      *address_or_error = "cannot open " + log.string();
      return false;
    }
    const pid_t parent = getpid();
    pid_ = fork();
    if (pid_ == 0) {  // child: async-signal-safe calls only
      prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (getppid() != parent) _exit(127);
      const int devnull = open("/dev/null", O_RDONLY);
      dup2(devnull, STDIN_FILENO);
      dup2(fds[1], STDOUT_FILENO);
      dup2(log_fd, STDERR_FILENO);
      execvp(argv[0], argv.data());
      _exit(127);
    }
    close(fds[1]);
    close(log_fd);
    if (pid_ < 0) {
      close(fds[0]);
      *address_or_error = "cannot start '" + binary + "'";
      return false;
    }
    const int out = fds[0];
    stdout_ = out;
    std::string text;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(kStartTimeoutMs);
    while (std::chrono::steady_clock::now() < deadline) {
      pollfd p{stdout_, POLLIN, 0};
      if (poll(&p, 1, 200) > 0) {
        char buf[512];
        const ssize_t n = read(stdout_, buf, sizeof buf);
        if (n <= 0) break;  // exited
        text.append(buf, n);
        const size_t at = text.find("grpc=");
        const size_t eol = text.find('\n', at);
        if (at != std::string::npos && eol != std::string::npos) {
          const size_t end = text.find(' ', at);
          *address_or_error = text.substr(at + 5, std::min(end, eol) - at - 5);
          return true;
        }
      }
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        break;
      }
    }
    *address_or_error = "dolsimd ('" + binary + "') did not start; see " + log.string();
    Stop();
    return false;
  }

  void Stop() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      for (int i = 0; i < 300 && waitpid(pid_, &status, WNOHANG) == 0; ++i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
      if (waitpid(pid_, &status, WNOHANG) == 0) {
        kill(pid_, SIGKILL);
        waitpid(pid_, &status, 0);
      }
      pid_ = -1;
    }
    if (stdout_ >= 0) close(stdout_);
    stdout_ = -1;
  }

 private:
  pid_t pid_ = -1;
  int stdout_ = -1;
};

// Relative cost of an experiment for the progress bar: its runs x robots per run x simulated
// seconds (a SANET run counts as 3 robots: a 12-robot, 3600 s SANET run costs about as much as a
// 3-robot foraging run of the same length).
double CostWeight(const dolsim::v1::ExperimentSpec& spec, int runs) {
  if (spec.has_sanet()) return runs * 3.0 * spec.sanet().duration_s();
  const auto& f = spec.foraging();
  double robots = 0;
  for (int g : f.group_sizes()) robots += g;
  return runs * (f.group_sizes_size() > 0 ? robots / f.group_sizes_size() : 1) * f.duration_s();
}

// "reproduce/<spec>/<instances>/<FNV-1a of the canonical spec>": the same experiment is reused on
// a second run, and an edited spec (another build) is a new one instead of ALREADY_EXISTS.
std::string RequestId(const ReproduceExperiment& e) {
  uint64_t h = 1469598103934665603ull;
  for (const unsigned char c : spec::CanonicalSpecJson(e.spec)) {
    h = (h ^ c) * 1099511628211ull;
  }
  return absl::StrFormat("reproduce/%s/%d/%016x", e.name, e.spec.instances(), h);
}

grpc::Status CollectForaging(dolsim::v1::AnalysisService::Stub& analysis, int64_t id,
                             const AnalysisPlan& plan, ForagingData* out) {
  if (plan.fit) {
    dolsim::v1::FitEfficiencyModelRequest req;
    req.set_experiment_id(id);
    dolsim::v1::EfficiencyModel model;
    const auto ctx = NewContext(kAnalysisTimeout);
    const grpc::Status s = analysis.FitEfficiencyModel(ctx.get(), req, &model);
    if (s.ok()) {
      out->model = model;
    } else if (s.error_code() == grpc::StatusCode::FAILED_PRECONDITION) {
      out->model_note = s.error_message();
    } else {
      return s;
    }
  } else {
    out->model_note = "not requested";
  }
  if (!plan.comparisons.empty()) {
    dolsim::v1::CompareGroupsRequest req;
    req.set_experiment_id(id);
    req.set_correction(dolsim::v1::CompareGroupsRequest::NONE);
    for (const auto& c : plan.comparisons) *req.add_comparisons() = c;
    const auto ctx = NewContext(kAnalysisTimeout);
    const grpc::Status s = analysis.CompareGroups(ctx.get(), req, &out->comparisons);
    if (!s.ok() && s.error_code() != grpc::StatusCode::FAILED_PRECONDITION) return s;
  }
  if (plan.division_of_labour) {
    dolsim::v1::GetDivisionOfLabourRequest req = *plan.division_of_labour;
    req.set_experiment_id(id);
    dolsim::v1::DivisionOfLabour dol;
    const auto ctx = NewContext(kAnalysisTimeout);
    const grpc::Status s = analysis.GetDivisionOfLabour(ctx.get(), req, &dol);
    if (s.ok()) {
      out->division_of_labour = dol;
    } else if (s.error_code() != grpc::StatusCode::FAILED_PRECONDITION) {
      return s;
    }
  }
  return grpc::Status::OK;
}

grpc::Status CollectSanet(dolsim::v1::ExperimentService::Stub& experiments,
                          dolsim::v1::TraceService::Stub& traces, int64_t id,
                          const dolsim::v1::ExperimentSpec& spec, SanetData* out) {
  out->experiment_id = id;
  std::string token;
  do {
    dolsim::v1::ListRunsRequest req;
    req.set_experiment_id(id);
    req.set_page_size(1000);
    req.set_page_token(token);
    dolsim::v1::ListRunsResponse page;
    const auto ctx = NewContext();
    grpc::Status s = experiments.ListRuns(ctx.get(), req, &page);
    if (!s.ok()) return s;
    for (const auto& run : page.runs()) {
      // The sheet reads the thesis's design (fidelity.cc): a sweep's runs at override levels
      // are not its cells.
      if (run.state() != dolsim::v1::SUCCEEDED || run.factor_levels_size() > 0) continue;
      dolsim::v1::GetEntropyTraceRequest treq;
      treq.set_run_id(run.id());
      dolsim::v1::EntropyTrace trace;
      const auto tctx = NewContext();
      s = traces.GetEntropyTrace(tctx.get(), treq, &trace);
      if (!s.ok()) return s;
      SanetRunEntropy r;
      r.robots = run.robots();
      r.help_density = run.help_density();
      for (int t : kEntropyTimesS) {
        const dolsim::v1::EntropyPoint* at = nullptr;  // the sample at t or the last before
        for (const auto& p : trace.points()) {
          if (p.t_s() <= t + 1e-6) at = &p;
        }
        if (at != nullptr && t <= spec.sanet().duration_s()) r.s[t] = at->single_linkage();
      }
      out->runs.push_back(std::move(r));
    }
    token = page.next_page_token();
  } while (!token.empty());
  if (spec.factors_size() > 0) return grpc::Status::OK;  // a sweep: every level pooled, so none
  for (int robots : spec.sanet().robots()) {
    for (double help : spec.sanet().help_densities()) {
      dolsim::v1::GetTaskDistributionRequest req;
      req.set_experiment_id(id);
      req.set_robots(robots);
      req.set_help_density(help);
      req.set_time_bin_s(kTaskTimeBinS);
      req.set_value_bins(kTaskValueBins);
      dolsim::v1::TaskDistribution dist;
      const auto ctx = NewContext(kAnalysisTimeout);
      const grpc::Status s = traces.GetTaskDistribution(ctx.get(), req, &dist);
      if (!s.ok()) return s;
      for (const auto& task : dist.tasks()) {
        if (task.counts_size() == 0) continue;
        const auto& last = task.counts(task.counts_size() - 1);
        out->final_tasks.push_back(
            {robots, help, task.task(), std::vector<int>(last.counts().begin(), last.counts().end())});
      }
    }
  }
  return grpc::Status::OK;
}

int RunReproduce(const ReproduceOptions& o) {
  const auto wall_start = std::chrono::steady_clock::now();
  if (!(o.scale > 0) || o.scale > 10) {
    std::fprintf(stderr, "dolsim reproduce: --scale: %g is out of range; allowed (0, 10]\n", o.scale);
    return kExitBadInput;
  }
  std::vector<std::string> chapters;
  for (const std::string& item : o.only) {
    for (absl::string_view c : absl::StrSplit(item, ',', absl::SkipEmpty())) {
      if (c != "ch4" && c != "ch5" && c != "ch6") {
        std::fprintf(stderr, "dolsim reproduce: --only: '%s' is not a chapter; allowed ch4, ch5, ch6\n",
                     std::string(c).c_str());
        return kExitBadInput;
      }
      chapters.emplace_back(c);
    }
  }
  absl::StatusOr<std::vector<ReproduceExperiment>> experiments =
      LoadReproduceExperiments(o.scale, chapters);
  if (!experiments.ok()) {
    std::fprintf(stderr, "dolsim reproduce: %s\n", std::string(experiments.status().message()).c_str());
    return kExitBadInput;
  }
  std::error_code ec;
  fs::create_directories(o.out, ec);
  if (ec || !fs::is_directory(o.out)) {
    std::fprintf(stderr, "dolsim reproduce: --out: cannot create directory '%s'%s%s\n", o.out.c_str(),
                 ec ? ": " : "", ec ? ec.message().c_str() : "");
    return kExitBadInput;
  }
  const fs::path out = o.out;

  PrivateServer private_server;
  std::string server = o.server;
  std::string server_note = "server " + server;
  if (server.empty()) {
    std::string address;
    const std::string binary = FindDolsimd(o.dolsimd);
    if (!private_server.Start(binary, out / "reproduce.db", o.workers, out / "dolsimd.log", &address)) {
      std::fprintf(stderr, "dolsim reproduce: %s\n", address.c_str());
      return kExitFailure;
    }
    server = address;
    server_note = absl::StrFormat("a private dolsimd (%d workers, database %s)", o.workers,
                                  (out / "reproduce.db").string());
    std::fprintf(stderr, "dolsim reproduce: private dolsimd at %s, database %s\n", server.c_str(),
                 (out / "reproduce.db").c_str());
  }
  const std::shared_ptr<grpc::Channel> channel = Connect(server);
  auto exp_stub = dolsim::v1::ExperimentService::NewStub(channel);
  auto trace_stub = dolsim::v1::TraceService::NewStub(channel);
  auto analysis_stub = dolsim::v1::AnalysisService::NewStub(channel);

  // Submit everything first: the server's queue then runs them back to back.
  std::vector<int64_t> ids;
  std::vector<double> weights;
  for (const ReproduceExperiment& e : *experiments) {
    dolsim::v1::SubmitExperimentRequest req;
    *req.mutable_spec() = e.spec;
    req.set_request_id(RequestId(e));
    dolsim::v1::Experiment submitted;
    const auto ctx = NewContext();
    const grpc::Status s = exp_stub->SubmitExperiment(ctx.get(), req, &submitted);
    if (!s.ok()) return ReportRpcError("reproduce", server, s, *channel);
    ids.push_back(submitted.id());
    weights.push_back(CostWeight(e.spec, submitted.runs_total()));
    std::fprintf(stderr, "dolsim reproduce: %s: experiment %lld, %d runs (%d instances)\n",
                 e.name.c_str(), static_cast<long long>(submitted.id()), submitted.runs_total(),
                 e.spec.instances());
  }
  std::vector<dolsim::v1::Experiment> final_states;
  const int watched = WatchExperiments("reproduce", server, channel, ids, weights, &final_states);
  if (watched != kExitOk && watched != kExitFailure) return watched;

  // The analyses each row needs.
  FidelityInputs inputs;
  SheetContext context;
  context.scale = o.scale;
  context.server = server_note;
  for (size_t i = 0; i < experiments->size(); ++i) {
    const ReproduceExperiment& e = (*experiments)[i];
    context.experiments.push_back({e.name, ids[i], final_states[i].runs_total(), e.spec.instances(),
                                   dolsim::v1::JobState_Name(final_states[i].state())});
    if (final_states[i].runs_succeeded() == 0) continue;
    const AnalysisPlan plan = PlanFor(e.name, e.spec);
    grpc::Status s;
    if (plan.sanet) {
      SanetData data;
      s = CollectSanet(*exp_stub, *trace_stub, ids[i], e.spec, &data);
      if (s.ok()) inputs.sanet = std::move(data);
    } else {
      ForagingData data;
      data.experiment_id = ids[i];
      data.spec = e.spec;
      s = CollectForaging(*analysis_stub, ids[i], plan, &data);
      if (s.ok()) inputs.foraging[e.name] = std::move(data);
    }
    if (!s.ok()) return ReportRpcError("reproduce", server, s, *channel);
  }

  // The thesis's figures, by the Python client, while the server is up.
  const std::string tool = o.figures ? FindReportTool(o.report_tool) : "";
  if (!o.figures) {
    context.figures_note = "not drawn (--no-figures)";
  } else if (tool.empty()) {
    context.figures_note =
        "not drawn: the Python client (build/python/bin/dolsim-report: python3 with grpcio and "
        "the generated stubs) was not found; set --report-tool or DOLSIM_REPORT";
  } else {
    int drawn = 0, failed = 0;
    for (size_t i = 0; i < experiments->size(); ++i) {
      const fs::path dir = out / "figures" / (*experiments)[i].name;
      fs::create_directories(dir, ec);
      std::fprintf(stderr, "dolsim reproduce: figures of %s\n", (*experiments)[i].name.c_str());
      const std::string log = (dir / "report.log").string();
      std::vector<std::string> args = {tool, std::to_string(ids[i]), "--server", server, "--out",
                                       dir.string()};
      // Fig. 4.16's third bar: the dynamic experiment's report reads its static partner too.
      if (const int partner = StaticPartner(*experiments, i);
          partner >= 0 && final_states[partner].runs_succeeded() > 0) {
        args.push_back("--static");
        args.push_back(std::to_string(ids[partner]));
      }
      // The report connects as this command does: the TLS files as options, the token through
      // DOLSIM_TOKEN (not on a command line, which other users can read).
      const ClientSecurity& security = Security();
      if (!security.token.empty()) setenv("DOLSIM_TOKEN", security.token.c_str(), 1);
      for (const auto& [flag, path] : {std::pair<std::string, std::string>{"--tls-ca", security.tls_ca},
                                       {"--tls-cert", security.tls_cert},
                                       {"--tls-key", security.tls_key}}) {
        if (path.empty()) continue;
        args.push_back(flag);
        args.push_back(path);
      }
      const pid_t pid = Spawn(args, log, nullptr);
      int status = 1;
      if (pid > 0) waitpid(pid, &status, 0);
      const bool ok = pid > 0 && WIFEXITED(status) && WEXITSTATUS(status) == 0;
      ok ? ++drawn : ++failed;
    }
    context.figures_note = absl::StrFormat(
        "drawn by the Python client (%s) into figures/<experiment>/ (index.html per experiment): "
        "%d experiments complete, %d with errors (see figures/<experiment>/report.log)",
        tool, drawn, failed);
  }
  private_server.Stop();

  std::vector<EvaluatedRow> rows = EvaluateRows(inputs);
  context.wall_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  // --only: the rows of the other chapters come from the sheet already in DIR, if there is one.
  if (!chapters.empty() && fs::exists(out / "fidelity.json")) {
    std::ifstream in(out / "fidelity.json");
    const std::string previous((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const absl::StatusOr<int> merged = MergePreviousSheet(previous, chapters, &rows, &context);
    if (merged.ok()) {
      std::fprintf(stderr, "dolsim reproduce: kept %d rows of the other chapters from %s\n", *merged,
                   (out / "fidelity.json").c_str());
    } else {
      std::fprintf(stderr, "dolsim reproduce: %s not merged (%s); the sheet has only this run's rows\n",
                   (out / "fidelity.json").c_str(), std::string(merged.status().message()).c_str());
    }
  }
  for (const auto& [name, text] : {std::pair{"fidelity.md", SheetMarkdown(rows, context)},
                                   std::pair{"fidelity.json", SheetJson(rows, context)}}) {
    std::ofstream f(out / name);
    f << text;
    if (!f.good()) {
      std::fprintf(stderr, "dolsim reproduce: cannot write %s\n", (out / name).c_str());
      return kExitFailure;
    }
  }
  std::printf("%s (wall %.0f s; %s)\n", SummaryLine(Summarise(rows)).c_str(), context.wall_seconds,
              (out / "fidelity.md").c_str());
  return watched;
}

}  // namespace

Command AddReproduceCommand(CLI::App& app) {
  auto o = std::make_shared<ReproduceOptions>();
  CLI::App* sub = app.add_subcommand(
      "reproduce", "Run every thesis experiment and write the fidelity sheet (DIR/fidelity.md)");
  sub->add_option("--scale", o->scale,
                  "instances per cell = round(thesis count x F), at least 2; (0, 10]")
      ->capture_default_str();
  sub->add_option("--only", o->only, "chapters to run, comma-separated: ch4, ch5, ch6 (default all)")
      ->delimiter(',');
  sub->add_option("--server", o->server,
                  "submit to this dolsimd (host:port); default: a private dolsimd with its "
                  "database in DIR");
  sub->add_option("--out", o->out, "output directory DIR")->capture_default_str();
  sub->add_option("--workers", o->workers, "worker threads of the private dolsimd")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  sub->add_option("--dolsimd", o->dolsimd,
                  "the dolsimd binary for the private server (default $DOLSIM_DOLSIMD, the build "
                  "tree's, or PATH)");
  sub->add_option("--report-tool", o->report_tool,
                  "the figure tool (default $DOLSIM_REPORT or build/python/bin/dolsim-report)");
  sub->add_flag("!--no-figures", o->figures, "do not draw the figures");
  return {sub, [o] { return RunReproduce(*o); }};
}

}  // namespace dolsim::cli

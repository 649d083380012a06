// The Slurm executor on a real Slurm (issue 12 item 4): each test starts a private single-node
// cluster with scripts/slurm-local.sh (its own munged, slurmctld and slurmd in a temporary
// directory) and stops it, runs dolsimd --executor slurm on a loopback port, and lets `dolsim
// worker` array tasks execute the runs. What the tests check:
//   - an experiment through Slurm equals the same spec run in process (`dolsim sim`): the hash
//     of every run's results, robot results, P_l changes and state transitions;
//   - scancel of a running array task, and kill -9 of a worker mid-run: every run done once,
//     the same hash;
//   - cancelling the experiment scancels its jobs;
//   - a dolsimd restart while tasks run loses nothing and leaks no job.
// Skipped (GTEST_SKIP, with the reason) only where Slurm cannot run: not installed (and not in
// CI, where scripts/install-deps.sh installs it, so a missing Slurm fails there) or not root.
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sqlite3.h>
#include <sys/socket.h>

#include <cstdlib>
#include <set>
#include <string>
#include <vector>

#include "tests/common/fnv_hash.h"
#include "tests/e2e/e2e_util.h"

namespace dolsim::e2e {
namespace {

namespace fs = std::filesystem;

std::string SourceDir() {
  const std::string env = EnvPath("DOLSIM_SOURCE_DIR");
  return env.empty() ? DOLSIM_SOURCE_DIR_PATH : env;
}

// `name` on PATH, "" when absent.
std::string Which(const std::string& name) {
  const char* path = std::getenv("PATH");
  std::istringstream dirs(path ? path : "/usr/bin:/bin");
  for (std::string d; std::getline(dirs, d, ':');) {
    const std::string p = d + "/" + name;
    if (access(p.c_str(), X_OK) == 0) return p;
  }
  return "";
}

// A free loopback port (bound then released: dolsimd binds it again, and a restart reuses it,
// as --advertise must stay the same).
int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  close(fd);
  return ntohs(a.sin_port);
}

// Every stored output of an experiment's runs, hashed in (run_index, ...) order with the tests'
// FNV-1a: results, robot results, P_l changes and state transitions. The same spec gives the
// same hash in any database, whoever executed the runs. `runs` gets the SUCCEEDED count.
std::string HashExperimentOutputs(const std::string& db_path, int64_t experiment_id, int* runs) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    ADD_FAILURE() << "cannot open " << db_path;
    sqlite3_close(db);
    return "";
  }
  test_hash::Fnv1a h;
  const char* const queries[] = {
      "SELECT r.run_index, x.prey_appeared, x.prey_retrieved, x.group_duty_time_s, x.efficiency, "
      "x.simulated_s FROM runs r JOIN run_results x ON x.run_id = r.id WHERE r.experiment_id = ?1 "
      "ORDER BY r.run_index",
      "SELECT r.run_index, x.robot, x.speed_factor, x.retrieved, x.failures, x.duty_time_s, "
      "x.final_pl, x.final_mean_rest_s, x.final_class FROM runs r JOIN robot_results x ON "
      "x.run_id = r.id WHERE r.experiment_id = ?1 ORDER BY r.run_index, x.robot",
      "SELECT r.run_index, x.robot, x.t_s, x.seq, x.pl, coalesce(x.tl_s, -1) FROM runs r JOIN "
      "pl_changes x ON x.run_id = r.id WHERE r.experiment_id = ?1 ORDER BY r.run_index, x.robot, "
      "x.t_s, x.seq",
      "SELECT r.run_index, x.robot, x.seq, x.t_s, x.from_state, x.to_state FROM runs r JOIN "
      "state_transitions x ON x.run_id = r.id WHERE r.experiment_id = ?1 ORDER BY r.run_index, "
      "x.robot, x.seq",
  };
  for (const char* q : queries) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, q, -1, &st, nullptr) != SQLITE_OK) {
      ADD_FAILURE() << "prepare: " << sqlite3_errmsg(db);
      break;
    }
    sqlite3_bind_int64(st, 1, experiment_id);
    while (sqlite3_step(st) == SQLITE_ROW) {
      for (int c = 0; c < sqlite3_column_count(st); ++c) {
        switch (sqlite3_column_type(st, c)) {
          case SQLITE_INTEGER: h.Mix(static_cast<int64_t>(sqlite3_column_int64(st, c))); break;
          case SQLITE_FLOAT: h.Mix(sqlite3_column_double(st, c)); break;
          default: {
            const std::string s(reinterpret_cast<const char*>(sqlite3_column_text(st, c)));
            for (char ch : s) h.Mix(ch);
            h.Mix('\0');
          }
        }
      }
    }
    sqlite3_finalize(st);
  }
  sqlite3_stmt* st = nullptr;
  *runs = 0;
  if (sqlite3_prepare_v2(db, "SELECT count(*) FROM runs WHERE experiment_id = ?1 AND state = "
                             "'SUCCEEDED'", -1, &st, nullptr) == SQLITE_OK) {
    sqlite3_bind_int64(st, 1, experiment_id);
    if (sqlite3_step(st) == SQLITE_ROW) *runs = sqlite3_column_int(st, 0);
  }
  sqlite3_finalize(st);
  sqlite3_close(db);
  return h.hex();
}

// Runs of `minutes`-long prey retrieval: 2 s-bots, 2 instances per policy.
SpecBuilder SlurmSpec(const std::string& name, int instances, double duration_s) {
  SpecBuilder s;
  s.name = name;
  s.seed = 1212;
  s.instances = instances;
  s.group_sizes = {2};
  s.densities = {0.02};
  s.policies = {"VARIABLE_DELTA"};
  s.duration_s = duration_s;
  return s;
}

class SlurmServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_FALSE(DolsimdPath().empty());
    ASSERT_FALSE(CliPath().empty());
    const bool ci = std::getenv("CI") != nullptr;
    const bool installed = !Which("slurmctld").empty() && !Which("sbatch").empty() &&
                           !Which("munged").empty();
    if (!installed && !ci) {
      GTEST_SKIP() << "Slurm is not installed (slurmctld, sbatch, munged): scripts/install-deps.sh "
                      "installs slurm-wlm and munge";
    }
    if (getuid() != 0 && !ci) {
      GTEST_SKIP() << "scripts/slurm-local.sh needs root (SlurmUser=root)";
    }
    cluster_dir_ = (dir_.path() / "slurm").string();
    const ProcessResult r =
        RunProcess("/bin/bash", {SourceDir() + "/scripts/slurm-local.sh", "start", cluster_dir_}, 90);
    ASSERT_EQ(r.exit_code, 0) << "scripts/slurm-local.sh start failed (CI installs Slurm, so this "
                                 "must work there): " << r.Describe();
    started_ = true;
    const std::string conf = cluster_dir_ + "/slurm.conf";
    ASSERT_NE(r.out.find("export SLURM_CONF=" + conf), std::string::npos) << r.out;
    setenv("SLURM_CONF", conf.c_str(), 1);  // dolsimd, its sbatch and our squeue use it
    squeue_ = Which("squeue");
    scancel_ = Which("scancel");
    port_ = FreePort();
  }

  void TearDown() override {
    rpc_ = Clients();
    if (server_.running()) {
      const WaitResult w = server_.Terminate(20);
      EXPECT_TRUE(w.exited && w.exit_code == 0) << "dolsimd after SIGTERM: " << w.exit_code;
    }
    if (HasFailure() && started_) {
      for (const std::string& log : {"slurmctld.log", "slurmd.log"}) {
        std::printf("--- %s (tail) ---\n%s\n", log,
                    Tail(ReadFileOrEmpty(cluster_dir_ + "/log/" + log), 3000).c_str());
      }
      std::printf("--- dolsimd (tail) ---\n%s\n", Tail(server_log_).c_str());
      for (const auto& e : fs::directory_iterator(dir_.path())) {
        if (e.path().extension() == ".out") {
          std::printf("--- %s ---\n%s\n", e.path().c_str(), Tail(ReadFileOrEmpty(e.path()), 1500).c_str());
        }
      }
    }
    if (started_) {
      const ProcessResult r =
          RunProcess("/bin/bash", {SourceDir() + "/scripts/slurm-local.sh", "stop", cluster_dir_}, 60);
      EXPECT_EQ(r.exit_code, 0) << r.Describe();
      unsetenv("SLURM_CONF");
    }
  }

  void StartDolsimd(const std::vector<std::string>& more = {}) {
    ServerOptions o;
    o.db = db();
    o.grpc_listen = "127.0.0.1:" + std::to_string(port_);
    o.workers = 0;
    o.extra_args = {"--executor", "slurm", "--slurm-poll-s", "0.5", "--slurm-idle-exit", "20",
                    "--slurm-worker-command", CliPath(), "--lease-seconds", "3",
                    "--slurm-output", (dir_.path() / "task-%A_%a.out").string(),
                    "--slurm-job-name", job_name_};
    o.extra_args.insert(o.extra_args.end(), more.begin(), more.end());
    std::string error;
    ++starts_;
    ASSERT_TRUE(server_.Start(o, dir_.path(), std::to_string(starts_), &error)) << error;
    rpc_.Connect(server_.grpc_address());
  }
  void StopDolsimd() {
    rpc_ = Clients();
    server_log_ += server_.Stderr();
    const WaitResult w = server_.Terminate(20);
    EXPECT_TRUE(w.exited && w.exit_code == 0) << "dolsimd after SIGTERM: " << w.exit_code;
  }

  // Our array tasks as squeue lists them: id -> state.
  std::map<std::string, std::string> Tasks() {
    const ProcessResult r = RunProcess(
        squeue_, {"--noheader", "--array", "--name=" + job_name_, "--format=%i|%T"}, 30);
    EXPECT_EQ(r.exit_code, 0) << r.Describe();
    std::map<std::string, std::string> tasks;
    for (const std::string& line : Lines(r.out)) {
      const size_t bar = line.find('|');
      if (bar != std::string::npos) tasks[line.substr(0, bar)] = line.substr(bar + 1);
    }
    return tasks;
  }
  bool WaitNoTasks(double timeout_s) {
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    while (Clock::now() < deadline) {
      bool any = false;
      for (const auto& [id, state] : Tasks()) any |= state != "COMPLETING";
      if (!any) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
    return false;
  }

  // The same spec run in process (`dolsim sim`, one thread): its hash.
  std::string InProcessHash(const SpecBuilder& spec) {
    const std::string spec_path = (dir_.path() / "spec.json").string();
    WriteFile(spec_path, spec.Json());
    const std::string local = (dir_.path() / "local.db").string();
    const ProcessResult r = RunCli({"sim", spec_path, "--db", local, "--threads", "1"}, 300);
    EXPECT_EQ(r.exit_code, 0) << r.Describe();
    int runs = 0;
    const std::string hash = HashExperimentOutputs(local, 1, &runs);
    EXPECT_EQ(runs, spec.Runs());
    return hash;
  }

  // Submits, waits for SUCCEEDED, checks every run succeeded once with the in-process hash.
  void ExpectSameAsInProcess(const SpecBuilder& spec, int64_t experiment_id) {
    bool reached = false;
    const v1::Experiment done = rpc_.WaitTerminal(experiment_id, 180, &reached);
    ASSERT_TRUE(reached) << done.ShortDebugString();
    ASSERT_EQ(done.state(), v1::SUCCEEDED) << done.ShortDebugString();
    EXPECT_EQ(done.runs_succeeded(), spec.Runs());
    EXPECT_EQ(done.runs_failed(), 0);
    int runs = 0;
    const std::string slurm_hash = HashExperimentOutputs(db(), experiment_id, &runs);
    EXPECT_EQ(runs, spec.Runs());
    EXPECT_EQ(slurm_hash, InProcessHash(spec)) << "results or traces differ from in-process";
  }

  // Waits until `n` runs of the experiment are RUNNING on Slurm workers; returns them.
  std::vector<v1::Run> WaitRunningOnSlurm(int64_t experiment_id, int n, double timeout_s) {
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    std::vector<v1::Run> running;
    while (Clock::now() < deadline) {
      std::vector<v1::Run> runs;
      running.clear();
      if (rpc_.AllRuns(experiment_id, &runs).ok()) {
        for (const v1::Run& r : runs) {
          if (r.state() == v1::RUNNING && !r.placement().slurm_array_job_id().empty()) {
            running.push_back(r);
          }
        }
        if (static_cast<int>(running.size()) >= n) return running;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ADD_FAILURE() << "fewer than " << n << " runs RUNNING on Slurm within " << timeout_s << " s";
    return running;
  }

  std::string db() const { return (dir_.path() / "dolsim.db").string(); }

  TempDir dir_{"dolsim-slurm"};
  std::string cluster_dir_;
  bool started_ = false;
  std::string squeue_, scancel_;
  std::string job_name_ = "dolsim-test-" + std::to_string(getpid());
  int port_ = 0;
  int starts_ = 0;
  Dolsimd server_;
  Clients rpc_;
  std::string server_log_;
};

TEST_F(SlurmServiceTest, ExperimentThroughSlurmEqualsInProcess) {
  // With a worker token, as on a real cluster: dolsimd checks it, the tasks read it from a file.
  const ProcessResult token = RunCli(
      {"admin", "hash-token", "--generate", "--principal", "slurm-workers", "--role", "submitter"});
  ASSERT_EQ(token.exit_code, 0) << token.Describe();
  const std::vector<std::string> lines = Lines(token.out);
  ASSERT_EQ(lines.size(), 2u) << token.out;
  const std::string token_file = (dir_.path() / "worker-token").string();
  const std::string hashes_file = (dir_.path() / "worker-tokens").string();
  WriteFile(token_file, lines[0] + "\n");
  WriteFile(hashes_file, lines[1] + "\n");
  ASSERT_NO_FATAL_FAILURE(StartDolsimd({"--slurm-runs-per-task", "2", "--slurm-max-array", "2",
                                        "--worker-token-file", hashes_file,
                                        "--slurm-worker-token-file", token_file}));
  const SpecBuilder spec = SlurmSpec("slurm-equal", 4, 1200);
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Submit(spec.Proto(), "slurm-equal", &e).ok());
  const auto start = Clock::now();
  ASSERT_NO_FATAL_FAILURE(ExpectSameAsInProcess(spec, e.id()));
  std::printf("4 runs through Slurm: %.2f s wall from submission\n",
              std::chrono::duration<double>(Clock::now() - start).count());
  // Where each run executed: a worker under an array task of ours, on this host.
  std::vector<v1::Run> runs;
  ASSERT_TRUE(rpc_.AllRuns(e.id(), &runs).ok());
  std::set<std::string> array_jobs;
  for (const v1::Run& r : runs) {
    EXPECT_FALSE(r.placement().slurm_array_job_id().empty()) << r.ShortDebugString();
    EXPECT_FALSE(r.placement().slurm_array_task_id().empty()) << r.ShortDebugString();
    array_jobs.insert(r.placement().slurm_array_job_id());
  }
  // `dolsim runs` says so too.
  const ProcessResult listed = RunCli({"runs", std::to_string(e.id()), "--server", server_.grpc_address()});
  ASSERT_EQ(listed.exit_code, 0) << listed.Describe();
  for (const std::string& job : array_jobs) {
    EXPECT_NE(listed.out.find(job), std::string::npos) << "no Slurm job " << job << " in:\n" << listed.out;
  }
  // The queue drained: no task of ours is left.
  EXPECT_TRUE(WaitNoTasks(20)) << "tasks left after the experiment ended";
}

TEST_F(SlurmServiceTest, ScancelOfATaskAndKill9OfAWorkerLoseNothing) {
  ASSERT_NO_FATAL_FAILURE(StartDolsimd({"--slurm-runs-per-task", "1", "--slurm-max-array", "2"}));
  const SpecBuilder spec = SlurmSpec("slurm-kill", 4, 36000);
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Submit(spec.Proto(), "slurm-kill", &e).ok());
  // scancel the array task of one running run.
  std::vector<v1::Run> running = WaitRunningOnSlurm(e.id(), 1, 90);
  ASSERT_FALSE(running.empty());
  const std::string task = running[0].placement().slurm_array_job_id() + "_" +
                           running[0].placement().slurm_array_task_id();
  const ProcessResult c = RunProcess(scancel_, {task}, 30);
  ASSERT_EQ(c.exit_code, 0) << c.Describe();
  std::printf("scancelled task %s running run %lld\n", task.c_str(),
              static_cast<long long>(running[0].id()));
  // kill -9 of the worker of a run under another task: its lease expires, the run is requeued.
  v1::Run victim;
  const auto find_deadline = Clock::now() + std::chrono::seconds(90);
  while (victim.id() == 0 && Clock::now() < find_deadline) {
    for (const v1::Run& r : WaitRunningOnSlurm(e.id(), 1, 90)) {
      const std::string t =
          r.placement().slurm_array_job_id() + "_" + r.placement().slurm_array_task_id();
      if (t != task) victim = r;
    }
    if (victim.id() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_NE(victim.id(), 0) << "no run running under another task";
  running = {victim};
  const pid_t worker = static_cast<pid_t>(running[0].placement().pid());
  ASSERT_GT(worker, 1) << running[0].ShortDebugString();
  // Only a `dolsim worker` of this test's server (a process our cluster started) is killed.
  const std::string cmdline = ReadFileOrEmpty("/proc/" + std::to_string(worker) + "/cmdline");
  ASSERT_NE(cmdline.find(std::string("worker") + '\0' + "--server" + '\0' + "127.0.0.1:" +
                         std::to_string(port_)),
            std::string::npos)
      << "pid " << worker << " is not our worker";
  ASSERT_EQ(kill(worker, SIGKILL), 0) << "kill -9 " << worker;
  const auto killed = Clock::now();
  // Requeued when its lease expires, then leased again by a task.
  bool requeued = false;
  const int64_t killed_run = running[0].id();
  while (Clock::now() - killed < std::chrono::seconds(60)) {
    std::vector<v1::Run> runs;
    if (rpc_.AllRuns(e.id(), &runs).ok()) {
      for (const v1::Run& r : runs) {
        if (r.id() == killed_run && (r.state() != v1::RUNNING ||
                                     r.placement().pid() != static_cast<int64_t>(worker))) {
          requeued = true;
        }
      }
    }
    if (requeued) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(requeued);
  std::printf("kill -9 of worker %d: run %lld requeued after %.2f s (lease 3 s)\n", worker,
              static_cast<long long>(killed_run),
              std::chrono::duration<double>(Clock::now() - killed).count());
  ASSERT_NO_FATAL_FAILURE(ExpectSameAsInProcess(spec, e.id()));
  EXPECT_TRUE(WaitNoTasks(20));
}

TEST_F(SlurmServiceTest, CancellingTheExperimentCancelsItsSlurmJobs) {
  ASSERT_NO_FATAL_FAILURE(StartDolsimd({"--slurm-runs-per-task", "1", "--slurm-max-array", "3"}));
  const SpecBuilder spec = SlurmSpec("slurm-cancel", 6, 200000);
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Submit(spec.Proto(), "slurm-cancel", &e).ok());
  const std::vector<v1::Run> running = WaitRunningOnSlurm(e.id(), 1, 90);
  ASSERT_FALSE(running.empty());
  EXPECT_FALSE(Tasks().empty());
  // `dolsim status` says where the runs execute: the Slurm array job and task.
  const std::string coordinate = "slurm " + running[0].placement().slurm_array_job_id() + "_" +
                                 running[0].placement().slurm_array_task_id();
  const ProcessResult status =
      RunCli({"status", std::to_string(e.id()), "--server", server_.grpc_address()});
  ASSERT_EQ(status.exit_code, 0) << status.Describe();
  EXPECT_NE(status.out.find(coordinate), std::string::npos)
      << "no '" << coordinate << "' in dolsim status:\n" << status.out;
  v1::Experiment cancelled;
  ASSERT_TRUE(rpc_.Cancel(e.id(), &cancelled).ok());
  const auto start = Clock::now();
  EXPECT_TRUE(WaitNoTasks(30)) << "array tasks still queued or running after the cancel";
  std::printf("no task left %.2f s after the cancel\n",
              std::chrono::duration<double>(Clock::now() - start).count());
  ASSERT_TRUE(rpc_.Get(e.id(), &cancelled).ok());
  EXPECT_EQ(cancelled.state(), v1::CANCELLED);
}

TEST_F(SlurmServiceTest, CoordinatorRestartWhileTasksRunLosesNothing) {
  ASSERT_NO_FATAL_FAILURE(StartDolsimd({"--slurm-runs-per-task", "2", "--slurm-max-array", "2"}));
  const SpecBuilder spec = SlurmSpec("slurm-restart", 4, 24000);
  v1::Experiment e;
  ASSERT_TRUE(rpc_.Submit(spec.Proto(), "slurm-restart", &e).ok());
  ASSERT_FALSE(WaitRunningOnSlurm(e.id(), 1, 90).empty());
  const std::map<std::string, std::string> before = Tasks();
  ASSERT_FALSE(before.empty());
  StopDolsimd();
  // The tasks outlive the coordinator (they retry), and the next one finds them by name.
  std::this_thread::sleep_for(std::chrono::seconds(1));
  ASSERT_NO_FATAL_FAILURE(StartDolsimd({"--slurm-runs-per-task", "2", "--slurm-max-array", "2"}));
  ASSERT_NO_FATAL_FAILURE(ExpectSameAsInProcess(spec, e.id()));
  EXPECT_TRUE(WaitNoTasks(20)) << "jobs leaked after the restart";
}

}  // namespace
}  // namespace dolsim::e2e

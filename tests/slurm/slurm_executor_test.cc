// The Slurm executor against fake sbatch, squeue and scancel (shell scripts in a temporary
// directory that record their argv and answer from files): what it submits for a demand, that
// it re-finds and cancels its jobs, that it never submits when squeue fails, that it backs off
// when tasks die without taking runs, and that no argument passes through a shell.
// The real Slurm: slurm_service_test.cc.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "dolsim/executors/command.h"
#include "dolsim/executors/shell_words.h"
#include "dolsim/executors/slurm_executor.h"
#include "tests/common/temp_files.h"

namespace dolsim::executors {
namespace {

using test_files::ReadFileOrEmpty;
using test_files::TempDir;
using test_files::WriteFile;

// Fake Slurm commands. sbatch appends its argv (one word per line, then "--") to sbatch.log and
// prints the next job id; squeue prints squeue.out (or fails when squeue.fail exists); scancel
// appends its argv to scancel.log.
class FakeSlurm {
 public:
  FakeSlurm() {
    Script("sbatch", "for a in \"$@\"; do printf '%s\\n' \"$a\"; done >> " + dir_.File("sbatch.log") +
                         "\necho -- >> " + dir_.File("sbatch.log") + "\n" +
                         "n=$(cat " + dir_.File("next") + " 2>/dev/null || echo 100)\n"
                         "echo $((n+1)) > " + dir_.File("next") + "\n"
                         "[ \"$1\" = --version ] && { echo 'slurm 22.05.8'; exit 0; }\n"
                         "echo \"$n;cluster\"\n");
    Script("squeue", "[ -f " + dir_.File("squeue.fail") + " ] && { echo 'slurm_load_jobs error: "
                     "Unable to contact slurm controller' >&2; exit 1; }\n"
                     "printf '%s\\n' \"$@\" > " + dir_.File("squeue.args") + "\n"
                     "cat " + dir_.File("squeue.out") + " 2>/dev/null; exit 0\n");
    Script("scancel", "printf '%s\\n' \"$@\" >> " + dir_.File("scancel.log") + "\necho -- >> " +
                          dir_.File("scancel.log") + "\n");
  }
  std::string bin(const std::string& name) const { return dir_.File(name); }
  std::string file(const std::string& name) const { return dir_.File(name); }
  void SetQueue(const std::string& lines) { WriteFile(dir_.File("squeue.out"), lines); }
  // The sbatch calls other than --version, each as its argv.
  std::vector<std::vector<std::string>> Submissions() const {
    std::vector<std::vector<std::string>> calls;
    std::vector<std::string> cur;
    std::istringstream in(ReadFileOrEmpty(dir_.File("sbatch.log")));
    for (std::string line; std::getline(in, line);) {
      if (line == "--" && (cur.empty() || cur[0] != "--version")) {
        calls.push_back(cur);
        cur.clear();
      } else if (line == "--") {
        cur.clear();
      } else {
        cur.push_back(line);
      }
    }
    return calls;
  }
  std::vector<std::vector<std::string>> Cancels() const {
    std::vector<std::vector<std::string>> calls;
    std::vector<std::string> cur;
    std::istringstream in(ReadFileOrEmpty(dir_.File("scancel.log")));
    for (std::string line; std::getline(in, line);) {
      if (line == "--") {
        calls.push_back(cur);
        cur.clear();
      } else {
        cur.push_back(line);
      }
    }
    return calls;
  }

 private:
  void Script(const std::string& name, const std::string& body) {
    WriteFile(dir_.File(name), "#!/bin/sh\n" + body);
    chmod(dir_.File(name).c_str(), 0755);
  }
  TempDir dir_{"dolsim-fake-slurm"};
};

class Demand {
 public:
  void Set(int64_t queued, int64_t running) {
    std::lock_guard<std::mutex> lock(mu_);
    d_ = {queued, running};
  }
  DemandFn fn() {
    return [this]() -> absl::StatusOr<QueueDemand> {
      std::lock_guard<std::mutex> lock(mu_);
      return d_;
    };
  }

 private:
  std::mutex mu_;
  QueueDemand d_;
};

SlurmExecutorOptions Options(const FakeSlurm& fake, const TempDir& dir) {
  SlurmExecutorOptions o;
  o.advertise = "head.example:50051";
  o.worker_command = "/opt/dolsim bin/dolsim";  // a blank in the path: one argv word
  o.worker_token_file = "/shared/worker token";
  o.max_array = 3;
  o.runs_per_task = 4;
  o.idle_exit_s = 30;
  o.job_name = "dolsim-test";
  o.script_path = dir.File("worker.sbatch");
  o.poll = std::chrono::hours(1);  // polls only when poked (and once at start)
  o.sbatch = fake.bin("sbatch");
  o.squeue = fake.bin("squeue");
  o.scancel = fake.bin("scancel");
  return o;
}

// Pokes and waits for one more poll to finish.
void PollOnce(SlurmExecutor& e) {
  const int64_t before = e.stats().polls;
  e.Poke();
  for (int i = 0; i < 500 && e.stats().polls <= before; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_GT(e.stats().polls, before) << "the executor did not poll within 5 s";
}

void WaitFirstPoll(SlurmExecutor& e) {
  for (int i = 0; i < 500 && e.stats().polls < 1; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_GE(e.stats().polls, 1);
}

TEST(SlurmExecutorTest, SubmitsAnArraySizedFromTheQueueWithTheWorkerArgvIntact) {
  FakeSlurm fake;
  TempDir dir("dolsim-slurm-exec");
  Demand demand;
  demand.Set(/*queued=*/6, /*running=*/0);
  SlurmExecutorOptions o = Options(fake, dir);
  o.partition = "short";
  o.sbatch_extra = {"--time=00:10:00", "--comment=$(touch " + dir.File("pwned") + ")"};
  auto e = SlurmExecutor::Start(o, demand.fn());
  ASSERT_TRUE(e.ok()) << e.status();
  WaitFirstPoll(**e);
  const auto subs = fake.Submissions();
  ASSERT_EQ(subs.size(), 1u);
  // ceil(6 / 4) = 2 tasks.
  const std::vector<std::string> want = {
      "--parsable", "--job-name=dolsim-test", "--array=0-1", "--ntasks=1", "--cpus-per-task=1",
      "--output=/dev/null", "--open-mode=append", "--partition=short", "--time=00:10:00",
      "--comment=$(touch " + dir.File("pwned") + ")", dir.File("worker.sbatch"),
      "/opt/dolsim bin/dolsim", "worker", "--server", "head.example:50051", "--max-runs", "4",
      "--idle-exit", "30", "--token-file", "/shared/worker token"};
  EXPECT_EQ(subs[0], want);
  EXPECT_FALSE(std::filesystem::exists(dir.File("pwned"))) << "an argument went through a shell";
  // The batch script only runs its arguments.
  EXPECT_NE(ReadFileOrEmpty(dir.File("worker.sbatch")).find("exec \"$@\""), std::string::npos);
  // squeue asked for this user's tasks of our name, one line per array task.
  const std::string args = ReadFileOrEmpty(fake.file("squeue.args"));
  EXPECT_NE(args.find("--name=dolsim-test\n"), std::string::npos) << args;
  EXPECT_NE(args.find("--array\n"), std::string::npos) << args;
  EXPECT_EQ((*e)->stats().tasks_submitted, 2);
}

TEST(SlurmExecutorTest, CapsAtMaxArrayAndSubmitsOnlyTheGap) {
  FakeSlurm fake;
  TempDir dir("dolsim-slurm-exec");
  Demand demand;
  demand.Set(100, 0);
  // One task of ours already pending, one running, one completing (not live), one of another name
  // is not listed (squeue filters by --name).
  fake.SetQueue("7_0|7|RUNNING\n7_1|7|PENDING\n7_2|7|COMPLETING\n");
  auto e = SlurmExecutor::Start(Options(fake, dir), demand.fn());
  ASSERT_TRUE(e.ok()) << e.status();
  WaitFirstPoll(**e);
  const auto subs = fake.Submissions();
  ASSERT_EQ(subs.size(), 1u);
  EXPECT_EQ(subs[0][2], "--array=0-0") << "max_array 3, two live: one more";
  EXPECT_EQ((*e)->stats().live_tasks, 2);
  // Now the three are live: nothing more.
  fake.SetQueue("7_0|7|RUNNING\n7_1|7|PENDING\n100_0|100|PENDING\n");
  PollOnce(**e);
  EXPECT_EQ(fake.Submissions().size(), 1u);
  EXPECT_TRUE(fake.Cancels().empty());
}

TEST(SlurmExecutorTest, ReplacesTasksThatDiedWhileRunsRemainQueued) {
  FakeSlurm fake;
  TempDir dir("dolsim-slurm-exec");
  Demand demand;
  demand.Set(2, 1);  // wanted = 1 + ceil(2/4) = 2
  fake.SetQueue("7_0|7|RUNNING\n7_1|7|RUNNING\n");
  auto e = SlurmExecutor::Start(Options(fake, dir), demand.fn());
  ASSERT_TRUE(e.ok()) << e.status();
  WaitFirstPoll(**e);
  EXPECT_TRUE(fake.Submissions().empty());
  // Task 7_1 was scancelled (or its node died): its run is back in the queue.
  fake.SetQueue("7_0|7|RUNNING\n");
  demand.Set(3, 1);
  PollOnce(**e);
  ASSERT_EQ(fake.Submissions().size(), 1u);
  EXPECT_EQ(fake.Submissions()[0][2], "--array=0-0");
}

TEST(SlurmExecutorTest, CancelsEveryJobOfItsNameWhenTheQueueIsEmpty) {
  FakeSlurm fake;
  TempDir dir("dolsim-slurm-exec");
  Demand demand;
  demand.Set(0, 0);
  // Jobs of a previous dolsimd on this database, found by name: cancelled, not leaked.
  fake.SetQueue("7_0|7|RUNNING\n7_3|7|PENDING\n9_1|9|RUNNING\n9_2|9|COMPLETING\n");
  auto e = SlurmExecutor::Start(Options(fake, dir), demand.fn());
  ASSERT_TRUE(e.ok()) << e.status();
  WaitFirstPoll(**e);
  const auto cancels = fake.Cancels();
  ASSERT_EQ(cancels.size(), 1u);
  EXPECT_EQ(cancels[0], (std::vector<std::string>{"7", "9"}));
  EXPECT_TRUE(fake.Submissions().empty());
}

TEST(SlurmExecutorTest, CancelsOnlyPendingSurplusTasks) {
  FakeSlurm fake;
  TempDir dir("dolsim-slurm-exec");
  Demand demand;
  demand.Set(0, 1);  // an experiment was cancelled: one run still running elsewhere
  fake.SetQueue("7_0|7|RUNNING\n7_1|7|RUNNING\n7_2|7|PENDING\n");
  auto e = SlurmExecutor::Start(Options(fake, dir), demand.fn());
  ASSERT_TRUE(e.ok()) << e.status();
  WaitFirstPoll(**e);
  const auto cancels = fake.Cancels();
  ASSERT_EQ(cancels.size(), 1u);
  EXPECT_EQ(cancels[0], (std::vector<std::string>{"7_2"}));
}

TEST(SlurmExecutorTest, NeverSubmitsWhenSqueueFails) {
  FakeSlurm fake;
  TempDir dir("dolsim-slurm-exec");
  WriteFile(fake.file("squeue.fail"), "");
  Demand demand;
  demand.Set(10, 0);
  auto e = SlurmExecutor::Start(Options(fake, dir), demand.fn());
  ASSERT_TRUE(e.ok()) << e.status();
  WaitFirstPoll(**e);
  EXPECT_TRUE(fake.Submissions().empty());
  EXPECT_NE((*e)->stats().last_error.find("Unable to contact slurm controller"), std::string::npos)
      << (*e)->stats().last_error;
  std::filesystem::remove(fake.file("squeue.fail"));
  PollOnce(**e);
  EXPECT_EQ(fake.Submissions().size(), 1u);
  EXPECT_EQ((*e)->stats().last_error, "");
}

TEST(SlurmExecutorTest, BacksOffWhenTasksEndWithoutTakingRuns) {
  FakeSlurm fake;
  TempDir dir("dolsim-slurm-exec");
  Demand demand;
  demand.Set(4, 0);
  SlurmExecutorOptions o = Options(fake, dir);
  auto e = SlurmExecutor::Start(o, demand.fn());
  ASSERT_TRUE(e.ok()) << e.status();
  WaitFirstPoll(**e);
  // Every task vanishes at once (a broken worker command): squeue stays empty.
  for (int i = 0; i < 6; ++i) PollOnce(**e);
  EXPECT_EQ(fake.Submissions().size(), 3u) << "after 3 fruitless submissions it waits";
}

TEST(SlurmExecutorTest, StartRefusesMissingSlurmAndBadOptions) {
  FakeSlurm fake;
  TempDir dir("dolsim-slurm-exec");
  Demand demand;
  SlurmExecutorOptions o = Options(fake, dir);
  o.sbatch = dir.File("no-such-sbatch");
  auto e = SlurmExecutor::Start(o, demand.fn());
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(e.status().message().find("is Slurm installed"), std::string::npos) << e.status();
  o = Options(fake, dir);
  o.advertise = "nohostport";
  EXPECT_EQ(SlurmExecutor::Start(o, demand.fn()).status().code(),
            absl::StatusCode::kInvalidArgument);
  o = Options(fake, dir);
  o.job_name = "a b";
  EXPECT_EQ(SlurmExecutor::Start(o, demand.fn()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(SlurmParseTest, SqueueAndSbatchOutput) {
  const auto t = ParseSqueue("12_3|12|RUNNING\n  13|13|PENDING \ngarbage\n\n");
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0].id, "12_3");
  EXPECT_EQ(t[0].array_job, "12");
  EXPECT_EQ(t[1].id, "13");
  EXPECT_EQ(t[1].state, "PENDING");
  EXPECT_EQ(*ParseSbatchJobId("4242\n"), "4242");
  EXPECT_EQ(*ParseSbatchJobId("4242;cluster\n"), "4242");
  EXPECT_FALSE(ParseSbatchJobId("sbatch: error: invalid partition").ok());
  EXPECT_EQ(DefaultSlurmJobName("vm", "/data/dolsim.db"), DefaultSlurmJobName("vm", "/data/dolsim.db"));
  EXPECT_NE(DefaultSlurmJobName("vm", "/data/dolsim.db"), DefaultSlurmJobName("vm", "/data/other.db"));
  EXPECT_EQ(DefaultSlurmJobName("vm", "/x").size(), std::string("dolsim-").size() + 8);
}

TEST(ShellWordsTest, SplitsLikeAShellWithoutExpanding) {
  using V = std::vector<std::string>;
  EXPECT_EQ(*SplitShellWords(""), V{});
  EXPECT_EQ(*SplitShellWords("  --time=01:00:00   --account=lab "),
            (V{"--time=01:00:00", "--account=lab"}));
  EXPECT_EQ(*SplitShellWords("--constraint='a b' --comment=\"x \\\"y\\\" $HOME\""),
            (V{"--constraint=a b", "--comment=x \"y\" $HOME"}));
  EXPECT_EQ(*SplitShellWords("a\\ b c;rm -rf / `id` $(id)"),
            (V{"a b", "c;rm", "-rf", "/", "`id`", "$(id)"}));
  EXPECT_EQ(*SplitShellWords("''"), V{""});
  auto bad = SplitShellWords("--comment='open");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("unterminated single quote at character 11"),
            std::string::npos)
      << bad.status();
  EXPECT_FALSE(SplitShellWords("x \"y").ok());
  EXPECT_FALSE(SplitShellWords("x\\").ok());
}

TEST(RunCommandTest, CapturesOutputExitCodeAndTimesOut) {
  auto r = RunCommand({"/bin/sh", "-c", "echo out; echo err >&2; exit 3"}, std::chrono::seconds(10));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->exit_code, 3);
  EXPECT_EQ(r->out, "out\n");
  EXPECT_EQ(r->err, "err\n");
  auto slow = RunCommand({"/bin/sleep", "10"}, std::chrono::milliseconds(200));
  ASSERT_FALSE(slow.ok());
  EXPECT_NE(slow.status().message().find("did not finish within 200 ms"), std::string::npos);
  EXPECT_FALSE(RunCommand({"no-such-command-dolsim"}, std::chrono::seconds(1)).ok());
}

// A stop request kills the command within 100 ms (Cancelled), and nothing starts once stopped;
// a command that closed its output but still runs is waited for with the same deadline.
TEST(RunCommandTest, AStopRequestKillsTheCommand) {
  std::atomic<bool> stop{false};
  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    stop.store(true);
  });
  const auto t0 = std::chrono::steady_clock::now();
  auto r = RunCommand({"/bin/sleep", "30"}, std::chrono::seconds(60), &stop);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  stopper.join();
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kCancelled) << r.status();
  EXPECT_LT(s, 5.0);
  EXPECT_EQ(RunCommand({"/bin/true"}, std::chrono::seconds(10), &stop).status().code(),
            absl::StatusCode::kCancelled);
  auto closed = RunCommand({"/bin/sh", "-c", "exec >&- 2>&-; sleep 30"},
                           std::chrono::milliseconds(300));
  ASSERT_FALSE(closed.ok());
  EXPECT_NE(closed.status().message().find("did not finish within 300 ms"), std::string::npos)
      << closed.status();
}

// A hung sbatch does not hold the executor's Shutdown (dolsimd's) for its 30 s timeout.
TEST(SlurmExecutorTest, ShutdownKillsAHungSbatch) {
  FakeSlurm fake;
  TempDir dir("dolsim-slurm-exec");
  // This sbatch answers --version (Start checks it), then hangs.
  WriteFile(fake.bin("sbatch"), "#!/bin/sh\n[ \"$1\" = --version ] && { echo 'slurm 22.05.8'; "
                                "exit 0; }\ntouch " + fake.file("sbatch.hung") + "\nexec sleep 60\n");
  Demand demand;
  demand.Set(/*queued=*/6, /*running=*/0);
  SlurmExecutorOptions o = Options(fake, dir);
  o.command_timeout = std::chrono::seconds(30);
  auto e = SlurmExecutor::Start(o, demand.fn());
  ASSERT_TRUE(e.ok()) << e.status();
  for (int i = 0; i < 500 && !std::ifstream(fake.file("sbatch.hung")).good(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(std::ifstream(fake.file("sbatch.hung")).good()) << "sbatch was not called";
  const auto t0 = std::chrono::steady_clock::now();
  (*e)->Shutdown();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(s, 5.0) << "Shutdown took " << s << " s";
}

}  // namespace
}  // namespace dolsim::executors

// Tests server/runner/isolated_run.cc's resource limits (RunLimits: dolsimd's and `dolsim sim`'s
// --run-memory-limit-mb and --run-cpu-limit-s): a run over its CPU or memory limit fails alone,
// with an error naming the limit, and a run within the default limits is unchanged.
#include "dolsim/ode/ode_thread.h"
#include "dolsim/runner/isolated_run.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include "dolsim/foraging/foraging_run.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"

namespace dolsim::runner {
namespace {

dolsim::v1::ExperimentSpec Spec(const std::string& json) {
  absl::StatusOr<dolsim::v1::ExperimentSpec> spec = spec::ParseSpecJson(json);
  EXPECT_TRUE(spec.ok()) << spec.status();
  EXPECT_TRUE(spec::ValidateSpec(*spec).ok());
  return *spec;
}

class IsolatedRunLimitsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ode::GlobalInit();
    ode::ThreadInit();
  }
};

// 20 WHEELED s-bots always out for 20 000 s: tens of CPU seconds, stopped after one.
TEST_F(IsolatedRunLimitsTest, RunOverItsCpuLimitFailsNamingTheLimit) {
  const dolsim::v1::ExperimentSpec spec = Spec(R"({"instances": 1, "foraging": {"robot": "SBOT",
      "physics": "WHEELED", "groupSizes": [20], "densities": [0.05], "policies": ["ALWAYS_OUT"],
      "durationS": 20000}})");
  RunLimits limits;
  limits.max_cpu_seconds = 1;
  absl::StatusOr<ExecutedRun> run = ExecuteRunIsolated(spec, spec::ExpandRuns(spec).at(0), {},
                                                       RunIsolation::kProcess, limits);
  ASSERT_FALSE(run.ok());
  EXPECT_EQ(run.status().code(), absl::StatusCode::kInternal);
  EXPECT_NE(run.status().message().find("used its CPU limit of 1 s (--run-cpu-limit-s)"),
            std::string::npos)
      << run.status();
}

// A malloc arena left by an exited thread, as a server's (or this binary's earlier tests')
// threads leave them: its heap keeps 64 MiB reserved, and glibc hands it to a thread whose
// allocation failed in its own arena.
void LeaveAThreadArena() {
  std::thread([] {
    void* volatile p = std::malloc(64 << 10);
    std::free(p);
  }).join();
}

// One MiB beyond the parent's memory: a SANET run of 12 robots (its network, event queue and
// traces: tens of MB) cannot get its memory, not even from the reserved part of an arena the
// parent had (RLIMIT_DATA; with RLIMIT_AS alone the run succeeded after LeaveAThreadArena).
// What a process has freed but still maps, a run may reuse uncounted (isolated_run.h): after
// the other tests of this binary, tens of MB. So the check runs in a fresh process (a
// death test re-executes the binary for this test alone), as under ctest.
TEST_F(IsolatedRunLimitsTest, RunOverItsMemoryLimitFailsNamingTheLimit) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_EXIT(
      {
        LeaveAThreadArena();
        const dolsim::v1::ExperimentSpec spec = Spec(R"({"instances": 1, "sanet": {
            "robots": [12], "helpDensities": [5e-5], "durationS": 3600}})");
        RunLimits limits;
        limits.max_memory_bytes = 1 << 20;
        absl::StatusOr<ExecutedRun> run = ExecuteRunIsolated(
            spec, spec::ExpandRuns(spec).at(0), {}, RunIsolation::kProcess, limits);
        const bool named = !run.ok() && run.status().message().find(
                                            "limited to 1 MiB beyond the server's: "
                                            "--run-memory-limit-mb") != std::string::npos;
        std::fprintf(stderr, "%s\n", run.ok() ? "the run succeeded"
                                               : std::string(run.status().message()).c_str());
        std::exit(named ? 0 : 1);
      },
      ::testing::ExitedWithCode(0), "limited to 1 MiB beyond the server's");
}

// The defaults change nothing: the same result in the child as in the thread.
TEST_F(IsolatedRunLimitsTest, DefaultLimitsLeaveTheRunAsInAThread) {
  const dolsim::v1::ExperimentSpec spec = Spec(R"({"instances": 1, "foraging": {"robot": "SBOT",
      "groupSizes": [4], "densities": [0.01], "policies": ["VARIABLE_DELTA"],
      "durationS": 300}})");
  const spec::RunPlan plan = spec::ExpandRuns(spec).at(0);
  absl::StatusOr<ExecutedRun> child = ExecuteRunIsolated(spec, plan, {}, RunIsolation::kProcess);
  absl::StatusOr<ExecutedRun> thread = ExecuteRunIsolated(spec, plan, {}, RunIsolation::kThread);
  ASSERT_TRUE(child.ok()) << child.status();
  ASSERT_TRUE(thread.ok()) << thread.status();
  EXPECT_EQ(child->foraging().result.prey_retrieved, thread->foraging().result.prey_retrieved);
  EXPECT_EQ(child->foraging().result.efficiency, thread->foraging().result.efficiency);
  EXPECT_EQ(child->foraging().pl_changes.size(), thread->foraging().pl_changes.size());
}

}  // namespace
}  // namespace dolsim::runner

// One run in a supervised child process, so that nothing the engine does can take the caller down:
// an ODE assertion (abort), a signal (SIGFPE, SIGSEGV) or an exception fails that run alone, with
// the signal and the engine's last words on stderr in the error. Cancel kills the child, so a run
// stops within the supervision interval (20 ms) whatever its step sizes.
//
// How: the caller's thread computes the engine config (PrepareRun: protobuf is not touched after
// the fork), forks, and the child - a copy of that thread, with its ODE thread data
// (ode::ThreadInit) and its address space - runs ExecutePrepared, writes the ExecutedRun into a
// memfd and _exits. The parent waits on a pidfd, mirrors the cancel flag and the progress through a
// shared page, and reads the output back. Both sides are the same binary image, so the output is
// copied as plain bytes (trivially copyable rows) plus strings. The child dies with its parent
// thread (PR_SET_PDEATHSIG), so a killed server leaves no orphan simulating. The engine computes
// the same bits in the child as in the thread: determinism does not depend on the isolation mode.
// Why processes rather than an ODE error handler: docs/threading.md.
#pragma once

#include "absl/status/statusor.h"
#include "dolsim/runner/execute_run.h"

namespace dolsim::runner {

// How runs execute: in a forked child (the default) or in the calling thread (no protection: an
// engine fault kills the process; for benchmarks and debugging).
enum class RunIsolation { kProcess, kThread };

// Parses "process" or "thread".
bool ParseRunIsolation(const std::string& text, RunIsolation* out);

// Resource limits of a run's child process (kProcess only; setrlimit in the child), so that a
// runaway run fails alone instead of exhausting the machine. dolsimd and `dolsim sim` take them
// as --run-memory-limit-mb and --run-cpu-limit-s. 0: no limit.
struct RunLimits {
  // Memory the run may add to what it inherits from the server (RLIMIT_AS and RLIMIT_DATA = the
  // server's address space and private writable memory at the fork + this): beyond it
  // allocations fail and the run is FAILED. Memory the server freed but still maps may be
  // reused on top. Default 4 GiB, about 100 times the largest run measured (a SANET run, 37 MB).
  int64_t max_memory_bytes = int64_t{4} << 30;
  // CPU seconds of the run (RLIMIT_CPU: SIGXCPU at the limit, SIGKILL a second later). Default
  // 6 h, above the longest run the cost ceilings allow (5e7 physics steps of 20 WHEELED robots,
  // estimated at under 2 h of one core).
  int64_t max_cpu_seconds = 6 * 3600;
};

// ExecutePrepared(PrepareRun(spec, plan), control), in a child process with kProcess (within
// `limits`). Internal when the run failed: "the simulation process was killed by signal 6
// (Aborted); its last output: ODE INTERNAL ERROR 1: ..." or the exception's message; a run over a
// limit says which ("... used its CPU limit of 60 s (--run-cpu-limit-s)"). A cancelled run (control.cancel) is
// returned as ExecutedRun::cancelled with the simulated time reached. REQUIRES: as PrepareRun and ExecutePrepared (execute_run.h).
absl::StatusOr<ExecutedRun> ExecuteRunIsolated(const dolsim::v1::ExperimentSpec& spec,
                                               const spec::RunPlan& plan,
                                               const RunControl& control, RunIsolation isolation,
                                               const RunLimits& limits = {});

}  // namespace dolsim::runner

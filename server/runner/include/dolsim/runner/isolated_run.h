// One run in a supervised child process, so that nothing the engine does can take the caller down:
// an ODE assertion (abort), a signal (SIGFPE, SIGSEGV) or an exception fails that run alone, with
// the signal and the engine's last words on stderr in the error. Cancel kills the child, so a run
// stops within the supervision interval (20 ms) whatever its step sizes.
//
// How: the caller's thread computes the engine config (PrepareRun: protobuf is not touched after
// the fork), forks, and the child - a copy of that thread, with its ODE thread data
// (EngineThreadInit) and its address space - runs ExecutePrepared, writes the ExecutedRun into a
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

// ExecutePrepared(PrepareRun(spec, plan), control), in a child process with kProcess. Internal
// when the run failed: "the simulation process was killed by signal 6 (Aborted); its last output:
// ODE INTERNAL ERROR 1: ..." or the exception's message. A cancelled run (control.cancel) is
// returned as ExecutedRun::cancelled with the simulated time reached. REQUIRES: as ExecuteRun.
absl::StatusOr<ExecutedRun> ExecuteRunIsolated(const dolsim::v1::ExperimentSpec& spec,
                                               const spec::RunPlan& plan,
                                               const RunControl& control, RunIsolation isolation);

}  // namespace dolsim::runner

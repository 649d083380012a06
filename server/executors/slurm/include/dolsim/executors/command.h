// Running an external command from an argv vector: no shell, so no argument is ever parsed,
// expanded or split by one. posix_spawnp (safe in a multi-threaded process), stdout and stderr
// captured (bounded), a deadline after which the command is killed.
#pragma once

#include <atomic>
#include <chrono>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace dolsim::executors {

struct CommandResult {
  int exit_code = -1;     // the exit status; 128 + N when killed by signal N
  std::string out;        // stdout, at most kMaxCapture bytes
  std::string err;        // stderr, at most kMaxCapture bytes
};

inline constexpr size_t kMaxCapture = 1 << 20;

// Runs argv[0] (looked up on PATH when it has no '/') with argv[1..]. Unavailable when it cannot
// be started (with the reason, e.g. "sbatch: No such file or directory") or when it outlives
// `timeout` (it is then SIGKILLed). Any exit status is a CommandResult. With `stop`: once *stop
// is true the command is SIGKILLed within 100 ms (or not started) and the answer is Cancelled,
// so that a hung sbatch does not hold dolsimd's shutdown for the whole timeout.
absl::StatusOr<CommandResult> RunCommand(const std::vector<std::string>& argv,
                                         std::chrono::milliseconds timeout,
                                         const std::atomic<bool>* stop = nullptr);

// argv as one line for logs and messages, each word quoted when it needs to be.
std::string FormatArgv(const std::vector<std::string>& argv);

}  // namespace dolsim::executors

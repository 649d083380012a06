// Splitting an option string such as --slurm-extra "--time=01:00:00 --constraint='a b'" into
// words the way a POSIX shell would split it, without running one: blanks separate words,
// single quotes keep everything literally, double quotes keep everything but \" \\ \$ \`, a
// backslash outside quotes escapes the next character. Nothing is expanded: $VAR, `cmd`, $(cmd),
// globs, ~ and ; | & < > stay literal characters of a word (sbatch then refuses what it does not
// know). InvalidArgument naming the position for an unterminated quote or a trailing backslash.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace dolsim::executors {

absl::StatusOr<std::vector<std::string>> SplitShellWords(std::string_view text);

}  // namespace dolsim::executors

// Subcommands of the dolsim CLI. Each registers its options on the app and returns the
// subcommand with the function that runs it once parsed.
// Exit codes: 0 success, 1 failure, 2 bad input (bad spec, bad flag, unreadable file).
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <utility>

namespace dolsim::cli {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitBadInput = 2;

using Command = std::pair<CLI::App*, std::function<int()>>;

Command AddSimCommand(CLI::App& app);
Command AddCalibrateCommand(CLI::App& app);

}  // namespace dolsim::cli

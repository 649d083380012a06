// Subcommands of the dolsim CLI. Each registers its options on the app and returns the
// subcommand with the function that runs it once parsed.
// Exit codes: 0 success, 1 failure, 2 bad input (bad spec, bad flag, unreadable file, a request
// the server refuses as invalid or conflicting), 3 not found, 4 server unreachable.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <utility>

namespace dolsim::cli {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitNotFound = 3;
inline constexpr int kExitUnreachable = 4;

using Command = std::pair<CLI::App*, std::function<int()>>;

// Local runs.
Command AddSimCommand(CLI::App& app);
Command AddCalibrateCommand(CLI::App& app);

// Maintenance of a database file (admin backup).
Command AddAdminCommand(CLI::App& app);

// Clients of dolsimd (gRPC, --server ADDR).
Command AddSubmitCommand(CLI::App& app);
Command AddWatchCommand(CLI::App& app);
Command AddStatusCommand(CLI::App& app);
Command AddListCommand(CLI::App& app);
Command AddCancelCommand(CLI::App& app);
Command AddSummaryCommand(CLI::App& app);
Command AddRunsCommand(CLI::App& app);
Command AddTraceCommand(CLI::App& app);
Command AddExportCommand(CLI::App& app);

// A remote worker of dolsimd (WorkerService, --server ADDR; issue 12).
Command AddWorkerCommand(CLI::App& app);

// Analysis (AnalysisService, --server ADDR).
Command AddFitCommand(CLI::App& app);
Command AddCompareCommand(CLI::App& app);
Command AddReportCommand(CLI::App& app);

// Every thesis experiment and the fidelity sheet (through a server, or a private dolsimd).
Command AddReproduceCommand(CLI::App& app);

}  // namespace dolsim::cli

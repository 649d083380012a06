#include <vector>

#include "rpc.h"

#include "commands.h"

int main(int argc, char** argv) {
  CLI::App app{"dolsim: division of labour in groups of robots - simulations and experiments"};
  app.require_subcommand(1);
  using namespace dolsim::cli;
  AddSecurityOptions(app);
  const std::vector<Command> commands = {
      AddSimCommand(app),    AddCalibrateCommand(app), AddSubmitCommand(app),
      AddWatchCommand(app),  AddStatusCommand(app),    AddListCommand(app),
      AddCancelCommand(app), AddSummaryCommand(app),   AddRunsCommand(app),
      AddTraceCommand(app),  AddFitCommand(app),       AddCompareCommand(app),
      AddReportCommand(app),    AddReproduceCommand(app), AddAdminCommand(app),
      AddExportCommand(app), AddWorkerCommand(app)};
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);  // prints help or the parse error
    return code == 0 ? kExitOk : kExitBadInput;
  }
  if (!LoadClientSecurity()) return kExitBadInput;
  for (const auto& [sub, run] : commands) {
    if (sub->parsed()) return run();
  }
  return kExitBadInput;
}

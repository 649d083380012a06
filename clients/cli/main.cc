#include <vector>

#include "commands.h"

int main(int argc, char** argv) {
  CLI::App app{"dolsim: division of labour in groups of robots - simulations and experiments"};
  app.require_subcommand(1);
  const std::vector<dolsim::cli::Command> commands = {dolsim::cli::AddSimCommand(app),
                                                      dolsim::cli::AddCalibrateCommand(app)};
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);  // prints help or the parse error
    return code == 0 ? dolsim::cli::kExitOk : dolsim::cli::kExitBadInput;
  }
  for (const auto& [sub, run] : commands) {
    if (sub->parsed()) return run();
  }
  return dolsim::cli::kExitBadInput;
}

// dolsim watch ID [--server ADDR]: progress until the experiment ends; exit 0 if it SUCCEEDED.
#include <memory>
#include <string>

#include "commands.h"
#include "rpc.h"
#include "watch.h"

namespace dolsim::cli {
namespace {

struct WatchOptions {
  int64_t id = 0;
  std::string server;
};

}  // namespace

Command AddWatchCommand(CLI::App& app) {
  auto o = std::make_shared<WatchOptions>();
  CLI::App* sub = app.add_subcommand(
      "watch", "Follow an experiment to its end (exit 0 if it succeeded, 1 if not)");
  AddIdArgument(sub, "id", "experiment id", &o->id);
  AddServerOption(sub, &o->server);
  return {sub, [o] { return WatchExperiment("watch", o->server, Connect(o->server), o->id); }};
}

}  // namespace dolsim::cli

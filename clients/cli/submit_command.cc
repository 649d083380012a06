// dolsim submit SPEC.json [--server ADDR] [--watch] [--request-id ID] [--instances K]
// Checks the spec locally (the server checks it again), submits it, prints the experiment id.
// --instances K replaces the spec's instance count before the checks.
#include <cstdio>
#include <memory>
#include <string>

#include "commands.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"
#include "dolsim/v1/service.grpc.pb.h"
#include "read_file.h"
#include "rpc.h"
#include "watch.h"

namespace dolsim::cli {
namespace {

struct SubmitOptions {
  std::string spec_path;
  std::string server;
  std::string request_id;
  bool watch = false;
  int instances = 0;  // 0: the spec's
};

int RunSubmit(const SubmitOptions& o) {
  std::string text;
  if (!ReadFile(o.spec_path, &text)) {
    std::fprintf(stderr, "dolsim submit: cannot read spec file '%s'\n", o.spec_path.c_str());
    return kExitBadInput;
  }
  absl::StatusOr<dolsim::v1::ExperimentSpec> spec = spec::ParseSpecJson(text);
  if (spec.ok() && o.instances > 0) spec->set_instances(o.instances);
  const absl::Status valid = spec.ok() ? spec::ValidateSpec(*spec) : spec.status();
  if (!valid.ok()) {
    std::fprintf(stderr, "dolsim submit: invalid spec '%s': %s\n", o.spec_path.c_str(),
                 std::string(valid.message()).c_str());
    return kExitBadInput;
  }
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto stub = dolsim::v1::ExperimentService::NewStub(channel);
  dolsim::v1::SubmitExperimentRequest request;
  *request.mutable_spec() = *std::move(spec);
  request.set_request_id(o.request_id);
  dolsim::v1::Experiment experiment;
  const std::unique_ptr<grpc::ClientContext> ctx = NewContext();
  const grpc::Status status = stub->SubmitExperiment(ctx.get(), request, &experiment);
  if (!status.ok()) return ReportRpcError("submit", o.server, status, *channel);
  std::printf("%lld\n", static_cast<long long>(experiment.id()));
  std::fflush(stdout);
  if (!o.watch) return kExitOk;
  return WatchExperiment("submit", o.server, channel, experiment.id());
}

}  // namespace

Command AddSubmitCommand(CLI::App& app) {
  auto o = std::make_shared<SubmitOptions>();
  CLI::App* sub = app.add_subcommand("submit", "Submit an experiment spec to dolsimd");
  sub->add_option("spec", o->spec_path, "experiment spec (JSON, protobuf JSON mapping)")
      ->required();
  AddServerOption(sub, &o->server);
  sub->add_option("--request-id", o->request_id,
                  "idempotency key: resubmitting the same spec with it returns the same "
                  "experiment");
  sub->add_flag("--watch", o->watch, "then follow the experiment to its end (as `dolsim watch`)");
  sub->add_option("--instances", o->instances,
                  "replace the spec's instance count (instances per factor cell)")
      ->check(CLI::Range(1, spec::kMaxInstances));
  return {sub, [o] { return RunSubmit(*o); }};
}

}  // namespace dolsim::cli

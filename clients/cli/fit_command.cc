// dolsim fit ID [--policy P]... [--confidence C] [--outlier-threshold X] [--outlier-passes N]
//               [--crossover A,B] [--level PATH=VALUE]... [--points] [--json] [--server ADDR]
// The efficiency model of Sec. 4.8.4 (Eq. 4.5) fitted per policy by the service
// (AnalysisService.FitEfficiencyModel), and the crossover of two policies (Eq. 4.6). A sweep
// (ExperimentSpec.factors) gets one fit per policy and factor cell, its levels under the row;
// --level fits only the cells at those levels.
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "analysis_format.h"
#include "commands.h"
#include "dolsim/v1/analysis_service.grpc.pb.h"
#include "rpc.h"

namespace dolsim::cli {
namespace {

struct FitOptions {
  int64_t id = 0;
  std::string server;
  std::vector<std::string> policies;
  std::optional<double> confidence;
  std::optional<double> outlier_threshold;
  std::optional<int> outlier_passes;
  std::vector<std::string> crossover;
  std::vector<std::string> levels;
  bool points = false;
  bool json = false;
};

int RunFit(const FitOptions& o) {
  const std::shared_ptr<grpc::Channel> channel = Connect(o.server);
  auto stub = dolsim::v1::AnalysisService::NewStub(channel);
  dolsim::v1::FitEfficiencyModelRequest request;
  request.set_experiment_id(o.id);
  for (const std::string& p : o.policies) request.add_policies(p);
  if (o.confidence) request.set_confidence(*o.confidence);
  if (o.outlier_threshold) request.set_outlier_threshold(*o.outlier_threshold);
  if (o.outlier_passes) request.set_outlier_passes(*o.outlier_passes);
  for (const std::string& p : o.crossover) request.add_crossover(p);
  for (const std::string& l : o.levels) request.add_factor_levels(l);
  request.set_include_points(o.points);
  dolsim::v1::EfficiencyModel model;
  const std::unique_ptr<grpc::ClientContext> ctx = NewContext();
  const grpc::Status status = stub->FitEfficiencyModel(ctx.get(), request, &model);
  if (!status.ok()) return ReportRpcError("fit", o.server, status, *channel);
  if (o.json) {
    std::printf("%s\n", AnalysisJson(model).c_str());
    return kExitOk;
  }
  std::printf("experiment %lld\n", static_cast<long long>(model.experiment_id()));
  PrintEfficiencyModel(model);
  if (o.points) {
    std::printf("%-15s %8s %9s %4s %12s %10s %10s %8s\n", "policy", "run", "D", "G", "nu",
                "fitted_ln", "residual", "std_res");
    for (const auto& f : model.fits()) {
      for (const auto& p : f.points()) {
        std::printf("%-15s %8lld %9.4g %4d %12.6g %10.4f %10.4f %8.3f\n", f.policy().c_str(),
                    static_cast<long long>(p.run_id()), p.density(), p.group_size(),
                    p.efficiency(), p.fitted_ln(), p.residual(), p.standardised_residual());
      }
      if (f.points_size() > 0 && f.factor_levels_size() > 0) {
        std::printf("    at %s\n", FactorLevelsText(f.factor_levels()).c_str());
      }
    }
  }
  return kExitOk;
}

}  // namespace

Command AddFitCommand(CLI::App& app) {
  auto o = std::make_shared<FitOptions>();
  CLI::App* sub = app.add_subcommand(
      "fit", "Fit the efficiency model nu = gamma D^alpha / G^beta (Eq. 4.5) per policy");
  AddIdArgument(sub, "id", "experiment id", &o->id);
  AddServerOption(sub, &o->server);
  sub->add_option("--policy", o->policies, "policy to fit (repeatable; default: every policy)");
  sub->add_option("--confidence", o->confidence, "confidence level of the intervals (default 0.95)");
  sub->add_option("--outlier-threshold", o->outlier_threshold,
                  "drop points with |studentised residual| above this (default 3.5)");
  sub->add_option("--outlier-passes", o->outlier_passes, "rounds of outlier rejection (default 1)");
  sub->add_option("--crossover", o->crossover,
                  "two policies A,B: where A is more efficient than B (Eq. 4.6)")
      ->delimiter(',')
      ->expected(2);
  sub->add_option("--level", o->levels,
                  "sweeps: fit only the factor cells at PATH=VALUE (repeatable; e.g. "
                  "policyOverrides.variableDelta.delta=0.005)");
  sub->add_flag("--points", o->points, "also print every used point with its residual");
  sub->add_flag("--json", o->json, "print the model as one JSON object");
  return {sub, [o] { return RunFit(*o); }};
}

}  // namespace dolsim::cli

#include "dolsim/runner/execute_run.h"

#include <chrono>
#include <string>

#include "absl/strings/str_cat.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/spec_json.h"

namespace dolsim::runner {
namespace {

// Collects one run's traces as storage rows.
class CollectingSink : public foraging::RunSink {
 public:
  explicit CollectingSink(storage::RunOutput& out) : out_(out) {}
  void OnPlChanges(std::span<const foraging::PlChange> changes) override {
    for (const foraging::PlChange& c : changes) {
      out_.pl_changes.push_back(storage::PlChangeRow{c.robot, c.t_s, 0, c.pl, c.tl_s});
    }
  }
  void OnStateTransitions(std::span<const foraging::StateTransition> transitions) override {
    for (const foraging::StateTransition& t : transitions) {
      out_.transitions.push_back(storage::TransitionRow{
          t.robot, 0, t.t_s, static_cast<int32_t>(t.from), static_cast<int32_t>(t.to)});
    }
  }

 private:
  storage::RunOutput& out_;
};

storage::RobotClass ToStorage(foraging::RobotClass c) {
  switch (c) {
    case foraging::RobotClass::kForager:
      return storage::RobotClass::kForager;
    case foraging::RobotClass::kUndecided:
      return storage::RobotClass::kUndecided;
    case foraging::RobotClass::kLoafer:
      return storage::RobotClass::kLoafer;
  }
  return storage::RobotClass::kUndecided;
}

template <typename Enum>
absl::Status ParseFactor(bool (*parse)(const std::string&, Enum*), const std::string& name,
                         const char* field, int64_t run_id, Enum* out) {
  if (!parse(name, out)) {
    return absl::InvalidArgumentError(
        absl::StrCat("run ", run_id, ": unknown ", field, " '", name, "'"));
  }
  return absl::OkStatus();
}

}  // namespace

storage::NewExperiment MakeNewExperiment(const dolsim::v1::ExperimentSpec& spec) {
  storage::NewExperiment experiment;
  experiment.name = spec.name();
  experiment.kind = "foraging";
  experiment.spec_json = spec::CanonicalSpecJson(spec);
  experiment.seed = spec.seed();
  return experiment;
}

std::vector<storage::RunRow> ToRunRows(const std::vector<spec::RunPlan>& plans) {
  std::vector<storage::RunRow> rows;
  rows.reserve(plans.size());
  for (const spec::RunPlan& p : plans) {
    storage::RunRow r;
    r.run_index = p.run_index;
    r.policy = p.policy_name;
    r.robot_kind = p.robot_name;
    r.fidelity = p.fidelity_name;
    r.group_size = p.group_size;
    r.density = p.density;
    r.instance = p.instance;
    r.speed_factors = p.speed_factors;
    r.run_seed = p.run_seed;
    r.instance_seed = p.instance_seed;
    rows.push_back(std::move(r));
  }
  return rows;
}

absl::StatusOr<spec::RunPlan> RunPlanFromRow(const storage::RunRow& row) {
  spec::RunPlan p;
  p.run_index = row.run_index;
  if (absl::Status s =
          ParseFactor(&dolsim::v1::RobotModel_Parse, row.robot_kind, "robot", row.id, &p.robot);
      !s.ok()) {
    return s;
  }
  if (absl::Status s =
          ParseFactor(&dolsim::v1::Physics_Parse, row.fidelity, "physics", row.id, &p.physics);
      !s.ok()) {
    return s;
  }
  if (absl::Status s =
          ParseFactor(&dolsim::v1::RestPolicy_Parse, row.policy, "policy", row.id, &p.policy);
      !s.ok()) {
    return s;
  }
  p.robot_name = row.robot_kind;
  p.fidelity_name = row.fidelity;
  p.policy_name = row.policy;
  p.group_size = row.group_size;
  p.density = row.density;
  p.instance = row.instance;
  p.speed_factors = row.speed_factors;
  p.instance_seed = row.instance_seed;
  p.run_seed = row.run_seed;
  return p;
}

ExecutedRun ExecuteForagingRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan,
                               const foraging::RunControl& control) {
  using Clock = std::chrono::steady_clock;
  ExecutedRun run;
  const foraging::ForagingRunConfig config = spec::ToForagingRunConfig(spec, plan);
  CollectingSink sink(run.output);
  const auto t0 = Clock::now();
  const foraging::RunResult r = foraging::RunForaging(config, &sink, control);
  run.output.wall_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  run.cancelled = r.cancelled;
  storage::RunResultRow& out = run.output.result;
  out.prey_appeared = r.prey_appeared;
  out.prey_retrieved = r.prey_retrieved;
  out.group_duty_time_s = r.group_duty_time_s;
  out.efficiency = r.efficiency;
  out.simulated_s = r.simulated_s;
  out.robots.reserve(r.robots.size());
  for (const foraging::RobotResult& rr : r.robots) {
    out.robots.push_back(storage::RobotResultRow{rr.robot, rr.speed_factor, rr.retrieved,
                                                 rr.failures, rr.duty_time_s, rr.final_pl,
                                                 rr.final_mean_rest_s, ToStorage(rr.final_class)});
  }
  return run;
}

}  // namespace dolsim::runner

// The prey-retrieval task: its factors as storage fields (RunRow's policy, robot_kind, fidelity,
// group_size, density, speed_factors: the table foraging_factors), the adapter (spec::ToForagingRunConfig), RunForaging with
// a sink that collects P_l changes and state transitions as storage rows, and
// Database::StoreRunOutput.
#include "foraging/foraging_task.h"

#include <chrono>
#include <span>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "dolsim/foraging/foraging_run.h"
#include "dolsim/spec/foraging_adapter.h"
#include "foraging/foraging_summary.h"
#include "task_util.h"

namespace dolsim::tasks {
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

class Foraging final : public Task {
 public:
  spec::RunKind kind() const override { return spec::RunKind::kForaging; }
  std::string_view name() const override { return "foraging"; }

  storage::RunRow ToRunRow(const spec::RunPlan& p) const override {
    storage::RunRow r = internal::CommonRunRow(p);
    const spec::ForagingFactors& f = p.foraging();
    r.policy = f.policy_name;
    r.robot_kind = f.robot_name;
    r.fidelity = f.fidelity_name;
    r.group_size = f.group_size;
    r.density = f.density;
    r.speed_factors = f.speed_factors;
    return r;
  }

  absl::StatusOr<spec::RunPlan> PlanFromRow(const storage::RunRow& row,
                                            const dolsim::v1::ExperimentSpec& spec) const override {
    spec::RunPlan p;
    spec::ForagingFactors& f = p.factors.emplace<spec::ForagingFactors>();
    if (absl::Status s =
            ParseFactor(&dolsim::v1::RobotModel_Parse, row.robot_kind, "robot", row.id, &f.robot);
        !s.ok()) {
      return s;
    }
    if (absl::Status s =
            ParseFactor(&dolsim::v1::Physics_Parse, row.fidelity, "physics", row.id, &f.physics);
        !s.ok()) {
      return s;
    }
    if (absl::Status s =
            ParseFactor(&dolsim::v1::RestPolicy_Parse, row.policy, "policy", row.id, &f.policy);
        !s.ok()) {
      return s;
    }
    f.robot_name = row.robot_kind;
    f.fidelity_name = row.fidelity;
    f.policy_name = row.policy;
    f.group_size = row.group_size;
    f.density = row.density;
    f.speed_factors = row.speed_factors;
    if (absl::Status s = internal::SetCommonPlan(row, spec, p); !s.ok()) return s;
    return p;
  }

  PreparedRun Prepare(const dolsim::v1::ExperimentSpec& spec,
                      const spec::RunPlan& plan) const override {
    return PreparedRun{spec::ToForagingRunConfig(spec, plan)};
  }

  ExecutedRun Execute(const PreparedRun& prepared, const RunControl& control) const override {
    using Clock = std::chrono::steady_clock;
    const auto& config = std::get<foraging::ForagingRunConfig>(prepared.config);
    ExecutedRun run;
    storage::RunOutput& o = run.output.emplace<storage::RunOutput>();
    CollectingSink sink(o);
    const auto t0 = Clock::now();
    const foraging::RunResult r = foraging::RunForaging(config, &sink, control);
    o.wall_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    run.cancelled = r.cancelled;
    storage::RunResultRow& out = o.result;
    out.prey_appeared = r.prey_appeared;
    out.prey_retrieved = r.prey_retrieved;
    out.group_duty_time_s = r.group_duty_time_s;
    out.efficiency = r.efficiency;
    out.simulated_s = r.simulated_s;
    out.robots.reserve(r.robots.size());
    for (const foraging::RobotResult& rr : r.robots) {
      out.robots.push_back(storage::RobotResultRow{rr.robot, rr.speed_factor, rr.retrieved,
                                                   rr.failures, rr.duty_time_s, rr.final_pl,
                                                   rr.final_mean_rest_s,
                                                   ToStorage(rr.final_class)});
    }
    return run;
  }

  ExecutedRun Cancelled(double simulated_s) const override {
    ExecutedRun run;
    run.cancelled = true;
    run.output.emplace<storage::RunOutput>().result.simulated_s = simulated_s;
    return run;
  }

  absl::Status Store(storage::Database& db, int64_t run_id,
                     const ExecutedRun& run) const override {
    return db.StoreRunOutput(run_id, run.foraging());
  }

  void SetRunFactors(const storage::RunRow& r, dolsim::v1::Run& run) const override {
    run.set_policy(r.policy);
    run.set_robot(r.robot_kind);
    run.set_physics(r.fidelity);
    run.set_group_size(r.group_size);
    run.set_density(r.density);
    for (double f : r.speed_factors) run.add_speed_factors(f);
  }

  absl::StatusOr<dolsim::v1::RunResult> StoredResult(storage::Database& reader,
                                                     const storage::RunRow& run) const override {
    absl::StatusOr<storage::RunResultRow> r = reader.GetRunResult(run.id);
    if (!r.ok()) return r.status();
    dolsim::v1::RunResult out;
    out.set_run_id(run.id);
    out.set_prey_appeared(r->prey_appeared);
    out.set_prey_retrieved(r->prey_retrieved);
    out.set_group_duty_time_s(r->group_duty_time_s);
    out.set_efficiency(r->efficiency);
    out.set_simulated_s(r->simulated_s);
    for (const storage::RobotResultRow& rr : r->robots) {
      dolsim::v1::RobotResult* p = out.add_robots();
      p->set_robot(rr.robot);
      p->set_speed_factor(rr.speed_factor);
      p->set_retrieved(rr.retrieved);
      p->set_failures(rr.failures);
      p->set_duty_time_s(rr.duty_time_s);
      p->set_final_pl(rr.final_pl);
      p->set_final_mean_rest_s(rr.final_mean_rest_s);
      p->set_final_class(std::string(storage::ToString(rr.final_class)));
    }
    return out;
  }

  absl::StatusOr<dolsim::v1::ExperimentSummary> Summarize(
      storage::Database& reader, const storage::ExperimentRow& experiment,
      const std::vector<storage::RunRow>& runs) const override {
    return SummarizeForaging(reader, experiment, runs);
  }
  std::span<const std::string_view> TraceCalls() const override { return kTraceCalls; }
  std::string_view DistributionCall() const override { return "GetPlDistribution"; }
  std::string_view Title() const override { return "prey retrieval"; }
  std::string_view RunsAdjective() const override { return "prey-retrieval"; }

 private:
  static constexpr std::string_view kTraceCalls[] = {"GetPlTrace"};
};

}  // namespace

const Task& ForagingTask() {
  static const Foraging task;
  return task;
}

}  // namespace dolsim::tasks

#include "dolsim/runner/execute_run.h"

#include <chrono>
#include <string>

#include "absl/strings/str_cat.h"
#include "dolsim/sanet/sanet_run.h"
#include "dolsim/spec/factors.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/sanet_adapter.h"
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

// Collects one SANET run's traces as storage rows.
class SanetCollectingSink : public sanet::SanetSink {
 public:
  explicit SanetCollectingSink(storage::SanetRunOutput& out) : out_(out) {}
  void OnEntropy(std::span<const sanet::EntropySample> samples) override {
    for (const sanet::EntropySample& e : samples) {
      out_.entropy.push_back(storage::EntropyRow{e.t_s, e.single_linkage, e.balch_cu});
    }
  }
  void OnTaskSnapshots(std::span<const sanet::TaskSnapshot> snapshots) override {
    for (const sanet::TaskSnapshot& t : snapshots) {
      storage::TaskSnapshotRow row;
      row.t_s = t.t_s;
      row.agent = t.agent;
      row.kind = static_cast<int32_t>(t.kind);
      row.x_m = t.x_m;
      row.y_m = t.y_m;
      for (int k = 0; k < sanet::kNumTasks && k < storage::kSanetTasks; ++k) {
        row.p[static_cast<size_t>(k)] = t.p[static_cast<size_t>(k)];
      }
      out_.snapshots.push_back(row);
    }
  }

 private:
  storage::SanetRunOutput& out_;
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
  experiment.kind = spec::KindName(spec);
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
    r.factor_levels = spec::FactorLevelsJson(p.factor_levels);
    if (p.kind == spec::RunKind::kSanet) {
      r.group_size = p.robots;
      r.density = p.help_density;
      r.instance = p.instance;
      r.run_seed = p.run_seed;
      r.instance_seed = p.instance_seed;
      rows.push_back(std::move(r));
      continue;
    }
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

namespace {

// The plan's factor levels from the row's (factors.h), matched against the spec's factors.
absl::Status SetFactorLevels(const storage::RunRow& row, const dolsim::v1::ExperimentSpec& spec,
                             spec::RunPlan& p) {
  if (spec.factors_size() == 0) return absl::OkStatus();
  p.factor_levels = spec::ParseFactorLevelsJson(row.factor_levels);
  absl::StatusOr<std::vector<int>> indices = spec::LevelIndices(spec, p.factor_levels);
  if (!indices.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("run ", row.id, ": stored factor levels ",
                                                   row.factor_levels, ": ",
                                                   indices.status().message()));
  }
  p.factor_level_indices = *std::move(indices);
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<spec::RunPlan> RunPlanFromRow(const storage::RunRow& row,
                                             const dolsim::v1::ExperimentSpec& spec) {
  spec::RunPlan p;
  if (!spec.has_sanet()) {
    absl::StatusOr<spec::RunPlan> plan = RunPlanFromRow(row);
    if (!plan.ok()) return plan.status();
    p = *std::move(plan);
  } else {
    p.kind = spec::RunKind::kSanet;
    p.run_index = row.run_index;
    p.robots = row.group_size;
    p.help_density = row.density;
    p.instance = row.instance;
    p.instance_seed = row.instance_seed;
    p.run_seed = row.run_seed;
  }
  if (absl::Status s = SetFactorLevels(row, spec, p); !s.ok()) return s;
  return p;
}

absl::Status StoreExecutedRun(storage::Database& db, int64_t run_id, const ExecutedRun& run) {
  if (run.sanet.has_value()) return db.StoreSanetRunOutput(run_id, *run.sanet);
  return db.StoreRunOutput(run_id, run.output);
}

PreparedRun PrepareRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan) {
  PreparedRun prepared;
  if (spec.has_sanet()) {
    prepared.config = spec::ToSanetRunConfig(spec, plan);
  } else {
    prepared.config = spec::ToForagingRunConfig(spec, plan);
  }
  return prepared;
}

ExecutedRun ExecuteRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan,
                       const RunControl& control) {
  return ExecutePrepared(PrepareRun(spec, plan), control);
}

ExecutedRun ExecuteSanetRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan,
                            const RunControl& control) {
  return ExecutePrepared(PrepareRun(spec, plan), control);
}

ExecutedRun ExecuteForagingRun(const dolsim::v1::ExperimentSpec& spec, const spec::RunPlan& plan,
                               const foraging::RunControl& control) {
  return ExecutePrepared(PrepareRun(spec, plan), control);
}

namespace {

ExecutedRun ExecuteSanet(const sanet::SanetRunConfig& config, const RunControl& control) {
  using Clock = std::chrono::steady_clock;
  ExecutedRun run;
  storage::SanetRunOutput& out = run.sanet.emplace();
  SanetCollectingSink sink(out);
  const auto t0 = Clock::now();
  const sanet::SanetRunResult r = sanet::RunSanet(config, &sink, control);
  out.wall_seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  run.cancelled = r.cancelled;
  storage::SanetResultRow& res = out.result;
  res.motes = r.motes;
  res.robots = r.robots;
  res.simulated_s = r.simulated_s;
  res.events = static_cast<int64_t>(r.events);
  res.entropy_method = std::string(sanet::ToString(config.measurement.entropy_method));
  res.lower_bound = r.lower_bound;
  res.upper_bound_estimate = r.upper_bound_estimate;
  res.final_entropy = r.final_entropy;
  res.delivery_ratio = r.delivery_ratio;
  res.help_raised = r.help_raised;
  res.help_served = r.help_served;
  res.help_served_ratio = r.help_served_ratio;
  res.median_time_to_serve_s = r.median_time_to_serve_s;
  for (int t = 0; t < sanet::kNumPacketTypes; ++t) {
    const sanet::PacketCounters& c = r.packets[static_cast<size_t>(t)];
    out.packets.push_back(storage::PacketCounterRow{
        std::string(sanet::ToString(static_cast<sanet::PacketType>(t))), c.originated,
        c.transmissions, c.delivered_to_base, c.filtered, c.route_failures, c.mac_drops,
        c.collisions});
  }
  out.help.reserve(r.help.size());
  for (const sanet::HelpRecord& h : r.help) {
    out.help.push_back(storage::HelpRow{h.mote, h.raised_s, h.served_s, h.robot});
  }
  return run;
}

ExecutedRun ExecuteForaging(const foraging::ForagingRunConfig& config,
                            const foraging::RunControl& control) {
  using Clock = std::chrono::steady_clock;
  ExecutedRun run;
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

}  // namespace

ExecutedRun ExecutePrepared(const PreparedRun& prepared, const RunControl& control) {
  if (const auto* sanet = std::get_if<sanet::SanetRunConfig>(&prepared.config)) {
    return ExecuteSanet(*sanet, control);
  }
  return ExecuteForaging(std::get<foraging::ForagingRunConfig>(prepared.config), control);
}

}  // namespace dolsim::runner

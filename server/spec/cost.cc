#include "dolsim/spec/cost.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "dolsim/foraging/foraging_config.h"
#include "dolsim/sanet/sanet_config.h"
#include "dolsim/spec/factors.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/sanet_adapter.h"

namespace dolsim::spec {
namespace {

// Kernel events one transmission costs: the MAC access, the end of the transmission and the MAC's
// completion (receptions are handled inside the end-of-transmission event).
constexpr double kEventsPerTransmission = 3;

std::string Number(double v) {
  if (v == std::trunc(v) && std::abs(v) < 1e9) return absl::StrCat(static_cast<int64_t>(v));
  char buf[32];
  const auto result = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, 3);
  return std::string(buf, result.ptr);
}

double Binomial(int n, int k) {
  double c = 1;
  for (int i = 1; i <= k; ++i) c = c * (n - k + i) / i;
  return std::round(c);
}

double ForagingRuns(const dolsim::v1::ExperimentSpec& spec) {
  const dolsim::v1::ForagingSpec& f = spec.foraging();
  double cells = static_cast<double>(f.densities_size()) * f.policies_size();
  if (f.speed_factor_pool().empty()) {
    cells *= f.group_sizes_size();
  } else {
    cells *= f.group_sizes().empty() ? 0 : Binomial(f.speed_factor_pool_size(), f.group_sizes(0));
  }
  return cells * spec.instances();
}

double ForagingPhysicsStepS(const dolsim::v1::ForagingSpec& f) {
  if (f.timing().has_physics_step_s() && f.timing().physics_step_s() > 0) {
    return f.timing().physics_step_s();
  }
  return dolsim::foraging::DefaultPhysicsStepS(ToFidelity(f.physics()));
}

// A world step's cost grows with the robots in it (flat per robot-second, bench/README.md): a
// step of G > kThesisNestRobots robots counts as G / kThesisNestRobots steps, so that the ceiling,
// set for the thesis's groups, bounds the robot-steps of large groups too.
constexpr int kThesisNestRobots = 20;
int LargestGroup(const dolsim::v1::ForagingSpec& f) {
  int g = 0;
  for (int v : f.group_sizes()) g = std::max(g, v);
  return g;
}
double ForagingGroupWeight(const dolsim::v1::ForagingSpec& f) {
  return std::max(1.0, static_cast<double>(LargestGroup(f)) / kThesisNestRobots);
}

// The engine config of the spec's costliest SANET cell: its most robots and highest help density.
dolsim::sanet::SanetRunConfig CostliestSanetConfig(const dolsim::v1::ExperimentSpec& spec) {
  RunPlan plan;
  const std::vector<int> robots = SanetRobotLevels(spec.sanet());
  const std::vector<double> help = SanetHelpDensityLevels(spec.sanet());
  plan.factors = SanetFactors{
      robots.empty() ? 0 : *std::max_element(robots.begin(), robots.end()),
      help.empty() ? 0 : *std::max_element(help.begin(), help.end())};
  return ToSanetRunConfig(spec, plan);
}

// Kernel events of one SANET run, from its periodic sources. A packet crosses half the mote grid
// (ceil(mote_grid_n / 2) hops, the base being at the centre) at kEventsPerTransmission events a
// hop. An idle agent selects a task every task_period_s with the initial, uniform probabilities
// and is busy while its stream lasts (one chunk every stream_chunk_interval_s), so its cycle is
// task_period_s plus the expected stream time. Measured on the thesis's scenario (12 robots,
// 3600 s, Table 6.3 defaults): 1.53e6 events; this estimates 1.1e7, an upper side on purpose,
// since the packet filter and the task learning only lower the real count.
double SanetEvents(const dolsim::sanet::SanetRunConfig& c) {
  const double d = c.duration_s;
  const double motes = static_cast<double>(c.scenario.mote_grid_n) * c.scenario.mote_grid_n;
  const double robots = c.scenario.robots;
  const double agents = motes + robots;
  const double hops = std::max(1, (c.scenario.mote_grid_n + 1) / 2);
  const double per_packet = kEventsPerTransmission * hops;
  const double hellos = motes / c.network.hello_period_mote_s +
                        robots / c.network.hello_period_robot_s +
                        1 / c.scenario.base_hello_period_s;
  const double chunk = std::max(1, c.app.stream_chunk_bytes);
  // Packets of T1 (one), T2 and T3 (streams of chunks) and T4 (a help exchange, one packet here).
  const double packets[] = {1, std::ceil(c.app.sound_stream_bytes / chunk),
                            std::ceil(c.app.video_stream_bytes / chunk), 1};
  double expected_packets = 0;
  for (double p : packets) expected_packets += p / std::size(packets);
  const double cycle_s = c.app.task_period_s + expected_packets * c.app.stream_chunk_interval_s;
  // Per agent and second: the selection, and each packet with its chunk timer and its hops.
  const double tasks = agents * (1 + expected_packets * (1 + per_packet)) / cycle_s;
  // Help requests: each raised one is retried and answered through the network.
  const double help = motes * c.scenario.help_density_per_s * (1 + c.app.m_retr) * 4 * per_packet;
  const double robot_timers = robots * (1 / c.robot.control_period_s + 1 / c.app.keepalive_period_s);
  const double physics = 1 / c.robot.physics_step_s;
  double measurements = 0;
  if (c.measurement.entropy_period_s > 0) measurements += 1 / c.measurement.entropy_period_s;
  if (c.measurement.snapshot_period_s > 0) measurements += 1 / c.measurement.snapshot_period_s;
  // The upper-bound search runs before the first event, outside the cancel checks of the event
  // loop: each of its iterations evaluates the entropy over all agents, counted as that many events.
  const double upper_bound = static_cast<double>(c.measurement.upper_bound_starts) *
                             c.measurement.upper_bound_iterations * (agents + 1);
  return d * (hellos * kEventsPerTransmission + tasks + help + robot_timers + physics +
              measurements) +
         upper_bound;
}

// AntHocNet's route tuples (engine/sanet/anthocnet.cc, Init): nodes x kNumTasks x nodes x nodes
// of 20 bytes (4 floats, 3 flags). The other tables are nodes^2 and small beside it.
constexpr double kRouteTupleBytes = 20;
double SanetTableBytes(const dolsim::sanet::SanetRunConfig& c) {
  const double nodes = static_cast<double>(c.scenario.mote_grid_n) * c.scenario.mote_grid_n +
                       c.scenario.robots + 1;
  return nodes * dolsim::sanet::kNumTasks * nodes * nodes * kRouteTupleBytes;
}

// The estimate of a spec without factors (or of one factor-level combination's spec).
CostEstimate EstimateUnfactored(const dolsim::v1::ExperimentSpec& spec) {
  CostEstimate e;
  if (spec.has_sanet()) {
    const dolsim::sanet::SanetRunConfig c = CostliestSanetConfig(spec);
    const double runs = static_cast<double>(SanetRobotLevels(spec.sanet()).size()) *
                        static_cast<double>(SanetHelpDensityLevels(spec.sanet()).size()) *
                        spec.instances();
    e.runs = static_cast<int64_t>(runs);
    e.physics_steps_per_run = c.duration_s / c.robot.physics_step_s;
    e.events_per_run = SanetEvents(c);
    e.table_bytes_per_run = SanetTableBytes(c);
    return e;
  }
  const dolsim::v1::ForagingSpec& f = spec.foraging();
  e.runs = static_cast<int64_t>(ForagingRuns(spec));
  e.physics_steps_per_run = f.duration_s() / ForagingPhysicsStepS(f) * ForagingGroupWeight(f);
  return e;
}

// The estimate of every factor-level combination: the runs of all of them, the per-run figures of
// the costliest, and which combination that is for each figure (index into FactorCombinations).
struct FactoredEstimate {
  CostEstimate total;
  size_t costliest_steps = 0, costliest_events = 0, costliest_tables = 0;
};
FactoredEstimate EstimateFactored(const dolsim::v1::ExperimentSpec& spec,
                                  const std::vector<std::vector<int>>& combinations) {
  FactoredEstimate out;
  for (size_t i = 0; i < combinations.size(); ++i) {
    const CostEstimate e = EstimateUnfactored(SpecAtLevels(spec, combinations[i]));
    out.total.runs += e.runs;
    if (i == 0 || e.physics_steps_per_run > out.total.physics_steps_per_run) {
      out.total.physics_steps_per_run = e.physics_steps_per_run;
      out.costliest_steps = i;
    }
    if (i == 0 || e.events_per_run > out.total.events_per_run) {
      out.total.events_per_run = e.events_per_run;
      out.costliest_events = i;
    }
    if (i == 0 || e.table_bytes_per_run > out.total.table_bytes_per_run) {
      out.total.table_bytes_per_run = e.table_bytes_per_run;
      out.costliest_tables = i;
    }
  }
  return out;
}

// " at factor levels policyOverrides.variableDelta.delta=0.02" ("" without factors).
std::string AtLevels(const dolsim::v1::ExperimentSpec& spec, const std::vector<int>& levels) {
  if (spec.factors_size() == 0) return "";
  return absl::StrCat(" at factor levels ", FactorLevelsLabel(FactorLevelsAt(spec, levels)));
}

}  // namespace

CostEstimate EstimateCost(const dolsim::v1::ExperimentSpec& spec) {
  if (spec.factors_size() == 0) return EstimateUnfactored(spec);
  return EstimateFactored(spec, FactorCombinations(spec)).total;
}

absl::Status CheckCost(const dolsim::v1::ExperimentSpec& factored, const CostLimits& limits) {
  // Factor levels multiply the runs; each per-run figure is that of its costliest combination,
  // and its message names that combination's levels.
  const std::vector<std::vector<int>> combinations = FactorCombinations(factored);
  const FactoredEstimate fe = EstimateFactored(factored, combinations);
  const CostEstimate& e = fe.total;
  std::vector<std::string> errors;
  if (e.runs > limits.max_runs_per_experiment) {
    const int64_t cells = e.runs / factored.instances();
    errors.push_back(absl::StrCat(
        "instances: the spec expands into ", e.runs, " runs (", factored.instances(),
        " instances of ", cells, " factor cells",
        factored.factors_size() > 0
            ? absl::StrCat(", ", combinations.size(), " of them combinations of factor levels")
            : std::string(),
        "); allowed at most ", limits.max_runs_per_experiment,
        " runs per experiment (--max-runs-per-experiment)"));
  }
  const std::string steps_at = AtLevels(factored, combinations[fe.costliest_steps]);
  const std::string events_at = AtLevels(factored, combinations[fe.costliest_events]);
  const std::string tables_at = AtLevels(factored, combinations[fe.costliest_tables]);
  if (e.physics_steps_per_run > limits.max_physics_steps_per_run) {
    const dolsim::v1::ExperimentSpec spec =
        SpecAtLevels(factored, combinations[fe.costliest_steps]);
    if (spec.has_sanet()) {
      const dolsim::sanet::SanetRunConfig c = CostliestSanetConfig(spec);
      errors.push_back(absl::StrCat(
          "sanet.robot.physicsStepS: ", Number(c.robot.physics_step_s), " gives ",
          Number(e.physics_steps_per_run), " physics steps per run (durationS ",
          Number(c.duration_s), " / physicsStepS); allowed at most ",
          Number(limits.max_physics_steps_per_run), " (--max-physics-steps-per-run)", steps_at));
    } else {
      const dolsim::v1::ForagingSpec& f = spec.foraging();
      errors.push_back(absl::StrCat(
          "foraging.timing.physicsStepS: ", Number(ForagingPhysicsStepS(f)),
          f.timing().has_physics_step_s() ? "" : " (default)", " gives ",
          Number(e.physics_steps_per_run), " physics steps per run (durationS ",
          Number(f.duration_s()), " / physicsStepS",
          ForagingGroupWeight(f) > 1
              ? absl::StrCat(" x ", LargestGroup(f), " / ", kThesisNestRobots,
                             " for the largest group, foraging.groupSizes ", LargestGroup(f))
              : "",
          "); allowed at most ", Number(limits.max_physics_steps_per_run),
          " (--max-physics-steps-per-run)", steps_at));
    }
  }
  if (e.events_per_run > limits.max_events_per_run) {
    errors.push_back(absl::StrCat(
        "sanet: the estimated cost is ", Number(e.events_per_run),
        " simulation events per run (from durationS and the periods of hellos, task selections, "
        "streams, help requests, robot control and physics); allowed at most ",
        Number(limits.max_events_per_run), " (--max-events-per-run)", events_at));
  }
  if (e.table_bytes_per_run > limits.max_table_bytes_per_run) {
    const dolsim::sanet::SanetRunConfig c =
        CostliestSanetConfig(SpecAtLevels(factored, combinations[fe.costliest_tables]));
    errors.push_back(absl::StrCat(
        "sanet.scenario.moteGridN: ", c.scenario.mote_grid_n, " (", c.scenario.mote_grid_n,
        " x ", c.scenario.mote_grid_n, " motes, ", c.scenario.robots,
        " robots) gives routing tables of ", Number(e.table_bytes_per_run),
        " bytes per run (4 tasks x nodes^3 x 20 bytes); allowed at most ",
        Number(limits.max_table_bytes_per_run), " (--max-table-bytes-per-run)", tables_at));
  }
  if (errors.empty()) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrJoin(errors, "; "));
}

}  // namespace dolsim::spec

// A validated spec's run plan through the engine adapter (ToForagingRunConfig / ToSanetRunConfig)
// into the engine itself (RunForaging / RunSanet), for a few simulated seconds. The input is a
// spec document, as for spec_fuzzer; the plan run is plans[seed % runs], so the fuzzer picks it
// by mutating "seed".
//
// Harness bounds, applied only after ValidateSpec and CheckCost accepted the spec (they keep each
// input to milliseconds; they are not properties of the code):
// - expansions over kMaxFuzzRuns runs are skipped;
// - the group is cut to kMaxFuzzGroup robots (the plan's first speed factors kept), SANET robots
//   to 4;
// - the run's duration is cut to kMaxFuzzSimulatedS, and further so that a foraging run takes at
//   most kMaxFuzzPhysicsSteps physics steps (runs with more than 10 times that in one control
//   cycle are skipped); a SANET run whose cost estimate, scaled to the cut
//   duration, is over kMaxFuzzEvents kernel events is skipped, and its upper-bound search is
//   capped at 2 starts x 200 iterations.
// Properties besides "no crash, no ODE abort, no leak, no UB": the run ends at the cut duration
// (not cancelled); every trace point lies in [0, duration] with P_l in [0, 1]; results are finite
// and consistent (one result per robot, retrieved <= appeared, ratios in [0, 1]).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "dolsim/engine/foraging_run.h"
#include "dolsim/engine/sanet_run.h"
#include "dolsim/spec/cost.h"
#include "dolsim/spec/foraging_adapter.h"
#include "dolsim/spec/run_plan.h"
#include "dolsim/spec/sanet_adapter.h"
#include "dolsim/spec/spec_json.h"
#include "dolsim/spec/validate.h"
#include "fuzz_check.h"

namespace {

constexpr int64_t kMaxFuzzRuns = 2048;
constexpr int kMaxFuzzGroup = 4;
constexpr double kMaxFuzzSimulatedS = 5;
constexpr double kMaxFuzzPhysicsSteps = 2000;
constexpr double kMaxFuzzEvents = 2e5;

constexpr double kTimeSlackS = 1.0;  // a control step at most (validated <= 1 s)

// Inputs that reached the engine, printed at exit (most inputs are refused before it).
int64_t foraging_runs = 0;
int64_t sanet_runs = 0;

std::string Num(double v) { return std::to_string(v); }

class CheckingSink : public dolsim::foraging::RunSink {
 public:
  CheckingSink(double duration_s, int robots) : duration_s_(duration_s), robots_(robots) {}
  void OnPlChanges(std::span<const dolsim::foraging::PlChange> changes) override {
    for (const auto& c : changes) {
      FUZZ_CHECK(c.t_s >= 0 && c.t_s <= duration_s_ + kTimeSlackS, Num(c.t_s));
      FUZZ_CHECK(c.robot >= 0 && c.robot < robots_, Num(c.robot));
      FUZZ_CHECK(c.pl >= 0 && c.pl <= 1, Num(c.pl));
    }
  }
  void OnStateTransitions(std::span<const dolsim::foraging::StateTransition> ts) override {
    for (const auto& t : ts) {
      FUZZ_CHECK(t.t_s >= 0 && t.t_s <= duration_s_ + kTimeSlackS, Num(t.t_s));
      FUZZ_CHECK(t.robot >= 0 && t.robot < robots_, Num(t.robot));
    }
  }

 private:
  double duration_s_;
  int robots_;
};

class CheckingSanetSink : public dolsim::sanet::SanetSink {
 public:
  explicit CheckingSanetSink(double duration_s) : duration_s_(duration_s) {}
  void OnEntropy(std::span<const dolsim::sanet::EntropySample> samples) override {
    for (const auto& e : samples) {
      FUZZ_CHECK(e.t_s >= 0 && e.t_s <= duration_s_ + kTimeSlackS, Num(e.t_s));
      FUZZ_CHECK(std::isfinite(e.single_linkage) && e.single_linkage >= 0, Num(e.single_linkage));
      FUZZ_CHECK(std::isfinite(e.balch_cu) && e.balch_cu >= 0, Num(e.balch_cu));
    }
  }
  void OnTaskSnapshots(std::span<const dolsim::sanet::TaskSnapshot> snapshots) override {
    for (const auto& s : snapshots) {
      FUZZ_CHECK(s.t_s >= 0 && s.t_s <= duration_s_ + kTimeSlackS, Num(s.t_s));
      for (double p : s.p) FUZZ_CHECK(p >= 0 && p <= 1, Num(p));
    }
  }

 private:
  double duration_s_;
};

void RunForagingPlan(const dolsim::v1::ExperimentSpec& spec, dolsim::spec::RunPlan plan) {
  if (plan.group_size > kMaxFuzzGroup) {
    plan.group_size = kMaxFuzzGroup;
    if (!plan.speed_factors.empty()) plan.speed_factors.resize(kMaxFuzzGroup);
    if (!plan.speed_pool_indices.empty()) plan.speed_pool_indices.resize(kMaxFuzzGroup);
  }
  dolsim::foraging::ForagingRunConfig c = dolsim::spec::ToForagingRunConfig(spec, plan);
  const double physics_step = c.physics_step_s > 0
                                  ? c.physics_step_s
                                  : dolsim::foraging::DefaultPhysicsStepS(c.fidelity);
  c.duration_s = std::min({c.duration_s, kMaxFuzzSimulatedS, kMaxFuzzPhysicsSteps * physics_step});
  // One control cycle is the least a run simulates: at 1 s over 10 us, 1e5 physics steps.
  if (c.control_step_s / physics_step > kMaxFuzzPhysicsSteps * 10) return;
  CheckingSink sink(c.duration_s, c.group_size);
  ++foraging_runs;
  const dolsim::foraging::RunResult r = dolsim::foraging::RunForaging(c, &sink);
  FUZZ_CHECK(!r.cancelled, "cancelled");
  FUZZ_CHECK(r.simulated_s >= c.duration_s - kTimeSlackS && r.simulated_s <= c.duration_s + kTimeSlackS,
             Num(r.simulated_s) + " of " + Num(c.duration_s));
  FUZZ_CHECK(static_cast<int>(r.robots.size()) == c.group_size, Num(r.robots.size()));
  FUZZ_CHECK(r.prey_retrieved >= 0 && r.prey_retrieved <= r.prey_appeared,
             Num(r.prey_retrieved) + " of " + Num(r.prey_appeared));
  FUZZ_CHECK(std::isfinite(r.efficiency) && r.efficiency >= 0, Num(r.efficiency));
  FUZZ_CHECK(std::isfinite(r.group_duty_time_s) && r.group_duty_time_s >= 0,
             Num(r.group_duty_time_s));
  for (const dolsim::foraging::RobotResult& rr : r.robots) {
    FUZZ_CHECK(rr.final_pl >= 0 && rr.final_pl <= 1, Num(rr.final_pl));
    FUZZ_CHECK(rr.duty_time_s >= 0 && rr.duty_time_s <= r.simulated_s + kTimeSlackS,
               Num(rr.duty_time_s));
  }
}

void RunSanetPlan(const dolsim::v1::ExperimentSpec& spec, dolsim::spec::RunPlan plan) {
  plan.robots = std::min(plan.robots, 4);
  dolsim::sanet::SanetRunConfig c = dolsim::spec::ToSanetRunConfig(spec, plan);
  const double full = c.duration_s;
  c.duration_s = std::min(c.duration_s, kMaxFuzzSimulatedS);
  const dolsim::spec::CostEstimate cost = dolsim::spec::EstimateCost(spec);
  if (cost.events_per_run * (c.duration_s / full) > kMaxFuzzEvents) return;
  c.measurement.upper_bound_starts = std::min(c.measurement.upper_bound_starts, 2);
  c.measurement.upper_bound_iterations = std::min(c.measurement.upper_bound_iterations, 200);
  CheckingSanetSink sink(c.duration_s);
  ++sanet_runs;
  const dolsim::sanet::SanetRunResult r = dolsim::sanet::RunSanet(c, &sink);
  FUZZ_CHECK(!r.cancelled, "cancelled");
  FUZZ_CHECK(r.simulated_s <= c.duration_s + kTimeSlackS, Num(r.simulated_s));
  FUZZ_CHECK(r.robots == plan.robots, Num(r.robots));
  FUZZ_CHECK(r.delivery_ratio >= 0 && r.delivery_ratio <= 1, Num(r.delivery_ratio));
  FUZZ_CHECK(r.help_served >= 0 && r.help_served <= r.help_raised,
             Num(r.help_served) + " of " + Num(r.help_raised));
  FUZZ_CHECK(std::isfinite(r.lower_bound) && std::isfinite(r.final_entropy),
             Num(r.lower_bound) + ", " + Num(r.final_entropy));
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  dolsim::foraging::EngineGlobalInit();
  dolsim::foraging::EngineThreadInit();
  std::atexit([] {
    std::fprintf(stderr, "engine runs: %lld foraging, %lld SANET\n",
                 static_cast<long long>(foraging_runs), static_cast<long long>(sanet_runs));
  });
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace spec = dolsim::spec;
  absl::StatusOr<dolsim::v1::ExperimentSpec> parsed =
      spec::ParseSpecJson(std::string_view(reinterpret_cast<const char*>(data), size));
  if (!parsed.ok() || !spec::ValidateSpec(*parsed).ok() ||
      !spec::CheckCost(*parsed, spec::CostLimits{}).ok()) {
    return 0;
  }
  if (spec::EstimateCost(*parsed).runs > kMaxFuzzRuns) return 0;
  const std::vector<spec::RunPlan> plans = spec::ExpandRuns(*parsed);
  FUZZ_CHECK(!plans.empty(), "no plans");
  const spec::RunPlan& plan = plans[parsed->seed() % plans.size()];
  if (parsed->has_sanet()) {
    RunSanetPlan(*parsed, plan);
  } else {
    RunForagingPlan(*parsed, plan);
  }
  return 0;
}

// The SANET task's model (Ch. 6): the validation of a spec's `sanet` part and its expansion into
// runs over robots and help densities (run_plan.h has the order and the seeds). No engine run, no
// storage: dolsim_task_sanet_model.
#include "sanet/sanet_model.h"

#include <cassert>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "dolsim/core/random.h"
#include "dolsim/sanet/sanet_config.h"
#include "dolsim/spec/checks.h"
#include "dolsim/spec/params.h"
#include "dolsim/spec/plan.h"
#include "google/protobuf/message.h"

namespace dolsim::tasks {
namespace {

using spec::CheckNoDuplicates;
using spec::CheckOrdered;
using spec::CheckOverrideRanges;
using spec::CheckRange;
using spec::Effective;
using spec::Errors;
using spec::FormatNumber;
using spec::Index;
using spec::kDefaultHelpDensities;
using spec::kDefaultSanetDurationS;
using spec::kDefaultSanetRobots;
using spec::kMaxDurationS;
using spec::kMaxRuns;
using spec::Range;

// ---- Validation. ----

inline constexpr int kMaxSanetRobots = 200;
inline constexpr double kMaxSamplesPerRun = 100000;

void ValidateSanet(Errors& errors, const dolsim::v1::SanetSpec& s, int instances,
                   double factor_cells) {
  // Factor lists (empty = the thesis's levels).
  const std::string kRobots = "sanet.robots";
  const Range robots_range = Range::Closed(4, kMaxSanetRobots);
  for (int i = 0; i < s.robots_size(); ++i) {
    const int r = s.robots(i);
    if (!robots_range.Contains(r)) {
      CheckRange(errors, Index(kRobots, i), r, robots_range);
    } else if (r % 4 != 0) {
      errors.Add(absl::StrCat(Index(kRobots, i), ": ", r,
                              " is not a multiple of 4 (robots / 4 start at each corner); allowed "
                              "4, 8, 12, ... up to ",
                              kMaxSanetRobots));
    }
  }
  CheckNoDuplicates(errors, kRobots, s.robots());
  const std::string kHelp = "sanet.helpDensities";
  for (int i = 0; i < s.help_densities_size(); ++i) {
    CheckRange(errors, Index(kHelp, i), s.help_densities(i), Range::Closed(0, 1));
  }
  CheckNoDuplicates(errors, kHelp, s.help_densities());

  const Range duration_range = Range::OpenClosed(0, kMaxDurationS);
  if (s.has_duration_s()) CheckRange(errors, "sanet.durationS", s.duration_s(), duration_range);
  const double duration = s.has_duration_s() && duration_range.Contains(s.duration_s())
                              ? s.duration_s()
                              : kDefaultSanetDurationS;

  const double robot_levels = s.robots().empty() ? std::size(kDefaultSanetRobots) : s.robots_size();
  const double help_levels =
      s.help_densities().empty() ? std::size(kDefaultHelpDensities) : s.help_densities_size();
  const double runs = robot_levels * help_levels * factor_cells * instances;
  if (runs > static_cast<double>(kMaxRuns)) {
    errors.Add(absl::StrCat(
        "instances: the spec expands into ", FormatNumber(runs), " runs (", robot_levels,
        " robot counts x ", help_levels, " help densities x ",
        factor_cells > 1 ? absl::StrCat(FormatNumber(factor_cells), " factor levels x ") : "",
        instances, " instances); allowed at most ", kMaxRuns));
  }

  const dolsim::sanet::SanetRunConfig d;
  {
    const auto& o = s.scenario();
    const std::string path = "sanet.scenario";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      const Effective side = DOLSIM_EFFECTIVE(o, d.scenario, area_side_m);
      const Effective grid = DOLSIM_EFFECTIVE(o, d.scenario, mote_grid_n);
      const Effective jitter = DOLSIM_EFFECTIVE(o, d.scenario, mote_jitter_m);
      if (!(jitter.value <= side.value / (2 * grid.value))) {
        errors.Add(absl::StrCat(path, ": requires moteJitterM <= areaSideM / (2 moteGridN) (a mote "
                                      "stays in its grid cell); got ",
                                jitter.ToString(), ", ", side.ToString(), ", ", grid.ToString()));
      }
      const Effective inset = DOLSIM_EFFECTIVE(o, d.scenario, corner_inset_m);
      if (!(inset.value < side.value / 2)) {
        errors.Add(absl::StrCat(path, ": requires cornerInsetM < areaSideM / 2; got ",
                                inset.ToString(), ", ", side.ToString()));
      }
    }
  }
  {
    const auto& o = s.radio();
    const std::string path = "sanet.radio";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.radio, cw_min), DOLSIM_EFFECTIVE(o, d.radio, cw_max)});
    }
  }
  {
    const auto& o = s.network();
    const std::string path = "sanet.network";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.network, hello_period_robot_s),
                    DOLSIM_EFFECTIVE(o, d.network, hello_timeout_mobile_s)});
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.network, hello_period_mote_s),
                    DOLSIM_EFFECTIVE(o, d.network, hello_timeout_static_s)});
    }
  }
  {
    const auto& o = s.filter();
    const std::string path = "sanet.filter";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.filter, q_min), DOLSIM_EFFECTIVE(o, d.filter, q_init),
                    DOLSIM_EFFECTIVE(o, d.filter, q_max)});
    }
  }
  {
    const auto& o = s.app();
    const std::string path = "sanet.app";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.app, tau_min), DOLSIM_EFFECTIVE(o, d.app, tau_init),
                    DOLSIM_EFFECTIVE(o, d.app, tau_max)});
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.app, rd_reach_m), DOLSIM_EFFECTIVE(o, d.app, rd_appr_m)});
    }
  }
  {
    const auto& o = s.robot();
    const std::string path = "sanet.robot";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      CheckOrdered(errors, path,
                   {DOLSIM_EFFECTIVE(o, d.robot, physics_step_s),
                    DOLSIM_EFFECTIVE(o, d.robot, control_period_s)});
    }
  }
  {
    const auto& o = s.measurement();
    const std::string path = "sanet.measurement";
    const size_t before = errors.size();
    CheckOverrideRanges(errors, o, path);
    if (errors.size() == before) {
      for (const Effective& period : {DOLSIM_EFFECTIVE(o, d.measurement, entropy_period_s),
                                      DOLSIM_EFFECTIVE(o, d.measurement, snapshot_period_s)}) {
        const double samples = duration / period.value;
        if (samples > kMaxSamplesPerRun) {
          errors.Add(absl::StrCat(path, ".", period.name, ": ", FormatNumber(period.value),
                                  " gives ", FormatNumber(std::floor(samples)),
                                  " samples per run of ", FormatNumber(duration),
                                  " s; allowed at most ", FormatNumber(kMaxSamplesPerRun),
                                  " (>= ", FormatNumber(duration / kMaxSamplesPerRun), " s)"));
        }
      }
    }
  }
}

// ---- Expansion. ----

void ExpandRuns(const dolsim::v1::ExperimentSpec& spec, int instances,
                std::span<const spec::LevelCell> level_cells,
                std::vector<spec::RunPlan>& runs) {
  assert(spec.has_sanet());
  assert(instances >= 1);
  for (const int robots : spec::SanetRobotLevels(spec.sanet())) {
    for (const double help_density : spec::SanetHelpDensityLevels(spec.sanet())) {
      for (const spec::LevelCell& cell : level_cells) {
        for (int k = 0; k < instances; ++k) {
          spec::RunPlan run = spec::PlanAt(static_cast<int>(runs.size()), k, cell, spec);
          run.factors = spec::SanetFactors{robots, help_density};
          run.run_seed = MixSeed({spec.seed(), static_cast<uint64_t>(k),
                                  static_cast<uint64_t>(robots), spec::DensityBits(help_density),
                                  spec::kSanetRunSeedTag});
          runs.push_back(std::move(run));
        }
      }
    }
  }
}

class Model final : public TaskModel {
 public:
  spec::RunKind kind() const override { return spec::RunKind::kSanet; }
  std::string_view name() const override { return "sanet"; }
  dolsim::v1::ExperimentSpec::KindCase spec_case() const override {
    return dolsim::v1::ExperimentSpec::kSanet;
  }
  const google::protobuf::Message& KindMessage(
      const dolsim::v1::ExperimentSpec& spec) const override {
    return spec.sanet();
  }
  void Validate(Errors& errors, const dolsim::v1::ExperimentSpec& spec,
                double factor_cells) const override {
    ValidateSanet(errors, spec.sanet(), spec.instances(), factor_cells);
  }
  void Expand(const dolsim::v1::ExperimentSpec& spec, int instances,
              std::span<const spec::LevelCell> cells,
              std::vector<spec::RunPlan>& runs) const override {
    ExpandRuns(spec, instances, cells, runs);
  }
  double RunDurationS(const dolsim::v1::ExperimentSpec& spec) const override {
    return spec::SanetDurationS(spec.sanet());
  }
  // Every agent, motes and robots: the motes' network is most of a SANET run's events.
  WorkWeights WorkPerSimulatedSecond(const dolsim::v1::ExperimentSpec& spec) const override {
    // sanet.scenario.moteGridN: default 5 (spec.proto).
    const double n = spec.sanet().scenario().has_mote_grid_n()
                         ? spec.sanet().scenario().mote_grid_n()
                         : 5;
    return WorkWeights{n * n, 1};
  }
};

}  // namespace

const TaskModel& SanetModel() {
  static const Model model;
  return model;
}

}  // namespace dolsim::tasks

#include "dolsim/foraging/calibration.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "dolsim/core/random.h"
#include "foraging/simulation.h"

namespace dolsim::foraging {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr uint64_t kCalibrationStream = 0x43414C4942ull;  // "CALIB"

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

ForagingRunConfig LoneRobot(const ForagingRunConfig& base, uint64_t run_seed) {
  ForagingRunConfig c = base;
  c.group_size = 1;
  c.speed_factors.clear();
  c.density = 0;
  c.density_changes.clear();
  c.run_seed = run_seed;
  return ResolveDefaults(c);
}

// Puts robot 0 at the nest border facing outward at bearing `angle`, and starts its search.
void LeaveNestAt(ForagingSimulation& sim, const ForagingRunConfig& c, double angle) {
  const double r = 0.9 * c.arena.nest_radius_m;
  sim.world().PlaceRobot(0, r * std::cos(angle), r * std::sin(angle), angle);
  sim.StartSearch(0);
}

}  // namespace

FindTimeStats MeasureLoneFindTime(const ForagingRunConfig& base, int trials, uint64_t seed,
                                  double max_s) {
  FindTimeStats stats;
  stats.trials = trials;
  Rng rng = Rng::Stream(seed, kCalibrationStream);
  double sum = 0;
  for (int k = 0; k < trials; ++k) {
    ForagingRunConfig c = LoneRobot(base, MixSeed({seed, static_cast<uint64_t>(k)}));
    c.robot.search_timeout_s = max_s + 1;  // search without giving up
    ForagingSimulation sim(c, {});
    const double rmin2 = c.arena.prey_min_r_m * c.arena.prey_min_r_m;
    const double rmax2 = c.arena.prey_max_r_m * c.arena.prey_max_r_m;
    const double pr = std::sqrt(rmin2 + rng.Uniform() * (rmax2 - rmin2));
    const double pa = rng.Uniform(-kPi, kPi);
    sim.AddPrey(pr * std::cos(pa), pr * std::sin(pa));
    LeaveNestAt(sim, c, rng.Uniform(-kPi, kPi));
    double found = std::numeric_limits<double>::infinity();
    while (sim.time_s() < max_s) {
      sim.Step();
      if (sim.state(0) == RobotState::kRetrieve) {
        found = sim.last_found_s(0);
        break;
      }
    }
    stats.times_s.push_back(found);
    if (std::isfinite(found)) {
      ++stats.found;
      sum += found;
    }
  }
  stats.median_s = Median(stats.times_s);
  // Ranks n/2 -+ 1.96 sqrt(n)/2 of the sorted sample bracket the median with ~95 % confidence.
  std::vector<double> sorted = stats.times_s;
  std::sort(sorted.begin(), sorted.end());
  const double n = static_cast<double>(sorted.size());
  const double half = 0.98 * std::sqrt(n);
  const auto at = [&](double rank) {
    const long i = std::clamp(std::lround(rank) - 1, 0L, static_cast<long>(sorted.size()) - 1);
    return sorted.empty() ? 0.0 : sorted[static_cast<size_t>(i)];
  };
  stats.median_ci_low_s = at(n / 2 - half);
  stats.median_ci_high_s = at(n / 2 + 1 + half);
  stats.mean_found_s = stats.found ? sum / stats.found : 0;
  return stats;
}

double MeasureMinDelay(const ForagingRunConfig& base, int trials, uint64_t seed) {
  Rng rng = Rng::Stream(seed, kCalibrationStream + 1);
  std::vector<double> delays;
  for (int k = 0; k < trials; ++k) {
    ForagingRunConfig c = LoneRobot(base, MixSeed({seed, 1000003u + static_cast<uint64_t>(k)}));
    ForagingSimulation sim(c, {});
    const double angle = rng.Uniform(-kPi, kPi);
    // Just outside the nest, in front of the robot.
    const double d = c.arena.nest_radius_m + c.robot.body_radius_m + c.arena.prey_radius_m + 0.05;
    sim.AddPrey(d * std::cos(angle), d * std::sin(angle));
    LeaveNestAt(sim, c, angle);
    const double start = sim.time_s();
    while (sim.time_s() < start + 600) {
      sim.Step();
      if (sim.last_success_s(0) >= 0) break;
    }
    if (sim.last_success_s(0) >= 0) delays.push_back(sim.last_success_s(0) - start);
  }
  return Median(delays);
}

double CalibrateSenseRange(const ForagingRunConfig& base, double target_s, int trials,
                           uint64_t seed, double tolerance_s, int max_iterations) {
  // The median find time decreases with the range; bisect on [lo, hi].
  double lo = 0.3 * base.robot.prey_sense_range_m, hi = 3.0 * base.robot.prey_sense_range_m;
  ForagingRunConfig c = base;
  double mid = base.robot.prey_sense_range_m;
  for (int it = 0; it < max_iterations; ++it) {
    mid = 0.5 * (lo + hi);
    c.robot.prey_sense_range_m = mid;
    const double median = MeasureLoneFindTime(c, trials, seed).median_s;
    if (std::abs(median - target_s) <= tolerance_s) break;
    if (median > target_s) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return mid;
}

}  // namespace dolsim::foraging

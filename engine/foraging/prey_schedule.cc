// The prey schedule of an instance (Sec. 4.8, set-up in Sec. 4.7.1): where and when prey appear.
#include "dolsim/foraging/prey_schedule.h"

#include <cmath>
#include <cstdint>
#include <vector>

#include "dolsim/core/random.h"

namespace dolsim::foraging {

namespace {
// Stream id of the prey schedule within an instance seed ("PREYSCHD"); no other stream uses it.
constexpr uint64_t kPreyScheduleStream = 0x5052455953434844ull;
constexpr double kTwoPi = 6.283185307179586;
}  // namespace

double DensityAt(double initial, const std::vector<DensityChange>& changes, double t_s) {
  // changes are sorted by at_s: the last one already in force wins.
  double density = initial;
  for (const DensityChange& change : changes) {
    if (change.at_s > t_s) break;
    density = change.density;
  }
  return density;
}

std::vector<PreyAppearance> MakePreySchedule(uint64_t instance_seed, double initial_density,
                                             const std::vector<DensityChange>& changes,
                                             double duration_s, const ArenaParams& arena) {
  std::vector<PreyAppearance> schedule;
  if (!(duration_s >= 1.0)) return schedule;
  Rng rng = Rng::Stream(instance_seed, kPreyScheduleStream);
  const double r2_min = arena.prey_min_r_m * arena.prey_min_r_m;
  const double r2_max = arena.prey_max_r_m * arena.prey_max_r_m;
  const auto seconds = static_cast<int64_t>(std::floor(duration_s));
  for (int64_t t = 1; t <= seconds; ++t) {
    // Always three draws per second, whatever the density: instances of different densities share
    // their candidate prey, so every prey at D also appears at any D' > D (coupling).
    const double u = rng.Uniform();
    const double v = rng.Uniform();
    const double w = rng.Uniform();
    const auto t_s = static_cast<double>(t);
    if (!(u < DensityAt(initial_density, changes, t_s))) continue;
    const double r = std::sqrt(r2_min + v * (r2_max - r2_min));  // uniform by area in the annulus
    const double angle = kTwoPi * w;
    schedule.push_back({t_s, r * std::cos(angle), r * std::sin(angle)});
  }
  return schedule;
}

}  // namespace dolsim::foraging

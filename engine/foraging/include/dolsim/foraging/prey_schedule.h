// The instance of a prey-retrieval experiment (Sec. 4.8): the seeded schedule of where and when prey
// appear. Each second t = 1, 2, ... one uniform u_t and one candidate position are drawn from the
// instance stream whatever the density, and a prey appears if u_t < D(t). Instance k is therefore
// the same for every policy and group size, and instances of different densities are coupled
// (a prey of D = 0.01 also appears at D = 0.02).
#pragma once

#include <cstdint>
#include <vector>

#include "dolsim/foraging/foraging_config.h"

namespace dolsim::foraging {

struct PreyAppearance {
  double t_s;   // simulated time of appearance
  double x_m;   // position relative to the arena centre
  double y_m;
};

// Density D(t): the initial density, then each change from its at_s on.
double DensityAt(double initial, const std::vector<DensityChange>& changes, double t_s);

// All appearances in (0, duration_s], sorted by time. Positions are uniform by area in the annulus
// [prey_min_r_m, prey_max_r_m].
std::vector<PreyAppearance> MakePreySchedule(uint64_t instance_seed, double initial_density,
                                             const std::vector<DensityChange>& changes,
                                             double duration_s, const ArenaParams& arena);

}  // namespace dolsim::foraging

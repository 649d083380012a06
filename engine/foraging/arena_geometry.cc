#include "dolsim/foraging/arena_geometry.h"

#include <cmath>
#include <limits>

namespace dolsim::foraging {

int NestCapacity(const ArenaParams& arena, const RobotModel& robot) {
  constexpr double kPi = 3.14159265358979323846;
  const double pitch = kRestPitchRadii * robot.body_radius_m;
  const double cell = std::sqrt(3.0) / 2 * pitch * pitch;
  const double fits = kPi * arena.nest_radius_m * arena.nest_radius_m / cell;
  if (!(fits >= 0)) return 0;
  if (fits >= static_cast<double>(std::numeric_limits<int>::max())) {
    return std::numeric_limits<int>::max();
  }
  return static_cast<int>(std::floor(fits));
}

double ArenaScaleForGroup(int group_size) {
  if (group_size <= kArenaReferenceGroupSize) return 1.0;
  return std::sqrt(static_cast<double>(group_size) / kArenaReferenceGroupSize);
}

ArenaParams ScaleArenaForGroup(const ArenaParams& arena, int group_size) {
  ArenaParams a = arena;
  const double s = ArenaScaleForGroup(group_size);
  if (s == 1.0) return a;
  a.radius_m *= s;
  a.nest_radius_m *= s;
  a.prey_min_r_m *= s;
  a.prey_max_r_m *= s;
  return a;
}

}  // namespace dolsim::foraging

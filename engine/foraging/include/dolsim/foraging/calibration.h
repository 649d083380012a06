// Calibration measurements (Sec. 4.7.1 and 5.4.1), shared by `dolsim calibrate` and the tests.
#pragma once

#include <cstdint>
#include <vector>

#include "dolsim/foraging/foraging_config.h"

namespace dolsim::foraging {

struct FindTimeStats {
  int trials = 0;
  int found = 0;               // trials that found the prey within max_s
  double median_s = 0;         // median over all trials (unfound ones count as +infinity)
  double median_ci_low_s = 0;  // distribution-free 95 % interval of the median (order statistics)
  double median_ci_high_s = 0;
  double mean_found_s = 0;     // mean over found trials
  std::vector<double> times_s; // per trial, +infinity when not found
};

// A lone robot leaves the nest (at its border, facing outward, random bearing) with one prey placed
// uniformly in the prey annulus, and searches without timeout until it grips the prey: the
// "median time needed by a single robot to find one prey when it is alone in the arena" from
// which the thesis chose the search timeouts (71.2 s s-bot, 228 s MindS-bot).
FindTimeStats MeasureLoneFindTime(const ForagingRunConfig& base, int trials, uint64_t seed,
                                  double max_s = 3600);

// ALLIANCE's min_delay (Sec. 5.4.1): "we experimentally estimated it by placing a prey just
// outside the nest and in front of the robot" - median time from leaving the nest to the deposit.
double MeasureMinDelay(const ForagingRunConfig& base, int trials, uint64_t seed);

// Bisection on robot.prey_sense_range_m in [0.3, 3] x its current value until the median lone find
// time equals target_s (within tolerance_s, or after max_iterations), on one common sample of
// prey positions and noise. Returns the range.
double CalibrateSenseRange(const ForagingRunConfig& base, double target_s, int trials,
                           uint64_t seed, double tolerance_s = 1.0, int max_iterations = 12);

}  // namespace dolsim::foraging

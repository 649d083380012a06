// Run control shared by both engines: a cancel flag polled between steps/events and a progress
// counter written with the simulated time reached.
#pragma once

#include <atomic>

namespace dolsim {

// Optional run control. cancel is polled between control cycles (foraging) or batches of events
// (SANET); progress_s is written with the simulated time reached (relaxed), for progress reports.
struct RunControl {
  const std::atomic<bool>* cancel = nullptr;
  std::atomic<double>* progress_s = nullptr;
};

}  // namespace dolsim

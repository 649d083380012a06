#include "dolsim/ode/ode_thread.h"

#include <ode/ode.h>

namespace dolsim::ode {

void CheckOdeRandomInterposed();  // ode_random.cc

void GlobalInit() {
  static const bool initialised = [] {
    CheckOdeRandomInterposed();
    dInitODE2(0);
    return true;
  }();
  (void)initialised;
}

// Debian's libode has no ODE_EXT_ou: its collision caches are global unless each thread allocates
// its own data (see docs/threading.md for the evidence that this makes parallel worlds safe).
void ThreadInit() { dAllocateODEDataForThread(dAllocateMaskAll); }
void ThreadCleanup() { dCleanupODEAllDataForThread(); }

}  // namespace dolsim::ode

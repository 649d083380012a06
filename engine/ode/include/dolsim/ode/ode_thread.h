// ODE's process and thread set-up, shared by every engine that steps an ODE world (foraging's
// arenas, the SANET's Robertino robots). Debian's libode keeps collision caches global unless each
// thread allocates its own data, and its dRand seed is interposed per thread (ode_random.cc), so:
// call GlobalInit() once per process before any run (it also checks that the interposition took
// effect), and ThreadInit() in every thread that runs simulations, ThreadCleanup() when it stops.
#pragma once

namespace dolsim::ode {

void GlobalInit();
void ThreadInit();
void ThreadCleanup();

}  // namespace dolsim::ode

// Thread-local replacement of ODE's random number generator.
//
// dWorldQuickStep randomly reorders constraints (RANDOMLY_REORDER_CONSTRAINTS in ODE's quickstep)
// using dRandInt, whose seed is one process-wide variable in Debian's libode (no ODE_EXT_ou). Two
// worlds stepping in two threads would race on it, and a run's result would depend on what ran
// before it in the same thread. libode calls these functions through its PLT, so definitions in
// the executable take precedence (ELF symbol interposition): with a thread-local seed that each
// ForagingWorld resets from its run seed, a run's physics depends on its own seed only.
// The generator is ODE's own (the same LCG and the same dRandInt mapping), so the solver behaves
// as it would with the library's version. tests/engine/foraging/determinism_test.cc checks that
// results are identical whatever ran before and whatever the number of threads.
#include <dlfcn.h>
#include <ode/ode.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>

namespace {
thread_local unsigned long g_ode_seed = 0;
}  // namespace

extern "C" {

unsigned long dRand() {
  g_ode_seed = (1664525UL * g_ode_seed + 1013904223UL) & 0xffffffffUL;
  return g_ode_seed;
}

unsigned long dRandGetSeed() { return g_ode_seed; }

void dRandSetSeed(unsigned long s) { g_ode_seed = s; }

int dRandInt(int n) {
  const uint64_t r = static_cast<uint32_t>(dRand());
  return static_cast<int>((r * static_cast<uint64_t>(static_cast<uint32_t>(n))) >> 32);
}

dReal dRandReal() { return static_cast<dReal>(dRand()) / static_cast<dReal>(0xffffffffUL); }

}  // extern "C"

namespace dolsim::ode {

// Aborts unless libode resolves dRand to the definition above (it would not if the engine were
// linked into a shared object with -Bsymbolic, or ODE linked statically with local symbols).
void CheckOdeRandomInterposed() {
  void* resolved = dlsym(RTLD_DEFAULT, "dRandInt");
  if (resolved != reinterpret_cast<void*>(&dRandInt)) {
    std::fprintf(stderr,
                 "dolsim: ODE's dRandInt is not interposed; parallel runs would not be "
                 "deterministic (see engine/ode/ode_random.cc)\n");
    std::abort();
  }
}

}  // namespace dolsim::ode

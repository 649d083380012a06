# The engine: simulation and statistics libraries. No gRPC, protobuf or SQLite anywhere here
# (tests/layering_test.cc checks it). docs/architecture.md draws the layering:
#   core/      dolsim_core (header-only): seeded random streams, run control
#   ode/       dolsim_ode: ODE's thread-local RNG interposition and per-thread set-up
#   stats/     dolsim_stats: the thesis's statistical tests, the efficiency model (Eq. 4.5) and
#              the pairing of samples by instance; Eigen and Boost only, no ODE
#   foraging/  dolsim_foraging_model (configuration, names, classes, division-of-labour measures;
#              no ODE) and dolsim_foraging (the prey-retrieval simulation, on ODE)
#   sanet/     dolsim_sanet_model (configuration, names; no ODE) and dolsim_sanet (the SANET
#              simulation and the social entropy)
# Each library's public headers are in its include/dolsim/<name>/; private sources include
# "<name>/..." relative to engine/.
foreach(dir core ode stats foraging sanet)
  add_subdirectory(${dir})
endforeach()

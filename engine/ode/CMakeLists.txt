# dolsim_ode: the thread-local replacement of ODE's dRand (ode_random.cc, ELF interposition) and
# ODE's process and per-thread set-up (ode_thread.h). Only what steps an ODE world links it.
add_library(dolsim_ode STATIC ode_random.cc ode_thread.cc)
target_include_directories(dolsim_ode PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_ode PUBLIC PkgConfig::ODE Threads::Threads ${CMAKE_DL_LIBS}
                                 PRIVATE dolsim_warnings)

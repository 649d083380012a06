# dolsim_core: header-only, no dependencies: seeded random streams (random.h) and the run control
# both engines poll (run_control.h).
add_library(dolsim_core INTERFACE)
target_include_directories(dolsim_core INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)

# dolsim_foraging_model: the prey-retrieval model without the simulation (no ODE): configuration
# and its names, default robot models, the classes of robots and the division-of-labour measures
# (Ch. 4-5). What spec validation and the analysis need.
add_library(dolsim_foraging_model STATIC
  arena_geometry.cc
  classes.cc
  division_of_labour.cc
  names.cc
  robot_models.cc
  samples.cc)
target_include_directories(dolsim_foraging_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_foraging_model PUBLIC dolsim_core dolsim_stats
                                            PRIVATE dolsim_warnings)

# dolsim_foraging: the simulation (thesis Ch. 4-5) on ODE, and the calibration.
add_library(dolsim_foraging STATIC
  calibration.cc
  foraging_run.cc
  prey_schedule.cc
  rest_policy.cc
  simulation.cc
  world.cc)
target_include_directories(dolsim_foraging PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(dolsim_foraging PUBLIC dolsim_foraging_model dolsim_ode
                                      PRIVATE dolsim_warnings)

# dolsim_sanet_model: the SANET's configuration and the names of its enums (no ODE).
add_library(dolsim_sanet_model STATIC names.cc)
target_include_directories(dolsim_sanet_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_sanet_model PUBLIC dolsim_core PRIVATE dolsim_warnings)

# dolsim_sanet: the discrete-event SANET simulation (thesis Ch. 3.3, 6), its robots on ODE, and
# the hierarchic social entropy (Eigen).
add_library(dolsim_sanet STATIC
  anthocnet.cc
  help_protocol.cc
  measurement.cc
  packet_filter.cc
  radio_mac.cc
  robot_world.cc
  sanet_run.cc
  sanet_simulation.cc
  social_entropy.cc
  task_allocation.cc)
target_include_directories(dolsim_sanet PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(dolsim_sanet PUBLIC dolsim_sanet_model dolsim_ode
                                   PRIVATE Eigen3::Eigen dolsim_warnings)

# The `dolsim` command line: local runs (sim, calibrate) now, server commands later.
add_executable(dolsim main.cc sim_command.cc calibrate_command.cc progress.cc)
target_link_libraries(dolsim PRIVATE dolsim_runner dolsim_summary dolsim_spec dolsim_storage
                                     dolsim_engine CLI11::CLI11 dolsim_warnings)

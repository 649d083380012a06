# dolsim_runner: executing runs (execute_run.h, shared by `dolsim sim` and dolsimd's workers) and
# the local runner (local_runner.h: worker threads + the calling thread as the one writer).
add_library(dolsim_runner STATIC execute_run.cc isolated_run.cc local_runner.cc)
target_include_directories(dolsim_runner PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_runner PUBLIC dolsim_tasks dolsim_spec dolsim_storage dolsim_foraging dolsim_sanet absl::statusor
                                    PRIVATE absl::strings dolsim_common dolsim_warnings Threads::Threads
                                            PkgConfig::ODE)  # the test-only fault hook (isolated_run.cc)

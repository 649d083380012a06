# dolsimd: the service binary (build/server/dolsimd/dolsimd). The REST gateway is linked when the
# dolsim_rest target exists (server/rest/); without it --http-listen is ignored with a warning.
add_executable(dolsimd main.cc memory_trim.cc executor_flags.cc)
target_link_libraries(dolsimd PRIVATE dolsim_service dolsim_workers dolsim_analysis_service gRPC::grpc++ gRPC::grpc++_reflection
                                      CLI11::CLI11 spdlog::spdlog dolsim_slurm_executor dolsim_common dolsim_warnings)
if(TARGET dolsim_rest)
  target_link_libraries(dolsimd PRIVATE dolsim_rest)
endif()

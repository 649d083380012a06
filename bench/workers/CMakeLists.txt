# worker_bench: the coordinator's capacity with simulated remote workers (issue 12, item 5;
# bench/workers/run.sh starts dolsimd --workers 0 and prints the figures).
if(TARGET dolsim_worker_wire)
  add_executable(worker_bench worker_bench.cc)
  target_link_libraries(worker_bench PRIVATE dolsim_worker_wire dolsim_grpc_proto gRPC::grpc++
                                             dolsim_warnings)
endif()

# service_bench: dolsimd's figures measured over gRPC on loopback (bench/service/run.sh starts the
# servers and prints every figure). Built when the gRPC stubs exist.
if(TARGET dolsim_grpc_proto)
  add_executable(service_bench service_bench.cc)
  target_link_libraries(service_bench PRIVATE dolsim_grpc_proto gRPC::grpc++ dolsim_warnings)
endif()

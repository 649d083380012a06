# Remote workers (issue 12; docs/workers.md).
# dolsim_worker_wire  a run's output <-> WorkerService.Complete chunks, a leased run -> its row
#                     (the worker side links this: clients/cli's `dolsim worker`)
# dolsim_workers      the WorkerService gRPC implementation over JobManager's lease API, and
#                     its authentication (dolsimd links this)
add_library(dolsim_worker_wire STATIC wire.cc)
target_include_directories(dolsim_worker_wire PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_worker_wire PUBLIC dolsim_grpc_proto dolsim_runner dolsim_storage
                                                absl::status absl::statusor
                                         PRIVATE absl::strings dolsim_common dolsim_warnings)

add_library(dolsim_workers STATIC worker_service.cc)
target_include_directories(dolsim_workers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_workers PUBLIC dolsim_worker_wire dolsim_service dolsim_auth
                                            dolsim_grpc_proto gRPC::grpc++
                                     PRIVATE spdlog::spdlog absl::strings dolsim_warnings)

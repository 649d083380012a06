# The Task seam (issue 11 item 1; docs/architecture.md): the interface and its one table
# (registry.cc), and each kind in its folder. It runs the simulations, so it links them; it builds
# the service's Run and RunResult messages (service.proto), so it links dolsim_grpc_proto.
add_library(dolsim_tasks STATIC
  registry.cc
  task_util.cc
  foraging/foraging_task.cc
  sanet/sanet_task.cc)
target_include_directories(dolsim_tasks PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                        PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dolsim_tasks
  PUBLIC dolsim_grpc_proto dolsim_spec dolsim_storage dolsim_foraging dolsim_sanet absl::status
         absl::statusor
  PRIVATE absl::strings dolsim_common dolsim_warnings)

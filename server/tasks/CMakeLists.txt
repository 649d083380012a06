# The model part of the Task seam (dolsim/tasks/model.h): each kind's validation and expansion in
# its folder (dolsim_task_<kind>_model), and their one table (dolsim_task_models, models.cc).
# They link server/spec's core and the engine's *_model libraries only: no ODE, storage or gRPC,
# so dolsim_spec and the CLI's validation stay free of the simulations.
add_library(dolsim_task_foraging_model STATIC foraging/foraging_model.cc)
add_library(dolsim_task_sanet_model STATIC sanet/sanet_model.cc)
add_library(dolsim_task_models STATIC models.cc)
target_link_libraries(dolsim_task_foraging_model PUBLIC dolsim_spec_core dolsim_foraging_model)
target_link_libraries(dolsim_task_sanet_model PUBLIC dolsim_spec_core dolsim_sanet_model)
target_link_libraries(dolsim_task_models
  PUBLIC dolsim_spec_core dolsim_task_foraging_model dolsim_task_sanet_model)
foreach(t dolsim_task_foraging_model dolsim_task_sanet_model dolsim_task_models)
  target_include_directories(${t} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${t} PRIVATE absl::strings dolsim_warnings)
endforeach()

# The fuzz build (DOLSIM_FUZZ) has no storage or service: only the models above.
if(DOLSIM_FUZZ)
  return()
endif()

# The Task seam (issue 11 item 1; docs/architecture.md): the interface and its one table
# (registry.cc), and each kind in its folder. It runs the simulations, so it links them; it builds
# the service's Run and RunResult messages (service.proto), so it links dolsim_grpc_proto.
add_library(dolsim_tasks STATIC
  registry.cc
  task_util.cc
  foraging/foraging_summary.cc
  foraging/foraging_task.cc
  sanet/sanet_summary.cc
  sanet/sanet_task.cc)
target_include_directories(dolsim_tasks PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                        PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dolsim_tasks
  PUBLIC dolsim_grpc_proto dolsim_spec dolsim_storage dolsim_foraging dolsim_sanet absl::status
         absl::statusor
  PRIVATE absl::strings dolsim_common dolsim_warnings)

# dolsim_service: dolsimd's job manager (durable queue in SQLite, one writer thread, worker
# threads), the plain functions behind every RPC, and the gRPC service classes over them.
# Public headers: include/dolsim/service/; service_util.h is private.
add_library(dolsim_service STATIC
  auth.cc
  experiments.cc
  grpc_services.cc
  watch_streams.cc
  job_manager.cc
  logging.cc
  page_token.cc
  request_parse_errors.cc
  service_util.cc
  entropy_samples.cc
  work_eta.cc
  traces.cc)
target_include_directories(dolsim_service PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                          PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(dolsim_service
  PUBLIC dolsim_grpc_proto dolsim_auth dolsim_storage dolsim_tasks dolsim_runner dolsim_spec dolsim_common absl::status absl::statusor
  PRIVATE dolsim_summary dolsim_foraging dolsim_sanet dolsim_ode spdlog::spdlog absl::strings
          dolsim_warnings Threads::Threads)

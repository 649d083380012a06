# dolsim_analysis: the calls of AnalysisService (proto/dolsim/v1/analysis_service.proto) as plain
# functions over the experiment store: the efficiency model, the statistical comparisons and the
# division-of-labour measures, computed by engine/stats/ and dolsim_foraging_model on the
# SUCCEEDED runs read through a storage::ReaderPool. No gRPC server and no ODE (tests/layering).
# Public headers: include/dolsim/analysis_service/ (analysis.h).
add_library(dolsim_analysis STATIC
  analysis.cc
  experiment_data.cc)
target_include_directories(dolsim_analysis PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                           PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(dolsim_analysis
  PUBLIC dolsim_proto dolsim_grpc_proto dolsim_storage absl::status absl::statusor
  PRIVATE dolsim_spec dolsim_stats dolsim_foraging_model dolsim_common absl::strings
          absl::str_format dolsim_warnings)

# dolsim_analysis_service: the gRPC class over them (analysis_grpc.h), authenticated and logged
# like dolsimd's other services.
add_library(dolsim_analysis_service STATIC analysis_grpc.cc)
target_include_directories(dolsim_analysis_service PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_analysis_service
  PUBLIC dolsim_analysis dolsim_grpc_proto dolsim_service
  PRIVATE dolsim_warnings)

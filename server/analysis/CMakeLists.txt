# dolsim_analysis_service: AnalysisService (proto/dolsim/v1/analysis_service.proto) over the
# experiment store: the efficiency model, the statistical comparisons and the division-of-labour
# measures, computed by engine/stats/ and engine/foraging/ (dolsim_foraging_model) on the SUCCEEDED runs read through the ReaderPool.
# Public headers: include/dolsim/analysis_service/.
add_library(dolsim_analysis_service STATIC
  analysis.cc
  analysis_grpc.cc
  experiment_data.cc)
target_include_directories(dolsim_analysis_service PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                                   PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(dolsim_analysis_service
  PUBLIC dolsim_grpc_proto dolsim_service dolsim_storage absl::status absl::statusor
  PRIVATE dolsim_spec dolsim_stats dolsim_foraging_model spdlog::spdlog absl::strings absl::str_format dolsim_warnings)

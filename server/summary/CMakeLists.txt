add_library(dolsim_summary STATIC experiment_summary.cc)
target_include_directories(dolsim_summary PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_summary PUBLIC dolsim_proto dolsim_storage absl::statusor
                                     PRIVATE dolsim_spec dolsim_foraging_model dolsim_common absl::strings
                                             dolsim_warnings)

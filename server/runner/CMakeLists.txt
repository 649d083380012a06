add_library(dolsim_runner STATIC local_runner.cc)
target_include_directories(dolsim_runner PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_runner PUBLIC dolsim_spec dolsim_storage absl::statusor
                                    PRIVATE dolsim_engine dolsim_warnings Threads::Threads)

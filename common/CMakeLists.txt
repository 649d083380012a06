# dolsim_common: the small support every layer above engine/ shares: status macros
# (status_macros.h), std::string_view <-> Abseil and case-insensitive comparison (strings.h),
# number formatting (format.h) and JSON string literals (json.h). Abseil only: no gRPC, protobuf,
# SQLite or engine (tests/layering checks it). Public headers: include/dolsim/common/.
add_library(dolsim_common STATIC format.cc json.cc strings.cc)
target_include_directories(dolsim_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_common PUBLIC absl::status absl::statusor absl::strings
                                    PRIVATE dolsim_warnings)
target_compile_features(dolsim_common PUBLIC cxx_std_20)

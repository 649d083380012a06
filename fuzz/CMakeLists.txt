# The libFuzzer targets (fuzz/README.md). Built only with DOLSIM_FUZZ=ON (clang, sanitize.cmake);
# scripts/fuzz.sh builds and runs them. The REST binder and the page tokens are compiled from
# their sources here, so that the fuzz build needs neither cpp-httplib nor the service.
add_library(dolsim_fuzz_rest STATIC
  ${PROJECT_SOURCE_DIR}/server/rest/http_status.cc
  ${PROJECT_SOURCE_DIR}/server/rest/path_template.cc
  ${PROJECT_SOURCE_DIR}/server/rest/request_binder.cc
  ${PROJECT_SOURCE_DIR}/server/rest/route_table.cc)
target_include_directories(dolsim_fuzz_rest PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dolsim_fuzz_rest PUBLIC dolsim_grpc_proto dolsim_spec dolsim_common gRPC::grpc++
                                              absl::status absl::statusor absl::strings)

add_library(dolsim_fuzz_page_token STATIC ${PROJECT_SOURCE_DIR}/server/service/page_token.cc)
target_include_directories(dolsim_fuzz_page_token PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dolsim_fuzz_page_token PUBLIC absl::status absl::statusor absl::strings)

# dolsim_fuzzer(NAME SOURCE LIBS...): the executable fuzz_NAME.
function(dolsim_fuzzer name source)
  add_executable(fuzz_${name} ${source})
  target_link_libraries(fuzz_${name} PRIVATE ${ARGN} dolsim_warnings)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endfunction()

dolsim_fuzzer(spec spec_fuzzer.cc dolsim_spec)
dolsim_fuzzer(rest rest_fuzzer.cc dolsim_fuzz_rest)
dolsim_fuzzer(page_token page_token_fuzzer.cc dolsim_fuzz_page_token)
dolsim_fuzzer(engine engine_fuzzer.cc dolsim_spec dolsim_foraging dolsim_sanet)
add_custom_target(fuzzers DEPENDS fuzz_spec fuzz_rest fuzz_page_token fuzz_engine)

# The only sources that include RapidJSON: sanitizer-ignorelist.txt says why. Every one of them
# needs it: RapidJSON's templates are inline, and the linker keeps one instantiation of each, so
# one instrumented file (factors.cc was, when it started to include RapidJSON) brings the report
# back into the others' parses.
set_source_files_properties(${PROJECT_SOURCE_DIR}/server/spec/strict_json.cc
                            ${PROJECT_SOURCE_DIR}/server/spec/factors.cc
  DIRECTORY ${PROJECT_SOURCE_DIR}/server/spec
  PROPERTIES COMPILE_OPTIONS "-fsanitize-ignorelist=${CMAKE_CURRENT_SOURCE_DIR}/sanitizer-ignorelist.txt")

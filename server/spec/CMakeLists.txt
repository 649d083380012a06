# dolsim_spec: the experiment spec's JSON loading, validation, expansion into runs, and the one
# adapter from protobuf to engine config structs. No gRPC, no SQLite.
add_library(dolsim_spec STATIC
  cost.cc
  factors.cc
  foraging_adapter.cc
  params.cc
  params_doc.cc
  run_plan.cc
  sanet_adapter.cc
  spec_json.cc
  strict_json.cc
  validate.cc)
target_include_directories(dolsim_spec PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                       PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dolsim_spec
  PUBLIC dolsim_proto dolsim_core dolsim_foraging_model dolsim_sanet_model absl::status absl::statusor
  PRIVATE absl::strings dolsim_warnings)

# docs/parameters.md, generated from the (dolsim.v1.param) options: `cmake --build build --target
# parameters_md` rewrites it in the source tree; ParamsTest.ReferenceIsCurrent checks it.
add_executable(dolsim-params-doc params_doc_main.cc)
target_link_libraries(dolsim-params-doc PRIVATE dolsim_spec dolsim_warnings)
add_custom_target(parameters_md
  COMMAND dolsim-params-doc ${PROJECT_SOURCE_DIR}/docs/parameters.md
  COMMENT "Writing docs/parameters.md"
  VERBATIM)

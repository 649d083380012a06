# dolsim_spec_core: the experiment spec's JSON loading, the declared parameters, the factors, the
# run plans' types, the checks every kind's validation uses (checks.h), the cost estimate, and the
# one adapter from protobuf to engine config structs. No gRPC, no SQLite, no ODE.
add_library(dolsim_spec_core STATIC
  checks.cc
  cost.cc
  factors.cc
  foraging_adapter.cc
  params.cc
  params_doc.cc
  plan.cc
  sanet_adapter.cc
  spec_json.cc
  strict_json.cc)
target_include_directories(dolsim_spec_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                            PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dolsim_spec_core
  PUBLIC dolsim_proto dolsim_core dolsim_foraging_model dolsim_sanet_model absl::status absl::statusor
  PRIVATE absl::strings dolsim_warnings)

# dolsim_spec: the whole-spec calls (ValidateSpec, ExpandRuns, RunDurationS) around each kind's
# validation and expansion, which are the kind's (server/tasks/<kind>/<kind>_model.cc, reached
# through dolsim_task_models). Still no ODE: the kinds' models link only the engine's *_model
# libraries.
add_library(dolsim_spec STATIC
  run_plan.cc
  validate.cc)
target_link_libraries(dolsim_spec
  PUBLIC dolsim_spec_core dolsim_task_models
  PRIVATE absl::strings dolsim_warnings)

# docs/parameters.md, generated from the (dolsim.v1.param) options: `cmake --build build --target
# parameters_md` rewrites it in the source tree; ParamsTest.ReferenceIsCurrent checks it.
add_executable(dolsim-params-doc params_doc_main.cc)
target_link_libraries(dolsim-params-doc PRIVATE dolsim_spec_core dolsim_warnings)
add_custom_target(parameters_md
  COMMAND dolsim-params-doc ${PROJECT_SOURCE_DIR}/docs/parameters.md
  COMMENT "Writing docs/parameters.md"
  VERBATIM)

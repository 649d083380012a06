include(GoogleTest)

# dolsim_add_gtest(NAME SOURCES... LIBS libs... [LABELS labels...])
function(dolsim_add_gtest name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main GTest::gmock dolsim_warnings)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
                       PROPERTIES LABELS "${ARG_LABELS}"
                                  ENVIRONMENT "DOLSIM_CLI=${PROJECT_BINARY_DIR}/clients/cli/dolsim;DOLSIM_DOLSIMD=${PROJECT_BINARY_DIR}/server/dolsimd/dolsimd;DOLSIM_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()

file(GLOB ENGINE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/engine/*/*_test.cc)
if(ENGINE_TEST_SOURCES)
  dolsim_add_gtest(engine_tests SOURCES ${ENGINE_TEST_SOURCES} LIBS dolsim_foraging dolsim_sanet dolsim_stats
                   LABELS unit)
  target_include_directories(engine_tests PRIVATE ${PROJECT_SOURCE_DIR}/engine)
endif()

file(GLOB STORAGE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/storage/*_test.cc)
if(STORAGE_TEST_SOURCES)
  dolsim_add_gtest(storage_tests SOURCES ${STORAGE_TEST_SOURCES} LIBS dolsim_storage LABELS unit)
endif()

file(GLOB SERVER_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/server/*_test.cc)
if(SERVER_TEST_SOURCES)
  dolsim_add_gtest(spec_tests SOURCES ${SERVER_TEST_SOURCES} LIBS dolsim_spec dolsim_foraging dolsim_sanet LABELS unit)
  # spec_example_hashes_test.cc reads examples/ and tests/data/ (and may rewrite the latter).
  target_compile_definitions(spec_tests PRIVATE DOLSIM_SOURCE_DIR_PATH="${PROJECT_SOURCE_DIR}")
endif()

file(GLOB CLIENT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/clients/*_test.cc)
if(CLIENT_TEST_SOURCES)
  dolsim_add_gtest(cli_tests SOURCES ${CLIENT_TEST_SOURCES} LIBS SQLite::SQLite3 LABELS cli)
  add_dependencies(cli_tests dolsim)
endif()

# Statistical validation against the thesis: long, labelled, still run by CI.
file(GLOB VALIDATION_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/validation/*_test.cc)
if(VALIDATION_TEST_SOURCES)
  dolsim_add_gtest(validation_tests SOURCES ${VALIDATION_TEST_SOURCES}
                   LIBS dolsim_foraging dolsim_sanet dolsim_stats Boost::headers LABELS validation)
endif()

# The service (issue 3): job manager and gRPC services; the REST gateway.
file(GLOB SERVICE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/service/*_test.cc)
if(SERVICE_TEST_SOURCES AND TARGET dolsim_service)
  dolsim_add_gtest(service_tests SOURCES ${SERVICE_TEST_SOURCES}
                                        ${PROJECT_SOURCE_DIR}/server/dolsimd/memory_trim.cc
                   LIBS dolsim_service dolsim_runner dolsim_summary dolsim_analysis dolsim_storage
                        SQLite::SQLite3
                   LABELS service)
endif()
file(GLOB REST_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/rest/*_test.cc)
if(REST_TEST_SOURCES AND TARGET dolsim_rest)
  dolsim_add_gtest(rest_tests SOURCES ${REST_TEST_SOURCES} LIBS dolsim_rest dolsim_grpc_proto
                   LABELS service)
endif()

# Service-level tests: start the real dolsimd on loopback ports with a temporary database.
file(GLOB E2E_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/e2e/*_test.cc)
if(E2E_TEST_SOURCES AND TARGET dolsimd)
  dolsim_add_gtest(e2e_tests SOURCES ${E2E_TEST_SOURCES}
                   LIBS dolsim_grpc_proto gRPC::grpc++ gRPC::grpc++_reflection SQLite::SQLite3
                        OpenSSL::SSL PkgConfig::LIBARCHIVE
                   LABELS e2e)
  add_dependencies(e2e_tests dolsimd dolsim)
  # gtest_discover_tests passes only the first ENVIRONMENT entry: compile the paths in as well.
  target_compile_definitions(e2e_tests PRIVATE DOLSIM_DOLSIMD_PATH="$<TARGET_FILE:dolsimd>"
                                               DOLSIM_CLI_PATH="$<TARGET_FILE:dolsim>"
                                               DOLSIM_SOURCE_DIR_PATH="${PROJECT_SOURCE_DIR}")
endif()

# `dolsim reproduce`: its fidelity rows on synthetic inputs and its embedded specs (cheap).
file(GLOB REPRODUCE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/clients/reproduce/*_test.cc)
if(REPRODUCE_TEST_SOURCES)
  dolsim_add_gtest(reproduce_tests SOURCES ${REPRODUCE_TEST_SOURCES} LIBS dolsim_reproduce
                   LABELS unit)
  target_compile_definitions(reproduce_tests PRIVATE DOLSIM_SOURCE_DIR_PATH="${PROJECT_SOURCE_DIR}")
endif()

# `dolsim reproduce --scale 0.1` end to end (label validation, 3-4 min on two free cores): its own
# binary (the other validation tests link only the engine) and one ctest test with its own
# timeout, above scripts/test.sh's 1500 s default, for a loaded machine.
file(GLOB REPRODUCE_VALIDATION_SOURCES CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/validation/reproduce/*_test.cc)
if(REPRODUCE_VALIDATION_SOURCES AND TARGET dolsimd)
  add_executable(reproduce_validation_tests ${REPRODUCE_VALIDATION_SOURCES})
  target_link_libraries(reproduce_validation_tests PRIVATE dolsim_grpc_proto gRPC::grpc++
                        SQLite::SQLite3 GTest::gtest_main dolsim_warnings)
  target_include_directories(reproduce_validation_tests PRIVATE ${PROJECT_SOURCE_DIR})
  add_dependencies(reproduce_validation_tests dolsimd dolsim)
  target_compile_definitions(reproduce_validation_tests PRIVATE
                             DOLSIM_DOLSIMD_PATH="$<TARGET_FILE:dolsimd>"
                             DOLSIM_CLI_PATH="$<TARGET_FILE:dolsim>")
  add_test(NAME ReproduceValidation.ScaleOneTenth COMMAND reproduce_validation_tests)
  set_tests_properties(ReproduceValidation.ScaleOneTenth PROPERTIES LABELS validation TIMEOUT 3000)
endif()

# The dashboard in a real browser (issue 13): Debian's chromium, chromium-driver and
# python3-selenium (scripts/install-deps.sh) drive the page dolsimd serves. Labels e2e and browser
# (`ctest -L browser`); about a minute. Screenshots in BUILD/test-artefacts/dashboard/.
if(TARGET dolsimd AND DOLSIM_PYTHON)
  add_test(NAME dashboard_browser COMMAND ${DOLSIM_PYTHON} -m unittest -v test_dashboard
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/browser)
  set_tests_properties(dashboard_browser PROPERTIES LABELS "e2e;browser" TIMEOUT 300
    ENVIRONMENT "PYTHONPATH=${CMAKE_CURRENT_SOURCE_DIR}/python;DOLSIM_DOLSIMD=$<TARGET_FILE:dolsimd>;DOLSIM_ARTEFACTS=${CMAKE_BINARY_DIR}/test-artefacts/dashboard;PYTHONPYCACHEPREFIX=${CMAKE_BINARY_DIR}/python-pycache")
endif()

# The Slurm executor (issue 12; docs/cluster.md), label slurm: slurm_executor_test.cc against fake
# sbatch/squeue/scancel; slurm_service_test.cc on a real single-node Slurm that it starts with
# scripts/slurm-local.sh (and stops), with dolsimd --executor slurm and `dolsim worker` tasks.
file(GLOB SLURM_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/slurm/*_test.cc)
if(SLURM_TEST_SOURCES AND TARGET dolsim_slurm_executor AND TARGET dolsimd)
  dolsim_add_gtest(slurm_tests SOURCES ${SLURM_TEST_SOURCES}
                   LIBS dolsim_slurm_executor dolsim_grpc_proto gRPC::grpc++ SQLite::SQLite3
                   LABELS slurm)
  add_dependencies(slurm_tests dolsimd dolsim)
  target_compile_definitions(slurm_tests PRIVATE DOLSIM_DOLSIMD_PATH="$<TARGET_FILE:dolsimd>"
                                                 DOLSIM_CLI_PATH="$<TARGET_FILE:dolsim>"
                                                 DOLSIM_SOURCE_DIR_PATH="${PROJECT_SOURCE_DIR}")
endif()

# Remote workers (issue 12): dolsimd's WorkerService with the real `dolsim worker`.
file(GLOB WORKER_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/workers/*_test.cc)
if(WORKER_TEST_SOURCES AND TARGET dolsimd)
  dolsim_add_gtest(worker_tests SOURCES ${WORKER_TEST_SOURCES}
                   LIBS dolsim_worker_wire dolsim_grpc_proto gRPC::grpc++ SQLite::SQLite3
                   LABELS service)
  add_dependencies(worker_tests dolsimd dolsim)
  target_compile_definitions(worker_tests PRIVATE DOLSIM_DOLSIMD_PATH="$<TARGET_FILE:dolsimd>"
                                                  DOLSIM_CLI_PATH="$<TARGET_FILE:dolsim>")
endif()

# The layering of docs/architecture.md: includes per directory and the link graph (label unit).
include(${CMAKE_CURRENT_SOURCE_DIR}/layering/link_closure.cmake)
dolsim_write_link_closures(${CMAKE_CURRENT_BINARY_DIR}/link_closures.txt
  dolsim_core dolsim_ode dolsim_stats dolsim_foraging_model dolsim_foraging dolsim_sanet_model
  dolsim_sanet dolsim_common dolsim_storage dolsim_spec_core dolsim_spec dolsim_task_models
  dolsim_task_foraging_model dolsim_task_sanet_model dolsim_summary dolsim_analysis)
dolsim_add_gtest(layering_tests SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/layering/layering_test.cc
                 LABELS unit)
target_compile_definitions(layering_tests PRIVATE DOLSIM_SOURCE_DIR_PATH="${PROJECT_SOURCE_DIR}"
  DOLSIM_LINK_CLOSURES_PATH="${CMAKE_CURRENT_BINARY_DIR}/link_closures.txt")

# common/ (dolsim_common).
dolsim_add_gtest(common_tests SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/common/common_lib_test.cc
                 LIBS dolsim_common LABELS unit)

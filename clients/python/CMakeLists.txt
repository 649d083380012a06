# The Python client (package `dolsim`, issue 5), assembled in ${CMAKE_BINARY_DIR}/python:
#
#   python/dolsim/*.py          symlinks to the hand-written sources here (edits need no rebuild)
#   python/dolsim/v1/*_pb2.py   messages and gRPC stubs generated from proto/ (imports read
#   python/dolsim/v1/*_pb2_grpc.py   `dolsim.v1.spec_pb2`, i.e. a subpackage of `dolsim`)
#   python/google/api/*_pb2.py  the HTTP annotations; `google` stays a namespace package, so it
#                               merges with Debian's google.protobuf
#
# Use: PYTHONPATH=build/python python3 -m dolsim.report ID --server ADDR --out DIR
#  or: build/python/bin/dolsim-report ID --server ADDR --out DIR (runs DOLSIM_PYTHON)
# Nothing generated is committed. Needs Debian's python3-grpcio, python3-protobuf, python3-pandas
# and python3-matplotlib (scripts/install-deps.sh) and grpc_python_plugin (protobuf-compiler-grpc).

# An interpreter that has Debian's grpcio: /usr/bin/python3 first, since a pyenv or venv python3
# earlier on PATH usually lacks the dist-packages. Override with -DDOLSIM_PYTHON=...
if(NOT DOLSIM_PYTHON)
  find_program(_dolsim_path_python3 python3)
  foreach(candidate /usr/bin/python3 ${_dolsim_path_python3})
    if(EXISTS ${candidate})
      execute_process(COMMAND ${candidate} -c "import grpc, google.protobuf"
                      RESULT_VARIABLE rc OUTPUT_QUIET ERROR_QUIET)
      if(rc EQUAL 0)
        set(DOLSIM_PYTHON ${candidate} CACHE FILEPATH "python3 with grpcio, protobuf, pandas, matplotlib")
        break()
      endif()
    endif()
  endforeach()
endif()
find_program(DOLSIM_GRPC_PYTHON_PLUGIN grpc_python_plugin)
if(NOT DOLSIM_PYTHON OR NOT DOLSIM_GRPC_PYTHON_PLUGIN)
  message(WARNING "Python client skipped: needs python3 with grpcio/protobuf (${DOLSIM_PYTHON}) "
                  "and grpc_python_plugin (${DOLSIM_GRPC_PYTHON_PLUGIN}); run scripts/install-deps.sh")
  return()
endif()

set(DOLSIM_PYTHON_DIR ${CMAKE_BINARY_DIR}/python)
set(proto_root ${PROJECT_SOURCE_DIR}/proto)

# The same .proto files as proto/CMakeLists.txt, relative to its root (their import paths).
file(GLOB proto_files CONFIGURE_DEPENDS RELATIVE ${proto_root}
     ${proto_root}/dolsim/v1/*.proto ${proto_root}/google/api/*.proto)
set(generated)
foreach(proto IN LISTS proto_files)
  string(REGEX REPLACE "\\.proto$" "" stem ${proto})
  list(APPEND generated ${DOLSIM_PYTHON_DIR}/${stem}_pb2.py ${DOLSIM_PYTHON_DIR}/${stem}_pb2_grpc.py)
endforeach()
list(TRANSFORM proto_files PREPEND ${proto_root}/ OUTPUT_VARIABLE proto_paths)

add_custom_command(
  OUTPUT ${generated} ${DOLSIM_PYTHON_DIR}/dolsim/v1/__init__.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${DOLSIM_PYTHON_DIR}/dolsim/v1
  COMMAND protobuf::protoc -I ${proto_root} --python_out=${DOLSIM_PYTHON_DIR}
          --grpc_python_out=${DOLSIM_PYTHON_DIR}
          --plugin=protoc-gen-grpc_python=${DOLSIM_GRPC_PYTHON_PLUGIN} ${proto_files}
  COMMAND ${CMAKE_COMMAND} -E touch ${DOLSIM_PYTHON_DIR}/dolsim/v1/__init__.py
  DEPENDS ${proto_paths}
  WORKING_DIRECTORY ${proto_root}
  COMMENT "Generating the Python stubs of dolsim.v1 in ${DOLSIM_PYTHON_DIR}"
  VERBATIM)

# The hand-written modules, linked one by one so that the generated dolsim/v1 stays out of the
# source tree.
file(GLOB package_sources CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
     ${CMAKE_CURRENT_SOURCE_DIR}/dolsim/*.py)
set(links)
foreach(src IN LISTS package_sources)
  add_custom_command(
    OUTPUT ${DOLSIM_PYTHON_DIR}/${src}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${DOLSIM_PYTHON_DIR}/dolsim
    COMMAND ${CMAKE_COMMAND} -E create_symlink ${CMAKE_CURRENT_SOURCE_DIR}/${src}
            ${DOLSIM_PYTHON_DIR}/${src}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${src}
    VERBATIM)
  list(APPEND links ${DOLSIM_PYTHON_DIR}/${src})
endforeach()

# The export's column lists, generated from the server's (server/export/export_columns_py.cc).
if(TARGET dolsim_export_columns)
  add_custom_command(
    OUTPUT ${DOLSIM_PYTHON_DIR}/dolsim/export_columns.py
    COMMAND ${CMAKE_COMMAND} -E make_directory ${DOLSIM_PYTHON_DIR}/dolsim
    COMMAND dolsim_export_columns ${DOLSIM_PYTHON_DIR}/dolsim/export_columns.py
    DEPENDS dolsim_export_columns
    COMMENT "Generating dolsim/export_columns.py from the server's export columns"
    VERBATIM)
  list(APPEND generated ${DOLSIM_PYTHON_DIR}/dolsim/export_columns.py)
endif()

add_custom_target(dolsim_python ALL DEPENDS ${generated} ${links})

# BUILD/python/bin/dolsim-report ID --server ADDR --out DIR: the report with the interpreter found
# above, whatever `python3` is first on PATH.
file(GENERATE OUTPUT ${DOLSIM_PYTHON_DIR}/bin/dolsim-report
     CONTENT "#!/bin/sh\nPYTHONPATH=\"${DOLSIM_PYTHON_DIR}\${PYTHONPATH:+:\$PYTHONPATH}\" exec \"${DOLSIM_PYTHON}\" -m dolsim.report \"\$@\"\n"
     FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ
                      WORLD_EXECUTE)

# Tests (tests/python/).
if(DOLSIM_BUILD_TESTS)
  set(test_dir ${PROJECT_SOURCE_DIR}/tests/python)
  # Bytecode caches go to the build tree, not to tests/python/__pycache__.
  set(test_env "PYTHONPATH=${DOLSIM_PYTHON_DIR}" "MPLBACKEND=Agg"
               "PYTHONPYCACHEPREFIX=${CMAKE_BINARY_DIR}/python-pycache"
               "DOLSIM_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  if(TARGET dolsimd)
    list(APPEND test_env "DOLSIM_DOLSIMD=$<TARGET_FILE:dolsimd>")
  else()
    list(APPEND test_env "DOLSIM_DOLSIMD=${CMAKE_BINARY_DIR}/server/dolsimd/dolsimd")
  endif()
  # Unit tests: a fake stub, no server (paging, data shaping, every figure, the report). About
  # 30 s of CPU; 240 s, since at load 9 with the e2e test beside it the wall time reached 119 s.
  add_test(NAME python_client_unit
           COMMAND ${DOLSIM_PYTHON} -m unittest -v test_client test_figures test_report
                   test_sweeps
           WORKING_DIRECTORY ${test_dir})
  set_tests_properties(python_client_unit PROPERTIES LABELS python TIMEOUT 240
                                                     ENVIRONMENT "${test_env}")
  # End to end: starts the real dolsimd on loopback ports with a temporary database.
  add_test(NAME python_client_e2e COMMAND ${DOLSIM_PYTHON} -m unittest -v test_e2e
           WORKING_DIRECTORY ${test_dir})
  set_tests_properties(python_client_e2e PROPERTIES LABELS python TIMEOUT 180
                                                    ENVIRONMENT "${test_env}")
  # Tokens and TLS against the real dolsimd (no workers; a few seconds).
  add_test(NAME python_client_auth COMMAND ${DOLSIM_PYTHON} -m unittest -v test_auth
           WORKING_DIRECTORY ${test_dir})
  set_tests_properties(python_client_auth PROPERTIES LABELS python TIMEOUT 120
                                                     ENVIRONMENT "${test_env}")
endif()

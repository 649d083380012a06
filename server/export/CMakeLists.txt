# dolsim_export: an experiment's files (run metrics, traces as CSV, the spec, a README of every
# column), read over gRPC, for `dolsim export` (a directory) and REST
# `GET /v1/experiments/{id}:export` (a zip or tar, written by libarchive: Debian's libarchive-dev).
# GLOBAL: the e2e tests read the archives with it.
pkg_check_modules(LIBARCHIVE REQUIRED IMPORTED_TARGET GLOBAL libarchive)
add_library(dolsim_export STATIC run_metrics.cc experiment_export.cc archive_writer.cc)
target_include_directories(dolsim_export PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dolsim_export
  PUBLIC dolsim_grpc_proto gRPC::grpc++
  PRIVATE dolsim_summary PkgConfig::LIBARCHIVE dolsim_warnings)

# The column lists above as a Python module for the Python client (clients/python/CMakeLists.txt
# runs it at build time).
add_executable(dolsim_export_columns export_columns_py.cc)
target_link_libraries(dolsim_export_columns PRIVATE dolsim_export dolsim_warnings)

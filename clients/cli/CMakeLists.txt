# The `dolsim` command line: local runs (sim, calibrate) and the clients of dolsimd (submit,
# watch, status, list, cancel, summary, runs, trace) over gRPC.
# The specs `dolsim reproduce` runs: the files of examples/, embedded as raw strings (edits to them
# re-run the configure step). A test checks the copies equal the files.
set(DOLSIM_REPRODUCE_SPECS
    # name            chapter
    ch4-efficiency    ch4
    ch5-comparison    ch5
    ch4-heterogeneous ch4
    ch5-dynamic       ch5
    ch4-dynamic       ch4
    ch6-sanet         ch6
    ch4-static        ch4
    ch4-mindsbots     ch4)
set(_reproduce_inc "")
list(LENGTH DOLSIM_REPRODUCE_SPECS _n)
math(EXPR _last "${_n} - 1")
foreach(i RANGE 0 ${_last} 2)
  math(EXPR j "${i} + 1")
  list(GET DOLSIM_REPRODUCE_SPECS ${i} _name)
  list(GET DOLSIM_REPRODUCE_SPECS ${j} _chapter)
  set(_file ${PROJECT_SOURCE_DIR}/examples/${_name}.json)
  file(READ ${_file} _text)
  string(APPEND _reproduce_inc "    {\"${_name}\", \"${_chapter}\", R\"dolsim_spec(${_text})dolsim_spec\"},\n")
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_file})
endforeach()
file(CONFIGURE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/generated/reproduce_specs.inc
     CONTENT "${_reproduce_inc}" @ONLY)

# `dolsim reproduce`'s embedded specs and its fidelity sheet (the rows), a library so that the rows
# can be unit-tested on synthetic inputs.
add_library(dolsim_reproduce STATIC fidelity.cc reproduce_specs.cc thesis_comparisons.cc)
target_include_directories(dolsim_reproduce PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}
                                           PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(dolsim_reproduce PUBLIC dolsim_spec dolsim_stats dolsim_grpc_proto
                                              absl::str_format
                                       PRIVATE Boost::headers dolsim_warnings)

add_executable(dolsim
  main.cc
  # the thesis's experiments and the fidelity sheet
  reproduce_command.cc
  # local runs
  sim_command.cc
  calibrate_command.cc
  admin_command.cc
  # dolsimd clients
  submit_command.cc
  watch_command.cc
  status_command.cc
  list_command.cc
  cancel_command.cc
  summary_command.cc
  runs_command.cc
  trace_command.cc
  export_command.cc
  # a remote worker of dolsimd (issue 12)
  worker_command.cc
  # analysis (AnalysisService)
  fit_command.cc
  compare_command.cc
  report_command.cc
  analysis_format.cc
  # shared
  experiment_format.cc
  progress.cc
  read_file.cc
  rpc.cc
  summary_table.cc
  watch.cc)
target_link_libraries(dolsim PRIVATE dolsim_worker_wire dolsim_auth dolsim_export dolsim_reproduce dolsim_runner dolsim_summary dolsim_spec dolsim_storage
                                     dolsim_foraging dolsim_sanet dolsim_grpc_proto gRPC::grpc++
                                     dolsim_common absl::str_format CLI11::CLI11 dolsim_warnings)

# spec/     spec loading, validation, expansion into runs, adapter to engine config structs
# summary/  per-cell experiment summaries computed from storage (shared by CLI and service)
# runner/   runs an experiment's runs on worker threads into storage
foreach(dir spec summary runner)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

# Spec loading, validation, expansion into runs, and the adapter to engine config structs.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/spec/CMakeLists.txt)
  add_subdirectory(spec)
endif()

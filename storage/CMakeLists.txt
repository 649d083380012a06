# dolsim_storage: the SQLite experiment store. Depends on SQLite, Abseil and common/ only: no engine,
# protobuf or gRPC headers. Public headers: include/dolsim/storage/; the rest is private.
# Schema and design: README.md here, and the migration SQL in migrations.cc.
file(GLOB DOLSIM_STORAGE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(dolsim_storage STATIC ${DOLSIM_STORAGE_SOURCES})
# Private sources include "storage/..." relative to the project root (as the tests do).
target_include_directories(dolsim_storage PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                          PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(dolsim_storage
                      PUBLIC absl::status absl::statusor
                      PRIVATE SQLite::SQLite3 absl::strings dolsim_common dolsim_warnings)
target_compile_features(dolsim_storage PUBLIC cxx_std_20)

# dolsim_rest: the REST/JSON gateway (cpp-httplib) in front of dolsimd's gRPC services. Routes come
# from the google.api.http annotations at run time; calls go through a grpc::GenericStub.
# cpp-httplib: Debian builds it as a shared library with OpenSSL/zlib/brotli support, and its header
# must see the same CPPHTTPLIB_* defines (they change class layouts), hence pkg-config. PRIVATE:
# nothing outside this library includes <httplib.h> (the tests use their own small client).
if(NOT TARGET PkgConfig::HTTPLIB)
  pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
endif()

add_library(dolsim_rest STATIC
  generic_call.cc
  http_front.cc
  http_status.cc
  path_template.cc
  request_binder.cc
  rest_gateway.cc
  route_table.cc)
target_include_directories(dolsim_rest PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                       PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dolsim_rest
  PUBLIC gRPC::grpc++ absl::statusor
  PRIVATE dolsim_grpc_proto dolsim_spec PkgConfig::HTTPLIB absl::status absl::strings dolsim_warnings)

# dolsim_rest: the REST/JSON gateway (cpp-httplib) in front of dolsimd's gRPC services. Routes come
# from the google.api.http annotations at run time; calls go through a grpc::GenericStub.
# cpp-httplib: Debian builds it as a shared library with OpenSSL/zlib/brotli support, and its header
# must see the same CPPHTTPLIB_* defines (they change class layouts), hence pkg-config. PRIVATE:
# nothing outside this library includes <httplib.h> (the tests use their own small client).
if(NOT TARGET PkgConfig::HTTPLIB)
  pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
endif()

# The dashboard (static_assets.h): its files, and Chart.js from Debian's libjs-chart.js, embedded
# as byte arrays at build time (embed_assets.cmake); an edit to any of them regenerates the source.
find_file(DOLSIM_CHARTJS chart.min.js PATHS /usr/share/javascript/chart.js NO_DEFAULT_PATH
          DOC "Chart.js 3 (UMD, minified), from Debian's libjs-chart.js")
if(NOT DOLSIM_CHARTJS)
  message(FATAL_ERROR "Chart.js not found (/usr/share/javascript/chart.js/chart.min.js): "
                      "run scripts/install-deps.sh (Debian package libjs-chart.js)")
endif()
set(_dashboard ${CMAKE_CURRENT_SOURCE_DIR}/dashboard)
set(DOLSIM_DASHBOARD_ASSETS
    /index.html=${_dashboard}/index.html
    /ui/app.js=${_dashboard}/app.js
    /ui/charts.js=${_dashboard}/charts.js
    /ui/app.css=${_dashboard}/app.css
    /ui/chart.min.js=${DOLSIM_CHARTJS})
set(_dashboard_files)
foreach(pair IN LISTS DOLSIM_DASHBOARD_ASSETS)
  string(REGEX REPLACE "^[^=]*=" "" _file ${pair})
  list(APPEND _dashboard_files ${_file})
endforeach()
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/dashboard_assets.cc
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/dashboard_assets.cc
          "-DASSETS=${DOLSIM_DASHBOARD_ASSETS}" -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  DEPENDS ${_dashboard_files} ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  COMMENT "Embedding the dashboard's assets"
  VERBATIM)

add_library(dolsim_rest STATIC
  ${CMAKE_CURRENT_BINARY_DIR}/dashboard_assets.cc
  static_assets.cc
  elastic_pool.cc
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
  PUBLIC gRPC::grpc++ absl::statusor dolsim_auth
  PRIVATE dolsim_grpc_proto dolsim_export dolsim_spec dolsim_common PkgConfig::HTTPLIB OpenSSL::SSL absl::status absl::strings dolsim_warnings)

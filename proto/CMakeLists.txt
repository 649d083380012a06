# C++ generated from dolsim/v1/*.proto, the API's single source of truth. Generated code is built
# without our warning flags, and its headers are SYSTEM includes so that they do not trip ours.
# Includes read "dolsim/v1/spec.pb.h".
#
# dolsim_proto       every file that declares no service: messages only, protobuf only (what
#                    dolsim_spec and dolsim_summary link; no gRPC).
# dolsim_grpc_proto  every file that declares a `service` (created only when there is one): its
#                    messages plus the gRPC stubs (.grpc.pb.h), linking dolsim_proto and gRPC++.
# google/api/*.proto: the HTTP annotations (googleapis subset; Debian ships none).
file(GLOB DOLSIM_PROTO_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/dolsim/v1/*.proto
     ${CMAKE_CURRENT_SOURCE_DIR}/google/api/*.proto)
set(DOLSIM_MESSAGE_PROTOS)
set(DOLSIM_SERVICE_PROTOS)
foreach(proto IN LISTS DOLSIM_PROTO_FILES)
  file(STRINGS ${proto} service_lines REGEX "^[ \t]*service[ \t]")
  if(service_lines)
    list(APPEND DOLSIM_SERVICE_PROTOS ${proto})
  else()
    list(APPEND DOLSIM_MESSAGE_PROTOS ${proto})
  endif()
endforeach()

add_library(dolsim_proto STATIC ${DOLSIM_MESSAGE_PROTOS})
protobuf_generate(TARGET dolsim_proto LANGUAGE cpp)
target_include_directories(dolsim_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(dolsim_proto PUBLIC protobuf::libprotobuf)

if(DOLSIM_SERVICE_PROTOS)
  add_library(dolsim_grpc_proto STATIC ${DOLSIM_SERVICE_PROTOS})
  protobuf_generate(TARGET dolsim_grpc_proto LANGUAGE cpp)
  protobuf_generate(TARGET dolsim_grpc_proto LANGUAGE grpc
                    GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                    PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>")
  target_include_directories(dolsim_grpc_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
  target_link_libraries(dolsim_grpc_proto PUBLIC dolsim_proto gRPC::grpc++)
endif()

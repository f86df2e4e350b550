# mixmatch_proto: the generated C++ messages and gRPC stubs of the service API.
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_program(MIXMATCH_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

set(MIXMATCH_PROTOS
  ${CMAKE_CURRENT_SOURCE_DIR}/mixmatch/v1/reaction.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/mixmatch/v1/augment.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/mixmatch/internal/session_snapshot.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/grpc/health/v1/health.proto)
set(MIXMATCH_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${MIXMATCH_PROTO_OUT})

set(MIXMATCH_PROTO_SRCS)
foreach(proto ${MIXMATCH_PROTOS})
  file(RELATIVE_PATH rel ${CMAKE_CURRENT_SOURCE_DIR} ${proto})
  string(REGEX REPLACE "\\.proto$" "" stem ${rel})
  set(outs
    ${MIXMATCH_PROTO_OUT}/${stem}.pb.cc ${MIXMATCH_PROTO_OUT}/${stem}.pb.h
    ${MIXMATCH_PROTO_OUT}/${stem}.grpc.pb.cc ${MIXMATCH_PROTO_OUT}/${stem}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${MIXMATCH_PROTO_OUT}
      --grpc_out=${MIXMATCH_PROTO_OUT}
      --plugin=protoc-gen-grpc=${MIXMATCH_GRPC_CPP_PLUGIN}
      ${rel}
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    DEPENDS ${proto}
    COMMENT "protoc ${rel}")
  list(APPEND MIXMATCH_PROTO_SRCS ${MIXMATCH_PROTO_OUT}/${stem}.pb.cc
    ${MIXMATCH_PROTO_OUT}/${stem}.grpc.pb.cc)
endforeach()

add_library(mixmatch_proto STATIC ${MIXMATCH_PROTO_SRCS})
# Generated code: its own warnings are not ours.
target_compile_options(mixmatch_proto PRIVATE -w)
target_include_directories(mixmatch_proto SYSTEM PUBLIC ${MIXMATCH_PROTO_OUT})
target_link_libraries(mixmatch_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

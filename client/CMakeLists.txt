# mixmatch_client: the client library over the generated stubs; mixmatch: the CLI.
find_package(gRPC CONFIG REQUIRED)

add_library(mixmatch_client STATIC client.cc cli.cc)
target_include_directories(mixmatch_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mixmatch_client PUBLIC mixmatch_proto mixmatch_model gRPC::grpc++
  absl::synchronization absl::time)

add_executable(mixmatch main.cc)
target_link_libraries(mixmatch PRIVATE mixmatch_client)

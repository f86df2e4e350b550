# mixmatch_client: the client library over the generated stubs (client.h), the load generator
# (bench.h) and the command line (cli.h); mixmatch: the CLI.
find_package(gRPC CONFIG REQUIRED)

add_library(mixmatch_client STATIC client.cc bench.cc cli.cc cli_augment.cc)
target_include_directories(mixmatch_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mixmatch_client PUBLIC mixmatch_proto mixmatch_model gRPC::grpc++
  absl::synchronization absl::time)

add_executable(mixmatch main.cc)
target_link_libraries(mixmatch PRIVATE mixmatch_client)

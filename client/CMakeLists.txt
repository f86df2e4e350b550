# mixmatch_client: the client library over the generated stubs (client.h), the load generator
# (bench.h) and the command line (cli.h); mixmatch: the CLI.
find_package(gRPC CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(NGHTTP2 REQUIRED IMPORTED_TARGET libnghttp2)  # bench's HTTP/2 engine

add_library(mixmatch_client STATIC client.cc bench.cc bench_http2.cc cli.cc cli_augment.cc
  cli_render.cc)
target_include_directories(mixmatch_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mixmatch_client PUBLIC mixmatch_proto mixmatch_model mixmatch_scene mixmatch_viz gRPC::grpc++
  absl::synchronization absl::time PkgConfig::NGHTTP2)

add_executable(mixmatch main.cc)
target_link_libraries(mixmatch PRIVATE mixmatch_client)

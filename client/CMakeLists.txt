# Two layers (cmake/layers.cmake):
#   mixmatch_client  the client library over the generated stubs (client.h): protobuf, gRPC,
#                    abseil and the model's util layer (files) only; no Eigen (its headers are
#                    not even on the include path) and no model code
#   mixmatch_cli     the command line (cli.h), the load generator (bench.h) and the motion
#                    files they read and write -> client, the model's data and eval layers, viz
# mixmatch (main.cc) only runs the command line.
find_package(gRPC CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(NGHTTP2 REQUIRED IMPORTED_TARGET libnghttp2)  # bench's HTTP/2 engine

mixmatch_add_layer(mixmatch_client STATIC
  HEADERS client/client.h SOURCES client/client.cc
  DEPS mixmatch_proto mixmatch_util gRPC::grpc++ absl::status absl::statusor absl::strings absl::str_format
       absl::synchronization absl::time)
mixmatch_add_layer(mixmatch_cli STATIC
  HEADERS client/*.h SOURCES client/*.cc
  EXCLUDE client/client.h client/client.cc
  DEPS mixmatch_client mixmatch_scene mixmatch_eval mixmatch_viz PkgConfig::NGHTTP2)

add_executable(mixmatch main.cc)
target_link_libraries(mixmatch PRIVATE mixmatch_cli)

# The service; mixmatch-server (main.cc) only wires flags to the server.
find_package(gRPC CONFIG REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)
find_package(spdlog REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(civetweb CONFIG REQUIRED)  # the live page (prometheus-cpp's pull brings it too)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)  # the PostgreSQL job store (libpq-dev)

# Three layers, each seeing only the ones under it (cmake/layers.cmake):
#   mixmatch_sessions  the model registry, sessions and their snapshots, request checks,
#                      coordinate conventions, the step batcher, metrics -> model serving, proto
#   mixmatch_jobs      augmentation jobs: specs, stores (SQLite, PostgreSQL), runner, service
#                      -> sessions
#   mixmatch_server    the server (server.h: options, life cycle) wiring the services
#                      (reaction_service.cc, admin_service.cc), the stream reactor
#                      (stream_reactor.h), auth and TLS (auth.h), the live page and the flags
#                      -> jobs, viz; server_impl.h is the state they share, internal to it
set(S server)
mixmatch_add_layer(mixmatch_sessions STATIC
  HEADERS ${S}/convention_proto.h ${S}/coordinates.h ${S}/metrics.h ${S}/model_registry.h
          ${S}/requests.h ${S}/session.h ${S}/step_batcher.h ${S}/work_queue.h
  SOURCES ${S}/convention_proto.cc ${S}/coordinates.cc ${S}/metrics.cc ${S}/model_registry.cc
          ${S}/requests.cc ${S}/session.cc ${S}/session_snapshot.cc ${S}/step_batcher.cc
  DEPS mixmatch_serving mixmatch_proto prometheus-cpp::core spdlog::spdlog
       absl::synchronization absl::time)
mixmatch_add_layer(mixmatch_jobs STATIC
  HEADERS ${S}/jobs/*.h SOURCES ${S}/jobs/*.cc
  DEPS mixmatch_sessions gRPC::grpc++ SQLite::SQLite3 PkgConfig::LIBPQ)
mixmatch_add_layer(mixmatch_server STATIC
  HEADERS ${S}/auth.h ${S}/callback_threads.h ${S}/flags.h ${S}/live_page.h ${S}/rpc_counter.h
          ${S}/server.h ${S}/server_impl.h ${S}/stream_reactor.h
  SOURCES ${S}/admin_service.cc ${S}/auth.cc ${S}/callback_threads.cc ${S}/flags.cc
          ${S}/live_page.cc ${S}/reaction_service.cc ${S}/rpc_counter.cc ${S}/server.cc
          ${S}/stream_reactor.cc
  DEPS mixmatch_jobs mixmatch_viz gRPC::grpc++ gRPC::grpc++_reflection prometheus-cpp::pull
       civetweb::civetweb)

add_executable(mixmatch-server main.cc)
target_link_libraries(mixmatch-server PRIVATE mixmatch_server)

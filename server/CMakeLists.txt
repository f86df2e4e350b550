# mixmatch_server: registry, sessions, batcher, services; mixmatch-server: flags and wiring.
find_package(gRPC CONFIG REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)
find_package(spdlog REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(civetweb CONFIG REQUIRED)  # the live page (prometheus-cpp's pull brings it too)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)  # the PostgreSQL job store (libpq-dev)

add_library(mixmatch_server STATIC
  callback_threads.cc
  convention_proto.cc
  coordinates.cc
  flags.cc
  live_page.cc
  metrics.cc
  model_registry.cc
  requests.cc
  rpc_counter.cc
  server.cc
  session.cc
  session_snapshot.cc
  step_batcher.cc
  jobs/augment_service.cc
  jobs/job_runner.cc
  jobs/job_spec.cc
  jobs/job_store.cc
  jobs/pg_job_store.cc
  jobs/sqlite_job_store.cc)
target_include_directories(mixmatch_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mixmatch_server PUBLIC
  mixmatch_model mixmatch_viz mixmatch_proto
  gRPC::grpc++ gRPC::grpc++_reflection
  prometheus-cpp::core prometheus-cpp::pull
  spdlog::spdlog
  SQLite::SQLite3
  PkgConfig::LIBPQ
  civetweb::civetweb
  absl::synchronization absl::time)

add_executable(mixmatch-server main.cc)
target_link_libraries(mixmatch-server PRIVATE mixmatch_server)

# libFuzzer targets: one executable per parser or request path (<name>_fuzz.cc), built only with
# -DMIXMATCH_FUZZ=ON and clang (see the top-level CMakeLists.txt). scripts/fuzz.sh builds them,
# prepares the seed corpora and runs them.

# The server sources the targets exercise, without gRPC's service layer, the metrics, the live
# page (viz) or the job store: sessions, coordinates, conventions, requests, the registry and job specs.
add_library(mixmatch_fuzz_server STATIC
  ${PROJECT_SOURCE_DIR}/server/convention_proto.cc
  ${PROJECT_SOURCE_DIR}/server/coordinates.cc
  ${PROJECT_SOURCE_DIR}/server/model_registry.cc
  ${PROJECT_SOURCE_DIR}/server/requests.cc
  ${PROJECT_SOURCE_DIR}/server/session.cc
  ${PROJECT_SOURCE_DIR}/server/session_snapshot.cc
  ${PROJECT_SOURCE_DIR}/server/jobs/job_spec.cc
  fuzz_util.cc)
# The headers of what it compiles, staged as the layers stage theirs (cmake/layers.cmake).
mixmatch_stage_headers(mixmatch_fuzz_server PUBLIC
  ${PROJECT_SOURCE_DIR}/server/convention_proto.h ${PROJECT_SOURCE_DIR}/server/coordinates.h
  ${PROJECT_SOURCE_DIR}/server/model_registry.h
  ${PROJECT_SOURCE_DIR}/server/requests.h ${PROJECT_SOURCE_DIR}/server/session.h
  ${PROJECT_SOURCE_DIR}/server/jobs/job_spec.h ${PROJECT_SOURCE_DIR}/fuzz/fuzz_util.h)
target_link_libraries(mixmatch_fuzz_server PUBLIC
  mixmatch_serving mixmatch_proto absl::synchronization absl::time)
target_compile_definitions(mixmatch_fuzz_server PUBLIC
  MIXMATCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

file(GLOB MIXMATCH_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzz.cc)
set(MIXMATCH_FUZZ_TARGETS)
foreach(src ${MIXMATCH_FUZZ_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE mixmatch_fuzz_server)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  list(APPEND MIXMATCH_FUZZ_TARGETS ${name})
endforeach()
# scripts/fuzz.sh reads the list of targets from here.
string(REPLACE ";" "\n" targets_text "${MIXMATCH_FUZZ_TARGETS}")
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/targets.txt "${targets_text}\n")

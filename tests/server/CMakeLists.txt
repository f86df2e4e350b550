# server_tests: the gRPC server, started in-process on a free loopback port, talked to with the
# generated stubs; the session logic, registry, step batcher and job store without a server;
# augmentation jobs (jobs/). Links the server layer and the eval layer, for the motion metrics some
# tests judge answers with.
find_package(civetweb CONFIG REQUIRED)  # live_page_test: HTTP and WebSocket client
file(GLOB MIXMATCH_SERVER_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/jobs/*_test.cc)
add_executable(server_tests ${MIXMATCH_SERVER_TEST_SOURCES} test_postgres.cc)
target_link_libraries(server_tests PRIVATE mixmatch_server mixmatch_eval civetweb::civetweb
  GTest::gtest GTest::gtest_main)
file(GLOB server_test_helpers CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
mixmatch_stage_headers(server_tests PRIVATE ${server_test_helpers}
  ${PROJECT_SOURCE_DIR}/tests/data/test_paths.h ${PROJECT_SOURCE_DIR}/tests/data/test_poses.h)
target_compile_definitions(server_tests PRIVATE
  MIXMATCH_SBU_DIR="${MIXMATCH_SBU_DIR}"
  MIXMATCH_SERVER_TESTDATA="${CMAKE_CURRENT_SOURCE_DIR}/testdata"
  MIXMATCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  MIXMATCH_SERVER_BIN="$<TARGET_FILE:mixmatch-server>")
add_dependencies(server_tests mixmatch-server)
gtest_discover_tests(server_tests DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
  PROPERTIES ENVIRONMENT "MIXMATCH_SBU_DIR=${MIXMATCH_SBU_DIR}")

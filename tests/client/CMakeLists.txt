# client_tests: the mixmatch client library, load generator and CLI against servers the tests
# start on free loopback ports (the real server with tiny models, and fakes of the job service),
# and the scene reader (assimp) the CLI reads glTF and FBX leaders with.
file(GLOB MIXMATCH_CLIENT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
add_executable(client_tests ${MIXMATCH_CLIENT_TEST_SOURCES})
target_link_libraries(client_tests PRIVATE mixmatch_cli mixmatch_server GTest::gtest
  GTest::gtest_main)
mixmatch_stage_headers(client_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/server/server_test_util.h
  ${PROJECT_SOURCE_DIR}/tests/data/test_paths.h ${PROJECT_SOURCE_DIR}/tests/data/test_poses.h)
target_compile_definitions(client_tests PRIVATE
  MIXMATCH_SBU_DIR="${MIXMATCH_SBU_DIR}"
  MIXMATCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  MIXMATCH_SERVER_TESTDATA="${PROJECT_SOURCE_DIR}/tests/server/testdata")
gtest_discover_tests(client_tests DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
  PROPERTIES ENVIRONMENT "MIXMATCH_SBU_DIR=${MIXMATCH_SBU_DIR}")

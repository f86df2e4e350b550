# One test binary per layer; the test tree mirrors the source tree (tests/<layer>/<file>_test.cc).
# Tests that read the real SBU data find it through MIXMATCH_SBU_DIR (default ../shared/data/sbu
# next to the checkout); they skip with a message when it is absent, and fail instead where it
# is required (CI=true or MIXMATCH_REQUIRE_SBU=1: tests/data/test_paths.h).
get_filename_component(MIXMATCH_DEFAULT_SBU "${PROJECT_SOURCE_DIR}/../shared/data/sbu" ABSOLUTE)
set(MIXMATCH_SBU_DIR "${MIXMATCH_DEFAULT_SBU}" CACHE PATH "SBU Kinect Interaction data set")

# Each binary links its own layer only (and so sees only the headers of that layer and the
# layers under it: cmake/layers.cmake), plus the test helpers of those layers.
set(data_helpers tests/data/test_paths.h tests/data/test_poses.h)
mixmatch_add_test_binary(util_tests SOURCES tests/util/*_test.cc DEPS mixmatch_util)
mixmatch_add_test_binary(data_tests SOURCES tests/data/*_test.cc DEPS mixmatch_data
  HELPERS ${data_helpers})
mixmatch_add_test_binary(nn_tests SOURCES tests/nn/*_test.cc DEPS mixmatch_nn
  HELPERS tests/nn/grad_check.h tests/data/test_paths.h)
mixmatch_add_test_binary(gan_tests SOURCES tests/gan/*_test.cc DEPS mixmatch_gan
  HELPERS tests/nn/grad_check.h tests/gan/tiny_config.h ${data_helpers})
mixmatch_add_test_binary(eval_tests SOURCES tests/eval/*_test.cc DEPS mixmatch_eval
  HELPERS ${data_helpers})
mixmatch_add_test_binary(serving_tests SOURCES tests/serving/*_test.cc DEPS mixmatch_serving
  HELPERS tests/gan/tiny_config.h ${data_helpers})
mixmatch_add_test_binary(viz_tests SOURCES tests/viz/*_test.cc DEPS mixmatch_viz PkgConfig::GD
  HELPERS ${data_helpers})  # decodes what it renders
# The tools' tests run mixmatch-train itself too.
mixmatch_add_test_binary(tools_tests SOURCES tests/tools/*_test.cc DEPS mixmatch_tools
  HELPERS ${data_helpers})
target_compile_definitions(tools_tests PRIVATE MIXMATCH_TRAIN_BIN="$<TARGET_FILE:mixmatch-train>")
add_dependencies(tools_tests mixmatch-train)

# The wall between the layers holds: a file of the gan layer that includes an eval header does
# not compile with the gan layer's include path (and does with the eval layer's, so the test
# fails for the right reason).
add_test(NAME layers.GanCannotIncludeEval COMMAND ${CMAKE_COMMAND}
  -DCXX=${CMAKE_CXX_COMPILER} -DSOURCE=${CMAKE_CURRENT_SOURCE_DIR}/layers/gan_includes_eval.cc
  -DALLOWED=$<JOIN:$<TARGET_PROPERTY:mixmatch_eval,INCLUDE_DIRECTORIES>,|>
  -DDENIED=$<JOIN:$<TARGET_PROPERTY:mixmatch_gan,INCLUDE_DIRECTORIES>,|>
  -P ${CMAKE_CURRENT_SOURCE_DIR}/layers/check_wall.cmake)
if(TARGET mixmatch_client)
  add_test(NAME layers.ClientLibraryHasNoEigen COMMAND ${CMAKE_COMMAND}
    -DCXX=${CMAKE_CXX_COMPILER} -DSOURCE=${CMAKE_CURRENT_SOURCE_DIR}/layers/client_includes_eigen.cc
    -DALLOWED=$<JOIN:$<TARGET_PROPERTY:mixmatch_cli,INCLUDE_DIRECTORIES>,|>
    -DDENIED=$<JOIN:$<TARGET_PROPERTY:mixmatch_client,INCLUDE_DIRECTORIES>,|>
    -P ${CMAKE_CURRENT_SOURCE_DIR}/layers/check_wall.cmake)
endif()

# Service tests (gRPC) live with their own CMake file, built only with the service.
if(MIXMATCH_BUILD_SERVICE AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/server/CMakeLists.txt)
  add_subdirectory(server)
endif()
if(MIXMATCH_BUILD_SERVICE AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/client/CMakeLists.txt)
  add_subdirectory(client)
endif()

# The viewer page in headless Debian chromium (tests/web/viewer_test.mjs, playwright-core from
# viz/web/node_modules); exit 77 = skipped, when chromium or playwright-core is missing.
if(MIXMATCH_NODE AND TARGET mixmatch)
  add_test(NAME web.viewer COMMAND ${MIXMATCH_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/web/viewer_test.mjs
    $<TARGET_FILE:mixmatch>)
  set_tests_properties(web.viewer PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120 LABELS browser)
endif()
# three.js's BVHLoader and GLTFLoader read the .bvh and .glb that `mixmatch convert` writes
# (tests/web/rig_loaders_test.mjs, Node only); skipped (77) without viz/web/node_modules.
if(MIXMATCH_NODE AND TARGET mixmatch)
  add_test(NAME web.rig_loaders COMMAND ${MIXMATCH_NODE}
    ${CMAKE_CURRENT_SOURCE_DIR}/web/rig_loaders_test.mjs $<TARGET_FILE:mixmatch>)
  set_tests_properties(web.rig_loaders PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 60 LABELS browser)
endif()
# The live page: mixmatch-server --web-port with the repository's models and the SBU data set
# (tests/web/live_test.mjs); skipped (77) without chromium, playwright-core or the data set.
if(MIXMATCH_NODE AND TARGET mixmatch-server)
  add_test(NAME web.live COMMAND ${MIXMATCH_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/web/live_test.mjs
    $<TARGET_FILE:mixmatch-server> ${PROJECT_SOURCE_DIR}/models)
  set_tests_properties(web.live PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120 LABELS browser
    ENVIRONMENT "MIXMATCH_SBU_DIR=${MIXMATCH_SBU_DIR}")
endif()

# bench/host_check (run by scripts/bench-server.sh): its per-CPU lines on stderr, then one
# line of three numbers; bad arguments exit 2.
if(TARGET host_check)
  add_test(NAME host_check.PrintsLostStallsLongest COMMAND host_check --seconds 0.05)
  set_tests_properties(host_check.PrintsLostStallsLongest PROPERTIES
    PASS_REGULAR_EXPRESSION "us\n[0-9]+\\.[0-9][0-9] [0-9]+ [0-9]+\n$")
  add_test(NAME host_check.RejectsBadArguments COMMAND host_check --seconds 0)
  set_tests_properties(host_check.RejectsBadArguments PROPERTIES WILL_FAIL TRUE)
endif()

# deploy/monitoring: the Prometheus rules' unit tests (promtool, Debian's prometheus package)
# and every metric the rules and the Grafana dashboard query exposed by a running server.
find_program(MIXMATCH_PROMTOOL promtool)
if(MIXMATCH_PROMTOOL)
  add_test(NAME deploy.prometheus_config COMMAND ${MIXMATCH_PROMTOOL} check config
    ${PROJECT_SOURCE_DIR}/deploy/monitoring/prometheus.yml)
  add_test(NAME deploy.rules COMMAND ${MIXMATCH_PROMTOOL} test rules
    ${PROJECT_SOURCE_DIR}/deploy/monitoring/tests/mixmatch.rules.test.yml)
endif()
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND AND TARGET mixmatch-server AND TARGET mixmatch)
  add_test(NAME deploy.metrics_used COMMAND ${Python3_EXECUTABLE}
    ${CMAKE_CURRENT_SOURCE_DIR}/deploy/metrics_used_test.py $<TARGET_FILE:mixmatch-server>
    $<TARGET_FILE:mixmatch> ${PROJECT_SOURCE_DIR})
  set_tests_properties(deploy.metrics_used PROPERTIES TIMEOUT 120)
endif()
# deploy/k8s rendered by kubectl's kustomize and checked offline (tests/deploy/k8s_test.py);
# exit 77 = skipped without kubectl or tests/deploy/k8s-schema/node_modules (not under CI).
if(Python3_Interpreter_FOUND AND MIXMATCH_NODE AND TARGET mixmatch-server)
  add_test(NAME deploy.k8s COMMAND ${Python3_EXECUTABLE}
    ${CMAKE_CURRENT_SOURCE_DIR}/deploy/k8s_test.py $<TARGET_FILE:mixmatch-server>
    ${MIXMATCH_NODE} ${PROJECT_SOURCE_DIR})
  set_tests_properties(deploy.k8s PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)
endif()
# deploy/proxy/haproxy.cfg in front of three servers spreads one connection's streams.
if(Python3_Interpreter_FOUND AND TARGET mixmatch-server AND TARGET mixmatch)
  add_test(NAME deploy.haproxy COMMAND ${Python3_EXECUTABLE}
    ${CMAKE_CURRENT_SOURCE_DIR}/deploy/haproxy_test.py $<TARGET_FILE:mixmatch-server>
    $<TARGET_FILE:mixmatch> ${PROJECT_SOURCE_DIR})
  set_tests_properties(deploy.haproxy PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)
endif()

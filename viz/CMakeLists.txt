# mixmatch_viz: pictures of motion (render.h: PNG contact sheets and GIFs through libgd) and the
# viewer page (viewer.h: viz/web/viewer.html with viewer.js bundled with three.js by esbuild,
# both linked in through assets.S). Looks down on model/ only.
enable_language(ASM)
find_package(PkgConfig REQUIRED)
pkg_check_modules(GD REQUIRED IMPORTED_TARGET GLOBAL gdlib)

set(web ${CMAKE_CURRENT_SOURCE_DIR}/web)
set(MIXMATCH_VIEWER_HTML ${web}/viewer.html)
set(bundle ${CMAKE_CURRENT_BINARY_DIR}/viewer.bundle.js)
find_program(MIXMATCH_NODE node)
if(MIXMATCH_NODE AND EXISTS ${web}/node_modules/.bin/esbuild
   AND EXISTS ${web}/node_modules/three/package.json)
  add_custom_command(OUTPUT ${bundle}
    COMMAND ${web}/node_modules/.bin/esbuild ${web}/viewer.js --bundle --minify --format=iife
            --target=es2020 --log-level=warning --outfile=${bundle}
    COMMAND ${CMAKE_COMMAND} -DBUNDLE=${bundle} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_bundle.cmake
    DEPENDS ${web}/viewer.js ${web}/package-lock.json ${CMAKE_CURRENT_SOURCE_DIR}/check_bundle.cmake
    COMMENT "viz: bundling viewer.js with three.js (esbuild)")
else()
  message(STATUS "viz: no viz/web/node_modules (npm ci --prefix viz/web): viewer pages disabled")
  set(bundle ${CMAKE_CURRENT_BINARY_DIR}/viewer.empty.js)
  file(WRITE ${bundle} "")
endif()
set(MIXMATCH_VIEWER_JS ${bundle})
configure_file(assets.S.in ${CMAKE_CURRENT_BINARY_DIR}/assets.S @ONLY)
# .incbin'd files are not in the preprocessor's output: name them as dependencies (ccache is
# the C++ compiler's launcher only, so it never serves a stale assets object).
set_source_files_properties(${CMAKE_CURRENT_BINARY_DIR}/assets.S PROPERTIES
  OBJECT_DEPENDS "${MIXMATCH_VIEWER_HTML};${bundle}")

add_library(mixmatch_viz STATIC scene.cc render.cc viewer.cc write.cc
  ${CMAKE_CURRENT_BINARY_DIR}/assets.S ${bundle})
target_include_directories(mixmatch_viz PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mixmatch_viz PUBLIC mixmatch_model PRIVATE PkgConfig::GD)

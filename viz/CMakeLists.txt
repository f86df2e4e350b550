# mixmatch_viz: pictures of motion (render.h: PNG contact sheets and GIFs through libgd) and the
# viewer page (viewer.h: viz/web/viewer.html with viewer.js bundled with three.js by esbuild,
# both linked in through assets.S). Looks down on the model's data layer only.
enable_language(ASM)
find_package(PkgConfig REQUIRED)
pkg_check_modules(GD REQUIRED IMPORTED_TARGET GLOBAL gdlib)

set(web ${CMAKE_CURRENT_SOURCE_DIR}/web)
set(MIXMATCH_VIEWER_HTML ${web}/viewer.html)
set(MIXMATCH_LIVE_HTML ${web}/live.html)
find_program(MIXMATCH_NODE node)
set(have_npm OFF)
if(MIXMATCH_NODE AND EXISTS ${web}/node_modules/.bin/esbuild
   AND EXISTS ${web}/node_modules/three/package.json)
  set(have_npm ON)
else()
  message(STATUS "viz: no viz/web/node_modules (npm ci --prefix viz/web): viewer pages disabled")
endif()
# A page script bundled with three.js into one file that can sit in an inline <script>.
function(mixmatch_bundle name out_var)
  set(out ${CMAKE_CURRENT_BINARY_DIR}/${name}.bundle.js)
  if(have_npm)
    add_custom_command(OUTPUT ${out}
      COMMAND ${web}/node_modules/.bin/esbuild ${web}/${name}.js --bundle --minify --format=iife
              --target=es2020 --log-level=warning --outfile=${out}
      COMMAND ${CMAKE_COMMAND} -DBUNDLE=${out} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_bundle.cmake
      DEPENDS ${web}/${name}.js ${web}/skeleton3d.js ${web}/package-lock.json ${CMAKE_CURRENT_SOURCE_DIR}/check_bundle.cmake
      COMMENT "viz: bundling ${name}.js with three.js (esbuild)")
  else()
    set(out ${CMAKE_CURRENT_BINARY_DIR}/${name}.empty.js)
    file(WRITE ${out} "")
  endif()
  set(${out_var} ${out} PARENT_SCOPE)
endfunction()
mixmatch_bundle(viewer MIXMATCH_VIEWER_JS)
mixmatch_bundle(live MIXMATCH_LIVE_JS)
configure_file(assets.S.in ${CMAKE_CURRENT_BINARY_DIR}/assets.S @ONLY)
# .incbin'd files are not in the preprocessor's output: name them as dependencies (ccache is
# the C++ compiler's launcher only, so it never serves a stale assets object).
set(assets ${MIXMATCH_VIEWER_HTML} ${MIXMATCH_VIEWER_JS} ${MIXMATCH_LIVE_HTML} ${MIXMATCH_LIVE_JS})
set_source_files_properties(${CMAKE_CURRENT_BINARY_DIR}/assets.S PROPERTIES
  OBJECT_DEPENDS "${assets}")

add_library(mixmatch_viz STATIC scene.cc render.cc viewer.cc write.cc
  ${CMAKE_CURRENT_BINARY_DIR}/assets.S ${MIXMATCH_VIEWER_JS} ${MIXMATCH_LIVE_JS})
file(GLOB viz_headers CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
mixmatch_stage_headers(mixmatch_viz PUBLIC ${viz_headers})
target_link_libraries(mixmatch_viz PUBLIC mixmatch_data PRIVATE PkgConfig::GD)

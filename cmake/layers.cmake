# Layers the build enforces. Every library stages its own headers, as links under
# build/include/<target>/ with their repository paths, and that folder is its only include
# directory for project headers. A target therefore finds the headers of the targets it links
# (their folders come with them) and no others: an include that reaches sideways or up fails to
# build. The repository root is on no target's include path.
#
#   mixmatch_add_layer(<target> <STATIC|INTERFACE> HEADERS <globs>... [SOURCES <globs>...]
#                      [EXCLUDE <files>...] [DEPS <targets>...])
#
# Globs are relative to the repository root. DEPS are linked PUBLIC (a layer's headers may name
# the types of the layers under it).
function(mixmatch_stage_headers target scope)
  set(dir ${PROJECT_BINARY_DIR}/include/${target})
  file(REMOVE_RECURSE ${dir})  # a header removed from the tree leaves no stale link
  foreach(h ${ARGN})
    file(RELATIVE_PATH rel ${PROJECT_SOURCE_DIR} ${h})
    get_filename_component(sub ${dir}/${rel} DIRECTORY)
    file(MAKE_DIRECTORY ${sub})
    file(CREATE_LINK ${h} ${dir}/${rel} SYMBOLIC)
  endforeach()
  file(MAKE_DIRECTORY ${dir})
  target_include_directories(${target} ${scope} ${dir})
endfunction()

# The files of globs relative to the repository root, in `out`.
function(mixmatch_glob out)
  set(files)
  foreach(g ${ARGN})
    file(GLOB found CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/${g})
    list(APPEND files ${found})
  endforeach()
  set(${out} ${files} PARENT_SCOPE)
endfunction()

function(mixmatch_add_layer target kind)
  cmake_parse_arguments(L "" "" "HEADERS;SOURCES;EXCLUDE;DEPS" ${ARGN})
  mixmatch_glob(headers ${L_HEADERS})
  mixmatch_glob(sources ${L_SOURCES})
  foreach(x ${L_EXCLUDE})
    list(REMOVE_ITEM headers ${PROJECT_SOURCE_DIR}/${x})
    list(REMOVE_ITEM sources ${PROJECT_SOURCE_DIR}/${x})
  endforeach()
  list(FILTER sources EXCLUDE REGEX "/main\\.cc$")
  if(kind STREQUAL "INTERFACE")
    add_library(${target} INTERFACE)
    mixmatch_stage_headers(${target} INTERFACE ${headers})
    target_link_libraries(${target} INTERFACE ${L_DEPS})
  else()
    add_library(${target} ${kind} ${sources})
    mixmatch_stage_headers(${target} PUBLIC ${headers})
    target_link_libraries(${target} PUBLIC ${L_DEPS})
  endif()
endfunction()

# A test binary of one layer: links that layer (and what it says), the test helpers of the
# layers under it, and GoogleTest; discovered by ctest.
function(mixmatch_add_test_binary name)
  cmake_parse_arguments(T "" "" "SOURCES;DEPS;HELPERS" ${ARGN})
  mixmatch_glob(sources ${T_SOURCES})
  if(NOT sources)
    return()
  endif()
  add_executable(${name} ${sources})
  target_link_libraries(${name} PRIVATE ${T_DEPS} GTest::gtest GTest::gtest_main)
  if(T_HELPERS)
    mixmatch_glob(helpers ${T_HELPERS})
    mixmatch_stage_headers(${name} PRIVATE ${helpers})
  endif()
  target_compile_definitions(${name} PRIVATE
    MIXMATCH_SBU_DIR="${MIXMATCH_SBU_DIR}"
    MIXMATCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
    PROPERTIES ENVIRONMENT "MIXMATCH_SBU_DIR=${MIXMATCH_SBU_DIR}")
endfunction()

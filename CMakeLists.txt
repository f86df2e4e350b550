cmake_minimum_required(VERSION 3.22)
project(mixmatch LANGUAGES CXX)

# Options ------------------------------------------------------------------------------------
option(MIXMATCH_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MIXMATCH_BUILD_SERVICE "Build the gRPC service (proto/, server/, client/)" ON)
option(MIXMATCH_BUILD_BENCH "Build benchmarks" ON)
# ThreadSanitizer (scripts/tsan.sh): run with build/tsan-absl/lib first on LD_LIBRARY_PATH
# (scripts/tsan-absl.sh), or TSan cannot see absl::Mutex.
option(MIXMATCH_TSAN "Build with ThreadSanitizer" OFF)
# libFuzzer targets (fuzz/, scripts/fuzz.sh). Needs clang (-DCMAKE_CXX_COMPILER=clang++): the
# whole build gets coverage and ASan/UBSan, and only the model, the protos and the fuzz targets
# are built (no viz, tools, server binary, client, bench or tests).
option(MIXMATCH_FUZZ "Build the libFuzzer targets (clang only)" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(MIXMATCH_NATIVE "Optimise for this machine's vector units (-march=native)" ON)
# -Wno-maybe-uninitialized: GCC 12 reports false positives inside its own AVX-512 intrinsics
# headers when it inlines Eigen kernels.
add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  add_compile_options(-Wno-maybe-uninitialized)
endif()
if(MIXMATCH_NATIVE)
  # The machine's own vector units; Eigen's GEMM speed depends on them.
  add_compile_options(-march=native)
endif()
if(MIXMATCH_SANITIZE OR MIXMATCH_TSAN)
  # Line tables only (-g1): sanitizer reports still name file and line, and the build is a
  # fraction of full -g's size (build/asan took 5.7 GB with -g, and a CI disk ran out linking it).
  set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG")
endif()
if(MIXMATCH_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(MIXMATCH_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()
if(MIXMATCH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "MIXMATCH_FUZZ needs clang: -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Coverage for libFuzzer everywhere; the fuzz executables add -fsanitize=fuzzer (main).
  # Assertions stay on (Eigen's index checks find bugs too); line tables name the frames.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
    -fno-sanitize-recover=undefined -gline-tables-only
    -Wno-unknown-warning-option)  # the GCC-only pragmas of a few files
  add_link_options(-fsanitize=address,undefined)
  set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O1")
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(absl REQUIRED)
find_package(Threads REQUIRED)

enable_testing()
find_package(GTest REQUIRED)
include(GoogleTest)

# Layers look down only, and the build enforces it (cmake/layers.cmake; the layers are drawn in
# model/, server/ and client/ CMakeLists.txt): model <- viz <- tools, proto <- server <- client,
# cli (which uses viz).
include(cmake/layers.cmake)
add_subdirectory(model)
if(MIXMATCH_FUZZ)
  # The fuzz targets need the model and the protos, and compile the server sources they use
  # themselves (fuzz/CMakeLists.txt); everything else is left out.
  add_subdirectory(proto)
  add_subdirectory(fuzz)
  return()
endif()
add_subdirectory(viz)
add_subdirectory(tools)
if(MIXMATCH_BUILD_SERVICE)
  foreach(dir proto server client)
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
      add_subdirectory(${dir})
    endif()
  endforeach()
endif()
if(MIXMATCH_BUILD_BENCH AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()
add_subdirectory(tests)

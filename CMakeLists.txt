cmake_minimum_required(VERSION 3.22)
project(mixmatch LANGUAGES CXX)

# Options ------------------------------------------------------------------------------------
option(MIXMATCH_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MIXMATCH_BUILD_SERVICE "Build the gRPC service (proto/, server/, client/)" ON)
option(MIXMATCH_BUILD_BENCH "Build benchmarks" ON)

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
add_compile_options(-Wall -Wextra -Wno-unused-parameter -Wno-maybe-uninitialized)
if(MIXMATCH_NATIVE)
  # The machine's own vector units; Eigen's GEMM speed depends on them.
  add_compile_options(-march=native)
endif()
if(MIXMATCH_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(absl REQUIRED)
find_package(Threads REQUIRED)

enable_testing()
find_package(GTest REQUIRED)
include(GoogleTest)

# Layers look down only: model <- viz <- tools, proto <- server <- client (client uses viz).
add_subdirectory(model)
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

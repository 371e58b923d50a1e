cmake_minimum_required(VERSION 3.20)
project(radiosity_engine LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(RADIOSITY_BUILD_TESTS "Build the test suite" ON)
option(RADIOSITY_TSAN "Build with ThreadSanitizer" OFF)
if(RADIOSITY_TSAN)
  # parallel/ switches to std::thread teams; Embree builds its BVH on one
  # thread (its TBB is not instrumented either). See .ci/tsan.
  add_compile_options(-fsanitize=thread -g -O1)
  add_link_options(-fsanitize=thread)
  add_compile_definitions(RADIOSITY_EMBREE_DEVICE_CONFIG="threads=1")
endif()
option(RADIOSITY_FUZZ "Build the libFuzzer targets with ASan and UBSan (clang; see .ci/fuzz)" OFF)
if(RADIOSITY_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "RADIOSITY_FUZZ needs clang (CMAKE_CXX_COMPILER=clang++)")
  endif()
  # The libraries are instrumented for coverage (fuzzer-no-link) and both
  # sanitizers; the targets link libFuzzer itself (tests/fuzz).
  add_compile_options(-fsanitize=address,undefined,fuzzer-no-link -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer -g -O1)
  add_link_options(-fsanitize=address,undefined)
endif()

# Order matters: CGAL's module path shadows OpenMesh and Eigen3 with Find
# modules that fail or give no target, so both are found first in CONFIG mode.
find_package(OpenMesh CONFIG REQUIRED)
find_package(Eigen3 CONFIG REQUIRED)
find_package(CGAL REQUIRED)
find_package(TBB REQUIRED)
find_package(embree 3 REQUIRED)
find_package(fmt REQUIRED)
find_package(tinyobjloader CONFIG REQUIRED)
find_package(TinyGLTF CONFIG REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(CLI11 QUIET)
find_package(PkgConfig REQUIRED)
# OpenImageIO's CMake config names a missing /usr/include/opencv4.
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)

# Designated initialisers leave fields at their defaults on purpose; GCC 12
# warns about each one under -Wextra.
add_compile_options(-Wall -Wextra -Wno-unused-parameter -Wno-missing-field-initializers)

add_subdirectory(parallel)
add_subdirectory(mesh)
add_subdirectory(radiosity)
add_subdirectory(apps)
add_subdirectory(bench)

if(RADIOSITY_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(RADIOSITY_FUZZ)
  enable_testing()
  add_subdirectory(tests/fuzz)
endif()

cmake_minimum_required(VERSION 3.18)
# The version lives in VERSION only (pyproject.toml reads it too).
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/VERSION" GDPNET_VERSION_STRING LIMIT_COUNT 1)
project(gdpnet VERSION ${GDPNET_VERSION_STRING} LANGUAGES CXX)

# Release by default: the speed targets assume optimised code.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(GDPNET_NATIVE_ARCH "Optimise for this machine's CPU (-march=native); turn off for portable builds" ON)
option(GDPNET_BUILD_TESTS "Build the GoogleTest suites" ON)
option(GDPNET_BUILD_PYTHON "Build the pybind11 module gdpnet._native" ON)
option(GDPNET_WITH_ESPEAK "Speech synthesis through espeak-ng (gdpnet.synthesize, the synthetic corpus)" ON)
# Fuzz targets with libFuzzer, ASan and UBSan (clang only; scripts/fuzz.sh builds them in
# build-fuzz/). The normal build replays their corpora instead (fuzz/CMakeLists.txt).
option(GDPNET_FUZZ "Build the libFuzzer targets of fuzz/ (clang)" OFF)
# The distributable module (scripts/build_portable.sh): every dependency comes from
# GDPNET_DEPS_PREFIX and GDPNET_HEADERS_DIR, built for the portable target by that script,
# and the module exports nothing but PyInit__native. See docs/portable.md.
option(GDPNET_PORTABLE "Build the distributable module against scripts/build_portable.sh's dependencies" OFF)

# The Python that scripts, tests and Blender use on Debian is /usr/bin/python3; a pyenv
# python earlier on PATH has no NumPy, so prefer the system one unless told otherwise.
if(NOT Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python used for the module and tests")
endif()

if(GDPNET_PORTABLE)
  # The same target names as below, defined on the portable build's own dependencies.
  include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/PortableDeps.cmake)
else()
  find_package(Eigen3 3.3 REQUIRED CONFIG)
  find_package(OpenMesh REQUIRED CONFIG)
  find_package(nlohmann_json 3 REQUIRED CONFIG)
  find_package(OpenMP REQUIRED)
  # Audio: libsndfile decodes WAV/FLAC/OGG, libsoxr resamples (pkg-config, as Debian ships them).
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(SNDFILE REQUIRED IMPORTED_TARGET sndfile)
  pkg_check_modules(SOXR REQUIRED IMPORTED_TARGET soxr)
  # Speech synthesis with phoneme events for the synthetic corpus.
  if(GDPNET_WITH_ESPEAK)
    pkg_check_modules(ESPEAK REQUIRED IMPORTED_TARGET espeak-ng)
  endif()
endif()

set(GDPNET_WARNINGS -Wall -Wextra -Wpedantic -Wno-unused-parameter)
# GCC 12 reports false "may be used uninitialized" inside its own AVX-512 intrinsics
# headers when Eigen is compiled with -march=native.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  list(APPEND GDPNET_WARNINGS -Wno-maybe-uninitialized)
endif()
# No errno from math functions (the core never reads it): lets GCC vectorise sqrt and
# friends (Adam's update ran scalar without it). Values are unchanged: IEEE sqrt is exact.
set(GDPNET_OPT_FLAGS -fno-math-errno)
if(GDPNET_NATIVE_ARCH)
  list(APPEND GDPNET_OPT_FLAGS -march=native)
endif()

# Optional sanitizer instrumentation of every target (scripts/sanitize.sh).
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/Sanitize.cmake)

add_subdirectory(native)

if(GDPNET_BUILD_TESTS)
  enable_testing()
  add_subdirectory(cpp_tests)
  add_subdirectory(blender_tests)
endif()
if(GDPNET_BUILD_TESTS OR GDPNET_FUZZ)
  add_subdirectory(fuzz)
endif()
# Sanitizer builds: tests and bindings unoptimised (cmake/Sanitize.cmake).
gdpnet_sanitize_glue(gdpnet_tests _native)

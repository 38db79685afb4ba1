# Dependencies of the portable module (GDPNET_PORTABLE=ON), as scripts/build_portable.sh
# lays them out. It defines the imported targets that the default configuration gets
# from find_package/pkg-config, under the same names, so native/CMakeLists.txt is shared:
#   GDPNET_DEPS_PREFIX   libraries built for the portable target, with their headers:
#                        lib/libomp.a, libOpenMeshCore.a, libOpenMeshTools.a, libsoxr.a,
#                        libsndfile.so (a self-contained manylinux_2_28 build);
#                        include/omp.h, soxr.h, sndfile.h, OpenMesh/
#   GDPNET_HEADERS_DIR   header-only libraries: eigen3/, nlohmann/, pybind11/. A folder
#                        of its own, so that no system include directory (with a newer
#                        C library's headers) ever reaches the compiler.
#   GDPNET_PYTHON_INCLUDE  CPython 3.11's headers (Python.h)
#   GDPNET_PYTHON_EXT_SUFFIX  the extension's file suffix, .cpython-311-x86_64-linux-gnu.so
#   GDPNET_PORTABLE_TARGET  the platform it is built for, gdpnet._native.build_info["target"]
if(GDPNET_NATIVE_ARCH)
  message(FATAL_ERROR "GDPNET_PORTABLE=ON needs -DGDPNET_NATIVE_ARCH=OFF: the portable module "
                      "must not be tuned to this machine's CPU (the toolchain sets the target CPU)")
endif()
if(GDPNET_BUILD_TESTS)
  message(FATAL_ERROR "GDPNET_PORTABLE=ON builds the Python module only: configure with "
                      "-DGDPNET_BUILD_TESTS=OFF (the test suites use the system's libraries)")
endif()
if(GDPNET_WITH_ESPEAK)
  message(FATAL_ERROR "GDPNET_PORTABLE=ON has no espeak-ng: configure with -DGDPNET_WITH_ESPEAK=OFF")
endif()

set(GDPNET_DEPS_PREFIX "" CACHE PATH "Dependencies built by scripts/build_portable.sh")
set(GDPNET_HEADERS_DIR "" CACHE PATH "Header-only libraries for the portable build (eigen3, nlohmann, pybind11)")
set(GDPNET_PYTHON_INCLUDE "" CACHE PATH "CPython headers (the folder holding Python.h)")
set(GDPNET_PYTHON_EXT_SUFFIX ".cpython-311-x86_64-linux-gnu.so" CACHE STRING "File suffix of the extension module")
set(GDPNET_PORTABLE_TARGET "manylinux_2_28_x86_64" CACHE STRING "The platform the module is built for (build_info)")

function(gdpnet_portable_require path what)
  if(NOT EXISTS "${path}")
    message(FATAL_ERROR "GDPNET_PORTABLE: ${what} not found at ${path} "
                        "(scripts/build_portable.sh builds and passes it)")
  endif()
endfunction()
set(_inc "${GDPNET_DEPS_PREFIX}/include")
set(_lib "${GDPNET_DEPS_PREFIX}/lib")
gdpnet_portable_require("${_inc}/omp.h" "LLVM's OpenMP runtime (omp.h)")
gdpnet_portable_require("${_lib}/libomp.a" "LLVM's OpenMP runtime (libomp.a)")
gdpnet_portable_require("${_lib}/libOpenMeshCore.a" "OpenMesh")
gdpnet_portable_require("${_lib}/libOpenMeshTools.a" "OpenMesh")
gdpnet_portable_require("${_lib}/libsoxr.a" "libsoxr")
gdpnet_portable_require("${_lib}/libsndfile.so" "libsndfile")
gdpnet_portable_require("${_inc}/sndfile.h" "libsndfile's header")
gdpnet_portable_require("${GDPNET_HEADERS_DIR}/eigen3/Eigen/Core" "Eigen")
gdpnet_portable_require("${GDPNET_HEADERS_DIR}/nlohmann/json.hpp" "nlohmann/json")
gdpnet_portable_require("${GDPNET_HEADERS_DIR}/pybind11/pybind11.h" "pybind11")
gdpnet_portable_require("${GDPNET_PYTHON_INCLUDE}/Python.h" "CPython's headers")

add_library(Eigen3::Eigen INTERFACE IMPORTED)
set_target_properties(Eigen3::Eigen PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${GDPNET_HEADERS_DIR}/eigen3")
add_library(nlohmann_json::nlohmann_json INTERFACE IMPORTED)
set_target_properties(nlohmann_json::nlohmann_json PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${GDPNET_HEADERS_DIR}")

# LLVM's OpenMP runtime, linked statically. glibc 2.28 keeps pthread, dlopen and shm_open
# in libpthread, libdl and librt.
add_library(OpenMP::OpenMP_CXX STATIC IMPORTED)
set_target_properties(OpenMP::OpenMP_CXX PROPERTIES
  IMPORTED_LOCATION "${_lib}/libomp.a"
  INTERFACE_INCLUDE_DIRECTORIES "${_inc}"
  INTERFACE_COMPILE_OPTIONS "-fopenmp"
  INTERFACE_LINK_LIBRARIES "pthread;dl;rt")

# OM_STATIC_BUILD: MeshIO.hh then references OpenMesh's reader and writer instances, which
# a static library would otherwise leave out (no PLY/OBJ support at run time).
add_library(OpenMeshCore STATIC IMPORTED)
set_target_properties(OpenMeshCore PROPERTIES
  IMPORTED_LOCATION "${_lib}/libOpenMeshCore.a" INTERFACE_INCLUDE_DIRECTORIES "${_inc}"
  INTERFACE_COMPILE_DEFINITIONS OM_STATIC_BUILD)
add_library(OpenMeshTools STATIC IMPORTED)
set_target_properties(OpenMeshTools PROPERTIES
  IMPORTED_LOCATION "${_lib}/libOpenMeshTools.a" INTERFACE_LINK_LIBRARIES OpenMeshCore)

add_library(PkgConfig::SOXR STATIC IMPORTED)
set_target_properties(PkgConfig::SOXR PROPERTIES
  IMPORTED_LOCATION "${_lib}/libsoxr.a" INTERFACE_INCLUDE_DIRECTORIES "${_inc}" INTERFACE_LINK_LIBRARIES m)
# libsndfile stays a shared library (LGPL): the wheel carries it in gdpnet.libs/.
add_library(PkgConfig::SNDFILE SHARED IMPORTED)
set_target_properties(PkgConfig::SNDFILE PROPERTIES
  IMPORTED_LOCATION "${_lib}/libsndfile.so" IMPORTED_SONAME "libsndfile.so.1"
  INTERFACE_INCLUDE_DIRECTORIES "${_inc}")
unset(_inc)
unset(_lib)

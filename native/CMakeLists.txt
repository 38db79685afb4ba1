# One folder per concern (src/ mirrors include/gdpnet/): layers/ and optim/ (Adam, weight
# initialisation) shared by both networks, model/ (the GDPnet network, its trainer and
# file format), mgcn/ (the geometry autoencoder), io/ (audio, features, meshes), synth/
# (the synthetic corpus).
file(GLOB_RECURSE GDPNET_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(gdpnet_core STATIC ${GDPNET_CORE_SOURCES})
target_include_directories(gdpnet_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                       PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(gdpnet_core PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json
                                         OpenMeshCore OpenMeshTools PkgConfig::SNDFILE PkgConfig::SOXR)
if(GDPNET_WITH_ESPEAK)
  target_link_libraries(gdpnet_core PUBLIC PkgConfig::ESPEAK)
else()
  # gdpnet.synthesize then raises RuntimeError saying this build has no synthesiser.
  set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/synth/speech.cpp PROPERTIES COMPILE_DEFINITIONS GDPNET_WITH_ESPEAK=0)
endif()
target_compile_options(gdpnet_core PRIVATE ${GDPNET_WARNINGS} PUBLIC ${GDPNET_OPT_FLAGS})
# All parallelism is the core's own (see gdpnet/parallel.h): Eigen stays single-threaded.
target_compile_definitions(gdpnet_core PUBLIC GDPNET_VERSION="${PROJECT_VERSION}" EIGEN_DONT_PARALLELIZE)

# The bindings: python/convert.h shared by one file per area, module.cpp registering them.
file(GLOB GDPNET_PYTHON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/*.cpp)
if(GDPNET_BUILD_PYTHON AND GDPNET_PORTABLE)
  # The distributable module: pybind11 and CPython headers from the portable build's own
  # folders (cmake/PortableDeps.cmake); one exported symbol; the C++ and OpenMP runtimes
  # inside it stay local (cmake/portable_exports.map).
  # libcxx_float_input.cpp: libc++'s streams would refuse subnormal numbers in OBJ/PLY files.
  add_library(_native MODULE ${GDPNET_PYTHON_SOURCES}
              ${PROJECT_SOURCE_DIR}/scripts/portable/libcxx_float_input.cpp)
  target_include_directories(_native SYSTEM PRIVATE ${GDPNET_HEADERS_DIR} ${GDPNET_PYTHON_INCLUDE})
  set_target_properties(_native PROPERTIES PREFIX "" SUFFIX "${GDPNET_PYTHON_EXT_SUFFIX}"
                        CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
  target_link_options(_native PRIVATE
    "-Wl,--version-script=${PROJECT_SOURCE_DIR}/cmake/portable_exports.map" -Wl,--no-undefined-version -s)
  set_property(TARGET _native APPEND PROPERTY LINK_DEPENDS ${PROJECT_SOURCE_DIR}/cmake/portable_exports.map)
  # gdpnet._native.build_info["target"] (the developer build says "native").
  target_compile_definitions(_native PRIVATE GDPNET_TARGET="${GDPNET_PORTABLE_TARGET}")
elseif(GDPNET_BUILD_PYTHON)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 REQUIRED CONFIG)
  pybind11_add_module(_native MODULE ${GDPNET_PYTHON_SOURCES})
endif()
if(GDPNET_BUILD_PYTHON)
  target_link_libraries(_native PRIVATE gdpnet_core)
  target_compile_options(_native PRIVATE ${GDPNET_WARNINGS})
  # In-tree build: the module lands inside the package at the repository root, so
  # `python3 -m gdpnet` works from the checkout (see README, "How the module is found").
  set(GDPNET_PACKAGE_DIR "${PROJECT_SOURCE_DIR}/gdpnet" CACHE PATH "Where _native is placed")
  set_target_properties(_native PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${GDPNET_PACKAGE_DIR})
endif()

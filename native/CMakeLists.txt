file(GLOB GDPNET_CORE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/layers/*.cpp)
add_library(gdpnet_core STATIC ${GDPNET_CORE_SOURCES})
target_include_directories(gdpnet_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                       PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(gdpnet_core PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json
                                         OpenMeshCore OpenMeshTools PkgConfig::SNDFILE PkgConfig::SOXR PkgConfig::ESPEAK)
target_compile_options(gdpnet_core PRIVATE ${GDPNET_WARNINGS} PUBLIC ${GDPNET_OPT_FLAGS})
# All parallelism is the core's own (see gdpnet/parallel.h): Eigen stays single-threaded.
target_compile_definitions(gdpnet_core PUBLIC GDPNET_VERSION="${PROJECT_VERSION}" EIGEN_DONT_PARALLELIZE)

if(GDPNET_BUILD_PYTHON)
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 REQUIRED CONFIG)
  pybind11_add_module(_native MODULE ${CMAKE_CURRENT_SOURCE_DIR}/python/module.cpp
                    ${CMAKE_CURRENT_SOURCE_DIR}/python/mgcn_bindings.cpp)
  target_link_libraries(_native PRIVATE gdpnet_core)
  target_compile_options(_native PRIVATE ${GDPNET_WARNINGS})
  # In-tree build: the module lands inside the package at the repository root, so
  # `python3 -m gdpnet` works from the checkout (see README, "How the module is found").
  set(GDPNET_PACKAGE_DIR "${PROJECT_SOURCE_DIR}/gdpnet" CACHE PATH "Where _native is placed")
  set_target_properties(_native PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${GDPNET_PACKAGE_DIR})
endif()

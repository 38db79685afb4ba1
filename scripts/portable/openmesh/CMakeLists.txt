# OpenMesh's Core (mesh kernel, PLY/OBJ/OFF/STL/OM readers and writers) and the one
# compiled file of its Tools that gdpnet uses (the decimater's observer; the decimater
# itself is templates), as static libraries for the portable module. Built from
# OpenMesh's own source tree (OPENMESH_SOURCE_DIR) by scripts/portable/build_deps.sh:
# OpenMesh's CMake would also build every Tools module and each library twice.
cmake_minimum_required(VERSION 3.18)
project(gdpnet_openmesh LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

set(OPENMESH_SOURCE_DIR "" CACHE PATH "OpenMesh's source tree (the folder with src/OpenMesh)")
set(_om ${OPENMESH_SOURCE_DIR}/src/OpenMesh)
if(NOT EXISTS ${_om}/Core/IO/MeshIO.hh)
  message(FATAL_ERROR "OPENMESH_SOURCE_DIR=${OPENMESH_SOURCE_DIR} is not OpenMesh's source tree")
endif()

# Every non-template source of Core, as OpenMesh's own build takes them ("...T.cc" files
# are template definitions that the headers include).
file(GLOB_RECURSE _core_sources ${_om}/Core/*.cc)
list(FILTER _core_sources EXCLUDE REGEX "T\\.cc$")
add_library(OpenMeshCore STATIC ${_core_sources})
add_library(OpenMeshTools STATIC ${_om}/Tools/Decimater/Observer.cc)
foreach(t OpenMeshCore OpenMeshTools)
  target_include_directories(${t} PRIVATE ${OPENMESH_SOURCE_DIR}/src)
  # INCLUDE_TEMPLATES: as OpenMesh builds itself (template bodies come with the headers).
  target_compile_definitions(${t} PRIVATE INCLUDE_TEMPLATES)
  target_compile_options(${t} PRIVATE -w)
endforeach()

install(TARGETS OpenMeshCore OpenMeshTools ARCHIVE DESTINATION lib)
# The headers, with the template definitions they include.
install(DIRECTORY ${_om}/Core ${_om}/Tools DESTINATION include/OpenMesh
        FILES_MATCHING PATTERN "*.hh" PATTERN "*.h" PATTERN "*.inl" PATTERN "*T.cc")

# Fuzz targets of the readers of untrusted input (one *_fuzz.cpp per reader).
#
# GDPNET_FUZZ=ON (clang only, scripts/fuzz.sh, build-fuzz/): the sources the readers
# need are compiled again into gdpnet_fuzz_core with libFuzzer coverage, ASan and
# UBSan, and every target is linked with libFuzzer (fuzz_<target>).
# Otherwise (the normal build, any compiler): every target is linked with
# replay_main.cpp against gdpnet_core (fuzz_replay_<target>), and CTest replays
# fuzz/corpus/<target> and fuzz/regressions/<target> through it (label "fuzz").
set(GDPNET_FUZZ_TARGETS safetensors model checkpoint mgcn mesh_ply mesh_obj audio config_json)

if(GDPNET_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "GDPNET_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  set(GDPNET_SANITIZE -fsanitize=address,undefined -fno-sanitize-recover=all)
  # Only what the readers reach: no speech synthesis, retargeting or audio features.
  file(GLOB GDPNET_FUZZ_CORE_SOURCES CONFIGURE_DEPENDS
       ${PROJECT_SOURCE_DIR}/native/src/layers/*.cpp ${PROJECT_SOURCE_DIR}/native/src/mgcn/*.cpp
       ${PROJECT_SOURCE_DIR}/native/src/model/*.cpp ${PROJECT_SOURCE_DIR}/native/src/optim/*.cpp)
  list(APPEND GDPNET_FUZZ_CORE_SOURCES ${PROJECT_SOURCE_DIR}/native/src/io/audio.cpp
       ${PROJECT_SOURCE_DIR}/native/src/io/mesh.cpp)
  # The parsers run optimised (-O1); the numeric code the loaders only construct
  # (layers, optimiser, network, PCA) is compiled at -O0, which on Eigen-heavy files
  # takes a fraction of the compile time and still carries coverage and sanitizers.
  set(GDPNET_FUZZ_PARSERS io/audio.cpp io/mesh.cpp model/safetensors.cpp model/config_json.cpp
      model/config.cpp model/model.cpp model/trainer.cpp mgcn/mgcn.cpp mgcn/mesh_hierarchy.cpp)
  foreach(src IN LISTS GDPNET_FUZZ_CORE_SOURCES)
    file(RELATIVE_PATH rel ${PROJECT_SOURCE_DIR}/native/src ${src})
    if(rel IN_LIST GDPNET_FUZZ_PARSERS)
      set_source_files_properties(${src} PROPERTIES COMPILE_OPTIONS -O1)
    else()
      set_source_files_properties(${src} PROPERTIES COMPILE_OPTIONS -O0)
    endif()
  endforeach()
  add_library(gdpnet_fuzz_core STATIC ${GDPNET_FUZZ_CORE_SOURCES})
  target_include_directories(gdpnet_fuzz_core PUBLIC ${PROJECT_SOURCE_DIR}/native/include
                                              PRIVATE ${PROJECT_SOURCE_DIR}/native/src)
  target_link_libraries(gdpnet_fuzz_core PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json
                                                OpenMeshCore OpenMeshTools PkgConfig::SNDFILE PkgConfig::SOXR)
  target_compile_definitions(gdpnet_fuzz_core PUBLIC GDPNET_VERSION="${PROJECT_VERSION}" EIGEN_DONT_PARALLELIZE)
  target_compile_options(gdpnet_fuzz_core PUBLIC -gline-tables-only -fno-omit-frame-pointer
                         -fsanitize=fuzzer-no-link ${GDPNET_SANITIZE})
  target_link_options(gdpnet_fuzz_core PUBLIC ${GDPNET_SANITIZE})
  foreach(t IN LISTS GDPNET_FUZZ_TARGETS)
    add_executable(fuzz_${t} ${CMAKE_CURRENT_SOURCE_DIR}/${t}_fuzz.cpp)
    target_link_libraries(fuzz_${t} PRIVATE gdpnet_fuzz_core)
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
    list(APPEND GDPNET_FUZZ_EXES fuzz_${t})
  endforeach()
  add_custom_target(fuzz_targets DEPENDS ${GDPNET_FUZZ_EXES})
else()
  add_library(gdpnet_fuzz_replay_main OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/replay_main.cpp)
  foreach(t IN LISTS GDPNET_FUZZ_TARGETS)
    add_executable(fuzz_replay_${t} ${CMAKE_CURRENT_SOURCE_DIR}/${t}_fuzz.cpp
                   $<TARGET_OBJECTS:gdpnet_fuzz_replay_main>)
    target_link_libraries(fuzz_replay_${t} PRIVATE gdpnet_core)
    target_compile_options(fuzz_replay_${t} PRIVATE ${GDPNET_WARNINGS})
    add_test(NAME fuzz_replay_${t}
             COMMAND fuzz_replay_${t} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t}
                     ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${t})
    set_tests_properties(fuzz_replay_${t} PROPERTIES LABELS fuzz TIMEOUT 300)
  endforeach()
endif()

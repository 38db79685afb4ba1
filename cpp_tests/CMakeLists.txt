find_package(GTest REQUIRED CONFIG)
include(GoogleTest)
file(GLOB GDPNET_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(gdpnet_tests ${GDPNET_TEST_SOURCES})
target_link_libraries(gdpnet_tests PRIVATE gdpnet_core GTest::gtest GTest::gtest_main)
target_compile_options(gdpnet_tests PRIVATE ${GDPNET_WARNINGS})
target_compile_definitions(gdpnet_tests PRIVATE
  GDPNET_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
gtest_discover_tests(gdpnet_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# Python tests of the module (pytest under Debian's python3, which has NumPy).
if(GDPNET_BUILD_PYTHON)
  add_test(NAME python_tests
           COMMAND ${Python_EXECUTABLE} -m pytest -q ${PROJECT_SOURCE_DIR}/tests
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(python_tests PROPERTIES
    ENVIRONMENT "PYTHONPATH=${PROJECT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1" TIMEOUT 900)
endif()

# Benchmark of the bounded-memory PCA at VOCASET scale (not a test: prints JSON lines).
add_executable(gdpnet_bench_pca ${CMAKE_CURRENT_SOURCE_DIR}/bench_pca_main.cpp)
target_link_libraries(gdpnet_bench_pca PRIVATE gdpnet_core)

# Benchmark of the MGCN geometry autoencoder at VOCASET scale (prints JSON lines).
add_executable(gdpnet_bench_mgcn ${CMAKE_CURRENT_SOURCE_DIR}/bench_mgcn_main.cpp)
target_link_libraries(gdpnet_bench_mgcn PRIVATE gdpnet_core)

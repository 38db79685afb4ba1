# Blender tests: real Blender, headless (blender -b --factory-startup). Off without Blender.
#   ctest --test-dir build -R blender --output-on-failure
find_program(BLENDER_EXECUTABLE blender)
if(NOT BLENDER_EXECUTABLE)
  message(STATUS "Blender not found: the blender_* tests are not registered")
  return()
endif()

set(GDPNET_BLENDER_FIXTURES ${CMAKE_CURRENT_BINARY_DIR}/fixtures)
set(GDPNET_BLENDER_ENV "PYTHONPATH=${PROJECT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1")

# Inputs shared by the tests (model, speech, meshes, damaged files): written once per run.
add_test(NAME blender_fixtures
         COMMAND ${Python_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/make_fixtures.py ${GDPNET_BLENDER_FIXTURES})
set_tests_properties(blender_fixtures PROPERTIES FIXTURES_SETUP gdpnet_blender_inputs
                     ENVIRONMENT "${GDPNET_BLENDER_ENV}" TIMEOUT 120)

# A test script run inside Blender.
function(gdpnet_blender_test name script)
  add_test(NAME blender_${name}
           COMMAND ${BLENDER_EXECUTABLE} -b --factory-startup --python-exit-code 1
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/${script} -- --fixtures ${GDPNET_BLENDER_FIXTURES} ${ARGN})
  set_tests_properties(blender_${name} PROPERTIES FIXTURES_REQUIRED gdpnet_blender_inputs
                       ENVIRONMENT "${GDPNET_BLENDER_ENV}" TIMEOUT 300)
endfunction()

# A driver (Python) that runs Blender as subprocesses.
function(gdpnet_blender_driver name script)
  add_test(NAME blender_${name}
           COMMAND ${Python_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/${script}
                   --fixtures ${GDPNET_BLENDER_FIXTURES} --blender ${BLENDER_EXECUTABLE})
  set_tests_properties(blender_${name} PROPERTIES FIXTURES_REQUIRED gdpnet_blender_inputs
                       ENVIRONMENT "${GDPNET_BLENDER_ENV}" TIMEOUT 300)
endfunction()

gdpnet_blender_test(exact_basis test_exact.py --mode basis)
gdpnet_blender_test(exact_per_frame test_exact.py --mode per-frame)
gdpnet_blender_test(ownership test_ownership.py)
gdpnet_blender_test(errors test_errors.py)
gdpnet_blender_driver(headless test_headless.py)
gdpnet_blender_driver(addon_zip test_zip.py)

# The interactive (modal) bake needs a window: run under a virtual X server where there is one.
find_program(XVFB_RUN xvfb-run)
if(XVFB_RUN)
  add_test(NAME blender_modal
           COMMAND ${XVFB_RUN} -a ${BLENDER_EXECUTABLE} --factory-startup --enable-event-simulate
                   --python-exit-code 1 -P ${CMAKE_CURRENT_SOURCE_DIR}/test_modal.py
                   -- --fixtures ${GDPNET_BLENDER_FIXTURES})
  set_tests_properties(blender_modal PROPERTIES FIXTURES_REQUIRED gdpnet_blender_inputs
                       ENVIRONMENT "${GDPNET_BLENDER_ENV}" TIMEOUT 120)
else()
  message(STATUS "xvfb-run not found: blender_modal (the interactive bake) is not registered")
endif()

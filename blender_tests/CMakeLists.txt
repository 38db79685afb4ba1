# Blender tests: every test runs once per Blender found at configure time, named by it:
#   blender-X.Y_<test>  the Blender program on PATH (Debian's blender 3.4.1): blender -b --factory-startup
#   bpy-X.Y_<test>      each Python with PyPI's bpy module (scripts/bpy_envs.sh makes them)
# Labels: "blender" (all of them) and one per Blender ("blender-3.4", "bpy-4.5"):
#   ctest --test-dir build -L blender --output-on-failure      # every version
#   ctest --test-dir build -L bpy-4.5 --output-on-failure      # one version
# The bpy Pythons are those `scripts/bpy_envs.sh --list` prints, unless GDPNET_BPY_PYTHONS
# names others (a ;-list). Reconfigure (cmake -S . -B build) after making new environments.
set(GDPNET_BPY_PYTHONS "" CACHE STRING
    "Pythons with the bpy module to run the Blender tests in (;-list; empty: scripts/bpy_envs.sh --list)")

set(GDPNET_BLENDER_FIXTURES ${CMAKE_CURRENT_BINARY_DIR}/fixtures)
set(GDPNET_BLENDER_ENV "PYTHONPATH=${PROJECT_SOURCE_DIR};PYTHONDONTWRITEBYTECODE=1")
set(GDPNET_BLENDER_SRC ${CMAKE_CURRENT_SOURCE_DIR})

# --- which Blenders ------------------------------------------------------------------------
set(GDPNET_BLENDER_RUNNERS)  # entries "<label>|<PROGRAM or MODULE>|<executable>|<X.Y>"

find_program(BLENDER_EXECUTABLE blender)
if(BLENDER_EXECUTABLE)
  execute_process(COMMAND ${BLENDER_EXECUTABLE} --version OUTPUT_VARIABLE _out ERROR_QUIET
                  RESULT_VARIABLE _rc TIMEOUT 120)
  if(_rc EQUAL 0 AND _out MATCHES "Blender ([0-9]+)\\.([0-9]+)")
    set(_v "${CMAKE_MATCH_1}.${CMAKE_MATCH_2}")
    list(APPEND GDPNET_BLENDER_RUNNERS "blender-${_v}|PROGRAM|${BLENDER_EXECUTABLE}|${_v}")
    message(STATUS "Blender tests: ${BLENDER_EXECUTABLE} is Blender ${_v} (tests blender-${_v}_*)")
  else()
    message(STATUS "Blender tests: ${BLENDER_EXECUTABLE} --version failed: no blender-X.Y_* tests")
  endif()
else()
  message(STATUS "Blender tests: no Blender program on PATH: no blender-X.Y_* tests")
endif()

set(_envs_script ${PROJECT_SOURCE_DIR}/scripts/bpy_envs.sh)
set(_wanted)  # versions scripts/bpy_envs.sh makes, to name the missing ones
if(EXISTS ${_envs_script})
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_envs_script})
  file(STRINGS ${_envs_script} _line REGEX "^VERSIONS=\\(")
  string(REGEX MATCHALL "[0-9]+\\.[0-9]+\\.[0-9]+" _wanted "${_line}")
endif()
if(GDPNET_BPY_PYTHONS)
  set(_pythons ${GDPNET_BPY_PYTHONS})
elseif(EXISTS ${_envs_script})
  execute_process(COMMAND bash ${_envs_script} --list OUTPUT_VARIABLE _list ERROR_QUIET TIMEOUT 60)
  string(REGEX REPLACE "\n+$" "" _list "${_list}")
  string(REPLACE "\n" ";" _pythons "${_list}")
  # a new environment changes the folder they live in: configure again then
  if(DEFINED ENV{GDPNET_BPY_ROOT})
    set(_root $ENV{GDPNET_BPY_ROOT})
  else()
    set(_root $ENV{HOME}/.cache/gdpnet/bpy)
  endif()
  if(IS_DIRECTORY ${_root})
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_root})
  endif()
else()
  set(_pythons)
endif()

set(_found)
foreach(_py IN LISTS _pythons)
  execute_process(COMMAND ${_py} -c "import importlib.metadata as m; print(m.version('bpy'))"
                  OUTPUT_VARIABLE _ver ERROR_QUIET RESULT_VARIABLE _rc TIMEOUT 60)
  string(STRIP "${_ver}" _ver)
  if(_rc EQUAL 0 AND _ver MATCHES "^([0-9]+)\\.([0-9]+)")
    set(_v "${CMAKE_MATCH_1}.${CMAKE_MATCH_2}")
    list(APPEND GDPNET_BLENDER_RUNNERS "bpy-${_v}|MODULE|${_py}|${_v}")
    list(APPEND _found ${_ver})
    message(STATUS "Blender tests: ${_py} has bpy ${_ver} (tests bpy-${_v}_*)")
  else()
    message(STATUS "Blender tests: ${_py} has no bpy module: skipped")
  endif()
endforeach()
if(NOT GDPNET_BPY_PYTHONS)
  foreach(_ver IN LISTS _wanted)
    if(NOT _ver IN_LIST _found)
      string(REGEX MATCH "^[0-9]+\\.[0-9]+" _v "${_ver}")
      message(STATUS "Blender tests: bpy ${_ver} is not installed (bash scripts/bpy_envs.sh makes it): "
                     "no bpy-${_v}_* tests")
    endif()
  endforeach()
endif()

if(NOT GDPNET_BLENDER_RUNNERS)
  message(STATUS "Blender tests: no Blender at all: the Blender tests are not registered")
  return()
endif()

# --- the tests -------------------------------------------------------------------------------
# Inputs shared by the tests of every Blender (model, speech, meshes, damaged files): written
# once per run; each test makes its own temporary folders.
add_test(NAME blender_fixtures
         COMMAND ${Python_EXECUTABLE} ${GDPNET_BLENDER_SRC}/make_fixtures.py ${GDPNET_BLENDER_FIXTURES})
set_tests_properties(blender_fixtures PROPERTIES FIXTURES_SETUP gdpnet_blender_inputs
                     ENVIRONMENT "${GDPNET_BLENDER_ENV}" TIMEOUT 120 LABELS blender)

# A Blender program built against the system's Python (Debian's) finds that Python's home
# through PATH: the folder of Python_EXECUTABLE goes first, so that another python3 on PATH
# (pyenv's, a venv's) cannot take its place.
get_filename_component(GDPNET_SYSTEM_PYTHON_DIR ${Python_EXECUTABLE} DIRECTORY)

function(_gdpnet_blender_props test label kind)
  set(env "${GDPNET_BLENDER_ENV}")
  if(kind STREQUAL MODULE)
    # the module has no --factory-startup: a user folder of the test's own keeps it factory-fresh
    list(APPEND env "BLENDER_USER_RESOURCES=${CMAKE_CURRENT_BINARY_DIR}/user/${test}")
  endif()
  set_tests_properties(${test} PROPERTIES FIXTURES_REQUIRED gdpnet_blender_inputs
                       ENVIRONMENT "${env}" TIMEOUT 300 LABELS "blender;${label}"
                       ENVIRONMENT_MODIFICATION "PATH=path_list_prepend:${GDPNET_SYSTEM_PYTHON_DIR}")
endfunction()

# A test script run inside Blender: blender -b ... -P script -- ARGS, or python script -- ARGS.
function(gdpnet_blender_test label kind exe name script)
  if(kind STREQUAL PROGRAM)
    set(cmd ${exe} -b --factory-startup --python-exit-code 1 -P ${GDPNET_BLENDER_SRC}/${script})
  else()
    set(cmd ${exe} ${GDPNET_BLENDER_SRC}/${script})
  endif()
  add_test(NAME ${label}_${name} COMMAND ${cmd} -- --fixtures ${GDPNET_BLENDER_FIXTURES} ${ARGN})
  _gdpnet_blender_props(${label}_${name} ${label} ${kind})
endfunction()

# A driver (Python) that runs the Blender program, or a Python with bpy, as subprocesses.
function(gdpnet_blender_driver label kind exe name script)
  if(kind STREQUAL PROGRAM)
    set(run --blender ${exe})
  else()
    set(run --bpy-python ${exe})
  endif()
  add_test(NAME ${label}_${name}
           COMMAND ${Python_EXECUTABLE} ${GDPNET_BLENDER_SRC}/${script} --fixtures ${GDPNET_BLENDER_FIXTURES} ${run}
                   ${ARGN})
  _gdpnet_blender_props(${label}_${name} ${label} ${kind})
endfunction()

find_program(XVFB_RUN xvfb-run)
set(_program)  # the Blender program: the bpy versions reopen and re-bake a .blend it baked
set(_program_v)
foreach(_runner IN LISTS GDPNET_BLENDER_RUNNERS)
  string(REPLACE "|" ";" _r "${_runner}")
  list(GET _r 0 _label)
  list(GET _r 1 _kind)
  list(GET _r 2 _exe)
  list(GET _r 3 _v)
  gdpnet_blender_test(${_label} ${_kind} ${_exe} exact_basis test_exact.py --mode basis)
  gdpnet_blender_test(${_label} ${_kind} ${_exe} exact_per_frame test_exact.py --mode per-frame)
  gdpnet_blender_test(${_label} ${_kind} ${_exe} ownership test_ownership.py)
  gdpnet_blender_test(${_label} ${_kind} ${_exe} retarget test_retarget.py)
  gdpnet_blender_test(${_label} ${_kind} ${_exe} errors test_errors.py)
  gdpnet_blender_test(${_label} ${_kind} ${_exe} background test_background.py)
  gdpnet_blender_test(${_label} ${_kind} ${_exe} preview test_preview.py)
  gdpnet_blender_test(${_label} ${_kind} ${_exe} save_faults test_save_faults.py)
  if(_kind STREQUAL PROGRAM)
    set(_program ${_exe})
    set(_program_v ${_v})
    gdpnet_blender_driver(${_label} ${_kind} ${_exe} headless test_headless.py)
  elseif(_program AND _program_v VERSION_LESS _v)
    gdpnet_blender_driver(${_label} ${_kind} ${_exe} headless test_headless.py --from-blender ${_program})
  else()
    gdpnet_blender_driver(${_label} ${_kind} ${_exe} headless test_headless.py)
  endif()
  if(_kind STREQUAL PROGRAM AND _v VERSION_LESS 4.2)
    # the legacy add-on zip (Preferences > Add-ons > Install); 4.2+ installs extensions
    gdpnet_blender_driver(${_label} ${_kind} ${_exe} addon_zip test_zip.py)
  endif()
  if(_kind STREQUAL MODULE AND NOT _v VERSION_LESS 4.2 AND EXISTS ${GDPNET_BLENDER_SRC}/test_extension.py)
    add_test(NAME ${_label}_extension
             COMMAND ${Python_EXECUTABLE} ${GDPNET_BLENDER_SRC}/test_extension.py
                     --fixtures ${GDPNET_BLENDER_FIXTURES} --bpy-python ${_exe})
    _gdpnet_blender_props(${_label}_extension ${_label} ${_kind})
  endif()
  # The interactive (modal) bake needs a window: the program under a virtual X server. The bpy
  # module has no window; its background test covers the prediction thread and the writing.
  if(_kind STREQUAL PROGRAM)
    if(XVFB_RUN)
      add_test(NAME ${_label}_modal
               COMMAND ${XVFB_RUN} -a ${_exe} --factory-startup --enable-event-simulate
                       --python-exit-code 1 -P ${GDPNET_BLENDER_SRC}/test_modal.py
                       -- --fixtures ${GDPNET_BLENDER_FIXTURES})
      _gdpnet_blender_props(${_label}_modal ${_label} ${_kind})
      set_tests_properties(${_label}_modal PROPERTIES TIMEOUT 120)
    else()
      message(STATUS "Blender tests: xvfb-run not found: ${_label}_modal (the interactive bake) is not registered")
    endif()
  endif()
endforeach()

# Sanitizer builds (scripts/sanitize.sh): GDPNET_SANITIZE picks the instrumentation that
# every target (core, tests, Python module) is compiled and linked with.
#   ""        none (the default)
#   address   AddressSanitizer + UndefinedBehaviorSanitizer; undefined behaviour stops the
#             process at its first report instead of printing and going on
#   thread    ThreadSanitizer; with clang and LLVM's libomp its OpenMP runtime tells TSan
#             about OpenMP's own synchronisation (GCC's libgomp does not: false reports)
# A Python module built this way needs the sanitizer's runtime loaded first
# (LD_PRELOAD), as scripts/sanitize.sh does.
set(GDPNET_SANITIZE "" CACHE STRING "Sanitizer instrumentation: empty, address or thread")
set_property(CACHE GDPNET_SANITIZE PROPERTY STRINGS "" address thread)

# gdpnet_sanitize_glue(targets...): the test suite and the bindings are compiled at -O0
# (instrumented all the same). Their own code does little work at run time (the core,
# optimised, does it), and unoptimised they build several times faster than at -O1.
function(gdpnet_sanitize_glue)
  if(GDPNET_SANITIZE)
    foreach(t IN LISTS ARGN)
      if(TARGET ${t})
        target_compile_options(${t} PRIVATE -O0)
      endif()
    endforeach()
  endif()
endfunction()

if(GDPNET_SANITIZE STREQUAL "")
  return()
elseif(GDPNET_SANITIZE STREQUAL "address")
  set(GDPNET_SANITIZE_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=undefined
                            -fno-omit-frame-pointer)
elseif(GDPNET_SANITIZE STREQUAL "thread")
  set(GDPNET_SANITIZE_FLAGS -fsanitize=thread -fno-omit-frame-pointer)
else()
  message(FATAL_ERROR "GDPNET_SANITIZE is '${GDPNET_SANITIZE}': it must be empty, 'address' or 'thread'")
endif()
if(GDPNET_PORTABLE)
  message(FATAL_ERROR "GDPNET_SANITIZE=${GDPNET_SANITIZE} is for developer builds: the portable module (GDPNET_PORTABLE) cannot be instrumented")
endif()
add_compile_options(${GDPNET_SANITIZE_FLAGS})
add_link_options(${GDPNET_SANITIZE_FLAGS})
# clang links its sanitizer runtime into executables only. With ASan the Python module
# names the shared runtime, the one scripts/sanitize.sh preloads into python3. TSan's
# shared runtime cannot be preloaded (it crashes in libstdc++'s start-up), so there the
# module leaves the runtime's symbols to the process: scripts/sanitize.sh runs Python
# through a small TSan-linked launcher that carries the runtime.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang" AND GDPNET_SANITIZE STREQUAL "address")
  string(APPEND CMAKE_MODULE_LINKER_FLAGS " -shared-libsan")
endif()
message(STATUS "gdpnet: sanitizer build (${GDPNET_SANITIZE}): ${GDPNET_SANITIZE_FLAGS}")


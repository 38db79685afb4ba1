/* python3 as a ThreadSanitizer executable, for scripts/sanitize.sh.
 *
 * TSan's runtime must start before any library does, which only an executable linked with
 * -fsanitize=thread arranges; preloading the runtime into /usr/bin/python3 crashes. This
 * program is CPython's own main (Py_BytesMain) linked that way, so the instrumented
 * module gdpnet._native finds the runtime in the process. Build:
 *   clang-14 -fsanitize=thread $(python3-config --includes) sanitize_python.c \
 *            $(python3-config --ldflags --embed) -o python3-tsan
 */
#include <Python.h>

int main(int argc, char** argv) { return Py_BytesMain(argc, argv); }

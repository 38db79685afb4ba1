#!/usr/bin/env bash
# Sanitizer runs of the core, the GoogleTest suite and the Python module.
#
#   bash scripts/sanitize.sh [asan|tsan|all]      (default: all)
#
# asan  clang 14, AddressSanitizer + UndefinedBehaviorSanitizer (undefined behaviour stops the
#       process), -O1 -g with assertions on (Eigen checks its indices), in build-asan/.
#       Runs the whole gdpnet_tests with leak checking, then the Python tests under
#       /usr/bin/python3 with clang's shared ASan runtime preloaded (leak checking off
#       there: CPython's own allocations would bury the module's).
#       clang rather than GCC: it compiles this code about twice as fast, and both parts
#       then share one compiler and one OpenMP runtime (LLVM's libomp).
# tsan  clang 14 + LLVM's libomp, ThreadSanitizer, in build-tsan/. libomp's OMPT tool
#       libarcher tells TSan about OpenMP's own synchronisation (GCC's libgomp cannot, and
#       gives false reports). Runs the threaded GoogleTests (predict, trainer, MGCN, Adam,
#       PCA, mesh hierarchy, concurrent mesh writes) with OMP_NUM_THREADS=4, and the
#       Python predict/train tests under build-tsan/python3-tsan (CPython's main linked
#       with TSan, scripts/sanitize_python.c). scripts/tsan.supp holds the suppressions.
#
# Each build's Python module is written into build-<part>/py/gdpnet/, a copy of the
# package that the script refreshes from gdpnet/, so the in-tree gdpnet/_native*.so of
# the developer build is left alone. Reports are written under build-<part>/reports/.
# Prints one JSON line per part: tests run and passed per suite, sanitizer reports,
# build and wall seconds. Exits non-zero when a test fails or a sanitizer reports.
#
# Environment: JOBS (build jobs, default 2), TSAN_THREADS (OpenMP threads, default 4),
# SAN_GTEST_FILTER / SAN_PYTEST_ARGS (narrow a run while investigating).
set -uo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
JOBS=${JOBS:-2}
WHAT=${1:-all}
case "$WHAT" in asan|tsan|all) ;; *) echo "usage: $0 [asan|tsan|all]" >&2; exit 2 ;; esac

gen=()
command -v ninja >/dev/null 2>&1 && ninja --version >/dev/null 2>&1 && gen=(-G Ninja)
status=0
# Waiting OpenMP threads sleep instead of spinning: the runs share the machine's cores.
export OMP_WAIT_POLICY=passive

# Python tests that do not run against the staged module, each with its reason.
PY_DESELECT=(
  # Builds and installs the distributable module (its own toolchain, no sanitizer).
  --ignore=tests/test_portable.py
  # Runs `python3 -m gdpnet check` from the repository root, which imports the in-tree
  # module, and compares its path with the staged one this process imported.
  --deselect=tests/test_check.py::test_check_runs_the_core_and_reports_the_build
)

now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { print b - a }'; }

# configure DIR COMPILER SANITIZER: a RelWithDebInfo build at -O1 with assertions.
configure() {
  local dir=$1 cxx=$2 san=$3
  mkdir -p "$dir"
  if [ ! -f "$dir/CMakeCache.txt" ]; then
    cmake -S . -B "$dir" "${gen[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" -DCMAKE_CXX_COMPILER="$cxx" \
      -DPython_EXECUTABLE=/usr/bin/python3 -DGDPNET_SANITIZE="$san" \
      -DGDPNET_PACKAGE_DIR="$ROOT/$dir/py/gdpnet" >"$dir/sanitize-configure.log" 2>&1 ||
      { cat "$dir/sanitize-configure.log" >&2; return 1; }
  fi
}

# stage DIR: DIR/py/gdpnet = the package's Python files + the sanitized module built there.
stage() {
  local py=$ROOT/$1/py
  mkdir -p "$py/gdpnet"
  find "$py/gdpnet" -mindepth 1 -maxdepth 1 ! -name '_native*.so' -exec rm -rf {} +
  (cd gdpnet && find . -mindepth 1 -maxdepth 1 ! -name '_native*.so' ! -name '_native.requires' \
     ! -name '__pycache__' -exec cp -r {} "$py/gdpnet/" \;)
  ln -sfn "$ROOT/data" "$py/data"  # gdpnet/realclips.py looks for ../data beside the package
  local got
  got=$(cd / && PYTHONPATH="$py" LD_PRELOAD="${PRELOAD:-}" ASAN_OPTIONS=detect_leaks=0 \
        "${PYEXE:-/usr/bin/python3}" -c 'import gdpnet._native as n; print(n.__file__)' 2>&1 | tail -1)
  case "$got" in
    "$py/gdpnet/"_native*.so) ;;
    *) echo "sanitize: the staged package does not import its own module: $got" >&2; return 1 ;;
  esac
}

# count_reports DIR: sanitizer reports in the log files there.
count_reports() {
  local n=0
  if compgen -G "$1/*" >/dev/null; then
    n=$(cat "$1"/* | grep -cE 'ERROR: (AddressSanitizer|LeakSanitizer)|runtime error:|WARNING: ThreadSanitizer')
  fi
  echo "$n"
}

# gtest_counts JSON: "run passed" from a --gtest_output=json file (0 0 when it is missing).
gtest_counts() {
  /usr/bin/python3 - "$1" <<'EOF'
import json, sys
try:
    d = json.load(open(sys.argv[1]))
except (OSError, ValueError):
    print(0, 0); sys.exit()
run = sum(1 for s in d["testsuites"] for t in s["testsuite"] if t.get("result") == "COMPLETED")
failed = sum(1 for s in d["testsuites"] for t in s["testsuite"] if t.get("failures"))
print(run, run - failed)
EOF
}

# pytest_counts XML: "run passed skipped" from a --junitxml file.
pytest_counts() {
  /usr/bin/python3 - "$1" <<'EOF'
import sys, xml.etree.ElementTree as ET
try:
    r = ET.parse(sys.argv[1]).getroot()
except (OSError, ET.ParseError):
    print(0, 0, 0); sys.exit()
s = r if r.tag == "testsuite" else r.find("testsuite")
tests, fail, err, skip = (int(s.get(k, 0)) for k in ("tests", "failures", "errors", "skipped"))
print(tests - skip, tests - skip - fail - err, skip)
EOF
}

run_asan() {
  local t0 dir=build-asan reports
  t0=$(now)
  reports=$ROOT/$dir/reports
  command -v clang++-14 >/dev/null || { echo "sanitize: asan needs clang-14 (scripts/setup.sh)" >&2; return 1; }
  configure "$dir" clang++-14 address || return 1
  cmake --build "$dir" --parallel "$JOBS" --target gdpnet_tests _native >"$dir/sanitize-build.log" 2>&1 ||
    { tail -40 "$dir/sanitize-build.log" >&2; return 1; }
  local tb; tb=$(now)
  rm -rf "$reports" && mkdir -p "$reports"
  local libasan; libasan=$(clang++-14 -print-file-name=libclang_rt.asan-x86_64.so)
  PRELOAD=$libasan stage "$dir" || return 1

  # The C++ suite, leaks included (but libvorbis's own, in fuzz/lsan.supp: libsndfile
  # refusing a malformed Ogg Vorbis stream leaves it, with nothing returned to free).
  LSAN_OPTIONS="suppressions=$ROOT/fuzz/lsan.supp:print_suppressions=0" \
  ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:strict_string_checks=1:detect_stack_use_after_return=1:check_initialization_order=1:log_path=$reports/gtest" \
  UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:log_path=$reports/gtest" \
    "$dir/cpp_tests/gdpnet_tests" --gtest_filter="${SAN_GTEST_FILTER:-*}" \
      --gtest_output="json:$ROOT/$dir/gtest.json" >"$dir/gtest.log" 2>&1
  local grc=$?
  read -r g_run g_pass < <(gtest_counts "$dir/gtest.json")
  local tg; tg=$(now)

  # The Python tests against the staged, sanitized module. The synthesisers festival and
  # flite run as processes of their own: third-party programs, started without the ASan
  # runtime (LD_PRELOAD would follow them, and Debian's flite 2.2 frees a voice it then
  # reads, delete_voice -> feat_present, which ASan reports as its own finding).
  rm -f "$dir/pytest.xml"
  local shims=$ROOT/$dir/engines
  mkdir -p "$shims"
  for e in festival flite; do
    printf '#!/bin/sh\nunset LD_PRELOAD\nexec %s "$@"\n' "$(command -v "$e" || echo /usr/bin/$e)" >"$shims/$e"
    chmod +x "$shims/$e"
  done
  # shellcheck disable=SC2086
  # PYTHONSAFEPATH: `python3 -m` would put the working directory (the repository, whose
  # gdpnet/ holds the plain module) ahead of PYTHONPATH.
  PATH="$shims:$PATH" LD_PRELOAD=$libasan PYTHONPATH="$ROOT/$dir/py:$ROOT" PYTHONSAFEPATH=1 PYTHONDONTWRITEBYTECODE=1 \
  ASAN_OPTIONS="detect_leaks=0:abort_on_error=0:log_path=$reports/py" \
  UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:log_path=$reports/py" \
    /usr/bin/python3 -m pytest -q -p no:cacheprovider "${PY_DESELECT[@]}" --junitxml="$dir/pytest.xml" \
      ${SAN_PYTEST_ARGS:-tests} >"$dir/pytest.log" 2>&1
  local prc=$?
  read -r p_run p_pass p_skip < <(pytest_counts "$dir/pytest.xml")
  local t1 nrep; t1=$(now); nrep=$(count_reports "$reports")
  [ "$grc" -eq 0 ] && [ "$prc" -eq 0 ] && [ "$nrep" -eq 0 ] || status=1
  printf '{"part": "asan", "compiler": "clang %s", "gtest": {"run": %d, "passed": %d, "rc": %d, "s": %.1f}, "pytest": {"run": %d, "passed": %d, "skipped": %d, "rc": %d, "s": %.1f}, "sanitizer_reports": %d, "build_s": %.1f, "wall_s": %.1f}\n' \
    "$(clang++-14 -dumpversion)" "$g_run" "$g_pass" "$grc" "$(elapsed $tb $tg)" \
    "$p_run" "$p_pass" "$p_skip" "$prc" "$(elapsed $tg $t1)" "$nrep" \
    "$(elapsed $t0 $tb)" "$(elapsed $t0 $t1)"
}

# The threaded code: predict (OpenMP chunks, concurrent callers), the trainer, MGCN
# encode/train, Adam's blocks, PCA, the mesh hierarchy, the GEMM helpers under them, and
# mesh writes from several threads.
TSAN_GTESTS='Model.*:ModelFile.*:Trainer.*:*VariantTraining*:MGCN.*:MeshHierarchy.*:Adam.*:Pca.*:Mesh.Concurrent*'
# Python: training with progress and cancel callbacks, predict from several Python threads
# (the GIL released), MGCN through the module.
TSAN_PYTESTS=(tests/test_module.py tests/test_mgcn.py)

run_tsan() {
  local t0 dir=build-tsan reports
  t0=$(now)
  reports=$ROOT/$dir/reports
  command -v clang++-14 >/dev/null || { echo "sanitize: tsan needs clang-14 (scripts/setup.sh)" >&2; return 1; }
  local archer=/usr/lib/llvm-14/lib/libarcher.so
  [ -f "$archer" ] || { echo "sanitize: tsan needs libomp-14-dev's libarcher.so (scripts/setup.sh)" >&2; return 1; }
  configure "$dir" clang++-14 thread || return 1
  cmake --build "$dir" --parallel "$JOBS" --target gdpnet_tests _native >"$dir/sanitize-build.log" 2>&1 ||
    { tail -40 "$dir/sanitize-build.log" >&2; return 1; }
  local tb; tb=$(now)
  rm -rf "$reports" && mkdir -p "$reports"
  # Python with the TSan runtime: scripts/sanitize_python.c (the runtime cannot be preloaded).
  local pyexe=$ROOT/$dir/python3-tsan
  if [ ! -x "$pyexe" ] || [ "$pyexe" -ot scripts/sanitize_python.c ]; then
    # shellcheck disable=SC2046
    clang-14 -O1 -g -fsanitize=thread $(/usr/bin/python3-config --includes) scripts/sanitize_python.c \
      $(/usr/bin/python3-config --ldflags --embed) -o "$pyexe" || return 1
  fi
  PYEXE=$pyexe stage "$dir" || return 1
  local threads=${TSAN_THREADS:-4}
  # ignore_noninstrumented_modules: accesses made inside libomp, libstdc++ and the other
  # uninstrumented libraries are not checked (libomp's own allocator and locks otherwise
  # give reports; this is the setting LLVM documents for Archer).
  local tsan_opts="suppressions=$ROOT/scripts/tsan.supp:ignore_noninstrumented_modules=1:halt_on_error=0:second_deadlock_stack=1:history_size=4"

  OMP_NUM_THREADS=$threads OMP_TOOL_LIBRARIES=$archer ARCHER_OPTIONS=verbose=1 \
  TSAN_OPTIONS="$tsan_opts:log_path=$reports/gtest" \
    "$dir/cpp_tests/gdpnet_tests" --gtest_filter="${SAN_GTEST_FILTER:-$TSAN_GTESTS}" \
      --gtest_output="json:$ROOT/$dir/gtest.json" >"$dir/gtest.log" 2>&1
  local grc=$?
  read -r g_run g_pass < <(gtest_counts "$dir/gtest.json")
  # libarcher says on start that it sees TSan; without it OpenMP's synchronisation is hidden.
  local archer_on=0
  grep -q "Archer detected OpenMP application with TSan" "$dir/gtest.log" && archer_on=1
  local tg; tg=$(now)

  rm -f "$dir/pytest.xml"
  # shellcheck disable=SC2086
  PYTHONPATH="$ROOT/$dir/py:$ROOT" PYTHONSAFEPATH=1 PYTHONDONTWRITEBYTECODE=1 \
  OMP_NUM_THREADS=$threads OMP_TOOL_LIBRARIES=$archer \
  TSAN_OPTIONS="$tsan_opts:log_path=$reports/py" \
    "$pyexe" -m pytest -q -p no:cacheprovider --junitxml="$dir/pytest.xml" \
      ${SAN_PYTEST_ARGS:-${TSAN_PYTESTS[*]}} >"$dir/pytest.log" 2>&1
  local prc=$?
  read -r p_run p_pass p_skip < <(pytest_counts "$dir/pytest.xml")
  local t1 nrep; t1=$(now); nrep=$(count_reports "$reports")
  [ "$grc" -eq 0 ] && [ "$prc" -eq 0 ] && [ "$nrep" -eq 0 ] && [ "$archer_on" -eq 1 ] || status=1
  printf '{"part": "tsan", "compiler": "clang %s", "omp_threads": %d, "archer": %s, "gtest": {"run": %d, "passed": %d, "rc": %d, "s": %.1f}, "pytest": {"run": %d, "passed": %d, "skipped": %d, "rc": %d, "s": %.1f}, "sanitizer_reports": %d, "build_s": %.1f, "wall_s": %.1f}\n' \
    "$(clang++-14 -dumpversion)" "$threads" "$([ $archer_on -eq 1 ] && echo true || echo false)" \
    "$g_run" "$g_pass" "$grc" "$(elapsed $tb $tg)" \
    "$p_run" "$p_pass" "$p_skip" "$prc" "$(elapsed $tg $t1)" "$nrep" \
    "$(elapsed $t0 $tb)" "$(elapsed $t0 $t1)"
}

if [ "$WHAT" = asan ] || [ "$WHAT" = all ]; then run_asan || status=1; fi
if [ "$WHAT" = tsan ] || [ "$WHAT" = all ]; then run_tsan || status=1; fi
[ "$status" -eq 0 ] || echo "sanitize: failures or sanitizer reports: see build-*/gtest.log, build-*/pytest.log, build-*/reports/" >&2
exit "$status"

#!/usr/bin/env bash
# Coverage-guided fuzzing of the readers of untrusted input (fuzz/*_fuzz.cpp) with
# libFuzzer, ASan and UBSan.
#
#   bash scripts/fuzz.sh [--seconds N] [--smoke] [--update-corpus] [TARGET...]
#
# Builds build-fuzz/ (clang++, GDPNET_FUZZ=ON; only the sources the readers need), then
# runs every TARGET (default: all of fuzz/CMakeLists.txt's list) for N seconds (default
# 60) from a scratch copy of fuzz/corpus/<target> plus fuzz/regressions/<target>, with
# the dictionary fuzz/dict/<target>.dict when there is one, a per-input timeout
# (FUZZ_TIMEOUT, 10 s) and a memory limit (FUZZ_RSS_MB, 2048 MiB; one allocation
# above it is an out-of-memory finding too). Crashes, timeouts, leaks and out-of-memory
# inputs land in the scratch folder (FUZZ_OUT, default a new folder under /tmp), which is
# kept. Prints one JSON line per target: executions, exec/s, coverage (cov, ft from
# libFuzzer's last status line), corpus size, what was found, and where.
#   --smoke          5 seconds per target (unless --seconds is given), with a fixed seed
#                    (FUZZ_SEED, default 1) so that a CI smoke replays one mutation
#                    sequence instead of finding something new on a random day; other
#                    runs take a random seed unless FUZZ_SEED is set
#   --no-build       run the targets already in build-fuzz/ (parallel runs of this script)
#   --update-corpus  afterwards, minimise the grown corpus into fuzz/corpus/<target>
#                    (libFuzzer -merge=1)
# Exits 1 when any target found anything (or failed to run), 0 otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
seconds=""
smoke=0
update=0
build=1
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds=$2; shift 2 ;;
    --seconds=*) seconds=${1#--seconds=}; shift ;;
    --smoke) smoke=1; shift ;;
    --update-corpus) update=1; shift ;;
    --no-build) build=0; shift ;;
    -h|--help) sed -n '2,23p' "$0"; exit 0 ;;
    -*) echo "fuzz.sh: unknown option $1" >&2; exit 2 ;;
    *) targets+=("$1"); shift ;;
  esac
done
if [ -z "$seconds" ]; then
  if [ "$smoke" = 1 ]; then seconds=5; else seconds=60; fi
fi
case "$seconds" in ''|*[!0-9]*) echo "fuzz.sh: --seconds needs a whole number, got '$seconds'" >&2; exit 2 ;; esac
all=$(sed -n 's/^set(GDPNET_FUZZ_TARGETS \(.*\))$/\1/p' fuzz/CMakeLists.txt)
[ ${#targets[@]} -gt 0 ] || read -r -a targets <<< "$all"
for t in "${targets[@]}"; do
  case " $all " in *" $t "*) ;; *) echo "fuzz.sh: unknown target '$t' (known: $all)" >&2; exit 2 ;; esac
done

BUILD_DIR=${FUZZ_BUILD_DIR:-build-fuzz}
CMAKE=/usr/bin/cmake
[ -x "$CMAKE" ] || CMAKE=cmake
gen=()
command -v ninja >/dev/null 2>&1 && gen=(-G Ninja)
build_start=$(date +%s.%N)
if [ "$build" = 1 ] && [ ! -f "$BUILD_DIR/CMakeCache.txt" ]; then
  "$CMAKE" -S . -B "$BUILD_DIR" "${gen[@]}" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=None \
    -DGDPNET_FUZZ=ON -DGDPNET_BUILD_TESTS=OFF -DGDPNET_BUILD_PYTHON=OFF -DGDPNET_WITH_ESPEAK=OFF \
    -DGDPNET_NATIVE_ARCH=OFF -DPython_EXECUTABLE=/usr/bin/python3 > /dev/null
fi
if [ "$build" = 1 ]; then
  "$CMAKE" --build "$BUILD_DIR" --target $(printf 'fuzz_%s ' "${targets[@]}") --parallel "${JOBS:-$(nproc)}"
  build_s=$(awk -v a="$build_start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
  echo "{\"fuzz_build_seconds\": $build_s}"
fi

OUT=${FUZZ_OUT:-}
keep_out=1
if [ -z "$OUT" ]; then
  OUT=$(mktemp -d /tmp/gdpnet-fuzz.XXXXXX)
  keep_out=$((1 - smoke))  # a smoke run's scratch folder goes when nothing was found
fi
mkdir -p "$OUT"
timeout_s=${FUZZ_TIMEOUT:-10}
seed=${FUZZ_SEED:-}
if [ "$smoke" = 1 ] && [ -z "$seed" ]; then seed=1; fi
rss_mb=${FUZZ_RSS_MB:-2048}
status=0
for t in "${targets[@]}"; do
  corpus="$OUT/corpus/$t"
  crashes="$OUT/crashes/$t"
  log="$OUT/$t.log"
  rm -rf "$corpus" "$crashes"
  mkdir -p "$corpus" "$crashes"
  [ -d "fuzz/corpus/$t" ] && cp -r "fuzz/corpus/$t/." "$corpus/"
  start_files=$(find "$corpus" -type f | wc -l)
  dirs=("$corpus")
  [ -d "fuzz/regressions/$t" ] && dirs+=("$ROOT/fuzz/regressions/$t")
  args=(-max_total_time="$seconds" -timeout="$timeout_s" -rss_limit_mb="$rss_mb"
        -print_final_stats=1 -artifact_prefix="$crashes/")
  if [ -n "$seed" ]; then args+=(-seed="$seed"); fi
  [ -f "fuzz/dict/$t.dict" ] && args+=(-dict="$ROOT/fuzz/dict/$t.dict")
  rc=0
  ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1} LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$ROOT/fuzz/lsan.supp} \
    UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1} \
    "$BUILD_DIR/fuzz/fuzz_$t" "${args[@]}" "${dirs[@]}" > "$log" 2>&1 || rc=$?
  stat() { local v; v=$(sed -n "s/^stat::$1: *\([0-9.]*\).*/\1/p" "$log" | tail -1); echo "${v:-null}"; }
  last=$(grep -aE '^#[0-9]+.*cov: [0-9]+' "$log" | tail -1 || true)
  cov=$(echo "$last" | sed -n 's/.*cov: \([0-9]*\).*/\1/p')
  ft=$(echo "$last" | sed -n 's/.*ft: \([0-9]*\).*/\1/p')
  n() { find "$crashes" -type f -name "$1-*" | wc -l; }
  found=$(( $(n crash) + $(n timeout) + $(n oom) + $(n leak) ))
  [ "$rc" = 0 ] && [ "$found" = 0 ] || status=1
  if [ "$update" = 1 ] && [ "$found" = 0 ]; then
    merged="$OUT/merged/$t"
    rm -rf "$merged"; mkdir -p "$merged"
    "$BUILD_DIR/fuzz/fuzz_$t" -merge=1 -timeout="$timeout_s" -rss_limit_mb="$rss_mb" \
      "$merged" "$corpus" > "$OUT/$t.merge.log" 2>&1
    rm -rf "fuzz/corpus/$t"; mkdir -p "fuzz/corpus/$t"; cp "$merged"/* "fuzz/corpus/$t/"
  fi
  printf '{"target": "%s", "seconds": %s, "seed": "%s", "executions": %s, "exec_per_s": %s, "cov": %s, "ft": %s, "corpus_start": %s, "corpus_files": %s, "new_units": %s, "peak_rss_mb": %s, "crashes": %s, "timeouts": %s, "ooms": %s, "leaks": %s, "rc": %s, "artifacts": "%s", "log": "%s"}\n' \
    "$t" "$seconds" "${seed:-random}" "$(stat number_of_executed_units)" "$(stat average_exec_per_sec)" \
    "${cov:-null}" "${ft:-null}" "$start_files" "$(find "$corpus" -type f | wc -l)" \
    "$(stat new_units_added)" "$(stat peak_rss_mb)" \
    "$(n crash)" "$(n timeout)" "$(n oom)" "$(n leak)" "$rc" "$crashes" "$log"
done
if [ "$status" = 0 ] && [ "$keep_out" = 0 ]; then rm -rf "$OUT"; fi
exit $status

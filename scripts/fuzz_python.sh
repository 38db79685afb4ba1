#!/usr/bin/env bash
# Coverage-guided fuzzing of the Python-side readers (fuzz/python/targets.py) with atheris.
#
#   bash scripts/fuzz_python.sh [--seconds N] [--smoke] [--list] [TARGET...]
#
# Makes .venv-fuzz/ (Debian's /usr/bin/python3 with --system-site-packages, so NumPy and
# the in-tree gdpnet._native are the system's; PyPI's atheris pinned below) on first use,
# then runs each TARGET (default: all of them) for N seconds (default 60; --smoke: 5)
# from its seeds in fuzz/python/corpus/<target>/ and fuzz/python/regressions/<target>/.
# New inputs go to build/fuzz-python/<target>/corpus/, findings (crash-*, timeout-*,
# oom-*) to build/fuzz-python/<target>/; each target prints one JSON line:
#   {"target", "seconds", "executions", "cov", "ft", "corpus", "crashes", "artifacts", "log"}
# Exit status 1 when any target had a finding. $GDPNET_FUZZ_ENV overrides the venv folder,
# $GDPNET_FUZZ_PYTHON the base Python; --list prints the target names.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT="$(pwd)"

PIN="atheris==2.3.0"
env="${GDPNET_FUZZ_ENV:-.venv-fuzz}"
base="${GDPNET_FUZZ_PYTHON:-/usr/bin/python3}"
seconds=60
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="${2:?--seconds needs a number}"; shift 2 ;;
    --seconds=*) seconds="${1#*=}"; shift ;;
    --smoke) seconds=5; shift ;;
    --list) "$base" -c 'import sys; sys.path.insert(0, "fuzz/python"); import targets; print("\n".join(targets.TARGETS))'; exit 0 ;;
    -h|--help) sed -n '2,16p' "$0"; exit 0 ;;
    -*) echo "fuzz_python.sh: unknown option $1" >&2; exit 2 ;;
    *) targets+=("$1"); shift ;;
  esac
done
case "$seconds" in ''|*[!0-9]*) echo "fuzz_python.sh: --seconds must be a whole number of seconds" >&2; exit 2 ;; esac

if [ ! -f "$env/.gdpnet-ready" ]; then
  rm -rf "$env"
  echo "fuzz_python.sh: installing $PIN into $env" >&2
  "$base" -m venv --system-site-packages "$env"
  "$env/bin/python" -m pip install -q --disable-pip-version-check --no-input --only-binary=:all: "$PIN"
  PYTHONPATH="$ROOT" "$env/bin/python" -c "import atheris, numpy, gdpnet._native"
  touch "$env/.gdpnet-ready"
fi
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <("$env/bin/python" -c 'import sys; sys.path.insert(0, "fuzz/python"); import targets; print("\n".join(targets.TARGETS))')
fi

found=0
for t in "${targets[@]}"; do
  harness="fuzz/python/fuzz_$t.py"
  if [ ! -f "$harness" ]; then
    echo "fuzz_python.sh: no target '$t' (no $harness; --list names them)" >&2
    exit 2
  fi
  work="build/fuzz-python/$t"
  mkdir -p "$work/corpus" fuzz/python/corpus/"$t"
  seeds=("fuzz/python/corpus/$t")
  [ -d "fuzz/python/regressions/$t" ] && seeds+=("fuzz/python/regressions/$t")
  rm -rf "$work/tmp" && mkdir -p "$work/tmp"  # the targets' scratch files (libFuzzer exits without cleanup)
  set +e
  TMPDIR="$ROOT/$work/tmp" PYTHONPATH="$ROOT" "$env/bin/python" "$harness" -max_total_time="$seconds" -timeout=20 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="$work/" "$work/corpus" "${seeds[@]}" > "$work/log.txt" 2>&1
  rc=$?
  set -e
  rm -rf "$work/tmp"
  "$base" - "$t" "$seconds" "$work" "$rc" <<'PY' || found=1
import json, os, re, sys
t, seconds, work, rc = sys.argv[1], int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
log = open(os.path.join(work, "log.txt"), errors="replace").read()
cov = ft = execs = None
for m in re.finditer(r"^#(\d+)\s+\S+\s+cov: (\d+) ft: (\d+)", log, re.M):
    execs, cov, ft = int(m.group(1)), int(m.group(2)), int(m.group(3))
m = re.search(r"stat::number_of_executed_units: (\d+)", log)
if m:
    execs = int(m.group(1))
arts = sorted(n for n in os.listdir(work) if re.match(r"(crash|timeout|oom|leak|slow-unit)-", n))
corpus = len(os.listdir(os.path.join(work, "corpus")))
print(json.dumps({"target": t, "seconds": seconds, "executions": execs, "cov": cov, "ft": ft,
                  "corpus": corpus, "crashes": len(arts), "artifacts": [os.path.join(work, a) for a in arts],
                  "rc": rc, "log": os.path.join(work, "log.txt")}), flush=True)
sys.exit(1 if arts or rc not in (0,) else 0)
PY
done
exit "$found"

#!/usr/bin/env bash
# Runs every test: installs what is missing, builds (incrementally), then CTest runs the
# GoogleTest suites and the Python tests (pytest under /usr/bin/python3).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build.sh
ctest --test-dir "${BUILD_DIR:-build}" --output-on-failure -j "${JOBS:-$(nproc)}" "$@"

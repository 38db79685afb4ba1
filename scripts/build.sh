#!/usr/bin/env bash
# Configures and builds the project into build/ (Release): the C++ core, the GoogleTest
# suites and the Python module, which lands in gdpnet/ (in-tree), so that
# `python3 -m gdpnet` works from the repository root afterwards.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
JOBS=${JOBS:-$(nproc)}
gen=()
command -v ninja >/dev/null 2>&1 && gen=(-G Ninja)
if [ ! -f "$BUILD_DIR/CMakeCache.txt" ]; then
  cmake -S . -B "$BUILD_DIR" "${gen[@]}" -DCMAKE_BUILD_TYPE=Release -DPython_EXECUTABLE=/usr/bin/python3
else
  # Configure again (seconds): the Blender tests registered depend on which bpy
  # environments exist now (scripts/bpy_envs.sh).
  cmake -S . -B "$BUILD_DIR" > /dev/null
fi
cmake --build "$BUILD_DIR" --parallel "$JOBS"

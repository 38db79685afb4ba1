#!/usr/bin/env bash
# Runs every test: installs what is missing, builds (incrementally), then CTest runs the
# GoogleTest suites, the Python tests (pytest under /usr/bin/python3) and the Blender tests
# against every Blender there is: Debian's blender and the bpy environments.
#   1. scripts/setup.sh         Debian packages
#   2. scripts/bpy_envs.sh      PyPI's bpy 4.2 / 4.5 / 5.0, one venv each (cached in ~/.cache/gdpnet)
#   3. scripts/build.sh         the developer build; its configure step registers a Blender
#                               test set per environment found
#   4. scripts/build_portable.sh the distributable module and wheel (toolchain and
#                               third-party builds cached in ~/.cache/gdpnet), which the
#                               extension, zip and isolation tests install
#   5. scripts/fuzz.sh --smoke  the libFuzzer targets (clang, ASan, UBSan; build-fuzz/), a
#                               few seconds each; fails on any crash, leak or timeout
#   6. scripts/real_speech_env.sh  pocketsphinx 5.1.1 in .venv-align (the aligner, which the
#                               lip seal's transcript test runs)
# Extra arguments go to ctest (e.g. -L bpy-5.0, -R python).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/bpy_envs.sh
bash scripts/build.sh
bash scripts/build_portable.sh
bash scripts/fuzz.sh --smoke
bash scripts/real_speech_env.sh
ctest --test-dir "${BUILD_DIR:-build}" --output-on-failure -j "${JOBS:-$(nproc)}" "$@"

#!/usr/bin/env bash
# Makes one virtual environment per supported Blender-as-a-module release (PyPI's `bpy`),
# each with pinned versions, so the Blender tests run against current Blender as well as
# Debian's blender 3.4.1. Environments are cached between runs on one machine:
#
#   ${GDPNET_BPY_ROOT:-~/.cache/gdpnet/bpy}/<version>/bin/python
#
#   bash scripts/bpy_envs.sh            # make the missing ones; prints one line per version
#   bash scripts/bpy_envs.sh --list     # print the Python of each ready environment
#
# The wheels need CPython 3.11 exactly (bpy's Requires-Python); the Python used is
# $GDPNET_BPY_BASE_PYTHON, else the first python3.11 / python3 on PATH that is 3.11.
# An environment is complete once its marker file `.gdpnet-ready` exists; an interrupted
# install is removed and made again on the next run.
set -euo pipefail
cd "$(dirname "$0")/.."

# version -> pins. 4.2 LTS, 4.5 LTS and 5.0, the newest release with Python 3.11 wheels
# (5.1 moved to Python 3.13). numpy < 2 is what these Blender builds are compiled against.
VERSIONS=(4.2.23 4.5.17 5.0.1)
PINS="numpy==1.26.4 cython==3.3.2 requests==2.34.2 zstandard==0.26.0"

root="${GDPNET_BPY_ROOT:-$HOME/.cache/gdpnet/bpy}"

if [ "${1:-}" = "--list" ]; then
  for v in "${VERSIONS[@]}"; do
    [ -f "$root/$v/.gdpnet-ready" ] && echo "$root/$v/bin/python"
  done
  exit 0
fi

base="${GDPNET_BPY_BASE_PYTHON:-}"
if [ -z "$base" ]; then
  for c in python3.11 python3 /usr/bin/python3; do
    if command -v "$c" >/dev/null 2>&1 &&
       "$c" -c 'import sys, venv; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      base="$(command -v "$c")"; break
    fi
  done
fi
if [ -z "$base" ]; then
  echo "bpy_envs.sh: no CPython 3.11 with venv found (set GDPNET_BPY_BASE_PYTHON)" >&2
  exit 1
fi

mkdir -p "$root"
for v in "${VERSIONS[@]}"; do
  env="$root/$v"
  if [ -f "$env/.gdpnet-ready" ]; then
    echo "bpy_envs.sh: bpy $v ready in $env"
    continue
  fi
  rm -rf "$env"
  echo "bpy_envs.sh: installing bpy $v into $env (about 370 MB download)"
  "$base" -m venv "$env"
  "$env/bin/python" -m pip install -q --disable-pip-version-check --no-input "bpy==$v" $PINS
  "$env/bin/python" -c "import bpy, sys; sys.exit(0 if bpy.app.version_string.startswith('${v%.*}') else 1)"
  touch "$env/.gdpnet-ready"
  echo "bpy_envs.sh: bpy $v ready in $env"
done

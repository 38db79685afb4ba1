#!/usr/bin/env bash
# Builds the installable Blender add-on zip (default build/gdpnet_blender.zip):
#
#   gdpnet_blender/                 the add-on (addon/gdpnet_blender), bl_info and blender_manifest.toml
#   gdpnet_blender/vendor/gdpnet/   the gdpnet package of this checkout WITH its built native module
#
# The add-on puts vendor/ on sys.path and imports gdpnet from there (gdpnet_blender/_deps.py), so
# Blender needs no pip step. The native module must be built first (bash scripts/build.sh); it is
# built for this platform and Python (Blender's Python must be the same minor version, 3.11 on
# Debian 12) and links the system's libgomp, OpenMesh, libsndfile, libsoxr and libespeak-ng.
#
#   bash scripts/build_addon.sh [OUT.zip]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-build/gdpnet_blender.zip}"
case "$out" in /*) ;; *) out="$PWD/$out" ;; esac
shopt -s nullglob
so=(gdpnet/_native*.so)
if [ ${#so[@]} -eq 0 ]; then
  echo "build_addon.sh: gdpnet/_native*.so is missing: build the native module first (bash scripts/build.sh)" >&2
  exit 1
fi
version="$(head -n1 VERSION)"
grep -q "^version = \"$version\"" addon/gdpnet_blender/blender_manifest.toml || {
  echo "build_addon.sh: blender_manifest.toml's version differs from VERSION ($version)" >&2; exit 1; }
grep -q "\"version\": ($(echo "$version" | sed 's/\./, /g'))" addon/gdpnet_blender/__init__.py || {
  echo "build_addon.sh: bl_info's version differs from VERSION ($version)" >&2; exit 1; }

stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT
dst="$stage/gdpnet_blender"
mkdir -p "$dst/vendor/gdpnet"
cp addon/gdpnet_blender/*.py addon/gdpnet_blender/blender_manifest.toml "$dst/"
# The package's committed sources (all of them outside a git checkout) and the built module.
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  mapfile -t py < <(git ls-files 'gdpnet/*.py' 'gdpnet/*.pyi')
else
  py=(gdpnet/*.py gdpnet/*.pyi)
fi
cp "${py[@]}" "${so[@]}" "$dst/vendor/gdpnet/"
mkdir -p "$(dirname "$out")"
rm -f "$out"
(cd "$stage" && /usr/bin/python3 - "$out" <<'PY'
import os, sys, zipfile
with zipfile.ZipFile(sys.argv[1], "w", zipfile.ZIP_DEFLATED) as z:
    for root, dirs, files in os.walk("gdpnet_blender"):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for f in sorted(files):
            z.write(os.path.join(root, f))
PY
)
echo "build_addon.sh: wrote $out ($(du -h "$out" | cut -f1), gdpnet $version, $(basename "${so[0]}"))"

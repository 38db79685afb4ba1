#!/usr/bin/env bash
# Builds the two installable forms of the Blender add-on, under build/ (or --out-dir DIR):
#
#   gdpnet_blender-<VERSION>-linux_x64.zip   the extension for Blender 4.2+ (Preferences > Get
#       Extensions > Install from Disk): the add-on's files at the zip root, blender_manifest.toml,
#       LICENSE, licenses/ and wheels/gdpnet-<VERSION>-cp311-cp311-<platform>.whl, which the
#       manifest lists in `wheels`; Blender installs the wheel into its extensions' site-packages.
#   gdpnet_blender.zip   the legacy add-on for Blender 3.x (Preferences > Add-ons > Install):
#       gdpnet_blender/ with LICENSE, licenses/ and vendor/gdpnet + vendor/gdpnet.libs, the same
#       package unpacked; the add-on puts vendor/ on sys.path (gdpnet_blender/_deps.py). It has
#       no blender_manifest.toml, so that Blender 4.2+ too installs it as a legacy add-on.
#
# Both carry the portable build of the gdpnet package (bash scripts/build_portable.sh: Linux
# x86-64-v3, glibc 2.28, its libraries bundled in gdpnet.libs/), so they run on other machines.
# --dev (or GDPNET_ADDON_DEV=1) packs this checkout's developer module instead (gdpnet/_native*.so
# from bash scripts/build.sh): compiled for this CPU and linked to this system's libraries, that
# build runs on this machine only.
#
#   bash scripts/build_addon.sh [--dev] [--out-dir DIR] [--portable DIR]
#
# --portable DIR: build_portable.sh's output, default build/portable (env GDPNET_PORTABLE_DIR):
# DIR/wheel/gdpnet-<VERSION>-cp311-cp311-<platform>.whl and DIR/site/ (gdpnet/, gdpnet.libs/).
# The versions of the manifest and of bl_info must equal VERSION.
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$PWD"
me="build_addon.sh"
die() { echo "$me: $*" >&2; exit 1; }

dev="${GDPNET_ADDON_DEV:-0}"
out_dir="build"
portable="${GDPNET_PORTABLE_DIR:-build/portable}"
while [ $# -gt 0 ]; do
  case "$1" in
    --dev) dev=1 ;;
    --out-dir) [ $# -ge 2 ] || die "--out-dir needs a folder"; out_dir="$2"; shift ;;
    --portable) [ $# -ge 2 ] || die "--portable needs a folder"; portable="$2"; shift ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) die "unknown argument '$1' (usage: bash scripts/build_addon.sh [--dev] [--out-dir DIR] [--portable DIR])" ;;
  esac
  shift
done
case "$dev" in 0|1) ;; *) die "GDPNET_ADDON_DEV must be 0 or 1, not '$dev'" ;; esac
case "$out_dir" in /*) ;; *) out_dir="$repo/$out_dir" ;; esac
case "$portable" in /*) ;; *) portable="$repo/$portable" ;; esac

version="$(head -n1 VERSION)"
manifest=addon/gdpnet_blender/blender_manifest.toml
grep -q "^version = \"$version\"" "$manifest" ||
  die "blender_manifest.toml's version differs from VERSION ($version)"
grep -q "\"version\": ($(echo "$version" | sed 's/\./, /g'))" addon/gdpnet_blender/__init__.py ||
  die "bl_info's version differs from VERSION ($version)"
grep -q '^wheels *=' "$manifest" &&
  die "blender_manifest.toml must not list wheels: this script adds the wheel it packs"
[ -f LICENSE ] && [ -d licenses ] || die "LICENSE or licenses/ is missing at the repository root"

stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT
shopt -s nullglob

if [ "$dev" = 1 ]; then
  so=(gdpnet/_native*.so)
  [ ${#so[@]} -eq 1 ] ||
    die "expected one gdpnet/_native*.so, found ${#so[@]}: build the developer module first (bash scripts/build.sh)"
  echo "$me: WARNING: --dev packs the developer module ($(basename "${so[0]}")): it is compiled for this" \
       "machine's CPU and linked to this system's libraries, so these zips run on this machine only" >&2
  # The package as it is in the working tree: its Python files, stubs, the built module and
  # the git-tracked files of gdpnet/models/ (the ready model, docs/ready-model.md).
  mkdir -p "$stage/site/gdpnet" "$stage/wheel"
  cp gdpnet/*.py gdpnet/*.pyi "${so[@]}" "$stage/site/gdpnet/"
  [ -f gdpnet/_native.requires ] && cp gdpnet/_native.requires "$stage/site/gdpnet/"
  models=()
  while IFS= read -r -d '' f; do [ "$(dirname "$f")" = gdpnet/models ] && [ -f "$f" ] && models+=("$f"); done \
    < <(git ls-files -z -- gdpnet/models 2>/dev/null)
  if [ ${#models[@]} -gt 0 ]; then
    mkdir -p "$stage/site/gdpnet/models"
    cp "${models[@]}" "$stage/site/gdpnet/models/"
  else
    echo "$me: WARNING: git tracks no gdpnet/models/ready.safetensors: the add-on has no ready model" \
         "(bash scripts/ready_model.sh builds it)" >&2
  fi
  site="$stage/site"
  wheel="$(/usr/bin/python3 - "$site" "$stage/wheel" "$version" "$(basename "${so[0]}")" <<'PY'
# A wheel of the unpacked package: dist-info with METADATA, WHEEL and a RECORD of sha256s.
import base64, hashlib, os, re, sys, zipfile
site, out, version, so = sys.argv[1:]
m = re.fullmatch(r"_native\.cpython-(\d)(\d+)-x86_64-linux-gnu\.so", so)
if not m:
    sys.exit(f"build_addon.sh: {so} is not a CPython x86-64 Linux module; the extension is for linux-x64")
py = f"cp{m[1]}{m[2]}"
name = f"gdpnet-{version}-{py}-{py}-linux_x86_64.whl"
info = f"gdpnet-{version}.dist-info"
files = {}
for root, dirs, fs in os.walk(os.path.join(site, "gdpnet")):
    dirs[:] = sorted(d for d in dirs if d != "__pycache__")
    for f in sorted(fs):
        p = os.path.join(root, f)
        with open(p, "rb") as fh:
            files[os.path.relpath(p, site)] = fh.read()
files[f"{info}/METADATA"] = (f"Metadata-Version: 2.1\nName: gdpnet\nVersion: {version}\n"
                             "Summary: GDPnet speech-driven 3D facial animation (developer build)\n"
                             "License: GPL-3.0-or-later\nRequires-Dist: numpy\n").encode()
files[f"{info}/WHEEL"] = (f"Wheel-Version: 1.0\nGenerator: build_addon.sh\nRoot-Is-Purelib: false\n"
                          f"Tag: {py}-{py}-linux_x86_64\n").encode()
files[f"{info}/top_level.txt"] = b"gdpnet\n"
record = []
for path, data in files.items():
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    record.append(f"{path},sha256={digest},{len(data)}")
record.append(f"{info}/RECORD,,")
files[f"{info}/RECORD"] = ("\n".join(record) + "\n").encode()
with zipfile.ZipFile(os.path.join(out, name), "w", zipfile.ZIP_DEFLATED) as z:
    for path, data in files.items():
        z.writestr(zipfile.ZipInfo(path, (2024, 1, 1, 0, 0, 0)), data, zipfile.ZIP_DEFLATED)
print(os.path.join(out, name))
PY
)"
else
  wheels=("$portable"/wheel/gdpnet-"$version"-cp311-cp311-*.whl)
  site="$portable/site"
  if [ ${#wheels[@]} -eq 0 ] || [ ! -d "$site/gdpnet" ]; then
    die "the portable gdpnet build is missing (no ${portable#"$repo"/}/wheel/gdpnet-$version-cp311-cp311-*.whl" \
        "or ${portable#"$repo"/}/site/gdpnet/): build it with 'bash scripts/build_portable.sh'," \
        "or pass --dev to pack this machine's developer module (runs on this machine only)"
  fi
  [ ${#wheels[@]} -eq 1 ] || die "several portable wheels for $version in ${portable#"$repo"/}/wheel/: ${wheels[*]##*/}"
  wheel="${wheels[0]}"
  # The wheel and site/ must be the same build, and should hold this checkout's Python sources.
  /usr/bin/python3 - "$wheel" "$site" "$repo/gdpnet" <<'PY'
import hashlib, os, sys, zipfile
wheel, site, src = sys.argv[1:]
with zipfile.ZipFile(wheel) as z:
    names = [n for n in z.namelist() if n.startswith("gdpnet/") and not n.endswith("/")]
    so = [n for n in names if n.startswith("gdpnet/_native") and n.endswith(".so")]
    if len(so) != 1:
        sys.exit(f"build_addon.sh: {os.path.basename(wheel)} holds {len(so)} gdpnet/_native*.so, expected 1")
    for n in so:
        p = os.path.join(site, n)
        if not os.path.isfile(p) or hashlib.sha256(open(p, "rb").read()).digest() != \
                hashlib.sha256(z.read(n)).digest():
            sys.exit(f"build_addon.sh: {n} differs between {os.path.basename(wheel)} and {site}: "
                     "rebuild both with 'bash scripts/build_portable.sh'")
    stale = [n for n in names if (n.endswith(".py") or n.startswith("gdpnet/models/"))
             and os.path.isfile(os.path.join(src, n[7:]))
             and open(os.path.join(src, n[7:]), "rb").read() != z.read(n)]
    missing = sorted(f for f in os.listdir(src) if f.endswith(".py") and f"gdpnet/{f}" not in names)
    models = os.path.join(src, "models")
    missing += sorted(f"models/{f}" for f in (os.listdir(models) if os.path.isdir(models) else [])
                      if f.startswith("ready.") and f"gdpnet/models/{f}" not in names)
if stale or missing:
    print(f"build_addon.sh: WARNING: the portable build's Python sources or ready model differ from the checkout's "
          f"(changed: {', '.join(os.path.basename(n) for n in stale) or 'none'}; not in the wheel: "
          f"{', '.join(missing) or 'none'}): rebuild it with 'bash scripts/build_portable.sh'", file=sys.stderr)
PY
fi

wheel_name="$(basename "$wheel")"
platform_tag="${wheel_name%.whl}"; platform_tag="${platform_tag##*-}"
case "$platform_tag" in
  linux_x86_64|manylinux*_x86_64) blender_platform=linux-x64 ;;
  *) die "$wheel_name is for '$platform_tag'; the manifest's platform is linux-x64" ;;
esac
grep -q "^platforms = \[\"$blender_platform\"\]" "$manifest" ||
  die "blender_manifest.toml's platforms must be [\"$blender_platform\"], the wheel's platform"

mkdir -p "$out_dir"
ext_zip="$out_dir/gdpnet_blender-$version-${blender_platform/-/_}.zip"
legacy_zip="$out_dir/gdpnet_blender.zip"
rm -f "$ext_zip" "$legacy_zip"

# Extension: the add-on at the root; the manifest gains the wheels entry before its first table.
ext="$stage/ext"
mkdir -p "$ext/wheels"
cp addon/gdpnet_blender/*.py LICENSE "$ext/"
cp -r licenses "$ext/"
cp "$wheel" "$ext/wheels/"
awk -v line="wheels = [\"./wheels/$wheel_name\"]" \
  '!done && /^\[/ { print line; print ""; done = 1 } { print } END { if (!done) print line }' \
  "$manifest" > "$ext/blender_manifest.toml"

# Legacy add-on: one folder, the package vendored unpacked.
leg="$stage/legacy/gdpnet_blender"
mkdir -p "$leg/vendor"
cp addon/gdpnet_blender/*.py LICENSE "$leg/"
cp -r licenses "$leg/"
for d in "$site"/gdpnet "$site"/gdpnet.libs; do [ ! -d "$d" ] || cp -r "$d" "$leg/vendor/"; done

/usr/bin/python3 - "$ext" "$ext_zip" "$stage/legacy" "$legacy_zip" <<'PY'
import os, sys, zipfile

def pack(src, out):
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for root, dirs, files in os.walk(src):
            dirs[:] = sorted(d for d in dirs if d != "__pycache__")
            for f in sorted(files):
                if f.endswith(".pyc"):
                    continue
                p = os.path.join(root, f)
                z.write(p, os.path.relpath(p, src))

pack(sys.argv[1], sys.argv[2])
pack(sys.argv[3], sys.argv[4])
PY
kind=$([ "$dev" = 1 ] && echo "developer module, this machine only" || echo "portable build")
echo "$me: wrote ${ext_zip#"$repo"/} ($(du -h "$ext_zip" | cut -f1), Blender 4.2+ extension, $wheel_name)"
echo "$me: wrote ${legacy_zip#"$repo"/} ($(du -h "$legacy_zip" | cut -f1), legacy add-on for Blender 3.x)"
echo "$me: gdpnet $version, $kind"

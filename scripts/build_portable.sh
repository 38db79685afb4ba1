#!/usr/bin/env bash
# Builds the distributable flavour of gdpnet._native, beside the developer build:
#   CPU     x86-64-v3 (AVX2, FMA; no AVX-512 instruction), not this machine's -march=native
#   C lib   glibc 2.28 or newer (manylinux_2_28); needs nothing outside glibc but the
#           libsndfile the wheel carries in gdpnet.libs/
#   C++     libc++ and LLVM's OpenMP runtime linked in, every symbol but PyInit__native hidden
#   speech  no espeak-ng: gdpnet.synthesize raises RuntimeError saying so
# Outputs (docs/portable.md):
#   build/portable/wheel/gdpnet-<VERSION>-cp311-cp311-manylinux_2_28_x86_64.whl
#   build/portable/site/   that wheel unpacked: PYTHONPATH=build/portable/site python3 -c "import gdpnet"
# The toolchain (zig from PyPI), the sources and the builds of the third-party libraries are
# cached under ${GDPNET_PORTABLE_CACHE:-~/.cache/gdpnet/portable}, keyed by their pins, so a
# second run only rebuilds gdpnet's own code. Everything downloaded is pinned by sha256.
# Needs: Debian 12 with scripts/setup.sh's packages (cmake, ninja, binutils, the header-only
# libraries Eigen, nlohmann-json and pybind11, libsndfile1-dev's header), and a CPython 3.11
# with venv and pip (python3.11 or python3 on PATH, or GDPNET_PORTABLE_PYTHON).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
CACHE=${GDPNET_PORTABLE_CACHE:-$HOME/.cache/gdpnet/portable}
OUT=$ROOT/build/portable
JOBS=${JOBS:-$(nproc)}
VERSION=$(head -n1 VERSION | tr -d '[:space:]')
TARGET=x86_64-linux-gnu.2.28   # zig's target: glibc 2.28 symbol versions
CPU=x86_64_v3                  # AVX, AVX2, BMI1/2, F16C, FMA, LZCNT, MOVBE; no AVX-512
PLAT=manylinux_2_28_x86_64
# What gdpnet/_cpu.py checks before loading the module: the level and its CPU flags as
# /proc/cpuinfo names them (abm: LZCNT), written to gdpnet/_native.requires.
REQUIRES="x86-64-v3 avx avx2 bmi1 bmi2 f16c fma abm movbe"
CFLAGS_ALL="-g0"               # zig emits DWARF unless told not to (5x the module's size)
t_start=$SECONDS

log() { printf 'build_portable: %s\n' "$*"; }
die() { printf 'build_portable: error: %s\n' "$*" >&2; exit 1; }
# pip as configured here, without its notes about local index folders that do not exist
pip_quiet() { "$@" 2> >(grep -v "^WARNING: Location" >&2); }

# Debian's CMake where it is there (a newer one earlier on PATH is fine too).
CMAKE=${CMAKE:-$(command -v /usr/bin/cmake || command -v cmake || true)}
[ -n "$CMAKE" ] || die "cmake is needed (bash scripts/setup.sh installs the build tools)"
for tool in ninja objdump readelf curl git; do
  command -v "$tool" >/dev/null || die "$tool is needed (bash scripts/setup.sh installs the build tools)"
done

# --- the Python that runs the tools and whose headers build the cp311 module --------------
PY=${GDPNET_PORTABLE_PYTHON:-}
if [ -z "$PY" ]; then
  for c in python3.11 python3; do
    if command -v "$c" >/dev/null && "$c" -c 'import sys, venv, pip; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      PY=$(command -v "$c"); break
    fi
  done
fi
[ -n "$PY" ] || die "needs a CPython 3.11 with venv and pip (the module is built for cp311); set GDPNET_PORTABLE_PYTHON"
"$PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' || die "$PY is not CPython 3.11"
PY_INCLUDE=$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
[ -f "$PY_INCLUDE/Python.h" ] || die "$PY has no headers ($PY_INCLUDE/Python.h)"
PY_ID=$("$PY" -c 'import sys; print(sys.version.split()[0], sys.base_prefix)')

# --- tools: zig (C/C++ toolchain with glibc 2.28 stubs), auditwheel, patchelf ------------------
TOOLS=$CACHE/tools/$( (echo "$PY_ID"; cat scripts/portable/requirements-tools.txt) | sha256sum | cut -c1-16)
if [ ! -f "$TOOLS/.complete" ]; then
  log "installing the toolchain into $TOOLS"
  rm -rf "$TOOLS"
  mkdir -p "$TOOLS"
  # No pip inside (Debian's python3 has no ensurepip): $PY's pip installs into it.
  "$PY" -m venv --without-pip "$TOOLS/venv"
  pip_quiet "$PY" -m pip --python "$TOOLS/venv/bin/python" install --quiet --disable-pip-version-check \
    --require-hashes --only-binary :all: --no-deps -r scripts/portable/requirements-tools.txt
  touch "$TOOLS/.complete"
fi
TPY=$TOOLS/venv/bin/python
ZIG=$("$TPY" -c 'import os, ziglang; print(os.path.join(os.path.dirname(ziglang.__file__), "zig"))')
ZIG_VERSION=$("$ZIG" version)
# Compiler wrappers: the target lives here, so every build (CMake's checks included) uses it.
ZBIN=$CACHE/zig-$ZIG_VERSION/bin
ZIG_CACHE=$CACHE/zig-$ZIG_VERSION/cache
mkdir -p "$ZBIN" "$ZIG_CACHE"
for t in cc c++ ar ranlib; do
  case $t in cc|c++) flags="-target $TARGET -mcpu=$CPU $CFLAGS_ALL" ;; *) flags="" ;; esac
  cat > "$ZBIN/zig-$t.new" <<EOF
#!/bin/sh
# zig $t for the portable gdpnet module ($TARGET, $CPU), written by scripts/build_portable.sh
export ZIG_GLOBAL_CACHE_DIR="$ZIG_CACHE" ZIG_LOCAL_CACHE_DIR="$ZIG_CACHE"
exec "$ZIG" $t $flags "\$@"
EOF
  chmod +x "$ZBIN/zig-$t.new"
  if cmp -s "$ZBIN/zig-$t.new" "$ZBIN/zig-$t"; then rm "$ZBIN/zig-$t.new"; else mv "$ZBIN/zig-$t.new" "$ZBIN/zig-$t"; fi
done
# zig builds its runtimes (glibc stubs, compiler-rt, libc++, libc++abi, libunwind) on first
# use, once for executables (CMake's compiler checks) and once for stripped shared objects
# (the module; -s is part of zig's key): about 75 s on 2 cores. On an empty cache they are
# built now in the background, overlapping the downloads, unpacking and CMake checks, which
# use one core.
WARM_PID=""
if [ ! -f "$ZIG_CACHE/.runtimes-$TARGET-$CPU-strip" ]; then
  (
    d=$(mktemp -d)
    trap 'rm -rf "$d"' EXIT
    echo 'int main(void) { return 0; }' > "$d/m.c"
    printf '#include <string>\nint main() { std::string s("x"); return int(s.size()) - 1; }\n' > "$d/m.cpp"
    "$ZBIN/zig-cc" -O2 "$d/m.c" -o "$d/c" && "$ZBIN/zig-c++" -O2 "$d/m.cpp" -o "$d/cxx" \
      && "$ZBIN/zig-c++" -O2 -shared -fPIC -s "$d/m.cpp" -o "$d/m.so" && touch "$ZIG_CACHE/.runtimes-$TARGET-$CPU-strip"
  ) > /dev/null 2>&1 &
  WARM_PID=$!
  trap '[ -n "$WARM_PID" ] && kill "$WARM_PID" 2>/dev/null; true' EXIT
fi
log "toolchain: zig $ZIG_VERSION (clang $("$ZIG" cc --version | sed -n 's/.*clang version \([0-9.]*\).*/\1/p' | head -1)), target $TARGET, cpu $CPU"

# --- third-party libraries (cached) --------------------------------------------------------
DEPS_KEY=$( (echo "$ZIG_VERSION $TARGET $CPU $CFLAGS_ALL"; cat scripts/portable/build_deps.sh scripts/portable/openmesh/CMakeLists.txt \
             scripts/portable/requirements-tools.txt scripts/portable/requirements-libsndfile.txt) | sha256sum | cut -c1-16)
DEPS=$CACHE/deps/$DEPS_KEY
if [ ! -f "$DEPS/.complete" ]; then
  log "building the third-party libraries into $DEPS"
  t0=$SECONDS
  rm -rf "$DEPS.tmp"
  CMAKE=$CMAKE GDPNET_ZIG_BIN=$ZBIN GDPNET_DOWNLOADS=$CACHE/downloads GDPNET_PIP_PY=$PY JOBS=$JOBS \
    bash scripts/portable/build_deps.sh "$DEPS.tmp"
  rm -rf "$DEPS"
  mv "$DEPS.tmp" "$DEPS"
  touch "$DEPS/.complete"
  log "third-party libraries built in $((SECONDS - t0)) s"
else
  log "third-party libraries: cached ($DEPS)"
fi

# NumPy's manylinux wheel for tests/test_portable.py's chroot (pinned; fetched once).
if ! ls "$CACHE"/downloads/numpy-*-cp311-cp311-manylinux*_x86_64*.whl >/dev/null 2>&1; then
  pip_quiet "$PY" -m pip download --quiet --disable-pip-version-check --no-deps --only-binary :all: \
    --platform manylinux_2_17_x86_64 --python-version 3.11 --implementation cp --abi cp311 \
    --require-hashes -r scripts/portable/requirements-test.txt -d "$CACHE/downloads" \
    || log "note: could not fetch NumPy's wheel for the chroot test (tests/test_portable.py fetches it then)"
fi

# --- header-only libraries: a folder of their own, no system include directory ------------------
mkdir -p "$OUT"
HDRS=$OUT/include
rm -rf "$HDRS"
mkdir -p "$HDRS"
for h in eigen3 nlohmann pybind11; do
  [ -d "/usr/include/$h" ] || die "/usr/include/$h is missing (Debian: libeigen3-dev, nlohmann-json3-dev, pybind11-dev; scripts/setup.sh)"
  ln -s "/usr/include/$h" "$HDRS/$h"
done

# --- licence texts of everything linked into the module or carried beside it ------------------
LIC=$OUT/licenses
rm -rf "$LIC"
mkdir -p "$LIC"
cp -r "$DEPS/licenses/." "$LIC/"
zig_lib=$(dirname "$ZIG")/lib
for c in libcxx libcxxabi libunwind; do
  mkdir -p "$LIC/llvm-$c"
  cp "$zig_lib/$c/LICENSE.TXT" "$LIC/llvm-$c/"
done
mkdir -p "$LIC/zig"
cp "$(dirname "$ZIG")/LICENSE" "$LIC/zig/LICENSE"   # compiler_rt and the glibc start-up stubs
for p in libeigen3-dev:eigen nlohmann-json3-dev:nlohmann-json pybind11-dev:pybind11; do
  f=/usr/share/doc/${p%%:*}/copyright
  [ -f "$f" ] || die "$f is missing (Debian package ${p%%:*})"
  mkdir -p "$LIC/${p##*:}"
  cp "$f" "$LIC/${p##*:}/copyright"
done

# --- gdpnet's own code -------------------------------------------------------------------------
BUILD=$OUT/cmake
MODDIR=$OUT/module
# CMake does not see a change of the compiler wrappers or of the dependencies: start afresh then.
BUILD_KEY="$ZBIN $ZIG_VERSION $TARGET $CPU $CFLAGS_ALL $DEPS $PY_INCLUDE $CMAKE"
if [ -f "$BUILD/.gdpnet-build-key" ] && [ "$(cat "$BUILD/.gdpnet-build-key")" != "$BUILD_KEY" ]; then
  rm -rf "$BUILD"
fi
mkdir -p "$BUILD"
echo "$BUILD_KEY" > "$BUILD/.gdpnet-build-key"
log "building gdpnet._native (portable) in $BUILD"
t0=$SECONDS
"$CMAKE" -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_CXX_COMPILER="$ZBIN/zig-c++" -DCMAKE_AR="$ZBIN/zig-ar" -DCMAKE_RANLIB="$ZBIN/zig-ranlib" \
  -DCMAKE_CXX_VISIBILITY_PRESET=hidden -DCMAKE_VISIBILITY_INLINES_HIDDEN=ON \
  -DGDPNET_PORTABLE=ON -DGDPNET_NATIVE_ARCH=OFF -DGDPNET_BUILD_TESTS=OFF -DGDPNET_WITH_ESPEAK=OFF \
  -DGDPNET_DEPS_PREFIX="$DEPS" -DGDPNET_HEADERS_DIR="$HDRS" -DGDPNET_PYTHON_INCLUDE="$PY_INCLUDE" \
  -DGDPNET_PORTABLE_TARGET="$PLAT" -DGDPNET_PACKAGE_DIR="$MODDIR" > "$OUT/configure.log" 2>&1 \
  || { tail -40 "$OUT/configure.log" >&2; die "configure failed (log: $OUT/configure.log)"; }
"$CMAKE" --build "$BUILD" --target _native --parallel "$JOBS" > "$OUT/build.log" 2>&1 \
  || { grep -E "error|Error" -A3 "$OUT/build.log" | head -60 >&2; die "build failed (log: $OUT/build.log)"; }
MODULE=$MODDIR/_native.cpython-311-x86_64-linux-gnu.so
[ -f "$MODULE" ] || die "the build did not produce $MODULE"
log "gdpnet._native built in $((SECONDS - t0)) s"

# --- the wheel: package, module, licences; auditwheel bundles libsndfile --------------------------
RAW=$OUT/raw
rm -rf "$RAW" "$OUT/wheel"
mkdir -p "$RAW" "$OUT/wheel"
"$TPY" scripts/portable/make_wheel.py --root "$ROOT" --version "$VERSION" --module "$MODULE" \
  --licenses "$LIC" --requires "$REQUIRES" --out "$RAW"
raw_whl=$(ls "$RAW"/*.whl)
# --ldpaths: the only folder searched for libraries to bundle is the portable build's own, so
# no system library (Debian's libsndfile needs glibc 2.34 and 40 others) can get in.
PATH=$TOOLS/venv/bin:$PATH "$TOOLS/venv/bin/auditwheel" repair --plat "$PLAT" --only-plat \
  --ldpaths "$DEPS/lib" -w "$OUT/wheel" "$raw_whl" > "$OUT/auditwheel.log" 2>&1 \
  || { cat "$OUT/auditwheel.log" >&2; die "auditwheel repair failed"; }
WHEEL=$OUT/wheel/gdpnet-$VERSION-cp311-cp311-$PLAT.whl
[ -f "$WHEEL" ] || { ls "$OUT/wheel" >&2; die "auditwheel did not write $WHEEL"; }

if [ -n "$WARM_PID" ]; then wait "$WARM_PID" || true; WARM_PID=""; fi

SITE=$OUT/site
rm -rf "$SITE"
"$TPY" -c 'import sys, zipfile; zipfile.ZipFile(sys.argv[1]).extractall(sys.argv[2])' "$WHEEL" "$SITE"
chmod -R u+rwX,go+rX "$SITE"
find "$SITE" -name "*.so*" -exec chmod 755 {} +

# --- checks: manylinux tag, glibc floor, instruction set, exported and needed symbols -------------
echo
echo "== auditwheel show $(basename "$WHEEL")"
PATH=$TOOLS/venv/bin:$PATH "$TOOLS/venv/bin/auditwheel" show "$WHEEL"
echo
echo "== scripts/portable/check_module.py $SITE"
"$TPY" scripts/portable/check_module.py "$SITE"
echo
log "wheel: $WHEEL"
log "site:  $SITE  (PYTHONPATH=$SITE python3 -c 'import gdpnet')"
log "done in $((SECONDS - t_start)) s"

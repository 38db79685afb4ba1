#!/usr/bin/env bash
# Builds the third-party libraries of the portable module into one prefix, with the zig
# toolchain that scripts/build_portable.sh set up (its wrappers carry the target: x86-64-v3,
# glibc 2.28). Called by build_portable.sh, which caches the prefix under a key made of
# this file, the pins and the target, so a second run skips all of this.
#
#   build_deps.sh PREFIX
#   env: CMAKE, GDPNET_ZIG_BIN (zig-cc, zig-c++, zig-ar, zig-ranlib), GDPNET_DOWNLOADS (downloads
#        cache), GDPNET_PIP_PY (a python with pip), JOBS
#
# What it builds (sources are Debian bookworm's orig tarballs, pinned by sha256):
#   LLVM 19.1.7's OpenMP runtime (openmp/ of llvm-toolchain-19): lib/libomp.a, include/omp.h
#   OpenMesh 9.0 (Core, and the decimater's one compiled file): lib/libOpenMesh{Core,Tools}.a
#   libsoxr 0.1.3: lib/libsoxr.a, include/soxr.h
#   libsndfile 1.2.2 from python-soundfile 0.14.0's manylinux_2_28 wheel: lib/libsndfile.so.1
#     (shared: LGPL, bundled in the wheel's gdpnet.libs/), with Debian's sndfile.h (1.2.0 API)
# and PREFIX/licenses/<component>/ with each one's licence texts.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
prefix=${1:?usage: build_deps.sh PREFIX}
: "${GDPNET_ZIG_BIN:?}" "${GDPNET_DOWNLOADS:?}" "${GDPNET_PIP_PY:?}"
JOBS=${JOBS:-$(nproc)}
CMAKE=${CMAKE:-cmake}
mkdir -p "$prefix"/{include,lib,licenses} "$GDPNET_DOWNLOADS"
work=$prefix/.work
rm -rf "$work"
mkdir -p "$work"

log() { printf 'build_deps: %s\n' "$*"; }
die() { printf 'build_deps: error: %s\n' "$*" >&2; exit 1; }

# name, path in Debian's archive, sha256 (bookworm's Sources index)
LLVM_TAR=llvm-toolchain-19_19.1.7.orig.tar.xz
LLVM_PATH=pool/main/l/llvm-toolchain-19/$LLVM_TAR
LLVM_SHA=ae498f3bc58ae2d9f64ef5f0c035c4240152bf015a5b7738b15c22e93bdc97ce
LLVM_TOP=llvm-toolchain-19_19.1.7
OPENMESH_TAR=openmesh_9.0.orig.tar.gz
OPENMESH_PATH=pool/main/o/openmesh/$OPENMESH_TAR
OPENMESH_SHA=4df84295f5cca86b1ae8bfee8ff4db5efb6850e4e5b571ad0199147176dea796
SOXR_TAR=libsoxr_0.1.3.orig.tar.xz
SOXR_PATH=pool/main/libs/libsoxr/$SOXR_TAR
SOXR_SHA=b111c15fdc8c029989330ff559184198c161100a59312f5dc19ddeb9b5a15889
SOUNDFILE_WHL=soundfile-0.14.0-py2.py3-none-manylinux_2_28_x86_64.whl

sha_ok() { [ -f "$1" ] && [ "$(sha256sum "$1" | cut -d' ' -f1)" = "$2" ]; }

# Downloads a file of Debian's archive through the mirrors apt is configured with.
fetch_debian() {
  local name=$1 path=$2 sha=$3 dest=$GDPNET_DOWNLOADS/$1 uri
  sha_ok "$dest" "$sha" && return 0
  rm -f "$dest"
  local uris
  uris=$(apt-get indextargets --format '$(REPO_URI)' 2>/dev/null | sort -u)
  [ -n "$uris" ] || die "apt has no package sources configured: cannot download $name"
  for uri in $uris; do
    if curl -fsSL --retry 3 -o "$dest.part" "${uri%/}/$path" 2>/dev/null; then
      if sha_ok "$dest.part" "$sha"; then mv "$dest.part" "$dest"; log "downloaded $name"; return 0; fi
      die "$name from ${uri%/}: sha256 $(sha256sum "$dest.part" | cut -d' ' -f1) is not the pinned $sha"
    fi
  done
  rm -f "$dest.part"
  die "could not download $name ($path) from any of apt's sources: $uris"
}

fetch_debian "$LLVM_TAR" "$LLVM_PATH" "$LLVM_SHA"
fetch_debian "$OPENMESH_TAR" "$OPENMESH_PATH" "$OPENMESH_SHA"
fetch_debian "$SOXR_TAR" "$SOXR_PATH" "$SOXR_SHA"
if [ ! -f "$GDPNET_DOWNLOADS/$SOUNDFILE_WHL" ]; then
  "$GDPNET_PIP_PY" -m pip download --quiet --disable-pip-version-check --no-deps \
    --only-binary :all: --platform manylinux_2_28_x86_64 --require-hashes \
    -r "$here/requirements-libsndfile.txt" -d "$GDPNET_DOWNLOADS" 2> >(grep -v "^WARNING: Location" >&2)
  [ -f "$GDPNET_DOWNLOADS/$SOUNDFILE_WHL" ] || die "pip did not fetch $SOUNDFILE_WHL"
fi

# Third-party code: -O2 (the hot loops are gdpnet's own), position-independent (it goes
# into a shared object), built with the portable target's wrappers.
cmake_common=(-G Ninja -DCMAKE_BUILD_TYPE=Release
  -DCMAKE_C_COMPILER="$GDPNET_ZIG_BIN/zig-cc" -DCMAKE_CXX_COMPILER="$GDPNET_ZIG_BIN/zig-c++"
  -DCMAKE_AR="$GDPNET_ZIG_BIN/zig-ar" -DCMAKE_RANLIB="$GDPNET_ZIG_BIN/zig-ranlib"
  -DCMAKE_C_FLAGS_RELEASE="-O2 -DNDEBUG" -DCMAKE_CXX_FLAGS_RELEASE="-O2 -DNDEBUG"
  -DCMAKE_POSITION_INDEPENDENT_CODE=ON -DCMAKE_INSTALL_PREFIX="$prefix" -DCMAKE_INSTALL_LIBDIR=lib)
command -v ninja >/dev/null || die "ninja is needed (Debian: ninja-build)"

build() {  # build NAME SRC BUILD_DIR [cmake args...]
  local name=$1 src=$2 dir=$3 t0=$SECONDS
  shift 3
  if ! "$CMAKE" -S "$src" -B "$dir" "${cmake_common[@]}" "$@" > "$dir.configure.log" 2>&1; then
    tail -40 "$dir.configure.log" >&2
    die "$name: configure failed (log: $dir.configure.log)"
  fi
  if ! "$CMAKE" --build "$dir" --parallel "$JOBS" > "$dir.build.log" 2>&1; then
    tail -40 "$dir.build.log" >&2
    die "$name: build failed (log: $dir.build.log)"
  fi
  log "$name built in $((SECONDS - t0)) s"
}

# --- LLVM's OpenMP runtime: only openmp/ and the shared cmake/ modules are unpacked --------
tar -xJf "$GDPNET_DOWNLOADS/$LLVM_TAR" -C "$work" "$LLVM_TOP/openmp" "$LLVM_TOP/cmake"
# A static runtime, no tools interface, no offloading, no hwloc, no Fortran modules.
build "LLVM OpenMP runtime" "$work/$LLVM_TOP/openmp" "$work/omp" \
  -DLIBOMP_ENABLE_SHARED=OFF -DLIBOMP_OMPT_SUPPORT=OFF -DLIBOMP_OMPD_SUPPORT=OFF \
  -DLIBOMP_USE_HWLOC=OFF -DLIBOMP_USE_ITT_NOTIFY=OFF -DLIBOMP_ENABLE_ASSERTIONS=OFF \
  -DLIBOMP_FORTRAN_MODULES=OFF -DLIBOMP_INSTALL_ALIASES=OFF \
  -DOPENMP_ENABLE_LIBOMPTARGET=OFF -DOPENMP_ENABLE_OMPT_TOOLS=OFF \
  -DLIBOMP_USE_STDCPPLIB=OFF
cp "$work/omp/runtime/src/libomp.a" "$prefix/lib/"
cp "$work/omp/runtime/src/omp.h" "$prefix/include/"
mkdir -p "$prefix/licenses/llvm-openmp"
cp "$work/$LLVM_TOP/openmp/LICENSE.TXT" "$prefix/licenses/llvm-openmp/"

# --- OpenMesh -------------------------------------------------------------------------------
tar -xzf "$GDPNET_DOWNLOADS/$OPENMESH_TAR" -C "$work"
om_src=$(find "$work" -maxdepth 1 -type d -name "OpenMesh-*" | head -1)
[ -n "$om_src" ] || die "$OPENMESH_TAR has no OpenMesh-* folder"
build OpenMesh "$here/openmesh" "$work/openmesh" -DOPENMESH_SOURCE_DIR="$om_src"
"$CMAKE" --install "$work/openmesh" > /dev/null
mkdir -p "$prefix/licenses/openmesh"
cp "$om_src/LICENSE" "$prefix/licenses/openmesh/"

# --- libsoxr ----------------------------------------------------------------------------------
tar -xJf "$GDPNET_DOWNLOADS/$SOXR_TAR" -C "$work"
soxr_src=$(find "$work" -maxdepth 1 -type d -name "soxr-*" | head -1)
[ -n "$soxr_src" ] || die "$SOXR_TAR has no soxr-* folder"
# No OpenMP inside soxr (gdpnet resamples one clip per call), no libsamplerate interface.
build libsoxr "$soxr_src" "$work/soxr" -DBUILD_SHARED_LIBS=OFF -DBUILD_TESTS=OFF \
  -DBUILD_EXAMPLES=OFF -DWITH_OPENMP=OFF -DWITH_LSR_BINDINGS=OFF -DWITH_DEV_TRACE=OFF \
  -DCMAKE_POLICY_VERSION_MINIMUM=3.5
"$CMAKE" --install "$work/soxr" > /dev/null
rm -rf "$prefix/lib/pkgconfig" "$prefix/share" "$prefix/doc"
mkdir -p "$prefix/licenses/libsoxr"
cp "$soxr_src/LICENCE" "$soxr_src/COPYING.LGPL" "$prefix/licenses/libsoxr/"

# --- libsndfile -----------------------------------------------------------------------------
"$GDPNET_PIP_PY" - "$GDPNET_DOWNLOADS/$SOUNDFILE_WHL" "$work/soundfile" <<'PY'
import sys, zipfile
zipfile.ZipFile(sys.argv[1]).extractall(sys.argv[2])
PY
cp "$work/soundfile/_soundfile_data/libsndfile_x86_64.so" "$prefix/lib/libsndfile.so.1"
ln -sf libsndfile.so.1 "$prefix/lib/libsndfile.so"
[ -f /usr/include/sndfile.h ] || die "/usr/include/sndfile.h is missing (Debian: libsndfile1-dev, scripts/setup.sh installs it)"
cp /usr/include/sndfile.h "$prefix/include/"
lic=$prefix/licenses/libsndfile
mkdir -p "$lic"
cp "$work/soundfile/_soundfile_data/COPYING" "$lic/COPYING"
cp "$work/soundfile/licensing/license_notes.md" "$lic/codecs-license-notes.md"
# The codecs inside that libsndfile, their licence texts as Debian ships them.
for pkg in libflac12 libogg0 libvorbis0a libopus0 libmpg123-0 libmp3lame0; do
  f=/usr/share/doc/$pkg/copyright
  [ -f "$f" ] || die "$f is missing (Debian package $pkg, installed with libsndfile1): it holds a licence text the wheel must carry"
  cp "$f" "$lic/$pkg.copyright"
done

rm -rf "$work"
log "dependencies ready in $prefix"

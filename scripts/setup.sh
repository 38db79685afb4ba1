#!/usr/bin/env bash
# Installs every Debian 12 package the project needs (build, tests, Blender, audio, docs,
# and scripts/sanitize.sh's clang, its sanitizer runtimes and LLVM's OpenMP with libarcher).
# Safe to run again: apt-get skips what is already installed.
set -euo pipefail
PKGS=(
  build-essential cmake ninja-build pkg-config binutils curl ca-certificates git xz-utils
  libeigen3-dev libopenmesh-dev libgtest-dev nlohmann-json3-dev
  pybind11-dev python3-dev python3-numpy python3-pytest python3-setuptools python3-pip python3-venv
  libsndfile1-dev libsoxr-dev libespeak-ng-dev espeak-ng-data ffmpeg
  festival festlex-cmu festlex-poslex festvox-kallpc16k festvox-kdlpc16k festvox-us-slt-hts flite
  blender python3-matplotlib xvfb xauth
  clang libclang-rt-14-dev libomp-14-dev
)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PKGS[@]} packages already installed"
  exit 0
fi
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO=sudo
echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"

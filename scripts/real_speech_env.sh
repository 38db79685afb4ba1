#!/usr/bin/env bash
# Makes the virtual environment of the forced aligner of the real-speech check
# (docs/real-speech.md): Debian's Python 3.11 with a pinned PyPI pocketsphinx 5 (a manylinux
# wheel for CPython 3.11; its default US English acoustic model and dictionary come with it).
#
#   bash scripts/real_speech_env.sh          # makes .venv-align/ in the repository root
#   .venv-align/bin/python -m gdpnet align-real [--clips ...] [--out data/real/alignments]
#
# The environment sees Debian's packages (numpy) through --system-site-packages and the
# repository's gdpnet through PYTHONPATH or the working directory. It is complete once its
# marker file `.gdpnet-ready` exists; an interrupted install is removed and made again.
# $GDPNET_ALIGN_ENV overrides the folder, $GDPNET_ALIGN_PYTHON the base Python.
set -euo pipefail
cd "$(dirname "$0")/.."

PIN="pocketsphinx==5.1.1"
env="${GDPNET_ALIGN_ENV:-.venv-align}"
base="${GDPNET_ALIGN_PYTHON:-/usr/bin/python3}"

if ! "$base" -c 'import sys, venv; sys.exit(sys.version_info[:2] < (3, 8))' 2>/dev/null; then
  echo "real_speech_env.sh: $base is not a Python >= 3.8 with venv (set GDPNET_ALIGN_PYTHON)" >&2
  exit 1
fi
if [ -f "$env/.gdpnet-ready" ]; then
  echo "real_speech_env.sh: $PIN ready in $env"
  exit 0
fi
rm -rf "$env"
echo "real_speech_env.sh: installing $PIN into $env"
"$base" -m venv --system-site-packages "$env"
"$env/bin/python" -m pip install -q --disable-pip-version-check --no-input --only-binary=:all: "$PIN"
"$env/bin/python" -c "import pocketsphinx, numpy; pocketsphinx.get_model_path()"
touch "$env/.gdpnet-ready"
echo "real_speech_env.sh: $PIN ready in $env"

#!/usr/bin/env bash
# Rebuilds the ready model the package ships, from scratch, with the project's own commands
# on the built-in demo head and its synthetic espeak-ng voices (no FLAME data):
#
#   bash scripts/ready_model.sh [OUT_DIR]          writes OUT_DIR/ready.safetensors and
#                                                  OUT_DIR/ready.json (default gdpnet/models/)
#   bash scripts/ready_model.sh --check [REF_DIR]  rebuilds into a temporary folder and compares
#                                                  with REF_DIR's model (default gdpnet/models/):
#                                                  bytes, tensors, metadata; exit 0 when identical
#
# Steps (scripts/ready_model.py runs them, each its own process):
#   python3 -m gdpnet synth --demo-head --subjects 12 --sentences 20 --seed 0 --no-cross-language
#   python3 -m gdpnet train --variant f --epochs 20 --seed 0 --threads 2   (MGCN latents first)
#   python3 -m gdpnet eval --split test --baseline
# Seeds and the thread count (2, whatever the machine has) are fixed: a rebuild on the same
# machine writes the same model file, byte for byte. The MGCN latents and the 20 epochs take
# most of the time (times in ready.json, docs/ready-model.md).
# Options for trial runs (not the shipped model): --subjects N --sentences N --epochs N,
# --keep-work (keep the temporary corpus). Needs the developer build: bash scripts/build.sh.
# docs/ready-model.md describes the model, its figures and its limits.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=/usr/bin/python3
if ! PYTHONPATH=$PWD "$PY" -c "import gdpnet" 2>/dev/null; then
  echo "ready_model.sh: the native module is not built here: run 'bash scripts/build.sh' first" >&2
  exit 2
fi
if ! PYTHONPATH=$PWD "$PY" -c "import gdpnet; gdpnet.synthesize('a')" >/dev/null 2>&1; then
  echo "ready_model.sh: this build cannot speak (no espeak-ng): the corpus needs it (bash scripts/setup.sh," \
       "then bash scripts/build.sh)" >&2
  exit 2
fi
exec env PYTHONPATH="$PWD" "$PY" scripts/ready_model.py "$@"

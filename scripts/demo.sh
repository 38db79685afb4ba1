#!/usr/bin/env bash
# The main job, from a fresh clone: set-up and build, then a new sentence baked with the
# shipped ready model onto two characters (the demo head in the model's own topology, and a
# head with its own ARKit-style shape keys, by retargeting), with the sound, saved as a
# .blend, and a contact sheet of both at the sentence's phonemes.
#
#   bash scripts/demo.sh [OUT_DIR]        (default: demo_out/ in the repository)
#
# Environment: DEMO_TEXT (the sentence), DEMO_VOICE (espeak-ng voice, default m3),
# DEMO_MODEL (a model file instead of the ready model), DEMO_ENGINE (cycles or workbench),
# DEMO_SKIP_SETUP=1 to skip apt and the build. Training the model yourself is a second
# command: bash scripts/ready_model.sh (docs/ready-model.md).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
OUT=$(mkdir -p "${1:-$ROOT/demo_out}" && cd "${1:-$ROOT/demo_out}" && pwd)
PY=/usr/bin/python3
export PYTHONPATH=$ROOT${PYTHONPATH:+:$PYTHONPATH}
TEXT=${DEMO_TEXT:-"Bob may buy a warm loaf of bread, five blue plums and a cup of coffee for Mum."}
START=$(date +%s)
step() { echo; echo "== $* ($(( $(date +%s) - START )) s)"; }

if [ "${DEMO_SKIP_SETUP:-0}" != 1 ]; then
  step "set-up and build"
  bash scripts/setup.sh
  bash scripts/build.sh
fi
MAIN_START=$(date +%s)

step "a new sentence, with its phoneme timing"
$PY -m gdpnet speak "$TEXT" --out "$OUT/sentence.wav" --phonemes "$OUT/sentence.json" --voice "${DEMO_VOICE:-m3}"
$PY -m gdpnet info "${DEMO_MODEL:-$($PY -c 'import gdpnet; print(gdpnet.ready_model_path())')}" | sed -n '1,8p'

step "bake onto the demo head and an ARKit-keyed head, with sound; render the contact sheet"
blender -b --factory-startup --python-exit-code 1 -P "$ROOT/scripts/demo_scene.py" -- \
  --audio "$OUT/sentence.wav" --phonemes "$OUT/sentence.json" --out "$OUT/demo.blend" \
  --sheet "$OUT/contact_sheet.png" --engine "${DEMO_ENGINE:-cycles}" ${DEMO_MODEL:+--model "$DEMO_MODEL"}

step "done: the bake took $(( $(date +%s) - MAIN_START )) s after set-up and build"
cat <<EOF
Outputs in $OUT:
  demo.blend          both characters with the baked animation and the sound strip (open in Blender, press Space)
  contact_sheet.png   both characters at the sentence's open vowels, /m b p/, /f v/ and rounded vowels
  sentence.wav        the sentence (sentence.json: its phonemes and their times)
Your own character: docs/retarget.md. Training the model again: bash scripts/ready_model.sh.
EOF

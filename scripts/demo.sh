#!/usr/bin/env bash
# The main job, from a fresh clone: set-up, build, a synthetic corpus on the built-in demo
# head, training, a new sentence baked into a .blend with its sound, and a contact sheet.
#
#   bash scripts/demo.sh [OUT_DIR]        (default: demo_out/ in the repository)
#
# Environment: DEMO_EPOCHS (default 20), DEMO_SUBJECTS (12), DEMO_SENTENCES (20),
# DEMO_TEXT (the sentence to animate), DEMO_SKIP_SETUP=1 to skip apt and the build.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
OUT=$(mkdir -p "${1:-$ROOT/demo_out}" && cd "${1:-$ROOT/demo_out}" && pwd)
PY=/usr/bin/python3
export PYTHONPATH=$ROOT${PYTHONPATH:+:$PYTHONPATH}
TEXT=${DEMO_TEXT:-"Every morning the baker brings warm bread to the little village shop."}
START=$(date +%s)
step() { echo; echo "== $* ($(( $(date +%s) - START )) s)"; }

if [ "${DEMO_SKIP_SETUP:-0}" != 1 ]; then
  step "set-up and build"
  bash scripts/setup.sh
  bash scripts/build.sh
fi

step "synthetic corpus on the demo head"
rm -rf "$OUT/corpus"
$PY -m gdpnet synth --demo-head --out "$OUT/corpus" --subjects "${DEMO_SUBJECTS:-12}" \
  --sentences "${DEMO_SENTENCES:-20}" --seed 0 --no-cross-language

step "training: variant (f) = dense + attention + geometry constraint (MGCN latents, normalised HSIC)"
$PY -m gdpnet train --data "$OUT/corpus" --out "$OUT/model.safetensors" --variant f \
  --epochs "${DEMO_EPOCHS:-20}" --seed 0 --report "$OUT/train.json"
$PY -m gdpnet eval --model "$OUT/model.safetensors" --data "$OUT/corpus" --split test --baseline

step "a sentence that is not in the corpus"
$PY -m gdpnet speak "$TEXT" --out "$OUT/sentence.wav" --voice m3
$PY -c "import gdpnet, sys; h = gdpnet.demo_head(); gdpnet.write_mesh(sys.argv[1], h['vertices'], h['faces'])" \
  "$OUT/head.ply"

step "bake into a .blend with its sound, and render a contact sheet"
blender -b --factory-startup --python-exit-code 1 -P "$ROOT/scripts/bake.py" -- \
  --model "$OUT/model.safetensors" --audio "$OUT/sentence.wav" --mesh "$OUT/head.ply" \
  --out "$OUT/demo.blend" --mode basis --fps 24 --preview "$OUT/contact_sheet.png" \
  --engine cycles --preview-frames 12 --preview-size 200 --preview-focus mouth --preview-yaw 15

step "done"
cat <<EOF
Outputs in $OUT:
  demo.blend          the head with the baked animation and the sound strip (open in Blender, press Space)
  contact_sheet.png   frames of the baked animation
  model.safetensors   the trained model (python3 -m gdpnet info $OUT/model.safetensors)
  sentence.wav        the new sentence; corpus/ the synthetic training corpus; train.json the training history
EOF

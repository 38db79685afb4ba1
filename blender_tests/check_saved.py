"""Checks that a saved bake animates by itself, with the add-on absent:

    blender -b --factory-startup FILE.blend --python-exit-code 1 -P check_saved.py -- \
        --object NAME --expected EXPECTED.npy --start N
    python check_saved.py -- --blend FILE.blend --object NAME --expected EXPECTED.npy --start N

(the second in a Python with the bpy module, which has no ``blender FILE`` command line:
``--blend`` opens the file). gdpnet and the add-on must not be importable here, yet the
evaluated mesh at every baked frame must equal EXPECTED (J, N, 3) within 1e-5 m and
differ from the rest shape. Only bpy and NumPy are used.
"""
import argparse
import importlib.util
import os
import sys

import bpy
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mesh_eval  # noqa: E402  (bpy and NumPy only)

if "--" in sys.argv:
    argv = sys.argv[sys.argv.index("--") + 1:]
else:
    argv = [] if bpy.app.binary_path else sys.argv[1:]
p = argparse.ArgumentParser()
p.add_argument("--blend", help="open this .blend first")
p.add_argument("--object", required=True)
p.add_argument("--expected", required=True)
p.add_argument("--start", type=int, required=True)
args = p.parse_args(argv)
if args.blend:
    bpy.ops.wm.open_mainfile(filepath=args.blend, load_ui=False)

problems = []
for mod in ("gdpnet", "gdpnet_blender"):
    if importlib.util.find_spec(mod) is not None:
        problems.append(f"{mod} is importable: the check would not prove the file stands alone")
if any(a.module.startswith("gdpnet") for a in bpy.context.preferences.addons):
    problems.append("a gdpnet add-on is enabled")
obj = bpy.data.objects[args.object]
ref = np.load(args.expected)
rest = np.empty(len(obj.data.vertices) * 3, np.float32)
obj.data.shape_keys.reference_key.data.foreach_get("co", rest)
rest = rest.reshape(-1, 3)
worst, moved = mesh_eval.deviation(obj, ref, args.start, rest)
if worst > 1e-5:
    problems.append(f"max error {worst:.3g} m against the prediction")
if moved < 1e-3:
    problems.append(f"the mesh hardly moves ({moved:.3g} m): not animated")
print(f"check_saved: Blender {bpy.app.version_string}: {len(ref)} frames, max error {worst:.3g} m, max motion {moved:.3g} m")
for msg in problems:
    print(f"check_saved: FAIL {msg}")
sys.exit(1 if problems else 0)

"""Blender side of test_zip.py: installs and enables the add-on zip in the user scripts
folder of BLENDER_USER_SCRIPTS (no PYTHONPATH: only the zip's vendored gdpnet exists),
then bakes the demo head with the Bake operator and checks every frame. With --bundled
(a portable build, whose libraries are in vendor/gdpnet.libs) it also checks that those
libraries, not the system's, are the ones loaded.

    BLENDER_USER_SCRIPTS=DIR blender -b --factory-startup --python-exit-code 1 -P zip_check.py -- \
        --zip gdpnet_blender.zip --model M --audio A [--bundled]
"""
import argparse
import os
import sys

import addon_utils
import bpy
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mesh_eval  # noqa: E402  (bpy and NumPy only: no gdpnet on the path)

argv = sys.argv[sys.argv.index("--") + 1:]
p = argparse.ArgumentParser()
p.add_argument("--zip", required=True)
p.add_argument("--model", required=True)
p.add_argument("--audio", required=True)
p.add_argument("--bundled", action="store_true", help="the zip vendors gdpnet.libs: check they are loaded")
args = p.parse_args(argv)

bpy.ops.preferences.addon_install(filepath=args.zip, overwrite=True)
mod = addon_utils.enable("gdpnet_blender", default_set=True, handle_error=None)
assert mod is not None, "the add-on did not enable"
user = os.path.realpath(os.environ["BLENDER_USER_SCRIPTS"])
assert os.path.realpath(mod.__file__).startswith(user), f"add-on loaded from {mod.__file__}"
gdpnet = mod._deps.gdpnet()
for m in (gdpnet, gdpnet._native):
    assert os.path.realpath(m.__file__).startswith(user), f"{m.__name__} loaded from {m.__file__}"
libs = os.path.join(os.path.dirname(os.path.realpath(gdpnet.__file__)), os.pardir, "gdpnet.libs")
libs = os.path.realpath(libs)
with open("/proc/self/maps") as f:
    mapped = sorted({ln.split()[-1] for ln in f if ".so" in ln.split()[-1]})
bundled = [os.path.basename(p) for p in mapped if p.startswith(libs + os.sep)]
if args.bundled:
    assert os.path.isdir(libs), f"no {libs}"
    assert bundled, f"none of the vendored libraries ({sorted(os.listdir(libs))}) is loaded"

bpy.ops.object.select_all(action="SELECT")
bpy.ops.object.delete()
head = gdpnet.demo_head()
me = bpy.data.meshes.new("head")
me.from_pydata(head["vertices"].tolist(), [], head["faces"].tolist())
obj = bpy.data.objects.new("head", me)
bpy.context.scene.collection.objects.link(obj)
bpy.context.view_layer.objects.active = obj
scene = bpy.context.scene
scene.render.fps, scene.render.fps_base = 30, 1.001
s = scene.gdpnet
s.model_path, s.audio_path, s.style, s.start_frame = args.model, args.audio, "carol", 3
assert bpy.ops.gdpnet.bake() == {"FINISHED"}

model = gdpnet.Model.load(args.model)
ref = model.predict(gdpnet.audio_features(args.audio, fps=model.fps), head["vertices"], style="carol")
ref = gdpnet.bake.resample(ref, model.fps, 30 / 1.001)
worst, _ = mesh_eval.deviation(obj, ref, 3)
assert worst <= 1e-5, f"max error {worst}"
assert np.abs(ref - head["vertices"]).max() > 1e-3, "the prediction hardly moves"
info = dict(getattr(gdpnet._native, "build_info", {}))
print(f"zip_check: Blender {bpy.app.version_string}: add-on and gdpnet from {user} (module for "
      f"{info.get('isa', '?')}, glibc {info.get('glibc_headers', '?')}); bundled libraries loaded: "
      f"{', '.join(bundled) or 'none (developer build)'}; {len(ref)} frames, max error {worst:.3g} m")

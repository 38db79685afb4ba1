"""The main job's Blender half: one sentence baked onto two characters, with its sound, and
a phoneme contact sheet of both.

    blender -b --factory-startup --python-exit-code 1 -P scripts/demo_scene.py -- \
        --audio sentence.wav --phonemes sentence.json --out demo.blend --sheet contact_sheet.png \
        [--model M.safetensors] [--engine cycles|workbench] [--cell 256] [--per-class 2]

The characters (gdpnet.characters, made in code):

* "Demo head": the ready model's own head, baked in its topology (basis mode: exact);
* "ARKit head": a head with its own 52 ARKit-style shape keys, in Blender's z-up frame,
  baked by retargeting onto those keys (docs/retarget.md), placed beside the first.

Both bakes use the lip seal (gdpnet.lipseal) from the sentence's phoneme timing: the lips
shut over every /m b p/ (``--no-seal``: as the model predicts them).

Both are coloured by the demo head's face regions; the sheet has one row per character and
one column per phoneme frame picked from the sentence's phoneme timing (gdpnet.phonemes:
open vowels, /m b p/, /f v/, rounded vowels), each labelled with its phoneme and time.
"""
import argparse
import math
import os
import sys
import time

_repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(_repo, "addon"))
sys.path.append(_repo)

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from gdpnet_blender import baking, preview  # noqa: E402
from gdpnet_blender._deps import gdpnet  # noqa: E402


def args_after_dashes():
    return sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []


def make_object(scene, name, ch, location, turn_up=False):
    """A mesh object of a character dict (vertices, faces, keys, regions)."""
    me = bpy.data.meshes.new(name)
    me.from_pydata(np.asarray(ch["vertices"]).tolist(), [], np.asarray(ch["faces"]).tolist())
    me.validate(verbose=False)
    me.polygons.foreach_set("use_smooth", [True] * len(me.polygons))
    me.update()
    obj = bpy.data.objects.new(name, me)
    obj.location = location
    if turn_up:  # FLAME's y-up data, turned to Blender's z up by the object's rotation
        obj.rotation_euler = (math.pi / 2, 0.0, 0.0)
    scene.collection.objects.link(obj)
    if ch.get("keys"):
        obj.shape_key_add(name="Basis", from_mix=False)
        for key, co in ch["keys"].items():
            kb = obj.shape_key_add(name=key, from_mix=False)
            kb.data.foreach_set("co", np.asarray(co, np.float32).reshape(-1))
            kb.value = 0.0
    if ch.get("regions") is not None:
        preview.region_colours(obj, ch["regions"], ch["region_names"])
    else:
        me.materials.append(preview.skin_material())
    return obj


def main():
    p = argparse.ArgumentParser(prog="demo_scene.py")
    p.add_argument("--audio", required=True)
    p.add_argument("--phonemes", required=True, help="the sentence's phoneme timing (gdpnet speak --phonemes)")
    p.add_argument("--out", required=True, help=".blend to write")
    p.add_argument("--sheet", required=True, help="contact sheet PNG to write")
    p.add_argument("--model", help="model file (default: the shipped ready model)")
    p.add_argument("--engine", choices=("cycles", "workbench"), default="cycles")
    p.add_argument("--cell", type=int, default=256, help="pixels per sheet cell")
    p.add_argument("--samples", type=int, default=16, help="Cycles samples")
    p.add_argument("--per-class", type=int, default=2, help="frames per phoneme class on the sheet")
    p.add_argument("--fps", type=int, default=30)
    p.add_argument("--no-seal", action="store_true",
                   help="the lips as the model predicts them (default: the lip seal from --phonemes)")
    a = p.parse_args(args_after_dashes())
    g = gdpnet()
    from gdpnet import characters, phonemes

    t0 = time.perf_counter()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = a.fps, 1.0
    demo = g.demo_head()
    names = demo.get("region_names")
    head = dict(vertices=demo["vertices"], faces=demo["faces"], keys={}, regions=demo.get("regions"),
                region_names=names)
    arkit = characters.to_blender(characters.arkit_head())
    arkit["region_names"] = names
    objs = [make_object(scene, "Demo head", head, (0, 0, 0), turn_up=True),
            make_object(scene, "ARKit head", arkit, (0.3, 0, 0))]
    model = a.model or g.ready_model_path()
    recs = []
    for i, obj in enumerate(objs):
        rec = baking.bake(obj, model, audio=a.audio, scene=scene, start_frame=1, add_sound=(i == 0),
                          fit_range=True, target="topology" if i == 0 else "keys", keys="arkit",
                          seal=None if a.no_seal else a.phonemes)
        recs.append(rec)
        what = rec["mode"] if rec["mode"] != "retarget" else f"{len(rec['driven'])} of its own keys"
        if rec.get("lip_seal"):
            what += f", lip seal over {rec['lip_seal']['bilabials']} bilabials"
        print(f"demo: '{obj.name}': {rec['frames']} frames baked ({what})", flush=True)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(a.out), check_existing=False)
    t1 = time.perf_counter()
    utt = phonemes.read_phonemes(a.phonemes)
    cells = phonemes.pick_frames(utt["phonemes"], a.fps, start_frame=1, per_class=a.per_class,
                                 duration_s=utt.get("seconds"))
    out = preview.phoneme_sheet(scene, objs, cells, a.sheet, size=a.cell, engine=a.engine, samples=a.samples)
    print(f"demo: {a.out} saved in {t1 - t0:.1f} s; contact sheet {a.sheet} ({out['columns']} phoneme "
          f"frames x {out['rows']} characters) in {time.perf_counter() - t1:.1f} s", flush=True)


if __name__ == "__main__":
    main()
